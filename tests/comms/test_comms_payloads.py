"""Payload codecs: round trips, and malformed bytes raise ValueError only."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fp_flight.comms.payloads import (
    BlobKind,
    ChunkHead,
    PeerStatus,
    PeerTarget,
    decode_chunk,
    decode_status,
    decode_target,
    decode_viewpoints,
    encode_chunk,
    encode_status,
    encode_target,
    encode_viewpoints,
)
from fp_flight.fp.merge import ViewpointSet

STATUS = PeerStatus(position=np.array([1.0, -2.0, 1.5]), velocity=np.array([0.1, 0.2, -0.3]),
                    yaw_deg=-45.0, phase="ready", target=np.array([3.0, 4.0, 1.5]),
                    map_version=77, exploring_done=True, acks={2: 10, 5: 99},
                    partial={2: (12, 19, frozenset({0, 3, 18}))})


def _head(kind: BlobKind, blob_id: int, part: int, n_parts: int, index: int, count: int,
          base: int, cut: int) -> ChunkHead:
    return ChunkHead(kind=kind, blob_id=blob_id, part=part, n_parts=n_parts, index=index,
                     count=count, base=base, cut=cut)


def test_status_round_trip():
    s = decode_status(encode_status(STATUS))
    np.testing.assert_allclose(s.position, STATUS.position)
    np.testing.assert_allclose(s.velocity, STATUS.velocity, atol=1e-6)
    np.testing.assert_allclose(s.target, STATUS.target)
    assert (s.yaw_deg, s.phase, s.map_version, s.exploring_done) == (-45.0, "ready", 77, True)
    assert s.acks == {2: 10, 5: 99} and s.partial == STATUS.partial
    bare = decode_status(encode_status(PeerStatus(np.zeros(3))))
    assert bare.target is None and bare.acks == {} and bare.partial == {}


def test_target_and_chunk_round_trip():
    t = decode_target(encode_target(PeerTarget(np.array([1.0, 2.0, 3.0]), 90.0)))
    assert t.position.tolist() == [1.0, 2.0, 3.0] and t.yaw_deg == 90.0
    assert decode_target(encode_target(PeerTarget(None))).position is None
    h = _head(BlobKind.DELTA, 7, 1, 3, 2, 4, 10, 20)
    assert decode_chunk(encode_chunk(h, b"abc")) == (h, b"abc")
    with pytest.raises(ValueError):
        decode_chunk(encode_chunk(_head(BlobKind.DELTA, 7, 3, 3, 0, 1, 0, 0), b""))
    with pytest.raises(ValueError):
        decode_chunk(encode_chunk(_head(BlobKind.DELTA, 7, 0, 1, 0, 1, 9, 2), b""))


def test_viewpoints_round_trip_drop_non_finite_rows():
    v = ViewpointSet(np.array([[1.0, 2, 3], [np.nan, 0, 0], [4, 5, 6]]),
                     np.array([0.5, 0.0, -1.0]), np.array([10.0, 5.0, np.inf]),
                     np.array([1, 1, 2]))
    out = decode_viewpoints(encode_viewpoints(v))
    assert len(out) == 1 and out.source.tolist() == [1]
    np.testing.assert_allclose(out.positions, [[1, 2, 3]])
    np.testing.assert_allclose(out.gains, [10.0])


def test_non_finite_status_or_target_is_refused():
    with pytest.raises(ValueError):
        decode_status(encode_status(PeerStatus(np.array([np.nan, 0, 0]))))
    with pytest.raises(ValueError):
        decode_target(encode_target(PeerTarget(np.array([0, np.inf, 0]))))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300), st.integers(0, 3))
def test_garbage_raises_value_error_only(data, which):
    good = [encode_status(STATUS), encode_target(PeerTarget(np.zeros(3))),
            encode_viewpoints(ViewpointSet.empty()),
            encode_chunk(_head(BlobKind.VIEWPOINTS, 1, 0, 1, 0, 1, 0, 0), b"x")][which]
    decoders = [decode_status, decode_target, decode_viewpoints, decode_chunk]
    for blob in (data, good[: len(data) % (len(good) + 1)], good + data[:3]):
        try:
            decoders[which](blob)
        except ValueError:
            pass


def test_comms_for_mission_uses_the_given_key_and_the_mission_budget():
    from fp_flight.clock import ManualClock
    from fp_flight.comms import agent_status, comms_for_mission
    from fp_flight.mission import Mission

    m = Mission.model_validate({"radio": {"bandwidth": 12345.0}})
    key = b"k1" * 8
    with comms_for_mission(m, 0, key, ("127.0.0.1", 0), [], ManualClock(), None) as c:
        assert c.bucket.rate == 12345.0 and c.endpoint._key == key
    s = agent_status([1, 2, 3], [0, 0, 0], 5.0, "ready", None, True)
    assert s.exploring_done and s.target is None and s.position.tolist() == [1, 2, 3]
