"""FAME-like target selection: explorer/collector roles, costs, ATSP order (paper Sec. II-C).

Per candidate viewpoint xi (reachable, not excluded, gain > 0) the cost (lower is better) is

    J = w_d * J_D + w_v * J_V + w_l * J_L + J_C

- ``J_D = d / d_max``: routed distance (m) over the largest candidate distance;
- ``J_V = angle(v, xi - x) / pi``: the change of heading (0 when flying on, 1 when turning
  back); 0 when the drone is slower than 0.1 m/s;
- ``J_L``: label cost, 0 for candidates of the current role, 1 for the others;
- ``J_C = kappa_a * U_a + kappa_r * sum_k [U_r(xi, target_k) + U_r(xi, x_k)]`` over alive
  peers k. The drone's assigned area is its Voronoi cell among the alive team's positions:
  ``U_a = clip((|xi - x| - min_k |xi - x_k|) / area_scale, 0, 1)`` is 0 inside the own cell
  and grows outside it. ``U_r(xi, p) = exp(-|xi - p|^2 / (2 sigma_r^2))``, sigma_r in m.
  With FP the attraction becomes ``-kappa_fp * P(k_c, I | xi) / P_max`` (normalised by the
  max over candidates because the raw joint probability is ~1/N^2).

Roles. Candidates are grouped by single linkage (``island_link`` m); an *island* is a group of
at most ``island_members`` viewpoints — a small pocket of frontier left behind. The drone is a
*collector* when an island lies behind it (angle to its velocity > 90 deg, or any direction
when hovering) within ``collect_radius`` routed metres, or when only islands remain; else an
*explorer*. The role's own label then costs 0 in ``J_L``.

Order. The ``top`` cheapest candidates are ordered by an open asymmetric TSP from the drone
(OR-Tools CP-SAT, exact): arc drone->j costs ``J_j`` (all terms); arc i->j between viewpoints
costs the travel only, ``w_d * |xi_i - xi_j| / d_max + w_v * turn(i->j)`` (euclidean:
routed distances are only known from the drone; turn: the heading change at i, arriving
along the drone->i direction). A viewpoint's label and collaboration costs thus decide where
the tour starts, and the rest of the tour is the cheapest way on through the others (as in
FAME/FUEL, where the tour is a travel-time ATSP). The target is the first stop. The current
target gets a ``switch_margin`` bonus on its arc from the drone (hysteresis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from fp_flight.planners.atsp import solve_open_atsp
from fp_flight.planners.context import Choice, PlanningContext, Role

MIN_SPEED = 0.1  # m/s below which the drone has no heading for J_V


@dataclass(frozen=True)
class FameWeights:
    """Weights of the FAME-like costs; distances in metres."""

    w_d: float = 1.0
    w_v: float = 0.3
    w_l: float = 1.0
    kappa_a: float = 1.0
    kappa_r: float = 1.0
    kappa_fp: float = 1.0
    area_scale: float = 5.0
    sigma_r: float = 3.0
    island_link: float = 2.0
    island_members: int = 3
    collect_radius: float = 6.0
    top: int = 6
    switch_margin: float = 0.1
    same_radius: float = 0.5
    tsp_time_limit_s: float = 0.5


@dataclass(frozen=True)
class FameCosts:
    """Costs of the candidates of one round: ``total`` (n,) J, the role, ``d_max`` m."""

    total: np.ndarray
    role: Role
    d_max: float


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (rad) between rows of ``a`` and ``b`` (broadcast), 0 for zero vectors."""
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    cos = np.einsum("...i,...i->...", a, b) / np.maximum(na * nb, 1e-12)
    return np.where((na > 1e-9) & (nb > 1e-9), np.arccos(np.clip(cos, -1, 1)), 0.0)


def islands(positions: np.ndarray, link: float, max_members: int) -> np.ndarray:
    """(n,) bool: member of a single-linkage group (``link`` m) of <= ``max_members``."""
    if len(positions) == 0:
        return np.zeros(0, bool)
    pairs = cKDTree(positions).query_pairs(link, output_type="ndarray")
    n = len(positions)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return np.bincount(labels)[labels] <= max_members


class FamePlanner:
    """Cost-based choice with roles and an ATSP over the best candidates."""

    def __init__(self, fp: bool, weights: FameWeights | None = None) -> None:
        self.fp = fp
        self.w = weights or FameWeights()

    def costs(self, ctx: PlanningContext, cand: np.ndarray) -> FameCosts:
        """J over the candidate indices ``cand`` of a checked context, and the role."""
        w = self.w
        xi = ctx.viewpoints_positions[cand]
        d = ctx.distances[cand]
        d_max = max(float(d.max()), 1e-9)
        j_d = d / d_max
        moving = np.linalg.norm(ctx.velocity) > MIN_SPEED
        heading = _angle(ctx.velocity[None, :], xi - ctx.position) if moving else np.zeros(len(xi))
        j_v = heading / np.pi
        island = islands(xi, w.island_link, w.island_members)
        behind = (heading > np.pi / 2) if moving else np.ones(len(xi), bool)
        role: Role = "collector" if (
            (island & behind & (d <= w.collect_radius)).any() or island.all()) else "explorer"
        j_l = np.where(island == (role == "collector"), 0.0, 1.0)
        peers = [p for p in ctx.peers if p.alive]
        rep = np.zeros(len(xi))
        for p in peers:
            rep += np.exp(-np.sum((xi - p.position) ** 2, axis=1) / (2 * w.sigma_r ** 2))
            if p.target is not None and np.isfinite(p.target).all():
                rep += np.exp(-np.sum((xi - p.target) ** 2, axis=1) / (2 * w.sigma_r ** 2))
        joint = ctx.joint()
        if self.fp:
            if joint is None:
                raise ValueError("fame planner with FP needs ctx.priorities")
            jc = joint[cand]
            attract = -w.kappa_fp * (jc / jc.max() if jc.max() > 0 else np.zeros(len(xi)))
        else:
            own = np.linalg.norm(xi - ctx.position, axis=1)
            nearest = own.copy()
            for p in peers:
                nearest = np.minimum(nearest, np.linalg.norm(xi - p.position, axis=1))
            attract = w.kappa_a * np.clip((own - nearest) / w.area_scale, 0, 1)
        j_c = attract + w.kappa_r * rep
        return FameCosts(total=w.w_d * j_d + w.w_v * j_v + w.w_l * j_l + j_c, role=role,
                         d_max=d_max)

    def choose(self, ctx: PlanningContext) -> Choice | None:
        """First stop of the ATSP over the ``top`` cheapest candidates, or None."""
        ctx = ctx.checked()
        cand = np.flatnonzero(ctx.candidates())
        if self.fp and ctx.priorities is None:
            raise ValueError("fame planner with FP needs ctx.priorities")
        if cand.size == 0:
            return None
        costs = self.costs(ctx, cand)
        total = costs.total
        scores = np.full(ctx.n, -np.inf)
        scores[cand] = -total
        top = np.argsort(total, kind="stable")[: self.w.top]
        first = total[top].copy()
        if ctx.current_target is not None:
            same = np.linalg.norm(ctx.viewpoints_positions[cand[top]] - ctx.current_target,
                                  axis=1) < self.w.same_radius
            first[same] -= self.w.switch_margin
        cost = self.tsp_costs(ctx, cand[top], first - first.min(), costs.d_max)
        order = [int(cand[top[i - 1]]) for i in solve_open_atsp(cost, self.w.tsp_time_limit_s)]
        best = order[0]
        reason = (f"fame{'+fp' if self.fp else ''} {costs.role}: J {total[cand == best][0]:.3f}"
                  f", {len(order)} stops")
        return Choice(index=best, target=ctx.viewpoints_positions[best].copy(),
                      yaw=float(ctx.viewpoint_yaws[best]), scores=scores, reason=reason,
                      role=costs.role, order=tuple(order))

    def tsp_costs(self, ctx: PlanningContext, idx: np.ndarray, first: np.ndarray,
                  d_max: float) -> np.ndarray:
        """(M+1, M+1) non-negative ATSP costs: node 0 the drone, nodes 1..M viewpoints ``idx``."""
        w = self.w
        xi = ctx.viewpoints_positions[idx]
        m = len(idx)
        step = xi[None, :, :] - xi[:, None, :]  # step[i, j] = xi_j - xi_i
        arrive = xi - ctx.position  # heading on arrival at i from the drone
        turn = _angle(arrive[:, None, :], step) / np.pi
        cost = np.zeros((m + 1, m + 1))
        cost[0, 1:] = first
        cost[1:, 1:] = w.w_d * np.linalg.norm(step, axis=2) / d_max + w.w_v * turn
        np.fill_diagonal(cost, 0.0)
        return cost
