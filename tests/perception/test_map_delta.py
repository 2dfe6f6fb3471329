"""Map deltas and merging: property tests (idempotent, commutative, equals one map fed all
scans within clamping, relays), and corrupt bytes are rejected."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fp_flight.perception import MapDelta, VoxelMap

V = 0.2
coord = st.floats(-2.5, 2.5, allow_nan=False, width=32)
point = st.tuples(coord, coord, coord)
scan = st.tuples(point, st.lists(point, min_size=1, max_size=25))
SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def fed(scans, source):
    m = VoxelMap(V, source_id=source)
    for origin, pts in scans:
        m.integrate(np.array(origin), np.array(pts), max_range=3.0)
    return m


def snapshot(m):
    """Fused state and log-odds over the test volume, as comparable arrays."""
    origin, states = m.dense(np.full(3, -4.0), np.full(3, 4.0))
    grid = np.stack(np.meshgrid(*[np.arange(s) for s in states.shape], indexing="ij"), -1)
    lo = m.log_odds(origin + (grid.reshape(-1, 3) + 0.5) * V)
    return states.copy(), lo


def same(a, b):
    return np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


@SETTINGS
@given(st.lists(scan, min_size=1, max_size=3))
def test_roundtrip_bytes(scans):
    d = fed(scans, 3).delta_since(0)
    e = MapDelta.from_bytes(d.to_bytes())
    assert (e.voxel, e.sender, e.sender_version) == (d.voxel, d.sender, d.sender_version)
    assert len(e.layers) == len(d.layers) <= 1
    for x, y in zip(d.layers, e.layers, strict=True):
        assert x.source == y.source
        assert np.array_equal(x.coords, y.coords)
        assert np.array_equal(x.versions, y.versions)
        assert np.array_equal(x.values, y.values)


@SETTINGS
@given(st.lists(scan, min_size=1, max_size=2), st.lists(scan, min_size=1, max_size=2))
def test_two_maps_merged_equal_one_map_fed_all_scans(sa, sb):
    # at most 4 scans: 4 hits (3.4) and 4 misses (-1.6) stay inside the clamping bounds
    a, b, c = fed(sa, 1), fed(sb, 2), fed(sa + sb, 9)
    a.merge(MapDelta.from_bytes(b.delta_since(0).to_bytes()))
    b.merge(MapDelta.from_bytes(fed(sa, 1).delta_since(0).to_bytes()))
    assert same(snapshot(a), snapshot(c))
    assert same(snapshot(b), snapshot(c))


@SETTINGS
@given(st.lists(scan, min_size=1, max_size=3), st.lists(scan, min_size=1, max_size=3))
def test_merge_is_idempotent_and_commutative(sa, sb):
    da, db = fed(sa, 1).delta_since(0), fed(sb, 2).delta_since(0)
    x = VoxelMap(V, source_id=7)
    x.merge(da)
    x.merge(db)
    once = snapshot(x)
    version = x.version
    assert x.merge(da) == 0 and x.merge(db) == 0  # nothing newer: a no-op
    assert x.version == version
    assert same(snapshot(x), once)
    y = VoxelMap(V, source_id=8)
    y.merge(db)
    y.merge(da)
    assert same(snapshot(y), once)


@SETTINGS
@given(st.lists(scan, min_size=2, max_size=4))
def test_out_of_order_deltas_of_one_source_and_relay(scans):
    a = VoxelMap(V, source_id=1)
    deltas = []
    version = 0
    for origin, pts in scans:
        a.integrate(np.array(origin), np.array(pts), 3.0)
        deltas.append(a.delta_since(version))
        version = a.version
    b = VoxelMap(V, source_id=2)
    for d in reversed(deltas):
        b.merge(d)
    assert same(snapshot(b), snapshot(a))
    # relay: c never hears from a directly
    c = VoxelMap(V, source_id=3)
    c.merge(b.delta_since(0))
    assert same(snapshot(c), snapshot(a))
    assert c.sources == ([3, 1] if a.version else [3])
    # a's own echo comes back through b: ignored
    v = a.version
    assert a.merge(c.delta_since(0)) == 0 and a.version == v


def test_incremental_deltas_only_carry_changes():
    a = VoxelMap(V, source_id=1)
    a.integrate(np.zeros(3), np.array([[1.0, 0.0, 0.0]]), 3.0)
    v = a.version
    assert a.delta_since(v).n_blocks == 0
    a.integrate(np.zeros(3), np.array([[-1.0, -1.0, 0.0]]), 3.0)
    d = a.delta_since(v)
    assert 0 < d.n_blocks < a.delta_since(0).n_blocks + 1
    assert d.sender_version == a.version


def test_merge_rejects_other_voxel_size():
    a = VoxelMap(0.1, source_id=1)
    a.integrate(np.zeros(3), np.array([[1.0, 0.0, 0.0]]), 3.0)
    with pytest.raises(ValueError, match="voxel"):
        VoxelMap(0.2).merge(a.delta_since(0))


@pytest.fixture(scope="module")
def sample_bytes():
    rng = np.random.default_rng(0)
    a = VoxelMap(V, source_id=4)
    a.integrate(np.zeros(3), rng.uniform(-2, 2, (200, 3)), 3.0)
    return a.delta_since(0).to_bytes()


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_corrupt_bytes_raise_value_error(sample_bytes, data):
    b = bytearray(sample_bytes)
    kind = data.draw(st.sampled_from(["flip", "truncate", "garbage", "extend"]))
    if kind == "flip":
        i = data.draw(st.integers(0, len(b) - 1))
        b[i] ^= data.draw(st.integers(1, 255))
    elif kind == "truncate":
        b = b[: data.draw(st.integers(0, len(b) - 1))]
    elif kind == "extend":
        b += data.draw(st.binary(min_size=1, max_size=64))
    else:
        b = bytearray(data.draw(st.binary(max_size=300)))
    with pytest.raises(ValueError):
        MapDelta.from_bytes(bytes(b))


def test_map_survives_corrupt_delta(sample_bytes):
    m = VoxelMap(V, source_id=0)
    before = snapshot(m)
    with pytest.raises(ValueError):
        m.merge(MapDelta.from_bytes(sample_bytes[:-3]))
    assert same(snapshot(m), before)
    m.merge(MapDelta.from_bytes(sample_bytes))
    assert m.sources == [0, 4]
