"""Ground-truth coverage of the real-time and follower harnesses keeps map.axis_range.

The rays capped by ``limits`` kept their full vector as "unit" direction, so samples ran
past the cap to the ray's end: one scan in the hall_pair hall marked voxels out to x = 36 m
through a 10 m box (43 % coverage from one scan where the maps could know 30 %; real time
read 72 % at take-off).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from emulator.harness.setup import setup_mission
from emulator.observed_volume import ObservedVolume
from fp_flight.mission import load_mission

ROOT = Path(__file__).resolve().parents[2]


def test_a_capped_ray_marks_only_up_to_its_cap() -> None:
    setup = setup_mission(load_mission(ROOT / "missions" / "hall_pair.toml"))
    truth = setup.world.ground_truth(setup.mission.map.voxel)
    o = np.array([[2.0, 9.0, 1.3]])
    end = np.array([[30.0, 9.0, 1.3]])
    capped, full = ObservedVolume(truth, 40.0), ObservedVolume(truth, 40.0)
    capped.add_rays(o, end, np.array([10.0]))
    full.add_rays(o, end)
    assert capped.centers()[:, 0].max() < 12.2  # 2 m + 10 m, one voxel of slack
    assert full.centers()[:, 0].max() > 29.5
    assert len(capped.centers()) < 0.5 * len(full.centers())



def test_a_ray_marks_each_voxel_its_half_voxel_samples_fall_in() -> None:
    """The compiled marking loop: a ray along x from a voxel centre marks the 11 voxels it
    crosses in 10 voxels of length and nothing beside them; a ray leaving the grid stops
    marking where the grid ends; NaN rays are dropped and counted."""
    setup = setup_mission(load_mission(ROOT / "missions" / "hall_pair.toml"))
    truth = setup.world.ground_truth(setup.mission.map.voxel)
    v = truth.voxel
    vol = ObservedVolume(truth, 40.0)
    o = (np.array([5, 40, 6]) + truth.origin_index + 0.5) * v
    vol.add_rays(o, o + np.array([10 * v, 0.0, 0.0]))
    ijk = np.round(vol.centers() / v - truth.origin_index - 0.5).astype(int)
    assert sorted(ijk[:, 0]) == list(range(5, 16))
    assert set(ijk[:, 1]) == {40} and set(ijk[:, 2]) == {6}
    out = ObservedVolume(truth, 40.0)
    out.add_rays(o, np.array([[o[0], o[1], o[2] + 1000.0], [np.nan, 0.0, 0.0]]))
    assert out.dropped == 1 and out.rays == 1
    top = np.round(out.centers() / v - truth.origin_index - 0.5).astype(int)[:, 2].max()
    assert top == truth.grid.shape[2] - 1  # up to the grid's last layer, no wrap-around
