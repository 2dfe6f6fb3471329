"""A dense copy of a region of the voxel map, kept up to date block by block.

``VoxelMap.dense(lo, hi)`` rebuilds a dense crop from every block of the region (about
14 ms for a 50 m x 50 m forest at 0.2 m); the planner, the blockage checks and the map log
ask for such crops several times a second. :class:`DenseMirror` keeps one dense int8 array
of the region (UNKNOWN 0, FREE 1, OCCUPIED 2) and, on each request, copies in only the
blocks whose *state* changed since the last request (``changed_blocks_since`` /
``block_states``, the contract :class:`~fp_flight.perception.frontiers.FrontierTracker`
relies on too), so a crop costs a copy plus the changed blocks.

It is a :class:`~fp_flight.control.paths.DenseMap`: ``dense(lo, hi)`` returns exactly what
the map's ``dense(lo, hi)`` returns (origin = world min corner of crop voxel (0, 0, 0), m;
states (X, Y, Z) int8, a fresh array the caller may keep), from the mirror when the
requested voxels lie inside the mirrored region, else from the map. Frames: world ENU, m.
Use it from the thread that owns the map.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

BLOCK = 8  # voxels per block edge (the VoxelMap's pools)
_LOCAL = np.stack(
    np.meshgrid(np.arange(BLOCK), np.arange(BLOCK), np.arange(BLOCK), indexing="ij"), -1
).reshape(-1, 3)  # (512, 3) voxel offsets inside a block, row order of block_states


class BlockMap(Protocol):
    """The part of :class:`~fp_flight.perception.VoxelMap` the mirror reads."""

    voxel: float
    version: int

    def dense(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def changed_blocks_since(self, version: int) -> np.ndarray: ...

    def block_states(self, coords: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


class DenseMirror:
    """Dense mirror of the voxels of ``voxel_map`` whose centres lie in [lo, hi] (world m)."""

    def __init__(self, voxel_map: BlockMap, lo: np.ndarray, hi: np.ndarray) -> None:
        self.map = voxel_map
        self.voxel = float(voxel_map.voxel)
        self._seen = voxel_map.version
        origin, states = voxel_map.dense(np.asarray(lo, float), np.asarray(hi, float))
        self.origin = np.asarray(origin, float)
        self._i0 = np.rint(self.origin / self.voxel).astype(np.int64)
        self._states = states
        self.blocks_copied = 0
        """Blocks copied in since the mirror was made (for benchmarks)."""

    def refresh(self) -> np.ndarray:
        """Copy in the blocks changed since the last refresh; the mirrored states (X, Y, Z)
        int8 (a view: do not modify)."""
        version = self.map.version
        if version != self._seen:
            changed = self.map.changed_blocks_since(self._seen)
            self._seen = version
            self._copy_in(np.asarray(changed, np.int64).reshape(-1, 3))
        return self._states

    def _copy_in(self, coords: np.ndarray) -> None:
        shape = np.array(self._states.shape)
        if coords.shape[0] == 0 or self._states.size == 0:
            return
        lo_b = self._i0 // BLOCK
        hi_b = (self._i0 + shape - 1) // BLOCK
        coords = coords[np.all((coords >= lo_b) & (coords <= hi_b), axis=1)]
        if coords.shape[0] == 0:
            return
        states, _ = self.map.block_states(coords)
        idx = coords[:, None, :] * BLOCK + _LOCAL[None] - self._i0  # (K, 512, 3)
        inside = np.all((idx >= 0) & (idx < shape), axis=2)
        rows, lin = np.nonzero(inside)
        ii = idx[rows, lin]
        self._states[ii[:, 0], ii[:, 1], ii[:, 2]] = states.reshape(len(coords), -1)[rows, lin]
        self.blocks_copied += int(coords.shape[0])

    def dense(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(origin (3,), states (X, Y, Z) int8)`` of the voxels whose centres lie in
        [lo, hi] (world m), as the map's own ``dense`` gives them."""
        lo = np.asarray(lo, np.float64)
        hi = np.asarray(hi, np.float64)
        i0 = np.ceil(lo / self.voxel - 0.5 - 1e-9).astype(np.int64)
        i1 = np.floor(hi / self.voxel - 0.5 + 1e-9).astype(np.int64) + 1
        a, b = i0 - self._i0, i1 - self._i0
        shape = np.array(self._states.shape)
        if np.any(i1 <= i0) or np.any(a < 0) or np.any(b > shape):
            return self.map.dense(lo, hi)
        states = self.refresh()
        return i0 * self.voxel, states[a[0]:b[0], a[1]:b[1], a[2]:b[2]].copy()
