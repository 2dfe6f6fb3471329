"""Paths on the inflated occupancy map: search, shortcut, blockage checks, replanning.

World frame ENU (metres). A path is a (K,3) polyline from the drone to a goal. It comes
from the one graph search (:class:`fp_flight.control.search.CostField`, obstacles inflated
by ``clearance`` = drone radius + safety margin; UNKNOWN voxels are not traversable unless
``allow_unknown``, which is a risk: unknown space may hide obstacles), then is shortcut
greedily: each waypoint connects to the farthest later waypoint whose straight segment
stays in traversable voxels (checked every third of a voxel), so the polyline has few
corners and keeps the search's clearance.

Maps: anything with ``voxel`` and ``dense(lo, hi) -> (centre of crop voxel 0, states)``
(:class:`fp_flight.perception.VoxelMap`), or a :class:`DenseCrop` whose ``origin`` is the
min corner of voxel (0, 0, 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fp_flight.control.search import CostField, traversable_mask


class DenseMap(Protocol):
    """The part of the voxel map the planner uses."""

    voxel: float

    def dense(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class DenseCrop:
    """States (X,Y,Z) int8 (UNKNOWN 0, FREE 1, OCCUPIED 2); ``origin`` = world min corner of
    voxel (0, 0, 0), m; ``voxel`` edge, m."""

    origin: np.ndarray
    states: np.ndarray
    voxel: float


def crop_of(source: DenseMap | DenseCrop, lo: np.ndarray, hi: np.ndarray) -> DenseCrop:
    """A dense crop covering [lo, hi] (world m) of a map, or the crop itself."""
    if isinstance(source, DenseCrop):
        return source
    corner, states = source.dense(np.asarray(lo, float), np.asarray(hi, float))
    return DenseCrop(np.asarray(corner, float), states, source.voxel)


def _samples(a: np.ndarray, b: np.ndarray, step: float) -> np.ndarray:
    n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
    return a + np.linspace(0.0, 1.0, n + 1)[:, None] * (b - a)


def _free_at(mask: np.ndarray, origin: np.ndarray, cell: float, pts: np.ndarray) -> np.ndarray:
    idx = np.floor((pts - origin) / cell).astype(np.intp)
    inside = np.all((idx >= 0) & (idx < np.array(mask.shape)), axis=1)
    idx = np.where(inside[:, None], idx, 0)
    return inside & mask[idx[:, 0], idx[:, 1], idx[:, 2]]


def shortcut(path: np.ndarray, traversable: np.ndarray, origin: np.ndarray,
             cell: float) -> np.ndarray:
    """Greedy line-of-sight shortcut of a (K,3) path over a traversable mask whose cell
    (0,0,0) has its min corner at ``origin`` (m). Consecutive waypoints always stay
    connected, so the result is never worse than the input."""
    pts = np.asarray(path, dtype=float)
    if len(pts) <= 2:
        return pts.copy()
    step = cell / 3.0
    out = [0]
    i = 0
    while i < len(pts) - 1:
        cand = np.arange(i + 2, len(pts))
        best = i + 1
        if len(cand):
            d = np.linalg.norm(pts[cand] - pts[i], axis=1)
            n = np.maximum(np.ceil(d / step).astype(int), 1) + 1
            seg = np.repeat(np.arange(len(cand)), n)
            start = np.cumsum(n) - n
            frac = (np.arange(n.sum()) - start[seg]) / (n[seg] - 1)
            samples = pts[i] + frac[:, None] * (pts[cand][seg] - pts[i])
            ok = _free_at(traversable, origin, cell, samples)
            blocked = np.add.reduceat((~ok).astype(int), start)
            clear = np.flatnonzero(blocked == 0)
            if len(clear):
                best = int(cand[clear[-1]])
        out.append(best)
        i = best
    return pts[out]


def plan_path(source: DenseMap | DenseCrop, start: np.ndarray, goal: np.ndarray,
              clearance: float, allow_unknown: bool = False, margin: float = 4.0,
              coarsen: int = 1) -> np.ndarray | None:
    """A shortcut path (K,3) from ``start`` to ``goal`` (world m) on the map inflated by
    ``clearance`` (m), or None if the goal is unreachable. The search covers the box around
    start and goal grown by ``margin`` (m); ``coarsen`` > 1 searches c-voxel blocks
    (faster, more conservative). The first point is ``start``, the last ``goal``."""
    start = np.asarray(start, dtype=float).reshape(3)
    goal = np.asarray(goal, dtype=float).reshape(3)
    if not (np.all(np.isfinite(start)) and np.all(np.isfinite(goal))):
        return None
    crop = crop_of(source, np.minimum(start, goal) - margin, np.maximum(start, goal) + margin)
    if crop.states.size == 0:
        return None
    cf = CostField.compute(crop.origin, crop.states, crop.voxel, start, clearance,
                           allow_unknown=allow_unknown, coarsen=coarsen)
    return path_on_field(cf, crop, start, goal, clearance, allow_unknown)


def path_on_field(field: CostField, crop: DenseCrop, start: np.ndarray, goal: np.ndarray,
                  clearance: float, allow_unknown: bool = False) -> np.ndarray | None:
    """The shortcut path (K,3) from ``start`` to ``goal`` read from a search already run
    from ``start`` (e.g. the one the information gain used) over ``crop``; None when the
    goal is unreachable. A goal in a blocked cell next to reachable ones (a viewpoint the
    search snapped) ends at the centre of the cheapest reachable neighbour instead."""
    start = np.asarray(start, dtype=float).reshape(3)
    goal = np.asarray(goal, dtype=float).reshape(3)
    raw = field.path(goal)
    end = goal
    if raw is None:
        cell = int(field.goal_cells(goal[None], snap=True)[0])
        if cell < 0:
            return None
        end = field.centres(np.array([cell]))[0]
        raw = field.path(end)
        if raw is None:
            return None
    pts = np.vstack([start, raw[1:-1], end]) if len(raw) > 1 else np.vstack([start, end])
    if np.isclose(field.voxel, crop.voxel):
        return shortcut(pts, field.traversable, field.origin, field.voxel)
    # shortcuts are checked at the map's own resolution (coarse cells are not conservative
    # for clearance between cell centres), on the part of the crop around the path only
    pad = int(np.ceil(clearance / crop.voxel)) + 2
    lo = np.floor((pts.min(axis=0) - crop.origin) / crop.voxel).astype(int) - pad
    hi = np.floor((pts.max(axis=0) - crop.origin) / crop.voxel).astype(int) + pad + 1
    lo, hi = np.maximum(lo, 0), np.minimum(hi, crop.states.shape)
    sub = crop.states[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    fine = traversable_mask(sub, crop.voxel, clearance, allow_unknown)
    return shortcut(pts, fine, crop.origin + lo * crop.voxel, crop.voxel)


def path_blocked(source: DenseMap | DenseCrop, path: np.ndarray, clearance: float,
                 allow_unknown: bool = False, ignore_radius: float | None = None) -> bool:
    """True if any point of the polyline (sampled every third of a voxel) lies in a voxel
    that is not traversable (occupied within ``clearance``, unknown unless allowed, or
    outside the crop). Samples within ``ignore_radius`` (m; default clearance + one voxel)
    of the first point are not checked: that is where the drone is."""
    pts = np.asarray(path, dtype=float).reshape(-1, 3)
    if len(pts) == 0:
        return False
    if not np.all(np.isfinite(pts)):
        return True
    pad = clearance + 2 * getattr(source, "voxel", 0.2)
    crop = crop_of(source, pts.min(axis=0) - pad, pts.max(axis=0) + pad)
    if crop.states.size == 0:
        return True
    ok = traversable_mask(crop.states, crop.voxel, clearance, allow_unknown)
    step = crop.voxel / 3.0
    samples = (np.vstack([_samples(a, b, step) for a, b in zip(pts[:-1], pts[1:], strict=True)])
               if len(pts) > 1 else pts)
    radius = clearance + crop.voxel if ignore_radius is None else ignore_radius
    check = np.linalg.norm(samples - pts[0], axis=1) > radius
    return bool(np.any(~_free_at(ok, crop.origin, crop.voxel, samples[check])))


def remaining_path(path: np.ndarray, position: np.ndarray) -> np.ndarray:
    """The part of a polyline still ahead of ``position``: the position's projection on
    the nearest segment, then the later waypoints."""
    pts = np.asarray(path, dtype=float).reshape(-1, 3)
    p = np.asarray(position, dtype=float).reshape(3)
    if len(pts) < 2:
        return pts.copy()
    a, b = pts[:-1], pts[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(
        np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    proj = a + t[:, None] * ab
    k = int(np.argmin(np.linalg.norm(proj - p, axis=1)))
    return np.vstack([proj[k], pts[k + 1:]])


@dataclass
class Replanner:
    """Keeps a path to the current goal and replans only when needed: no path yet, the goal
    moved by more than ``goal_tolerance`` (m), or the map now blocks what is left of it."""

    clearance: float
    allow_unknown: bool = False
    goal_tolerance: float = 0.3
    margin: float = 4.0
    coarsen: int = 1
    path: np.ndarray | None = None
    goal: np.ndarray | None = None
    replans: int = 0

    def update(self, source: DenseMap | DenseCrop, position: np.ndarray,
               goal: np.ndarray) -> bool:
        """Check (and replan if needed); True when ``path`` changed, i.e. a new trajectory
        is due. ``path`` is None when the goal is unreachable."""
        goal = np.asarray(goal, dtype=float).reshape(3)
        moved = self.goal is None or float(np.linalg.norm(goal - self.goal)) > self.goal_tolerance
        if not moved and self.path is not None:
            ahead = remaining_path(self.path, position)
            if not path_blocked(source, ahead, self.clearance, self.allow_unknown):
                return False
        # otherwise (new goal, blocked path, or an unreachable goal the map may have opened)
        self.goal = goal
        old = self.path
        self.path = plan_path(source, position, goal, self.clearance, self.allow_unknown,
                              self.margin, self.coarsen)
        self.replans += 1
        return not (old is None and self.path is None)
