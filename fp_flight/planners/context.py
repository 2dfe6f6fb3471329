"""What one planning round hands to a planner, and what the planner hands back.

All positions are world frame (ENU, metres, z up), velocities m/s, yaws rad (ENU, from +x
towards +y), gains bits, distances routed metres from the drone (``inf`` = unreachable).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

if TYPE_CHECKING:  # only a type here; importing fp_flight.fp costs ~1 s (scikit-learn)
    from fp_flight.fp import Priorities

Role = Literal["explorer", "collector"]


@dataclass(frozen=True)
class PeerInfo:
    """A teammate as last heard: ``target`` is its announced target (or None)."""

    id: int
    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    target: np.ndarray | None = None
    alive: bool = True


@dataclass(frozen=True)
class PlanningContext:
    """Inputs of one planning round for drone ``drone_id`` over N candidate viewpoints.

    ``priorities`` is the FP result for the same N viewpoints in the same order (None when
    FP is off); ``excluded`` marks viewpoints already visited or left to peers.
    """

    drone_id: int
    position: np.ndarray
    velocity: np.ndarray
    viewpoints_positions: np.ndarray
    viewpoint_yaws: np.ndarray
    gains: np.ndarray
    distances: np.ndarray
    priorities: Priorities | None = None
    peers: list[PeerInfo] = field(default_factory=list)
    current_target: np.ndarray | None = None
    excluded: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Number of candidate viewpoints."""
        return len(self.viewpoints_positions)

    def checked(self) -> PlanningContext:
        """A copy with float arrays of consistent shapes and no NaN (NaN gain -> 0, NaN or
        negative distance -> inf, NaN position -> unreachable); raises ValueError on shape
        mismatch, which is a programming error of the caller, not bad sensor data."""
        pos = np.asarray(self.viewpoints_positions, dtype=float).reshape(-1, 3)
        n = len(pos)
        gains = np.asarray(self.gains, dtype=float).reshape(-1)
        dist = np.asarray(self.distances, dtype=float).reshape(-1)
        yaws = np.asarray(self.viewpoint_yaws, dtype=float).reshape(-1)
        excl = (np.zeros(n, bool) if self.excluded is None
                else np.asarray(self.excluded, dtype=bool).reshape(-1))
        sizes = {"gains": len(gains), "distances": len(dist), "viewpoint_yaws": len(yaws),
                 "excluded": len(excl)}
        if self.priorities is not None:
            sizes["priorities"] = len(self.priorities.joint)
        bad = {k: v for k, v in sizes.items() if v != n}
        if bad:
            raise ValueError(f"planning context: {n} viewpoints but sizes {bad}")
        bad_pos = ~np.isfinite(pos).all(axis=1)
        dist = np.where(np.isfinite(dist) & (dist >= 0) & ~bad_pos, dist, np.inf)
        gains = np.where(np.isfinite(gains), gains, 0.0)
        yaws = np.where(np.isfinite(yaws), yaws, 0.0)
        own = np.nan_to_num(np.asarray(self.position, dtype=float).reshape(3))
        vel = np.nan_to_num(np.asarray(self.velocity, dtype=float).reshape(3))
        cur = None
        if self.current_target is not None:
            cur = np.asarray(self.current_target, dtype=float).reshape(3)
            cur = cur if np.isfinite(cur).all() else None
        peers = [p for p in self.peers if p.id != self.drone_id
                 and np.isfinite(np.asarray(p.position, dtype=float)).all()]
        return PlanningContext(drone_id=self.drone_id, position=own, velocity=vel,
                               viewpoints_positions=np.nan_to_num(pos), viewpoint_yaws=yaws,
                               gains=gains, distances=dist, priorities=self.priorities,
                               peers=peers, current_target=cur, excluded=excl)

    def candidates(self) -> np.ndarray:
        """(N,) bool: reachable, not excluded and with positive gain (call on ``checked()``)."""
        return np.isfinite(self.distances) & ~self.excluded & (self.gains > 0)

    def joint(self) -> np.ndarray | None:
        """(N,) P(k_c, I | xi) with NaN as 0, or None when FP is off."""
        if self.priorities is None:
            return None
        j = np.asarray(self.priorities.joint, dtype=float)
        return np.where(np.isfinite(j), j, 0.0)


@dataclass(frozen=True)
class Choice:
    """A planner's decision: fly to viewpoint ``index`` (``target`` (3,), ``yaw`` rad).

    ``scores`` (N,) is the per-viewpoint score for logging (higher is better, ``-inf`` for
    non-candidates); ``role`` is FAME's explorer/collector mode (``"explorer"`` otherwise);
    ``order`` is FAME's TSP visiting order (viewpoint indices), else ``(index,)``.
    """

    index: int
    target: np.ndarray
    yaw: float
    scores: np.ndarray
    reason: str
    role: Role = "explorer"
    order: tuple[int, ...] = ()


def keep_current(scores: np.ndarray, positions: np.ndarray, current: np.ndarray | None,
                 best: int, switch_margin: float, same_radius: float) -> int:
    """Hysteresis: the candidate at ``current`` (within ``same_radius`` m) stays chosen unless
    ``best`` scores at least ``switch_margin`` higher."""
    if current is None or not np.isfinite(scores).any():
        return best
    near = (np.linalg.norm(positions - current[None, :], axis=1) < same_radius)
    near &= np.isfinite(scores)
    if not near.any():
        return best
    keep = int(np.flatnonzero(near)[np.argmax(scores[near])])
    return keep if scores[best] < scores[keep] + switch_margin else best


def near_any(positions: np.ndarray, points: np.ndarray, radius: float) -> np.ndarray:
    """(N,) bool: viewpoint ``positions`` (N, 3) within ``radius`` m of any of ``points``
    (K, 3) — e.g. visited spots or peers' targets, to build ``PlanningContext.excluded``."""
    pos = np.asarray(positions, dtype=float).reshape(-1, 3)
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pos) == 0 or len(pts) == 0:
        return np.zeros(len(pos), bool)
    return np.linalg.norm(pos[:, None, :] - pts[None], axis=2).min(axis=1) < radius


def targets_left_to_peers(peers: list[PeerInfo], position: np.ndarray,
                          drone_id: int) -> np.ndarray:
    """(K, 3) the current targets of the live peers that have the better claim on them: a
    peer closer to its target than drone ``drone_id`` (at ``position``, m), or as close with
    a lower id. Leaving every peer's target to the peer made two drones that picked the same
    target both drop it, then both pick the same next one, round after round."""
    t = [p.target for p in peers if p.alive and p.target is not None
         and _claim(p.position, p.target, p.id) < _claim(position, p.target, drone_id)]
    return np.asarray(t, float).reshape(-1, 3)


def _claim(position: np.ndarray, target: np.ndarray, drone_id: int) -> tuple[float, int]:
    """Who has the better claim on a target: the nearer drone (to 0.1 m), then the lower id."""
    return round(float(np.linalg.norm(np.subtract(target, position))) / 0.1), drone_id
