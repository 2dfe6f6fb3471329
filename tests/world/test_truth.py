"""Ground truth: states, coverage, alignment to the world voxel lattice, caching."""

from __future__ import annotations

import numpy as np
import pytest

from emulator.world import FREE, OCCUPIED, UNOBSERVABLE, World, make_forest, make_hall
from emulator.world.geometry import MeshParts, boxes


@pytest.fixture(scope="module")
def forest() -> World:
    return make_forest("dense", size=(20.0, 20.0), seed=11)


def test_coverage_is_zero_when_nothing_known_and_one_when_all_known(forest: World) -> None:
    truth = forest.ground_truth(0.2)
    assert truth.coverage(np.zeros((0, 3))) == 0.0
    observable = np.vstack([truth.centers(FREE), truth.occupied_centers()])
    assert truth.coverage(observable) == pytest.approx(1.0)
    # duplicates, unobservable voxels, NaN and far-away points add nothing
    extra = np.vstack([observable[:100], truth.centers(UNOBSERVABLE), [[np.nan, 0, 1]],
                       [[1e6, 0, 0]]])
    assert truth.coverage(extra) == pytest.approx(100 / truth.observable_count)
    half = observable[: len(observable) // 2]
    assert truth.coverage(half) == pytest.approx(0.5, abs=1e-3)


def test_trunk_interiors_are_never_free_and_surfaces_are_occupied(forest: World) -> None:
    truth = forest.ground_truth(0.2)
    free = truth.centers(FREE)
    t = forest.trunks
    d = np.hypot(free[:, None, 0] - t[None, :, 0], free[:, None, 1] - t[None, :, 1])
    assert np.all(d >= t[None, :, 2] - 1e-6)  # no free voxel centre inside a trunk
    occ = truth.occupied_centers()
    gap = np.min(np.abs(np.hypot(occ[:, None, 0] - t[None, :, 0],
                                 occ[:, None, 1] - t[None, :, 1]) - t[None, :, 2]), axis=1)
    assert gap.max() <= 0.2 * np.sqrt(2) / 2 + 1e-6  # occupied voxels touch a trunk
    assert truth.counts()["unobservable"] > 0  # thick trunks have a hidden core
    # the free space is most of the volume of a forest
    assert truth.counts()["free"] > 0.9 * truth.grid.size


def test_grid_is_aligned_to_the_world_lattice_and_covers_the_bounds(forest: World) -> None:
    truth = forest.ground_truth(0.2)
    # bounds z 0.5..2.5 at 0.2 m: voxel centres 0.5, 0.7, ..., 2.3 (10 layers)
    z = np.unique(truth.centers(FREE)[:, 2])
    np.testing.assert_allclose(z, 0.5 + 0.2 * np.arange(10), atol=1e-9)
    assert truth.grid.shape == (100, 100, 10)
    assert truth.state_at(np.array([[10.0, 10.0, 5.0], [-1.0, 3.0, 1.0]])).tolist() == [-1, -1]
    x, y, _ = forest.trunks[0]
    assert truth.state_at(np.array([[x, y, 1.5]]))[0] in (OCCUPIED, UNOBSERVABLE)


def test_sealed_pocket_is_unobservable_and_seeds_pick_the_region() -> None:
    # a hollow box (closed shell) in an open volume: its inside cannot be seen
    outer = boxes([[2, 2, 0]], [[6, 6, 4]])
    inner = boxes([[2.4, 2.4, 0.4]], [[5.6, 5.6, 3.6]])
    flipped = MeshParts(inner.vertices, inner.triangles[:, ::-1])
    w = World(outer + flipped, MeshParts.empty(), ((0, 0, 0), (8, 8, 4)))
    truth = w.ground_truth(0.2)
    assert truth.state_at(np.array([[4.0, 4.0, 2.0]]))[0] == UNOBSERVABLE
    assert truth.state_at(np.array([[1.0, 1.0, 2.0]]))[0] == FREE
    inside = w.ground_truth(0.2, seeds=np.array([[4.0, 4.0, 2.0]]))
    assert inside.state_at(np.array([[4.0, 4.0, 2.0], [1.0, 1.0, 2.0]])).tolist() == [
        FREE, UNOBSERVABLE]


def test_ground_truth_is_cached_per_voxel() -> None:
    h = make_hall()
    a = h.ground_truth(0.4)
    assert h.ground_truth(0.4) is a
    assert h.ground_truth(0.5) is not a
    with pytest.raises(ValueError):
        h.ground_truth(0.0)


def test_dense_grid_coverage_equals_centre_coverage_for_offset_crops(forest: World) -> None:
    """aligned + coverage_of_mask (what the lockstep harness logs) give exactly the
    coverage of the same voxels listed as centres, for crops sticking out of the grid on
    any side; coverage's reused scratch leaves no trace between calls."""
    truth = forest.ground_truth(0.2)
    rng = np.random.default_rng(5)
    for first in ([-7, 3, 0], [40, -5, 4], [0, 0, 2], [95, 95, 9], [300, 0, 0]):
        first = np.array(first)
        known = rng.random((30, 120, 12)) < 0.4
        ijk = np.argwhere(known)
        centres = (ijk + first + 0.5) * 0.2
        mask = truth.aligned(known, first)
        assert mask.shape == truth.grid.shape
        want = truth.coverage(centres)
        assert truth.coverage_of_mask(mask) == want
        assert truth.coverage(centres) == want
    assert truth.coverage_of_mask(np.zeros(truth.grid.shape, bool)) == 0.0
    with pytest.raises(ValueError, match="shape"):
        truth.coverage_of_mask(np.zeros((3, 3, 3), bool))
    with pytest.raises(ValueError, match="grid"):
        truth.aligned(np.zeros((3, 3), bool), np.zeros(3))
