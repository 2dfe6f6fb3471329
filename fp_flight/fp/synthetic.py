"""A synthetic, partially explored forest map crop, for tests and benchmarks of ``fp_flight.fp``.

``partial_forest`` builds the dense (X, Y, Z) int8 state crop that ``VoxelMap.dense`` would
return after a drone flew a short path through a forest: trees are vertical trunks (discs of
radius 0.15-0.3 m at ``density`` trees per m^2), everything within ``seen_radius`` of the
flown path is known (trunks OCCUPIED, the rest FREE), the rest UNKNOWN.
``simple_frontiers`` finds FREE voxels with an UNKNOWN 6-neighbour and their unknown
directions, a stand-in for the perception room's frontier detector.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

UNKNOWN, FREE, OCCUPIED = 0, 1, 2


@dataclass(frozen=True)
class ForestCrop:
    """A dense state crop: ``origin`` (3,) world min corner m, ``states`` (X, Y, Z) int8,
    ``voxel`` m, ``trees`` (T, 3) trunk (x, y, radius) m, ``flown`` (P, 3) the flown path."""

    origin: np.ndarray
    states: np.ndarray
    voxel: float
    trees: np.ndarray
    flown: np.ndarray


def partial_forest(
    size: float = 50.0,
    height: float = 2.0,
    voxel: float = 0.2,
    density: float = 0.1,
    seen_radius: float = 8.0,
    seed: int = 0,
) -> ForestCrop:
    """A size x size x height m forest (floor at z = 0.5 m), explored along an L-shaped path
    from (2, 2) to (size / 2, size / 2); see the module docstring."""
    rng = np.random.default_rng(seed)
    n_xy = int(round(size / voxel))
    n_z = int(round(height / voxel))
    origin = np.array([0.0, 0.0, 0.5])
    n_trees = int(density * size * size)
    trees = np.column_stack([rng.uniform(0, size, (n_trees, 2)), rng.uniform(0.15, 0.3, n_trees)])
    flown = np.concatenate([
        np.column_stack([np.linspace(2, size / 2, 40), np.full(40, 2.0), np.full(40, 1.5)]),
        np.column_stack([np.full(40, size / 2), np.linspace(2, size / 2, 40), np.full(40, 1.5)]),
    ])
    trees = trees[np.min(np.linalg.norm(trees[:, None, :2] - flown[None, :, :2], axis=2), 1) > 1.0]
    centres = (np.arange(n_xy) + 0.5) * voxel
    gx, gy = np.meshgrid(centres, centres, indexing="ij")
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    seen = cKDTree(flown[:, :2]).query(xy, distance_upper_bound=seen_radius)[0] < np.inf
    d_tree, i_tree = cKDTree(trees[:, :2]).query(xy)
    trunk = d_tree <= trees[i_tree, 2]
    col = np.where(seen, np.where(trunk, OCCUPIED, FREE), UNKNOWN).astype(np.int8)
    states = np.repeat(col.reshape(n_xy, n_xy, 1), n_z, axis=2)
    return ForestCrop(origin, states, voxel, trees, flown)


def simple_frontiers(
    origin: np.ndarray, states: np.ndarray, voxel: float
) -> tuple[np.ndarray, np.ndarray]:
    """Centres (F, 3) of FREE voxels with an UNKNOWN 6-neighbour inside the crop, and unit
    directions (F, 3) towards their unknown neighbours (mean of the neighbour offsets)."""
    free = states == FREE
    unk = states == UNKNOWN
    direction = np.zeros(states.shape + (3,))
    for axis in range(3):
        for sign in (-1, 1):
            nb = np.zeros_like(unk)
            src = [slice(None)] * 3
            dst = [slice(None)] * 3
            if sign > 0:
                dst[axis], src[axis] = slice(0, -1), slice(1, None)
            else:
                dst[axis], src[axis] = slice(1, None), slice(0, -1)
            nb[tuple(dst)] = unk[tuple(src)]
            direction[..., axis] += sign * nb
    norm = np.linalg.norm(direction, axis=-1)
    mask = free & (norm > 0)
    idx = np.argwhere(mask)
    dirs = direction[mask] / norm[mask][:, None]
    return np.asarray(origin) + (idx + 0.5) * voxel, dirs
