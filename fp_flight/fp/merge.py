"""Pool the viewpoints of the drones in radio range and merge duplicates (Sec. II-B-1, xi^M).

Rule: viewpoints closer than ``radius`` (m, world frame) are linked; each connected group of
the link graph (single linkage, so a chain of close viewpoints is one group) becomes one
viewpoint: its member with the largest information gain, keeping that member's position, yaw,
gain and source (ties: the first in pooled order, own viewpoints first). Vectorised with
scipy's cKDTree and connected components.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


@dataclass(frozen=True)
class ViewpointSet:
    """Viewpoints with gains: ``positions`` (N, 3) world m, ``yaws`` (N,) rad, ``gains`` (N,)
    bits, ``source`` (N,) int id of the drone that generated each one."""

    positions: np.ndarray
    yaws: np.ndarray
    gains: np.ndarray
    source: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.positions)
        for name in ("yaws", "gains", "source"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} must have length {n}, got {len(getattr(self, name))}")

    def __len__(self) -> int:
        return len(self.positions)

    @classmethod
    def empty(cls) -> ViewpointSet:
        return cls(np.zeros((0, 3)), np.zeros(0), np.zeros(0), np.zeros(0, dtype=int))


@dataclass(frozen=True)
class Merged:
    """The merged set and, for each merged viewpoint, the row of the pooled input it keeps
    (``kept``) and the group of every pooled row (``group``, (M,) into the merged set)."""

    viewpoints: ViewpointSet
    kept: np.ndarray
    group: np.ndarray


def merge_viewpoints(parts: Sequence[ViewpointSet], radius: float) -> Merged:
    """Pool ``parts`` (own first, then peers') and merge duplicates within ``radius`` m.

    Rows with a non-finite position or gain (a corrupt peer message) are dropped first
    (``group`` = -1 for them).
    """
    if radius < 0:
        raise ValueError(f"radius must be >= 0, got {radius}")
    parts = [p for p in parts if len(p)]
    if not parts:
        return Merged(ViewpointSet.empty(), np.zeros(0, dtype=np.intp),
                      np.zeros(0, dtype=np.intp))
    pos = np.concatenate([np.asarray(p.positions, dtype=float).reshape(-1, 3) for p in parts])
    yaw = np.concatenate([np.asarray(p.yaws, dtype=float) for p in parts])
    gain = np.concatenate([np.asarray(p.gains, dtype=float) for p in parts])
    src = np.concatenate([np.asarray(p.source) for p in parts])
    good = np.all(np.isfinite(pos), axis=1) & np.isfinite(gain) & np.isfinite(yaw)
    rows = np.flatnonzero(good)
    m = len(rows)
    group = np.full(len(pos), -1, dtype=np.intp)
    if m == 0:
        return Merged(ViewpointSet.empty(), np.zeros(0, dtype=np.intp), group)
    pairs = cKDTree(pos[rows]).query_pairs(radius, output_type="ndarray") if radius > 0 else (
        np.zeros((0, 2), dtype=np.intp))
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    _, labels = connected_components(graph, directed=False)
    # best member per group: sort by (group, -gain, row) and take each group's first
    order = np.lexsort((np.arange(m), -gain[rows], labels))
    first = np.ones(m, dtype=bool)
    first[1:] = labels[order][1:] != labels[order][:-1]
    best = order[first]  # one per group, in group-label order
    kept = rows[best]
    # renumber groups in pooled order of their kept member
    rank = np.argsort(np.argsort(kept))
    kept = np.sort(kept)
    group[rows] = rank[labels]
    vs = ViewpointSet(pos[kept], yaw[kept], gain[kept], src[kept])
    return Merged(vs, kept, group)
