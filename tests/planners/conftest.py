"""Hand-made planning rounds: viewpoints with euclidean 'routed' distances from the drone."""

from collections.abc import Callable

import numpy as np
import pytest

from fp_flight.fp import Priorities
from fp_flight.planners import PeerInfo, PlanningContext


def priorities_of(joint: np.ndarray, positions: np.ndarray) -> Priorities:
    """A Priorities carrying the given P(k_c, I | xi) (other fields filler)."""
    joint = np.asarray(joint, float)
    n = len(joint)
    return Priorities(joint=joint, info=np.full(n, 1 / max(n, 1)),
                      coherence=np.full(n, 1 / max(n, 1)), component=0, n_components=1,
                      order=np.argsort(-joint, kind="stable"), means=np.zeros((1, 3)),
                      variances=np.ones((1, 3)), weights=np.ones(1), labels=None,
                      positions=np.asarray(positions, float).reshape(-1, 3))


def context(positions, gains=None, *, position=(0.0, 0.0, 1.2), velocity=(0.0, 0.0, 0.0),
            distances=None, joint=None, peers: list[PeerInfo] | None = None,
            current=None, excluded=None, drone_id: int = 0) -> PlanningContext:
    """A planning round; distances default to euclidean from ``position``; joint=None gives
    uniform-by-gain priorities (so FP planners always get some)."""
    pos = np.asarray(positions, float).reshape(-1, 3)
    n = len(pos)
    own = np.asarray(position, float)
    g = np.ones(n) if gains is None else np.asarray(gains, float)
    d = (np.linalg.norm(pos - own, axis=1) if distances is None
         else np.asarray(distances, float))
    j = (g / max(g.sum(), 1e-9)) / max(n, 1) if joint is None else np.asarray(joint, float)
    return PlanningContext(
        drone_id=drone_id, position=own, velocity=np.asarray(velocity, float),
        viewpoints_positions=pos, viewpoint_yaws=np.zeros(n), gains=g, distances=d,
        priorities=priorities_of(j, pos), peers=peers or [],
        current_target=None if current is None else np.asarray(current, float),
        excluded=None if excluded is None else np.asarray(excluded, bool))


def row(x0: float, y0: float, n: int = 4, dx: float = 0.0, dy: float = 1.0,
        z: float = 1.2) -> np.ndarray:
    """n viewpoints from (x0, y0) in steps (dx, dy), metres."""
    k = np.arange(n)[:, None]
    return np.hstack([x0 + dx * k, y0 + dy * k, np.full((n, 1), z)])


@pytest.fixture
def ctx() -> Callable[..., PlanningContext]:
    return context


@pytest.fixture
def make_row() -> Callable[..., np.ndarray]:
    return row
