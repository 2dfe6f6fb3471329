"""Ground truth of an exploration volume: which voxels are free, occupied or unobservable.

The grid is aligned to the world voxel lattice: voxel ``(i, j, k)`` spans
``[i * voxel, (i + 1) * voxel)`` on x (likewise y, z), i.e. a world point ``p`` lies in
voxel ``floor(p / voxel)`` — the convention an onboard voxel map anchored at the world
origin uses, so map voxel centres can be compared directly. The grid holds every voxel
whose centre lies inside the bounds ``[lo, hi)``.

States (int8):

- ``OCCUPIED``: the voxel cube is crossed by a surface of the world (the voxels a
  perfect LiDAR map would mark). Tested per voxel with Open3D's closest point on the
  surface ``q`` to the centre ``c``: the tangent plane at ``q`` crosses the cube iff
  ``|c - q|^2 <= voxel/2 * |c - q|_1``.
- ``FREE``: not occupied and 6-connected to the largest free region (or to ``seeds``).
- ``UNOBSERVABLE``: neither, e.g. inside trunks, pillars and sealed pockets; it never
  counts towards coverage.

Coverage is the fraction of the observable voxels (free or occupied) that the team
knows.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import open3d as o3d
from scipy import ndimage

FREE = np.int8(0)
OCCUPIED = np.int8(1)
UNOBSERVABLE = np.int8(2)

_CHUNK = 1 << 20


@dataclass(frozen=True)
class GroundTruth:
    """Dense ``grid[nx, ny, nz]`` of voxel states over the bounds (see the module doc).

    ``origin_index``: world voxel index of ``grid[0, 0, 0]``; ``voxel``: edge, metres.
    """

    voxel: float
    origin_index: np.ndarray
    grid: np.ndarray

    @cached_property
    def _observable(self) -> np.ndarray:
        return (self.grid != UNOBSERVABLE).reshape(-1)

    @cached_property
    def _seen(self) -> np.ndarray:
        """Scratch of :meth:`coverage` (one flag per grid voxel), reused between calls."""
        return np.zeros(self.grid.size, bool)

    @cached_property
    def observable_count(self) -> int:
        """Voxels that are free or occupied (the denominator of coverage)."""
        return int(np.count_nonzero(self._observable))

    def counts(self) -> dict[str, int]:
        """Number of voxels in each state."""
        return {
            "free": int(np.count_nonzero(self.grid == FREE)),
            "occupied": int(np.count_nonzero(self.grid == OCCUPIED)),
            "unobservable": int(np.count_nonzero(self.grid == UNOBSERVABLE)),
        }

    def _grid_index(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grid indices (M, 3) of world points and whether each lies in the grid."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        with np.errstate(invalid="ignore"):
            f = np.floor(pts * (1.0 / self.voxel)) - self.origin_index
            inside = np.all((f >= 0) & (f < np.array(self.grid.shape)), axis=1)
        idx = np.where(inside[:, None], f, 0).astype(np.int64)
        return idx, inside

    def state_at(self, points: np.ndarray) -> np.ndarray:
        """State of the voxel holding each world point (M, 3); -1 outside the grid."""
        idx, inside = self._grid_index(points)
        out = np.full(len(idx), -1, np.int8)
        out[inside] = self.grid[tuple(idx[inside].T)]
        return out

    def coverage(self, known_centers: np.ndarray) -> float:
        """Fraction of observable voxels in bounds that ``known_centers`` (K, 3, world
        metres; any point inside a voxel counts for it; duplicates, points outside the
        bounds and non-finite points are ignored) cover."""
        total = self.observable_count
        if total == 0:
            return 0.0
        idx, inside = self._grid_index(known_centers)
        if not inside.any():
            return 0.0
        ijk = idx[inside]
        _, ny, nz = self.grid.shape
        lin = (ijk[:, 0] * ny + ijk[:, 1]) * nz + ijk[:, 2]
        seen = self._seen
        seen[lin] = self._observable[lin]
        count = np.count_nonzero(seen)  # each voxel once, however often it is listed
        seen[lin] = False
        return float(count) / float(total)

    def aligned(self, known: np.ndarray, first_index: np.ndarray) -> np.ndarray:
        """A dense bool grid ``known`` (X, Y, Z) whose voxel (0, 0, 0) is world voxel
        ``first_index`` (3,) (e.g. a voxel map's dense crop ``!= UNKNOWN``), cropped and
        padded with False onto this grid's shape and lattice (same voxel size)."""
        known = np.asarray(known, bool)
        if known.ndim != 3:
            raise ValueError(f"known must be an (X, Y, Z) grid, got shape {known.shape}")
        off = np.asarray(first_index, np.int64).reshape(3) - self.origin_index
        src = tuple(
            slice(max(0, -o), max(0, min(n, g - o)))
            for o, n, g in zip(off, known.shape, self.grid.shape, strict=True)
        )
        dst = tuple(slice(s.start + o, s.stop + o) for s, o in zip(src, off, strict=True))
        out = np.zeros(self.grid.shape, bool)
        out[dst] = known[src]
        return out

    def coverage_of_mask(self, mask: np.ndarray) -> float:
        """Fraction of observable voxels flagged in ``mask`` (this grid's shape, bool), e.g.
        the union over drones of :meth:`aligned` maps: the dense-grid form of
        :meth:`coverage`, without per-voxel coordinates."""
        total = self.observable_count
        if mask.shape != self.grid.shape:
            raise ValueError(f"mask shape {mask.shape} != ground-truth grid {self.grid.shape}")
        if total == 0:
            return 0.0
        observed = np.count_nonzero(mask.reshape(-1) & self._observable)
        return float(observed) / float(total)

    def centers(self, state: np.int8) -> np.ndarray:
        """World centres (M, 3) float64 of the voxels in ``state``."""
        ijk = np.argwhere(self.grid == state)
        return (ijk + self.origin_index + 0.5) * self.voxel

    def occupied_centers(self) -> np.ndarray:
        """World centres (M, 3) of the occupied voxels (for precision/recall of a map)."""
        return self.centers(OCCUPIED)


def grid_range(lo: np.ndarray, hi: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """First world voxel index and shape of the voxels whose centres lie in [lo, hi)."""
    first = np.ceil(np.asarray(lo, float) / voxel - 0.5 - 1e-9).astype(np.int64)
    stop = np.ceil(np.asarray(hi, float) / voxel - 0.5 - 1e-9).astype(np.int64)
    return first, np.maximum(stop - first, 0)


def build_ground_truth(
    scene: o3d.t.geometry.RaycastingScene,
    lo: np.ndarray,
    hi: np.ndarray,
    voxel: float,
    seeds: np.ndarray | None = None,
) -> GroundTruth:
    """Classify every voxel of [lo, hi) against the surfaces in ``scene`` (module doc).

    ``seeds`` (S, 3) world points in free space pick the free regions; by default the
    largest connected non-occupied region is the free space.
    """
    if not voxel > 0:
        raise ValueError(f"ground truth voxel must be > 0, got {voxel}")
    first, shape = grid_range(lo, hi, voxel)
    if np.any(shape == 0):
        raise ValueError(f"bounds {lo}..{hi} hold no voxel of {voxel} m")
    ijk = np.indices(tuple(shape)).reshape(3, -1).T
    occupied = np.zeros(len(ijk), bool)
    for s in range(0, len(ijk), _CHUNK):
        c = ((ijk[s : s + _CHUNK] + first + 0.5) * voxel).astype(np.float32)
        q = scene.compute_closest_points(o3d.core.Tensor(c))["points"].numpy()
        d = (c - q).astype(np.float64)
        occupied[s : s + _CHUNK] = (
            np.sum(d * d, axis=1) <= 0.5 * voxel * np.sum(np.abs(d), axis=1) + 1e-12
        )
    occupied = occupied.reshape(tuple(shape))
    labels, n = ndimage.label(~occupied)
    grid = np.full(tuple(shape), UNOBSERVABLE, np.int8)
    grid[occupied] = OCCUPIED
    if n > 0:
        if seeds is not None and len(seeds):
            sidx = np.floor(np.asarray(seeds, float).reshape(-1, 3) / voxel).astype(np.int64)
            sidx -= first
            ok = np.all((sidx >= 0) & (sidx < shape), axis=1)
            keep = np.unique(labels[tuple(sidx[ok].T)])
            keep = keep[keep > 0]
        else:
            sizes = np.bincount(labels.reshape(-1))
            sizes[0] = 0
            keep = np.array([int(np.argmax(sizes))])
        grid[np.isin(labels, keep)] = FREE
    return GroundTruth(voxel=float(voxel), origin_index=first, grid=grid)
