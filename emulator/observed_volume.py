"""Ground-truth coverage from what the sensors saw, for runs whose maps live elsewhere.

In a real-time mission the agents' maps are inside other processes, so the emulator
measures coverage itself: :class:`ObservedVolume` marks every ground-truth voxel that a
scan's rays traverse, from each ray's origin to its return (or to the maximum range for
a ray without one), sampled every ``voxel / 2`` along the ray, vectorised with numpy.
That is what an ideal onboard map carving free space along rays and marking hits would
know; :meth:`coverage` scores it with the ground truth's own ``coverage``.

Frames: world ENU metres, the ground truth's voxel lattice (voxel ``floor(p / voxel)``).
"""

from __future__ import annotations

import numba
import numpy as np

from emulator.world import GroundTruth


class ObservedVolume:
    """The set of ground-truth voxels the rays have crossed (module doc).

    ``max_range`` (m) caps every ray (no-return points lie beyond it). Non-finite rays
    are dropped and counted in ``dropped``.
    """

    def __init__(self, truth: GroundTruth, max_range: float) -> None:
        self.truth = truth
        self.max_range = float(max_range)
        self.seen = np.zeros(truth.grid.size, bool)
        self.rays = 0
        self.dropped = 0
        self._shape = np.asarray(truth.grid.shape)
        self._strides = np.array([truth.grid.shape[1] * truth.grid.shape[2],
                                  truth.grid.shape[2], 1])

    def add_rays(self, origins: np.ndarray, points: np.ndarray,
                 limits: np.ndarray | None = None) -> None:
        """Mark the voxels along rays from ``origins`` ((N, 3) or one (3,)) to ``points``
        (N, 3), world metres, each ray capped at ``max_range`` (and at its ``limits`` (N,),
        m, when given: what the agents' maps take of a scan, ``map.axis_range``)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        org = np.broadcast_to(np.asarray(origins, dtype=np.float64).reshape(-1, 3), pts.shape)
        d = pts - org
        full = np.linalg.norm(d, axis=1)
        length = full if limits is None else np.minimum(full, limits)
        ok = np.isfinite(length) & np.all(np.isfinite(org), axis=1)
        self.dropped += int(np.count_nonzero(~ok))
        org, d, length, full = org[ok], d[ok], length[ok], full[ok]
        self.rays += len(length)
        if not len(length):
            return
        # grid voxel units, float32: voxel (i, j, k) spans [i, i+1) x [j, j+1) x [k, k+1);
        # samples every half voxel from the origin, the last one exactly at the ray's end
        inv = 1.0 / self.truth.voxel
        o = (org * inv - self.truth.origin_index).astype(np.float32)
        # the direction from the ray's full length: a ray capped by ``limits`` keeps it
        unit = (d / np.maximum(full, 1e-12)[:, None]).astype(np.float32)
        length = (np.minimum(length, self.max_range) * inv).astype(np.float32)
        _mark(o, unit, length, self._shape, self._strides, self.seen)

    def centers(self) -> np.ndarray:
        """World centres (M, 3) of the voxels observed so far."""
        return _centers(self.truth, self.seen)

    def coverage(self) -> float:
        """Ground-truth coverage (0..1) of the observed voxels."""
        return float(self.truth.coverage(self.centers()))


def team_coverage(volumes: list[ObservedVolume]) -> float:
    """Ground-truth coverage (0..1) of what any of ``volumes`` (one ground truth) saw."""
    seen = np.logical_or.reduce([v.seen for v in volumes])
    truth = volumes[0].truth
    return float(truth.coverage(_centers(truth, seen)))


@numba.njit(cache=True, nogil=True)
def _mark(o: np.ndarray, unit: np.ndarray, length: np.ndarray, shape: np.ndarray,
          strides: np.ndarray, seen: np.ndarray) -> None:
    """Mark ``seen`` (flat, C order over ``shape``) at samples ``o + unit t`` of each ray,
    t = 0, 0.5, 1, ... (grid voxel units, float32 as given) and t = ``length`` exactly,
    floored to voxel indices; samples outside the grid are skipped."""
    for r in range(length.shape[0]):
        end = length[r]
        k = 0
        while True:
            t = np.float32(k) * np.float32(0.5)
            last = t >= end
            if last:
                t = end
            flat = 0
            inside = True
            for axis in range(3):
                c = np.int64(np.floor(o[r, axis] + unit[r, axis] * t))
                if c < 0 or c >= shape[axis]:
                    inside = False
                    break
                flat += c * strides[axis]
            if inside:
                seen[flat] = True
            if last:
                break
            k += 1


def _centers(truth: GroundTruth, seen: np.ndarray) -> np.ndarray:
    ijk = np.column_stack(np.unravel_index(np.flatnonzero(seen), truth.grid.shape))
    return (ijk + truth.origin_index + 0.5) * truth.voxel


__all__ = ["ObservedVolume", "team_coverage"]
