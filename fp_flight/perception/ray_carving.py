"""Compiled ray traversal for the occupancy map (numba; one core, no Python loop per ray).

All coordinates here are in *local voxel units*: a world point ``p`` (ENU, metres) maps to
``p / voxel - lo_index`` where ``lo_index`` is the integer voxel index of the scratch grid's
corner (a multiple of 8), so local voxel ``(x, y, z)`` spans ``[x, x+1) x [y, y+1) x [z, z+1)``.
The scratch grid is stored in 8^3 blocks, in the same row order as the map's block pools.
"""

from __future__ import annotations

import numba
import numpy as np

MARK_FREE = 1
MARK_HIT = 2


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _carve(
    origin: np.ndarray,
    ends: np.ndarray,
    is_hit: np.ndarray,
    flat: np.ndarray,
    tflat: np.ndarray,
    nbx: int,
    nby: int,
    nbz: int,
) -> int:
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
        for _ in range(n):
            if cx >= 0 and cy >= 0 and cz >= 0:
                bx, by, bz = cx >> 3, cy >> 3, cz >> 3
                if bx < nbx and by < nby and bz < nbz:
                    b = (bx * nby + by) * nbz + bz
                    i = (b << 9) | ((cx & 7) << 6) | ((cy & 7) << 3) | (cz & 7)
                    if flat[i] == 0:
                        flat[i] = MARK_FREE
                        tflat[b] = True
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
            if cx >= 0 and cy >= 0 and cz >= 0:
                bx, by, bz = cx >> 3, cy >> 3, cz >> 3
                if bx < nbx and by < nby and bz < nbz:
                    b = (bx * nby + by) * nbz + bz
                    flat[(b << 9) | ((cx & 7) << 6) | ((cy & 7) << 3) | (cz & 7)] = MARK_HIT
                    tflat[b] = True
                    visits += 1
    return visits


def carve_rays(
    origin: np.ndarray,
    ends: np.ndarray,
    is_hit: np.ndarray,
    scratch: np.ndarray,
    touched: np.ndarray,
) -> int:
    """Mark every voxel a ray passes through before its end as free, and hit ends as hits.

    ``origin`` (3,) and ``ends`` (N, 3) are float64 in local voxel units, ``is_hit`` (N,) bool.
    ``scratch`` (BX, BY, BZ, 512) int8, C-contiguous, holds the local grid in 8^3 blocks
    (voxel (x, y, z) at ``[x >> 3, y >> 3, z >> 3, ((x & 7) * 8 + (y & 7)) * 8 + (z & 7)]``);
    it is zero on entry and receives ``MARK_FREE`` / ``MARK_HIT``; a hit always wins over
    free within one call. The end voxel of a ray that is not a hit (a no-return ray truncated
    at max range) is marked free. ``touched`` (BX, BY, BZ) bool flags the blocks that got a
    mark. Voxels outside the grid are skipped. Traversal is Amanatides-Woo (every voxel the
    segment crosses). Returns the number of voxel visits.
    """
    nbx, nby, nbz = touched.shape
    return int(
        _carve(
            np.ascontiguousarray(origin, np.float64),
            np.ascontiguousarray(ends, np.float64),
            np.ascontiguousarray(is_hit, np.bool_),
            scratch.reshape(-1),
            touched.reshape(-1),
            nbx,
            nby,
            nbz,
        )
    )
