"""Frontier voxels of a :class:`VoxelMap`, kept up to date incrementally.

A frontier is a FREE voxel whose centre lies inside the exploration region (mission bounds
intersected with the altitude band) and which has at least one UNKNOWN 6-neighbour whose
centre is also inside the region. Frontiers are world-frame voxel centres (ENU, metres);
each comes with a unit vector pointing towards its unknown neighbours (the normalised sum of
the axis directions to them; when those cancel, the first unknown direction). Only blocks
whose states changed since the previous :meth:`FrontierTracker.update`, and their face
neighbours, are recomputed.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from fp_flight.perception.voxel_map import (
    BLOCK,
    FREE,
    UNKNOWN,
    VoxelMap,
    pack_blocks,
    unpack_blocks,
)

_DIRS = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], np.int64)


class Frontiers(NamedTuple):
    """``positions`` (F, 3) world centres of frontier voxels, metres; ``directions`` (F, 3)
    unit vectors towards their unknown neighbours. Unpacks as ``pts, dirs = ft.update()``."""

    positions: np.ndarray
    directions: np.ndarray


class FrontierTracker:
    """Incremental frontier set of ``voxel_map`` inside ``bounds`` = (lo (3,), hi (3,)) world
    metres and the altitude band ``z_band`` = (z_lo, z_hi) metres (None: the bounds' z)."""

    def __init__(
        self,
        voxel_map: VoxelMap,
        bounds: tuple[np.ndarray, np.ndarray],
        z_band: tuple[float, float] | None = None,
    ) -> None:
        lo = np.asarray(bounds[0], np.float64).copy()
        hi = np.asarray(bounds[1], np.float64).copy()
        if z_band is not None:
            lo[2] = max(lo[2], float(z_band[0]))
            hi[2] = min(hi[2], float(z_band[1]))
        if lo.shape != (3,) or hi.shape != (3,) or np.any(lo > hi):
            raise ValueError("frontier region must be lo <= hi, (3,) each")
        self.map = voxel_map
        self.lo, self.hi = lo, hi
        self._seen_version = 0
        self._blocks: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self.frontiers = np.zeros((0, 3))
        self.unknown_directions = np.zeros((0, 3))
        self.last_ms = 0.0
        self.last_blocks = 0

    @property
    def normals(self) -> np.ndarray:
        """Alias of :attr:`unknown_directions` (F, 3) unit vectors."""
        return self.unknown_directions

    def update(self) -> Frontiers:
        """Refresh around what changed since the last call; returns the whole current set
        (also kept in :attr:`frontiers` and :attr:`unknown_directions`)."""
        t0 = time.perf_counter()
        m = self.map
        version = m.version
        changed = m.changed_blocks_since(self._seen_version)
        self._seen_version = version
        if changed.shape[0]:
            near = np.concatenate([changed, (changed[:, None, :] + _DIRS[None]).reshape(-1, 3)])
            # keys sort as (x, y, z) do: the order of np.unique(axis=0), ~10x faster
            dirty = unpack_blocks(np.unique(pack_blocks(near)))
            size = BLOCK * m.voxel
            overlaps = np.all(((dirty + 1) * size > self.lo) & (dirty * size <= self.hi), 1)
            dirty = dirty[overlaps]
            self.last_blocks = int(dirty.shape[0])
            if dirty.shape[0]:
                self._recompute(dirty)
                self._collect()
        else:
            self.last_blocks = 0
        self.last_ms = (time.perf_counter() - t0) * 1e3
        return Frontiers(self.frontiers, self.unknown_directions)

    def _recompute(self, coords: np.ndarray) -> None:
        m = self.map
        k = coords.shape[0]
        # the blocks and their 6 face neighbours, each looked up once
        near = np.concatenate([coords[None], coords[None] + _DIRS[:, None]]).reshape(-1, 3)
        keys, inv = np.unique(pack_blocks(near), return_inverse=True)
        states, present = m.block_states(unpack_blocks(keys))
        inv = inv.reshape(7, k)
        centre, exists = states[inv[0]], present[inv[0]]
        pad = np.zeros((k, BLOCK + 2, BLOCK + 2, BLOCK + 2), np.int8)  # UNKNOWN
        pad[:, 1:-1, 1:-1, 1:-1] = centre
        inner = slice(1, -1)
        for d, (face_to, face_from) in enumerate(((0, -1), (-1, 0)) * 3):
            axis = d // 2
            nb = states[inv[d + 1]]
            dst = [slice(None), inner, inner, inner]
            src = [slice(None), slice(None), slice(None), slice(None)]
            dst[axis + 1] = face_to
            src[axis + 1] = face_from
            pad[tuple(dst)] = nb[tuple(src)]
        # region masks, separable per axis, for padded indices 0..9 (voxel index - 1)
        g = coords[:, :, None] * BLOCK - 1 + np.arange(BLOCK + 2)[None, None, :]  # (K, 3, 10)
        c = (g + 0.5) * m.voxel
        inside = (c >= self.lo[None, :, None]) & (c <= self.hi[None, :, None])
        region = inside[:, 0, :, None, None] & inside[:, 1, None, :, None]
        region = region & inside[:, 2, None, None, :]
        unknown = (pad == UNKNOWN) & region
        free = (centre == FREE) & region[:, 1:-1, 1:-1, 1:-1] & exists[:, None, None, None]
        shifted = [  # unknown at the -x, +x, -y, +y, -z, +z neighbour, (K, 8, 8, 8) each
            unknown[:, :-2, 1:-1, 1:-1],
            unknown[:, 2:, 1:-1, 1:-1],
            unknown[:, 1:-1, :-2, 1:-1],
            unknown[:, 1:-1, 2:, 1:-1],
            unknown[:, 1:-1, 1:-1, :-2],
            unknown[:, 1:-1, 1:-1, 2:],
        ]
        front = free & np.logical_or.reduce(shifted)
        rows, x, y, z = np.unravel_index(np.flatnonzero(front), front.shape)  # C order
        sh = np.stack([u[rows, x, y, z] for u in shifted], -1)  # (F, 6)
        vec = sh.astype(np.float64) @ _DIRS.astype(np.float64)
        norm = np.linalg.norm(vec, axis=1)
        weak = norm < 1e-9
        vec[weak] = _DIRS[np.argmax(sh[weak], axis=1)]
        norm[weak] = 1.0
        vec /= norm[:, None]
        idx = coords[rows] * BLOCK + np.stack([x, y, z], 1)
        centres = (idx + 0.5) * m.voxel
        keys = pack_blocks(coords).tolist()
        bounds = np.searchsorted(rows, np.arange(k + 1))
        for i, key in enumerate(keys):
            a, b = bounds[i], bounds[i + 1]
            if b > a:
                self._blocks[key] = (centres[a:b], vec[a:b])
            else:
                self._blocks.pop(key, None)

    def _collect(self) -> None:
        if self._blocks:
            parts = list(self._blocks.values())
            self.frontiers = np.concatenate([p[0] for p in parts])
            self.unknown_directions = np.concatenate([p[1] for p in parts])
        else:
            self.frontiers = np.zeros((0, 3))
            self.unknown_directions = np.zeros((0, 3))
