"""Target selection once per planning round: greedy, FroShe-like and FAME-like, each +-FP.

    from fp_flight.planners import PlanningContext, PeerInfo, make_planner
    planner = make_planner(mission.planner, mission.limits, seed=mission.seed + drone_id)
    choice = planner.choose(PlanningContext(
        drone_id=drone_id, position=position, velocity=velocity,
        viewpoints_positions=vp_positions, viewpoint_yaws=vp_yaws, gains=gains,
        distances=distances, priorities=priorities, peers=peers,
        current_target=current_target, excluded=excluded))
    if choice is not None: fly to choice.target, yaw choice.yaw (rad)

``separation_velocity`` is the inter-drone safety correction for velocity setpoints.
"""

from fp_flight.planners.atsp import solve_open_atsp
from fp_flight.planners.context import (
    Choice,
    PeerInfo,
    PlanningContext,
    near_any,
    targets_left_to_peers,
)
from fp_flight.planners.factory import Planner, make_planner
from fp_flight.planners.fame import FamePlanner, FameWeights
from fp_flight.planners.froshe import FroShePlanner
from fp_flight.planners.greedy import GreedyPlanner, GreedyWeights, choose_target, greedy_scores
from fp_flight.planners.separation import separation_velocity

__all__ = [
    "Choice",
    "FamePlanner",
    "FameWeights",
    "FroShePlanner",
    "GreedyPlanner",
    "GreedyWeights",
    "PeerInfo",
    "Planner",
    "PlanningContext",
    "choose_target",
    "greedy_scores",
    "make_planner",
    "near_any",
    "separation_velocity",
    "solve_open_atsp",
    "targets_left_to_peers",
]
