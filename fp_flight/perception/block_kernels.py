"""Compiled (numba) passes over the voxel map's 8^3 block pools.

Pools are ``(capacity, 512)`` int8 arrays, one row per block, voxel ``(x, y, z)`` of a
block at column ``(x * 8 + y) * 8 + z``; layer values are quantised log-odds with
``unobserved`` (-128) for never observed; states are 0 unknown, 1 free, 2 occupied (see
:mod:`fp_flight.perception.voxel_map`). Each kernel is one pass over the rows it is given,
replacing a dozen numpy passes with temporaries.
"""

from __future__ import annotations

import numba
import numpy as np

_UNKNOWN, _FREE, _OCCUPIED = 0, 1, 2


@numba.njit(cache=True, nogil=True)
def touched_blocks(grid: np.ndarray) -> np.ndarray:
    """Block coordinates (K, 3) int64, in C order, of the 8^3 blocks of a plain ``(X, Y,
    Z)`` int8 scratch grid (each dimension a multiple of 8) holding any nonzero mark."""
    nx, ny, nz = grid.shape
    bx_n, by_n, bz_n = nx // 8, ny // 8, nz // 8
    out = np.empty((bx_n * by_n * bz_n, 3), np.int64)
    k = 0
    for bx in range(bx_n):
        for by in range(by_n):
            for bz in range(bz_n):
                hit = False
                for x in range(bx * 8, bx * 8 + 8):
                    for y in range(by * 8, by * 8 + 8):
                        for z in range(bz * 8, bz * 8 + 8):
                            if grid[x, y, z] != 0:
                                hit = True
                                break
                        if hit:
                            break
                    if hit:
                        break
                if hit:
                    out[k, 0], out[k, 1], out[k, 2] = bx, by, bz
                    k += 1
    return out[:k].copy()


@numba.njit(cache=True, nogil=True)
def apply_marks(
    grid: np.ndarray,
    blocks: np.ndarray,
    slots: np.ndarray,
    values: np.ndarray,
    mark_q: np.ndarray,
    lo_q: int,
    hi_q: int,
    unobserved: int,
) -> np.ndarray:
    """Add the log-odds of the scratch ``grid``'s marks (``mark_q[mark]``, int16) to the
    pool rows ``values[slots[k]]`` of the scratch blocks ``blocks[k]`` (local block
    coordinates), clamped to [lo_q, hi_q]; an unobserved voxel starts from 0 and stays
    unobserved without a mark. In place; returns (K,) bool: the row changed."""
    changed = np.zeros(blocks.shape[0], np.bool_)
    for k in range(blocks.shape[0]):
        row = values[slots[k]]
        x0, y0, z0 = blocks[k, 0] * 8, blocks[k, 1] * 8, blocks[k, 2] * 8
        ch = False
        for x in range(8):
            for y in range(8):
                for z in range(8):
                    m = grid[x0 + x, y0 + y, z0 + z]
                    if m == 0:
                        continue
                    j = (x * 8 + y) * 8 + z
                    old = np.int16(row[j])
                    base = np.int16(0) if old == unobserved else old
                    new = min(max(base + mark_q[m], lo_q), hi_q)
                    if new != old:
                        row[j] = new
                        ch = True
        changed[k] = ch
    return changed


@numba.njit(cache=True, nogil=True)
def refuse(
    values: np.ndarray,
    slots: np.ndarray,
    fused: np.ndarray,
    state: np.ndarray,
    lo_q: int,
    hi_q: int,
    unobserved: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Recompute ``fused[s] = clamp(sum of the observed layer values)`` and ``state[s]``
    for each slot ``s`` from ``values`` (L, capacity, 512), in place. Returns (K,) bool
    pairs: the row's fused values or states changed, and its states changed."""
    n_layers = values.shape[0]
    changed = np.zeros(slots.shape[0], np.bool_)
    state_changed = np.zeros(slots.shape[0], np.bool_)
    total = np.empty(512, np.int16)
    seen = np.empty(512, np.bool_)
    for k in range(slots.shape[0]):
        s = slots[k]
        total[:] = 0
        seen[:] = False
        for layer in range(n_layers):
            row = values[layer, s]
            for j in range(512):  # branch-free, so it vectorises
                v = row[j]
                obs = v != unobserved
                total[j] += v if obs else 0
                seen[j] |= obs
        f_row, s_row = fused[s], state[s]
        ch, sch = False, False
        for j in range(512):
            f = np.int8(min(max(total[j], lo_q), hi_q))
            st = np.int8((_OCCUPIED if f > 0 else _FREE) if seen[j] else _UNKNOWN)
            ch |= f != f_row[j]
            sch |= st != s_row[j]
            f_row[j] = f
            s_row[j] = st
        changed[k] = ch or sch
        state_changed[k] = sch
    return changed, state_changed


@numba.njit(cache=True, nogil=True)
def dense_crop(
    coords: np.ndarray, slots: np.ndarray, state: np.ndarray, i0: np.ndarray, out: np.ndarray
) -> None:
    """Copy the states of blocks ``coords[k]`` (block coordinates, rows ``slots[k]``) into
    the dense crop ``out`` (X, Y, Z) whose voxel (0, 0, 0) has map voxel index ``i0``."""
    nx, ny, nz = out.shape
    for k in range(slots.shape[0]):
        row = state[slots[k]]
        bx, by, bz = coords[k, 0] * 8 - i0[0], coords[k, 1] * 8 - i0[1], coords[k, 2] * 8 - i0[2]
        for x in range(max(0, -bx), min(8, nx - bx)):
            for y in range(max(0, -by), min(8, ny - by)):
                for z in range(max(0, -bz), min(8, nz - bz)):
                    out[bx + x, by + y, bz + z] = row[(x * 8 + y) * 8 + z]


@numba.njit(cache=True, nogil=True)
def voxel_centers(
    coords: np.ndarray,
    slots: np.ndarray,
    state: np.ndarray,
    occupied_only: bool,
    i0: np.ndarray,
    i1: np.ndarray,
    voxel: float,
) -> np.ndarray:
    """World centres (M, 3) float64 of the known (or only the occupied) voxels with index
    in [i0, i1) of blocks ``coords[k]`` (rows ``slots[k]``), block by block, in row order."""
    n = 0
    for k in range(slots.shape[0]):
        row = state[slots[k]]
        for j in range(512):
            st = row[j]
            if st == _OCCUPIED or (st == _FREE and not occupied_only):
                n += 1
    out = np.empty((n, 3), np.float64)
    m = 0
    for k in range(slots.shape[0]):
        row = state[slots[k]]
        bx, by, bz = coords[k, 0] * 8, coords[k, 1] * 8, coords[k, 2] * 8
        for j in range(512):
            st = row[j]
            if st == _OCCUPIED or (st == _FREE and not occupied_only):
                x, y, z = bx + (j >> 6), by + ((j >> 3) & 7), bz + (j & 7)
                if i0[0] <= x < i1[0] and i0[1] <= y < i1[1] and i0[2] <= z < i1[2]:
                    out[m, 0] = (x + 0.5) * voxel
                    out[m, 1] = (y + 0.5) * voxel
                    out[m, 2] = (z + 0.5) * voxel
                    m += 1
    return out[:m].copy()
