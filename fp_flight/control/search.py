"""One graph search on the voxel map: a Dijkstra from the drone reaching every voxel.

``CostField.compute`` runs scikit-image's ``graph.MCP_Geometric`` (a C Dijkstra on the grid,
26-connectivity, edge cost = Euclidean step length in metres) once from the start, over a
dense crop of the map; every query afterwards (distances to all viewpoints, the path to any of
them) is a lookup in its cost and predecessor arrays, so N viewpoints cost one search, not N.

Grid: ``states`` is a dense (X, Y, Z) int8 crop of the map (UNKNOWN = 0, FREE = 1,
OCCUPIED = 2) whose voxel (0, 0, 0) has its min corner at ``states_origin`` (world ENU, m);
voxel index = floor((p - origin) / voxel), centre = origin + (index + 0.5) * voxel.

Traversable voxels: FREE (and UNKNOWN when ``allow_unknown``) whose centre is farther than
``clearance`` (m) from the centre of every OCCUPIED voxel (obstacles inflated by the
clearance). With ``coarsen = c > 1`` the search runs on a grid of c x c x c blocks, max-pooled
(a block is OCCUPIED if any voxel in it is, else UNKNOWN if any is, else FREE): conservative,
and c^3 times fewer nodes (0.4 m blocks for the 0.2 m map: ~35 ms instead of ~350 ms for a
50 m x 50 m x 2 m forest crop on one core).

A start voxel that is not traversable (the drone hugging a tree, map noise) is snapped to the
nearest traversable voxel within ``clearance + voxel``; a start outside the crop or with no
traversable voxel nearby leaves every distance infinite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from skimage.graph import MCP_Geometric

UNKNOWN, FREE, OCCUPIED = 0, 1, 2
MAX_SHIFTS = 64  # clearance balls up to this many cells are dilated by shifted ORs


def _rank(states: np.ndarray) -> np.ndarray:
    """Pooling rank FREE 0 < UNKNOWN 1 < OCCUPIED 2 of int8 states (the map of UNKNOWN 0,
    FREE 1, OCCUPIED 2 swaps its two lowest codes; the map is its own inverse)."""
    return states ^ (states < OCCUPIED).view(np.int8)


def _pool(states: np.ndarray, c: int) -> np.ndarray:
    """Max-pool an (X, Y, Z) state crop into c-blocks: OCCUPIED if any voxel is, else UNKNOWN
    if any is, else FREE; padding counts as UNKNOWN. (Strided maxima, one axis at a time.)"""
    pad = [(0, (-n) % c) for n in states.shape]
    r = np.pad(_rank(states.astype(np.int8, copy=False)), pad, constant_values=_rank(
        np.array(UNKNOWN, np.int8)))
    for axis in range(3):
        parts = [r[(slice(None),) * axis + (slice(k, None, c),)] for k in range(c)]
        r = np.maximum.reduce(parts)
    return _rank(r)


def _ball_offsets(cell: float, clearance: float) -> np.ndarray:
    """(M, 3) integer cell offsets whose centre distance (m) is within ``clearance``."""
    r = int(np.floor(clearance / cell))
    k = np.arange(-r, r + 1)
    d = np.sqrt((k[:, None, None] * cell) ** 2 + (k[None, :, None] * cell) ** 2
                + (k[None, None, :] * cell) ** 2)
    return np.argwhere(d <= clearance) - r


def traversable_mask(
    states: np.ndarray, voxel: float, clearance: float, allow_unknown: bool = False
) -> np.ndarray:
    """Voxels the drone may occupy: FREE (or UNKNOWN if allowed) and > clearance (m) from
    every OCCUPIED voxel centre. Small clearance balls (at most ``MAX_SHIFTS`` cells, e.g.
    0.75 m on the 0.4 m search grid) are one shifted OR per ball cell; larger ones a
    Euclidean distance transform (same voxels either way)."""
    ok = (states == FREE) | ((states == UNKNOWN) if allow_unknown else False)
    occupied = states == OCCUPIED
    if clearance > 0 and occupied.any():
        offsets = _ball_offsets(voxel, clearance)
        if len(offsets) <= MAX_SHIFTS:
            r = int(np.abs(offsets).max(initial=0))
            padded = np.pad(occupied, r)
            X, Y, Z = occupied.shape
            near = np.zeros_like(occupied)
            for a, b, c in (offsets + r).tolist():
                near |= padded[a:a + X, b:b + Y, c:c + Z]
            ok &= ~near
        else:
            dist = ndimage.distance_transform_edt(~occupied, sampling=voxel)
            ok &= dist > clearance
    return ok


@dataclass(frozen=True)
class CostField:
    """Shortest path lengths (m) from one start over a voxel grid, with predecessors.

    Attributes:
        origin: (3,) world min corner of the search grid, m.
        voxel: edge of one search cell, m (the map voxel times ``coarsen``).
        costs: (X, Y, Z) path length from the start cell centre to each cell centre, m
            (inf = unreachable or beyond ``max_cost``).
        parent: (X*Y*Z,) flat index of each cell's predecessor (itself for the start and for
            unreachable cells).
        start_index: (3,) int index of the (possibly snapped) start cell, or None.
        traversable: (X, Y, Z) bool, the cells the search could use.
    """

    origin: np.ndarray
    voxel: float
    costs: np.ndarray
    parent: np.ndarray
    start_index: np.ndarray | None
    traversable: np.ndarray

    @classmethod
    def compute(
        cls,
        states_origin: np.ndarray,
        states: np.ndarray,
        voxel: float,
        start: np.ndarray,
        clearance: float,
        allow_unknown: bool = False,
        max_cost: float = np.inf,
        coarsen: int = 1,
    ) -> CostField:
        """One Dijkstra from ``start`` (3,) world m over the crop ``states`` (see module doc).

        ``max_cost`` (m) marks cells farther than it unreachable (the search still covers the
        whole crop: scikit-image deprecated its early-stop parameter)."""
        origin = np.asarray(states_origin, dtype=float).reshape(3)
        start = np.asarray(start, dtype=float).reshape(-1)
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise ValueError(f"start must be 3 finite numbers, got {start}")
        if states.ndim != 3:
            raise ValueError(f"states must be a 3-D array, got shape {states.shape}")
        if coarsen < 1:
            raise ValueError(f"coarsen must be >= 1, got {coarsen}")
        grid = _pool(states, coarsen) if coarsen > 1 else states
        cell = voxel * coarsen
        ok = traversable_mask(grid, cell, clearance, allow_unknown)
        shape = grid.shape
        costs = np.full(shape, np.inf)
        parent = np.arange(ok.size)
        idx = _snap_start(ok, np.floor((start - origin) / cell).astype(int), clearance, cell)
        if idx is None:
            return cls(origin, cell, costs, parent, None, ok)
        mcp = MCP_Geometric(np.where(ok, 1.0, np.inf), fully_connected=True,
                            sampling=(cell, cell, cell))
        costs, tb = mcp.find_costs([tuple(idx)])
        costs = np.where(np.isfinite(costs) & (costs <= max_cost), costs, np.inf)
        offsets = np.asarray(mcp.offsets, dtype=np.intp)
        strides = np.array([shape[1] * shape[2], shape[2], 1], dtype=np.intp)
        flat_off = offsets @ strides
        tb = tb.reshape(-1).astype(np.intp)  # offset index from the predecessor; -1 start, -2 none
        step = np.where(tb >= 0, flat_off[np.maximum(tb, 0)], 0)
        parent = np.where(np.isfinite(costs.reshape(-1)), parent - step, parent)
        return cls(origin, cell, costs, parent, idx, ok)

    def _index(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices (M, 3) of world points (M, 3) and whether each is inside the grid."""
        idx = np.floor((points - self.origin) / self.voxel).astype(np.intp)
        inside = np.all((idx >= 0) & (idx < np.array(self.costs.shape)), axis=1)
        return np.where(inside[:, None], idx, 0), inside

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Routed path length (m) from the start to the cell of each point (M, 3) -> (M,);
        inf when unreachable or outside the grid."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        idx, inside = self._index(pts)
        d = self.costs[idx[:, 0], idx[:, 1], idx[:, 2]]
        return np.where(inside, d, np.inf)

    def centres(self, flat: np.ndarray) -> np.ndarray:
        """World centres (..., 3) of cells given by flat indices (...)."""
        ijk = np.stack(np.unravel_index(flat, self.costs.shape), axis=-1)
        return self.origin + (ijk + 0.5) * self.voxel

    def goal_cells(self, points: np.ndarray, snap: bool = True) -> np.ndarray:
        """Flat cell index of each point (M, 3) -> (M,), -1 if unreachable. With ``snap``,
        an unreachable point takes its cheapest reachable 26-neighbour (a viewpoint next to a
        frontier often falls in a block the conservative pooling marked UNKNOWN)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        idx, inside = self._index(pts)
        shape = np.array(self.costs.shape)
        flat = np.ravel_multi_index(idx.T, self.costs.shape)
        ok = inside & np.isfinite(self.costs.reshape(-1)[flat])
        if snap and not ok.all():
            nb = np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"),
                          -1).reshape(-1, 3)
            cand = idx[:, None, :] + nb[None]
            valid = np.all((cand >= 0) & (cand < shape), axis=2) & inside[:, None]
            cand = np.where(valid[..., None], cand, 0)
            cflat = np.ravel_multi_index(cand.reshape(-1, 3).T, self.costs.shape).reshape(
                cand.shape[:2])
            c = np.where(valid, self.costs.reshape(-1)[cflat], np.inf)
            best = np.argmin(c, axis=1)
            snapped = np.isfinite(c[np.arange(len(c)), best]) & ~ok
            flat = np.where(snapped, cflat[np.arange(len(c)), best], flat)
            ok |= snapped
        return np.where(ok, flat, -1)

    def path(self, goal: np.ndarray) -> np.ndarray | None:
        """World waypoints (K, 3), cell centres from the start cell to the goal's cell, or
        None when the goal is unreachable or outside the grid."""
        goal = np.asarray(goal, dtype=float).reshape(1, 3)
        if not np.isfinite(self.distance(goal)[0]):
            return None
        flat = int(self.goal_cells(goal, snap=False)[0])
        chain = [flat]
        while self.parent[flat] != flat:
            flat = int(self.parent[flat])
            chain.append(flat)
        return self.centres(np.array(chain[::-1]))

    def ancestor_tables(self, levels: int) -> list[np.ndarray]:
        """``levels`` flat predecessor tables: table j maps every cell to its ancestor 2^j
        cells back along its shortest path (the start and unreachable cells map to
        themselves)."""
        tables = [self.parent]
        for _ in range(1, levels):
            tables.append(tables[-1][tables[-1]])
        return tables

    def depth(self) -> np.ndarray:
        """(X*Y*Z,) number of cells between each cell and the start along its shortest path
        (0 for the start and unreachable cells), by pointer jumping."""
        p = self.parent
        d = (p != np.arange(p.size)).astype(np.int64)
        while True:
            pp = p[p]
            if np.array_equal(pp, p):
                return d
            d = d + d[p]
            p = pp


def _snap_start(
    ok: np.ndarray, idx: np.ndarray, clearance: float, cell: float
) -> np.ndarray | None:
    """The start cell, or the nearest traversable cell within clearance + cell; None if none."""
    shape = np.array(ok.shape)
    if np.any(idx < 0) or np.any(idx >= shape):
        return None
    if ok[tuple(idx)]:
        return idx
    r = int(np.ceil((clearance + cell) / cell))
    lo = np.maximum(idx - r, 0)
    hi = np.minimum(idx + r + 1, shape)
    window = ok[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
    cand = np.argwhere(window) + lo
    if len(cand) == 0:
        return None
    d = np.linalg.norm(cand - idx, axis=1)
    best = cand[np.argmin(d)]
    return best if d.min() * cell <= clearance + cell else None
