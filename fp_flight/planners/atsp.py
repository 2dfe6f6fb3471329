"""Open asymmetric TSP from a fixed start, solved with OR-Tools' routing solver."""

from __future__ import annotations

import numpy as np
from ortools.constraint_solver import pywrapcp, routing_enums_pb2

COST_SCALE = 1000.0  # OR-Tools wants integer arc costs: cost units -> milli-units


def solve_open_atsp(cost: np.ndarray, time_limit_s: float = 0.05) -> list[int]:
    """Visiting order of nodes 1..M starting at node 0, minimising the summed ``cost[i, j]``.

    ``cost`` is (M+1, M+1), non-negative, asymmetric allowed; the path is open (it does not
    return to node 0). Returns the M node indices (1-based, node 0 omitted) in visiting order.
    Guided local search within ``time_limit_s`` (exact on the handful of nodes used here).
    """
    n = len(cost)
    if n <= 1:
        return []
    if n == 2:
        return [1]
    c = np.rint(np.clip(np.nan_to_num(cost, nan=1e6, posinf=1e6), 0, 1e6) * COST_SCALE)
    c = c.astype(np.int64)
    c[:, 0] = 0  # open path: ending anywhere is free
    manager = pywrapcp.RoutingIndexManager(n, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    table = c.tolist()

    def arc(i: int, j: int) -> int:
        return table[manager.IndexToNode(i)][manager.IndexToNode(j)]

    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitCallback(arc))
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
    params.time_limit.FromMilliseconds(max(1, int(time_limit_s * 1000)))
    solution = routing.SolveWithParameters(params)
    if solution is None:  # cannot happen on a complete graph; fall back to cheapest-first
        return [int(i) for i in np.argsort(c[0, 1:], kind="stable") + 1]
    order, index = [], routing.Start(0)
    index = solution.Value(routing.NextVar(index))
    while not routing.IsEnd(index):
        order.append(manager.IndexToNode(index))
        index = solution.Value(routing.NextVar(index))
    return order


def path_cost(cost: np.ndarray, order: list[int]) -> float:
    """Summed cost of the open path 0 -> order[0] -> order[1] ... (no return)."""
    stops = [0, *order]
    return float(sum(cost[a, b] for a, b in zip(stops[:-1], stops[1:], strict=True)))
