"""Input hygiene for LiDAR scans: drop what would poison odometry or the map, and count it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FilterCounts:
    """How many points of a scan went where. ``beyond_range`` points are finite and farther
    than max range: odometry ignores them but the map uses their direction to carve free
    space up to max range (a no-return ray)."""

    total: int
    kept: int
    nonfinite: int
    too_near: int
    beyond_range: int
    duplicates: int
    bad_time: int

    @property
    def dropped(self) -> int:
        """Points neither kept nor beyond range."""
        return self.total - self.kept - self.beyond_range


@dataclass(frozen=True)
class FilteredScan:
    """Clean points of one scan, sensor frame, metres. ``points`` (N, 3) float64 within
    [min_range, max_range], in input order; ``times`` (N,) float64 seconds since the scan
    start; ``beyond`` (M, 3) float64 finite points farther than max range."""

    points: np.ndarray
    times: np.ndarray
    beyond: np.ndarray

    def __len__(self) -> int:
        return int(self.points.shape[0])


def filter_scan(
    points: np.ndarray, times: np.ndarray, min_range: float, max_range: float
) -> tuple[FilteredScan, FilterCounts]:
    """Filter one scan (sensor frame, metres; times in s since scan start).

    Dropped and counted, in this order: points or times that are NaN/inf (``nonfinite``),
    negative times (``bad_time``), exact duplicate records (same time and same xyz, e.g. a
    repeated driver packet; ``duplicates``), points nearer than ``min_range`` (the drone's
    own frame; ``too_near``). Points beyond ``max_range`` are set aside in ``beyond``. Points
    sharing a timestamp but not a position are legitimate (several lasers fire at once) and
    kept. Malformed arrays (wrong shapes) give an empty result, counted as non-finite.
    """
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    if p.ndim != 2 or p.shape[-1] != 3 or t.shape != (p.shape[0],):
        n = int(p.shape[0]) if p.ndim >= 1 else 0
        empty = np.zeros((0, 3))
        return FilteredScan(empty, np.zeros(0), empty), FilterCounts(n, 0, n, 0, 0, 0, 0)
    total = p.shape[0]
    finite = np.all(np.isfinite(p), axis=1) & np.isfinite(t)
    nonfinite = int(total - finite.sum())
    p, t = p[finite], t[finite]
    good_t = t >= 0
    bad_time = int(good_t.size - good_t.sum())
    p, t = p[good_t], t[good_t]
    dup = _duplicate_records(p, t)
    duplicates = int(dup.sum())
    p, t = p[~dup], t[~dup]
    r = np.sqrt(np.einsum("ij,ij->i", p, p))
    near = r < min_range
    beyond = r > max_range
    keep = ~near & ~beyond
    counts = FilterCounts(
        total=total,
        kept=int(keep.sum()),
        nonfinite=nonfinite,
        too_near=int(near.sum()),
        beyond_range=int(beyond.sum()),
        duplicates=duplicates,
        bad_time=bad_time,
    )
    return FilteredScan(p[keep], t[keep], p[beyond]), counts


_PRIMES = np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9], np.uint64)


def _duplicate_records(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N,) bool: True for every exact repeat (same t and xyz) of an earlier record. Only
    records that share their time with another are hashed (O(N) for sorted times)."""
    n = p.shape[0]
    dup = np.zeros(n, bool)
    if n < 2:
        return dup
    order = None if np.all(t[1:] >= t[:-1]) else np.argsort(t, kind="stable")
    ts = t if order is None else t[order]
    same_t = ts[1:] == ts[:-1]
    if not same_t.any():
        return dup
    cand = np.zeros(n, bool)
    cand[1:] |= same_t
    cand[:-1] |= same_t
    idx = np.flatnonzero(cand) if order is None else np.sort(order[cand])
    sub_p, sub_t = p[idx], t[idx]
    bits = np.ascontiguousarray(sub_p).view(np.uint64)
    with np.errstate(over="ignore"):
        key = np.ascontiguousarray(sub_t).view(np.uint64) ^ (bits * _PRIMES).sum(1, dtype=np.uint64)
    o = np.argsort(key, kind="stable")
    ks = key[o]
    c = np.flatnonzero(ks[1:] == ks[:-1])
    if c.size:
        a, b = o[c], o[c + 1]  # stable sort: a came first in the input
        same = (sub_t[a] == sub_t[b]) & np.all(sub_p[a] == sub_p[b], axis=1)
        dup[idx[b[same]]] = True
    return dup
