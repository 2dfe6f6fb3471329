"""Frontier Prioritization (the paper's Sec. II-B): viewpoints, gains, DP-GMM priorities.

    from fp_flight.fp import FrontierPrioritizer, Priorities
    fp = FrontierPrioritizer()            # fast setting; FrontierPrioritizer.paper() = paper
    pr = fp.prioritize(positions, gains, robot_position)
    target = pr.positions[pr.order[0]]
"""

from fp_flight.fp.priorities import Priorities
from fp_flight.fp.prioritizer import FrontierPrioritizer

__all__ = ["FrontierPrioritizer", "Priorities"]
