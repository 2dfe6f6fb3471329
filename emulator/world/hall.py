"""An indoor hall like the paper's real-world volume: 18 m x 36 m x 3 m, few features.

Interior x in [0, 18], y in [0, 36], z in [0, 3] (world ENU metres). Floor (ground) at
z = 0, ceiling slab above z = 3 and walls 0.2 m thick just outside the interior. A few
seeded obstacles stand inside: pillars (r 0.3 m, floor to ceiling) and crates
(about 1 x 1 x 1 m), kept out of the start corner (x < 4, y < 10) and 1.5 m from walls.
"""

from __future__ import annotations

import numpy as np

from emulator.world.geometry import MeshParts, boxes, vertical_cylinders
from emulator.world.world import Bounds, World

HALL_SIZE = (18.0, 36.0, 3.0)
HALL_BOUNDS: Bounds = ((0.0, 0.0, 0.3), (18.0, 36.0, 2.7))
WALL = 0.2


def _obstacle_sites(rng: np.random.Generator, count: int) -> np.ndarray:
    sx, sy, _ = HALL_SIZE
    sites: list[np.ndarray] = []
    while len(sites) < count:
        p = rng.uniform([1.5, 1.5], [sx - 1.5, sy - 1.5])
        if p[0] < 4.0 and p[1] < 10.0:
            continue
        if all(np.linalg.norm(p - q) > 4.0 for q in sites):
            sites.append(p)
    return np.array(sites)


def make_hall(
    bounds: Bounds | None = None, seed: int = 0, pillars: int = 3, crates: int = 3
) -> World:
    """The hall (module doc); ``bounds`` defaults to ``((0, 0, 0.3), (18, 36, 2.7))``."""
    sx, sy, sz = HALL_SIZE
    w = WALL
    ground = boxes([[-w, -w, -w]], [[sx + w, sy + w, 0.0]])
    shell = boxes(
        [[-w, -w, sz], [-w, -w, 0.0], [sx, -w, 0.0], [0.0, -w, 0.0], [0.0, sy, 0.0]],
        [[sx + w, sy + w, sz + w], [0.0, sy + w, sz], [sx + w, sy + w, sz], [sx, 0.0, sz],
         [sx, sy + w, sz]],
    )
    rng = np.random.default_rng([seed, 3])
    sites = _obstacle_sites(rng, pillars + crates)
    obstacles: MeshParts = shell + vertical_cylinders(sites[:pillars], 0.3, 0.0, sz)
    c = sites[pillars:]
    half = rng.uniform(0.4, 0.6, (len(c), 2))
    tall = rng.uniform(0.8, 1.2, len(c))
    obstacles = obstacles + boxes(
        np.column_stack([c - half, np.zeros(len(c))]), np.column_stack([c + half, tall])
    )
    return World(obstacles, ground, bounds or HALL_BOUNDS, name=f"hall-{seed}")
