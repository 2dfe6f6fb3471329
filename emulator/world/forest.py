"""Seeded forests like the paper's (50 m x 50 m, exploration volume 2 m high).

Trunks are upright capped cylinders with radii 0.1-0.3 m (clipped normal, mean 0.18 m,
sd 0.05 m) and heights 6-12 m (well above the volume), placed uniformly at random with
a hard core (surfaces at least ``MIN_GAP`` apart) at the target density. ``multi``
splits the area into a 3 x 3 grid of regions, three of each density, in a seeded order.
Optional low branches: thin cylinders (r 0.02-0.05 m, 0.4-1.2 m long, 10-30 deg
upward) between 0.6 m and 3 m. Ground: a slab whose top is z = 0 reaching
``GROUND_MARGIN`` beyond the forest, so sensors near the edge still see ground.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from emulator.world.geometry import MeshParts, boxes, cylinders, vertical_cylinders
from emulator.world.world import Bounds, World, WorldError

Density = Literal["sparse", "mid", "dense", "multi"]
DENSITIES: dict[str, float] = {"sparse": 0.10, "mid": 0.15, "dense": 0.20}
"""Trees per square metre, as in the paper's setup."""

MIN_GAP = 0.5
GROUND_MARGIN = 15.0
R_MIN, R_MAX, R_MEAN, R_SD = 0.10, 0.30, 0.18, 0.05


class _HardCore:
    """Trunks placed so far, bucketed in a grid of cells at least as wide as the largest
    possible centre distance that can still conflict (2 * R_MAX + MIN_GAP)."""

    CELL = 2 * R_MAX + MIN_GAP

    def __init__(self) -> None:
        self.trunks: list[tuple[float, float, float]] = []
        self._cells: dict[tuple[int, int], list[int]] = {}

    def fits(self, x: float, y: float, r: float) -> bool:
        cx, cy = int(np.floor(x / self.CELL)), int(np.floor(y / self.CELL))
        for i in (cx - 1, cx, cx + 1):
            for j in (cy - 1, cy, cy + 1):
                for k in self._cells.get((i, j), ()):
                    ox, oy, orad = self.trunks[k]
                    if np.hypot(ox - x, oy - y) < orad + r + MIN_GAP:
                        return False
        return True

    def add(self, x: float, y: float, r: float) -> None:
        key = (int(np.floor(x / self.CELL)), int(np.floor(y / self.CELL)))
        self._cells.setdefault(key, []).append(len(self.trunks))
        self.trunks.append((x, y, r))


def _place(
    rng: np.random.Generator,
    region_lo: np.ndarray,
    region_hi: np.ndarray,
    count: int,
    placed: _HardCore,
) -> None:
    """Add ``count`` trunks uniformly in the region, hard-core against those placed;
    a trunk that finds no room in 200 tries is skipped."""
    for _ in range(count):
        xy = rng.uniform(region_lo, region_hi, (200, 2))
        r = np.clip(rng.normal(R_MEAN, R_SD, 200), R_MIN, R_MAX)
        for k in range(200):
            if placed.fits(xy[k, 0], xy[k, 1], r[k]):
                placed.add(float(xy[k, 0]), float(xy[k, 1]), float(r[k]))
                break


def _regions(
    density: Density, size: tuple[float, float], rng: np.random.Generator
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    sx, sy = size
    if density != "multi":
        return [(np.zeros(2), np.array([sx, sy]), DENSITIES[density])]
    order = rng.permutation(["sparse", "mid", "dense"] * 3)
    out = []
    for k, name in enumerate(order):
        i, j = divmod(k, 3)
        lo = np.array([i * sx / 3, j * sy / 3])
        out.append((lo, lo + np.array([sx / 3, sy / 3]), DENSITIES[str(name)]))
    return out


def forest_regions(
    density: Density, size: tuple[float, float] = (50.0, 50.0), seed: int = 0
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The regions of a forest: (xy lo, xy hi, trees per m^2) each (one unless multi)."""
    return _regions(density, size, np.random.default_rng([seed, 1]))


def _branches(rng: np.random.Generator, trunks: np.ndarray) -> MeshParts:
    n = rng.poisson(2.0, len(trunks))
    idx = np.repeat(np.arange(len(trunks)), n)
    if len(idx) == 0:
        return MeshParts.empty()
    az = rng.uniform(0, 2 * np.pi, len(idx))
    el = np.radians(rng.uniform(10, 30, len(idx)))
    length = rng.uniform(0.4, 1.2, len(idx))
    z = rng.uniform(0.6, 3.0, len(idx))
    base = np.column_stack([trunks[idx, 0], trunks[idx, 1], z])
    d = np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    axis = d * (length + trunks[idx, 2])[:, None]  # starts on the trunk axis
    return cylinders(base, axis, rng.uniform(0.02, 0.05, len(idx)))


def make_forest(
    density: Density = "sparse",
    size: tuple[float, float] = (50.0, 50.0),
    seed: int = 0,
    branches: bool = False,
    bounds: Bounds | None = None,
) -> World:
    """A forest of ``size`` (m, from the origin along +x, +y) at ``density`` (module doc).

    ``bounds`` defaults to the paper's volume ``((0, 0, 0.5), (sx, sy, 2.5))``. The same
    arguments always give the same forest.
    """
    if density != "multi" and density not in DENSITIES:
        raise WorldError(f"forest density must be sparse, mid, dense or multi, got {density!r}")
    sx, sy = (float(s) for s in size)
    if not (sx > 0 and sy > 0):
        raise WorldError(f"forest size must be positive, got {size!r}")
    if bounds is None:
        bounds = ((0.0, 0.0, 0.5), (sx, sy, 2.5))
    placed = _HardCore()
    rng = np.random.default_rng([seed, 2])
    for lo, hi, rho in forest_regions(density, (sx, sy), seed):
        _place(rng, lo, hi, int(round(rho * float(np.prod(hi - lo)))), placed)
    trunks = np.array(placed.trunks).reshape(-1, 3)
    heights = rng.uniform(6.0, 12.0, len(trunks))
    # trunks start just below the ground top so no sliver of air shows at their feet
    obstacles = vertical_cylinders(trunks[:, :2], trunks[:, 2], -0.05, heights)
    if branches:
        obstacles = obstacles + _branches(rng, trunks)
    m = GROUND_MARGIN
    ground = boxes([[-m, -m, -0.2]], [[sx + m, sy + m, 0.0]])
    return World(obstacles, ground, bounds, trunks=trunks, name=f"forest-{density}-{seed}")
