"""Forests, the hall and mesh worlds: densities, clear starts, collisions, mesh loading."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from emulator.world import (
    DENSITIES,
    HALL_BOUNDS,
    WorldError,
    forest_regions,
    load_mesh_world,
    make_forest,
    make_hall,
    make_world,
)


@pytest.mark.parametrize("density", ["sparse", "mid", "dense"])
def test_forest_density_matches_target(density: str) -> None:
    w = make_forest(density, seed=1)
    measured = len(w.trunks) / 2500.0
    assert measured == pytest.approx(DENSITIES[density], rel=0.02)
    assert w.bounds == ((0.0, 0.0, 0.5), (50.0, 50.0, 2.5))
    assert np.all((w.trunks[:, :2] >= 0) & (w.trunks[:, :2] <= 50))


def test_multi_density_has_regions_of_all_three_densities() -> None:
    w = make_forest("multi", seed=2)
    regions = forest_regions("multi", seed=2)
    seen = set()
    for lo, hi, rho in regions:
        inside = np.all((w.trunks[:, :2] >= lo) & (w.trunks[:, :2] < hi), axis=1)
        assert inside.sum() / np.prod(hi - lo) == pytest.approx(rho, rel=0.05)
        seen.add(rho)
    assert seen == set(DENSITIES.values())


def test_trunks_have_realistic_radii_and_do_not_overlap() -> None:
    t = make_forest("dense", seed=3).trunks
    assert t[:, 2].min() >= 0.1 and t[:, 2].max() <= 0.3
    assert t[:, 2].std() > 0.03
    d = np.hypot(t[:, None, 0] - t[None, :, 0], t[:, None, 1] - t[None, :, 1])
    gap = d - t[:, None, 2] - t[None, :, 2]
    np.fill_diagonal(gap, np.inf)
    assert gap.min() >= 0.5 - 1e-9


def test_forest_is_deterministic_per_seed() -> None:
    a, b, c = make_forest(seed=5), make_forest(seed=5), make_forest(seed=6)
    assert np.array_equal(a.trunks, b.trunks)
    assert not np.array_equal(a.trunks[:10], c.trunks[:10])


def test_mesh_holds_every_triangle_of_the_scene() -> None:
    w = make_forest(size=(10.0, 10.0), seed=2)
    assert w.mesh.triangle.indices.shape[0] == w.triangle_count
    assert w.mesh.vertex.positions.numpy()[:, 2].min() == pytest.approx(-0.2)  # ground slab


def test_branches_add_geometry() -> None:
    plain, branchy = make_forest(seed=4), make_forest(seed=4, branches=True)
    assert np.array_equal(plain.trunks, branchy.trunks)
    assert branchy.triangle_count > plain.triangle_count


def test_clear_starts_are_clear_of_trunks_and_spaced() -> None:
    w = make_forest("dense", seed=7)
    starts = w.clear_starts(6, spacing=2.0, near=(1.0, 1.0), radius=0.5)
    assert starts.shape == (6, 4)
    for x, y, z, yaw in starts:
        gap = np.hypot(w.trunks[:, 0] - x, w.trunks[:, 1] - y) - w.trunks[:, 2]
        assert gap.min() >= 0.5 - 0.01
        assert z == 0.0 and yaw == 0.0
    d = np.linalg.norm(starts[:, None, :2] - starts[None, :, :2], axis=2)
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 2.0 - 1e-9
    assert np.all(starts[:, 0] < 5.0)  # they stay near the requested corner line


def test_clear_starts_keeps_the_requested_line_when_free() -> None:
    w = make_hall()
    starts = w.clear_starts(3, spacing=2.0, near=(1.0, 1.0))
    np.testing.assert_allclose(starts[:, :2], [[1, 1], [1, 3], [1, 5]])


def test_clear_starts_fails_clearly_when_impossible() -> None:
    w = make_forest(size=(3.0, 3.0), bounds=((0, 0, 0.5), (3, 3, 2.5)))
    with pytest.raises(WorldError, match="no clear start"):
        w.clear_starts(10, spacing=2.0)


def test_collides_with_trunks_ground_and_not_in_free_air() -> None:
    w = make_forest("sparse", seed=8)
    t = w.trunks
    d = np.hypot(t[:, None, 0] - t[None, :, 0], t[:, None, 1] - t[None, :, 1])
    np.fill_diagonal(d, np.inf)
    x, y, r = t[np.argmax(d.min(axis=1))]  # the most isolated trunk (> 2 m to others)
    assert d.min(axis=1).max() > 2.5
    assert w.collides(np.array([x, y, 1.5]), 0.1) is True  # inside the trunk
    assert w.collides(np.array([x + r + 0.3, y, 1.5]), 0.5) is True
    assert w.collides(np.array([x + r + 0.6, y, 1.5]), 0.5) is False
    assert w.collides(np.array([25.0, 25.0, -0.1]), 0.1) is True  # below ground
    many = np.array([[x, y, 1.0], [x, y, -1.0], [np.nan, 0, 1]])
    assert w.collides(many, 0.1).tolist() == [True, True, True]
    free = w.clear_starts(1, radius=0.5)[0, :3] + [0, 0, 1.5]
    assert w.collides(free, 0.5) is False


def test_hall_has_walls_ceiling_and_obstacles() -> None:
    h = make_hall()
    assert h.bounds == HALL_BOUNDS
    assert h.collides(np.array([9.0, 36.1, 1.5]), 0.05)  # inside a wall
    assert h.collides(np.array([9.0, 18.0, 2.9]), 0.2)  # near the ceiling
    assert not h.collides(np.array([1.0, 1.0, 1.5]), 0.5)
    # a vertical ray from the middle of the start corner meets the ceiling at 3 m
    rays = o3d.core.Tensor(np.array([[2.0, 2.0, 1.0, 0, 0, 1]], np.float32))
    assert h.scene.cast_rays(rays)["t_hit"].numpy()[0] == pytest.approx(2.0, abs=1e-4)


def test_load_mesh_world_reads_a_ply(tmp_path) -> None:
    box = o3d.geometry.TriangleMesh.create_box(2.0, 2.0, 2.0)
    box.translate((4.0, -1.0, 0.0))
    path = tmp_path / "box.ply"
    assert o3d.io.write_triangle_mesh(str(path), box)
    w = load_mesh_world(path, ((0, -5, 0.5), (10, 5, 2.5)))
    rays = o3d.core.Tensor(np.array([[0.0, 0.0, 1.0, 1, 0, 0]], np.float32))
    assert w.scene.cast_rays(rays)["t_hit"].numpy()[0] == pytest.approx(4.0, abs=1e-5)
    assert w.collides(np.array([5.0, 0.0, 1.0]), 0.1)
    assert not w.collides(np.array([1.0, 0.0, 1.0]), 0.5)
    assert make_world("mesh", mesh=path, bounds=w.bounds).triangle_count == 12


def test_load_mesh_world_errors_are_clear(tmp_path) -> None:
    with pytest.raises(WorldError, match="no such mesh file"):
        load_mesh_world(tmp_path / "missing.ply", ((0, 0, 0), (1, 1, 1)))
    junk = tmp_path / "junk.stl"
    junk.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(WorldError, match="no triangles"):
        load_mesh_world(junk, ((0, 0, 0), (1, 1, 1)))
    with pytest.raises(WorldError, match="below max"):
        load_mesh_world(junk, ((0, 0, 2), (1, 1, 1)))


def test_make_world_dispatches_and_rejects_unknown_kinds() -> None:
    assert make_world("forest", density="mid", size=(20, 20)).name == "forest-mid-0"
    assert make_world("hall").name == "hall-0"
    with pytest.raises(WorldError):
        make_world("cave")  # type: ignore[arg-type]
    with pytest.raises(WorldError):
        make_forest("jungle")  # type: ignore[arg-type]
