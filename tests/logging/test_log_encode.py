"""JSON encoding never fails on numbers: non-finite floats become null and are counted."""

from __future__ import annotations

import base64
import json
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fp_flight.logging.encode import pack_points, stamp, to_json, unpack_points

leaves = st.one_of(st.none(), st.booleans(), st.integers(-2**60, 2**60), st.text(max_size=8),
                   st.floats(allow_nan=True, allow_infinity=True))
trees = st.recursive(leaves, lambda kids: st.one_of(
    st.lists(kids, max_size=4), st.dictionaries(st.text(max_size=4), kids, max_size=4)),
    max_leaves=20)


def _non_finite(x: object) -> int:
    if isinstance(x, float):
        return 0 if math.isfinite(x) else 1
    if isinstance(x, dict):
        return sum(_non_finite(v) for v in x.values())
    if isinstance(x, list):
        return sum(_non_finite(v) for v in x)
    return 0


@settings(max_examples=200, deadline=None)
@given(trees)
def test_any_json_tree_encodes_with_nan_as_null(tree: object) -> None:
    data, n = to_json({"v": tree})
    back = json.loads(data, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
    assert n == _non_finite(tree)
    assert _non_finite(back) == 0


def test_numpy_values_and_arrays_encode() -> None:
    data, n = to_json({"a": np.array([[1.0, np.nan]]), "b": np.float32(2.5), "c": np.int64(3),
                       "d": np.bool_(True), "e": (1, 2)})
    assert json.loads(data) == {"a": [[1.0, None]], "b": 2.5, "c": 3, "d": True, "e": [1, 2]}
    assert n == 1


def test_stamp_and_rgba_point_packing() -> None:
    assert stamp(1_500_000_001) == {"sec": 1, "nsec": 500_000_001}
    pts = np.arange(12, dtype=np.float32).reshape(4, 3)
    rgba = np.array([[255, 0, 0, 255]] * 4, dtype=np.uint8)
    data, fields, stride, dropped = pack_points(pts, {"t": np.ones(4)}, rgba)
    assert stride == 20 and dropped == 0 and len(data) == 80
    back, ch = unpack_points({"data": base64.b64encode(data).decode(), "point_stride": stride,
                              "fields": fields})
    np.testing.assert_array_equal(back, pts)
    np.testing.assert_array_equal(ch["red"], 255)
    np.testing.assert_array_equal(ch["t"], 1.0)


def test_point_cloud_data_is_spliced_as_base64_and_rest_sanitised() -> None:
    raw = bytes(range(256)) * 10
    data, n = to_json({"frame_id": "f", "bad": float("nan"), "data": raw})
    back = json.loads(data)
    assert base64.b64decode(back["data"]) == raw and back["bad"] is None and n == 1
    assert json.loads(to_json({"data": b"\x01"})[0]) == {"data": "AQ=="}
