"""Compiled ray traversal for the occupancy map (numba; one core, no Python loop per ray).

All coordinates here are in *local voxel units*: a world point ``p`` (ENU, metres) maps to
``p / voxel - lo_index`` where ``lo_index`` is the integer voxel index of the scratch grid's
corner, so local voxel ``(x, y, z)`` spans ``[x, x+1) x [y, y+1) x [z, z+1)``. The scratch
grid is a plain C-ordered ``(X, Y, Z)`` int8 array (constant strides, so a ray steps by
adding a stride; the map regroups it into its 8^3 blocks afterwards).
"""

from __future__ import annotations

import numba
import numpy as np

MARK_FREE = 1
MARK_HIT = 2


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _carve(origin: np.ndarray, ends: np.ndarray, is_hit: np.ndarray, grid: np.ndarray) -> int:
    nx, ny, nz = grid.shape
    flat = grid.reshape(-1)
    visits = 0
    ox, oy, oz = origin[0], origin[1], origin[2]
    inf = 1e30
    for r in range(ends.shape[0]):
        ex_f, ey_f, ez_f = ends[r, 0], ends[r, 1], ends[r, 2]
        cx, cy, cz = int(np.floor(ox)), int(np.floor(oy)), int(np.floor(oz))
        ex, ey, ez = int(np.floor(ex_f)), int(np.floor(ey_f)), int(np.floor(ez_f))
        dx, dy, dz = ex_f - ox, ey_f - oy, ez_f - oz
        sx = 1 if dx > 0 else -1
        sy = 1 if dy > 0 else -1
        sz = 1 if dz > 0 else -1
        tdx = abs(1.0 / dx) if dx != 0 else inf
        tdy = abs(1.0 / dy) if dy != 0 else inf
        tdz = abs(1.0 / dz) if dz != 0 else inf
        tmx = ((cx + (sx > 0)) - ox) / dx if dx != 0 else inf
        tmy = ((cy + (sy > 0)) - oy) / dy if dy != 0 else inf
        tmz = ((cz + (sz > 0)) - oz) / dz if dz != 0 else inf
        # n steps visit the n voxels before the end voxel; a truncated ray also frees its end
        n = abs(ex - cx) + abs(ey - cy) + abs(ez - cz) + (0 if is_hit[r] else 1)
        # A walk stays within one voxel of the box spanned by its first and last voxels
        # (rounding can only swap two near-simultaneous steps), so a ray whose box keeps a
        # one-voxel margin inside the grid needs no per-step bounds check.
        inside = (
            min(cx, ex) >= 1
            and min(cy, ey) >= 1
            and min(cz, ez) >= 1
            and max(cx, ex) < nx - 1
            and max(cy, ey) < ny - 1
            and max(cz, ez) < nz - 1
        )
        if inside:
            i = (cx * ny + cy) * nz + cz
            step_x, step_y, step_z = sx * ny * nz, sy * nz, sz
            for _ in range(n):
                flat[i] = MARK_FREE  # only free marks exist until the hit pass below
                if tmx <= tmy and tmx <= tmz:
                    i += step_x
                    tmx += tdx
                elif tmy <= tmz:
                    i += step_y
                    tmy += tdy
                else:
                    i += step_z
                    tmz += tdz
            visits += n
            continue
        for _ in range(n):
            if 0 <= cx < nx and 0 <= cy < ny and 0 <= cz < nz:
                flat[(cx * ny + cy) * nz + cz] = MARK_FREE
                visits += 1
            if tmx <= tmy and tmx <= tmz:
                cx += sx
                tmx += tdx
            elif tmy <= tmz:
                cy += sy
                tmy += tdy
            else:
                cz += sz
                tmz += tdz
    for r in range(ends.shape[0]):
        if is_hit[r]:
            cx = int(np.floor(ends[r, 0]))
            cy = int(np.floor(ends[r, 1]))
            cz = int(np.floor(ends[r, 2]))
            if 0 <= cx < nx and 0 <= cy < ny and 0 <= cz < nz:
                flat[(cx * ny + cy) * nz + cz] = MARK_HIT
                visits += 1
    return visits


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _ray_ends(
    origin: np.ndarray, vec: np.ndarray, dist: np.ndarray, max_range: float
) -> tuple[np.ndarray, np.ndarray]:
    keep = 0
    for r in range(dist.shape[0]):
        if np.isfinite(dist[r]) and dist[r] > 1e-9:
            keep += 1
    ends = np.empty((keep, 3), np.float64)
    is_hit = np.empty(keep, np.bool_)
    k = 0
    for r in range(dist.shape[0]):
        d = dist[r]
        if np.isfinite(d) and d > 1e-9:
            far = d > max_range
            scale = max_range / d if far else 1.0
            for a in range(3):
                ends[k, a] = origin[a] + vec[r, a] * scale
            is_hit[k] = not far
            k += 1
    return ends, is_hit


@numba.njit(cache=True, nogil=True)
def bounding_box(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis min and max (3,) of ``points`` (N >= 1, 3) float64 (one pass; numpy's
    ``min(0)`` on an (N, 3) array walks it with a stride per axis)."""
    lo = points[0].copy()
    hi = points[0].copy()
    for r in range(1, points.shape[0]):
        for a in range(3):
            p = points[r, a]
            if p < lo[a]:
                lo[a] = p
            if p > hi[a]:
                hi[a] = p
    return lo, hi


def ray_ends(
    origin: np.ndarray, vec: np.ndarray, dist: np.ndarray, max_range: float
) -> tuple[np.ndarray, np.ndarray]:
    """Ends of the rays from ``origin`` (3,) along ``vec`` (N, 3) of lengths ``dist`` (N,)
    (same units, e.g. world metres): rays of non-finite or ~zero length (<= 1e-9) are
    dropped, rays longer than ``max_range`` are cut to it. Returns ends (M, 3) float64 in
    ray order and ``is_hit`` (M,) bool (False for the cut rays)."""
    return _ray_ends(
        np.ascontiguousarray(origin, np.float64),
        np.ascontiguousarray(vec, np.float64),
        np.ascontiguousarray(dist, np.float64),
        float(max_range),
    )


def carve_rays(origin: np.ndarray, ends: np.ndarray, is_hit: np.ndarray, grid: np.ndarray) -> int:
    """Mark every voxel a ray passes through before its end as free, and hit ends as hits.

    ``origin`` (3,) and ``ends`` (N, 3) are float64 in local voxel units, ``is_hit`` (N,) bool.
    ``grid`` (X, Y, Z) int8, C-contiguous, zero on entry, receives ``MARK_FREE`` /
    ``MARK_HIT``; a hit always wins over free within one call. The end voxel of a ray that
    is not a hit (a no-return ray truncated at max range) is marked free. Voxels outside
    the grid are skipped. Traversal is Amanatides-Woo (every voxel the segment crosses).
    Returns the number of voxel visits (steps inside the grid, plus one per hit end).
    """
    if grid.dtype != np.int8 or grid.ndim != 3 or not grid.flags.c_contiguous:
        raise ValueError("carve_rays: grid must be a C-contiguous (X, Y, Z) int8 array")
    return int(
        _carve(
            np.ascontiguousarray(origin, np.float64),
            np.ascontiguousarray(ends, np.float64),
            np.ascontiguousarray(is_hit, np.bool_),
            grid,
        )
    )
