"""Optimistic planning, safe flight: the way ahead must have been seen before it is flown.

World frame ENU (m, m/s). With ``limits.fly_unknown`` the planner routes through unknown
space as FAME/FUEL do (their ``sdf_map/optimistic``: the trajectory optimiser's distance
field counts only occupied voxels, and the first ``exploration/init_plan_num`` A* searches
run through unknown space). FUEL's safety check (``FastPlannerManager::checkTrajCollision``,
run by its FSM while flying) tests the next 6 m of the trajectory against *occupied* voxels
only: its camera looks along the path (``planYawExplore``), so the way ahead is normally
seen long before it is flown, and the check is what replans when it is not free. Here the
check is stricter, because nothing else in this pipeline guarantees that the camera has
looked: :func:`unseen_ahead` finds the first point, within a horizon ahead of the drone,
where the path's tube (``radius``) reaches space never seen (UNKNOWN) or comes within
``clearance`` of an obstacle; the agent then stops short of it, looking at it
(:func:`stop_before`), and flies on once the map has it.

Maps: anything :func:`fp_flight.control.paths.crop_of` takes (the live ``VoxelMap`` or a
:class:`~fp_flight.control.paths.DenseCrop`).
"""

from __future__ import annotations

import math

import numpy as np

from fp_flight.control.paths import DenseCrop, DenseMap, crop_of, remaining_path
from fp_flight.control.search import FREE, OCCUPIED, UNKNOWN, traversable_mask

__all__ = ["GUARD_MARGIN_M", "STOP_MARGIN_M", "guard_stop", "path_prefix", "stop_before",
           "unseen_ahead"]

GUARD_MARGIN_M = 1.0
"""The check looks this far (m) beyond the braking distance v^2 / 2 a_max, so that a
stop short of what it finds still fits in (it runs at the scan rate: 0.1 m at 1 m/s)."""
STOP_MARGIN_M = 0.3
"""The drone stops this far (m) before the first unseen point along its path."""


def _arc(pts: np.ndarray) -> np.ndarray:
    """Cumulative arc length (m) at each waypoint of a (K, 3) polyline."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])


def path_prefix(path: np.ndarray, length: float) -> np.ndarray:
    """The first ``length`` metres of a (K, 3) polyline (the whole of it if shorter)."""
    pts = np.asarray(path, dtype=float).reshape(-1, 3)
    if len(pts) < 2:
        return pts.copy()
    s = _arc(pts)
    if length >= s[-1]:
        return pts.copy()
    k = int(np.searchsorted(s, length, side="right"))  # s[k-1] <= length < s[k]
    f = (length - s[k - 1]) / max(s[k] - s[k - 1], 1e-12)
    return np.vstack([pts[:k], pts[k - 1] + f * (pts[k] - pts[k - 1])])


def unseen_ahead(source: DenseMap | DenseCrop, path: np.ndarray, horizon: float,
                 radius: float, clearance: float, ignore: float) -> float | None:
    """Arc length (m) along ``path`` ((K, 3), from the drone) of the first sample (every
    third of a voxel, up to ``horizon`` m) whose ball of ``radius`` m holds an UNKNOWN voxel
    or that lies within ``clearance`` m of an OCCUPIED one; None if all are clear. Samples
    within ``ignore`` m of the first point (where the drone is) are not checked, nor are
    unknown voxels that near it; a sample outside the map's crop counts as unseen."""
    pts = path_prefix(path, horizon)
    if len(pts) < 2:
        return None
    v = getattr(source, "voxel", 0.2)
    pad = max(radius, clearance) + 2 * v
    crop = crop_of(source, pts.min(axis=0) - pad, pts.max(axis=0) + pad)
    if crop.states.size == 0:
        return 0.0
    step = crop.voxel / 3.0
    seg = np.diff(pts, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    s0 = _arc(pts)
    parts = []
    for i in range(len(seg)):
        n = max(int(math.ceil(lengths[i] / step)), 1)
        f = np.arange(n + 1) / n
        parts.append(np.column_stack([s0[i] + f * lengths[i], pts[i] + f[:, None] * seg[i]]))
    samples = np.vstack(parts)
    far = np.linalg.norm(samples[:, 1:] - pts[0], axis=1) > ignore
    samples = samples[far]
    if len(samples) == 0:
        return None
    seen = crop.states.copy()
    seen[seen == UNKNOWN] = OCCUPIED  # unseen space: kept ``radius`` away, as a wall is
    # but not within ``ignore`` of the drone: that is where it is (and, at a camera's apex,
    # what it cannot see while it stands there)
    centres = [crop.origin[a] + (np.arange(n) + 0.5) * crop.voxel
               for a, n in enumerate(seen.shape)]
    gx, gy, gz = np.meshgrid(*centres, indexing="ij")
    here = ((gx - pts[0, 0]) ** 2 + (gy - pts[0, 1]) ** 2 + (gz - pts[0, 2]) ** 2
            <= ignore * ignore)
    seen[here & (crop.states == UNKNOWN)] = FREE
    ok = (traversable_mask(seen, crop.voxel, radius)
          & traversable_mask(crop.states, crop.voxel, clearance, allow_unknown=True))
    idx = np.floor((samples[:, 1:] - crop.origin) / crop.voxel).astype(np.intp)
    inside = np.all((idx >= 0) & (idx < np.array(ok.shape)), axis=1)
    idx = np.where(inside[:, None], idx, 0)
    good = inside & ok[idx[:, 0], idx[:, 1], idx[:, 2]]
    bad = np.flatnonzero(~good)
    return None if len(bad) == 0 else float(samples[bad[0], 0])


def stop_before(path: np.ndarray, unseen_at: float, braking: float
                ) -> tuple[np.ndarray, float | None]:
    """The path ((K, 3), from the drone) cut ``STOP_MARGIN_M`` before ``unseen_at`` (m
    along it), but no shorter than the braking distance ``braking`` (m), and the yaw (deg)
    from the cut's end towards the unseen point (None when they coincide), so the camera
    looks at what it has to see."""
    pts = np.asarray(path, dtype=float).reshape(-1, 3)
    cut = path_prefix(pts, max(unseen_at - STOP_MARGIN_M, braking))
    target = path_prefix(pts, unseen_at + STOP_MARGIN_M)[-1]
    d = target[:2] - cut[-1][:2]
    if np.hypot(*d) < 1e-3:
        d = target[:2] - pts[0][:2]
    yaw = math.degrees(math.atan2(d[1], d[0])) if np.hypot(*d) >= 1e-3 else None
    return cut, yaw


def guard_stop(source: DenseMap | DenseCrop, path: np.ndarray, position: np.ndarray,
               velocity: np.ndarray, a_max: float, radius: float, clearance: float
               ) -> tuple[np.ndarray, float | None] | None:
    """The stop the drone at ``position`` flying ``path`` at ``velocity`` (m/s) must make,
    or None: the part of ``path`` ahead of it is checked (:func:`unseen_ahead`, tube
    ``radius``, obstacles within ``clearance``, the drone's own ``clearance`` ignored) up to
    the braking distance at ``a_max`` plus ``GUARD_MARGIN_M``; what it finds gives the stop
    path (from ``position``) and the yaw to face (:func:`stop_before`). None also when the
    stop would be the whole path (it ends there already)."""
    v = np.asarray(velocity, dtype=float).reshape(3)
    braking = float(v @ v) / (2 * a_max)
    ahead = remaining_path(path, position)
    at = unseen_ahead(source, ahead, braking + GUARD_MARGIN_M, radius, clearance,
                      ignore=clearance)
    if at is None:
        return None
    stop, yaw = stop_before(ahead, at, braking)
    if len(ahead) < 2 or np.linalg.norm(stop[-1] - ahead[-1]) < 1e-6:
        return None
    stop[0] = np.asarray(position, dtype=float)
    return stop, yaw
