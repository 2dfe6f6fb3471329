"""Hostile and broken traffic: every bad datagram is dropped and counted by reason, never
raises, and leaves the link working."""

from __future__ import annotations

import socket

import numpy as np
import pytest
from comms_helpers import KEY, fly, states, step
from hypothesis import given, settings
from hypothesis import strategies as st

from fp_flight.comms import CommsConfig, PeerKind, PeerStatus
from fp_flight.comms.payloads import BlobKind, ChunkHead, encode_chunk, encode_status
from fp_flight.comms.replay import ReplayWindow
from fp_flight.comms.wire import HEADER, DropReason, MsgType, open_datagram, seal


@pytest.fixture
def raw():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(1.0)
    yield s
    s.close()


def _status_payload() -> bytes:
    return encode_status(PeerStatus(position=np.array([1.0, 2.0, 3.0])))


def test_forged_corrupt_truncated_replayed_old_are_dropped_by_reason(make_team, raw):
    clock, (a, b) = make_team(2)
    a.add_peer(raw.getsockname())  # the attacker hears a's traffic, as on a shared channel
    a.set_status(PeerStatus(position=np.zeros(3)))
    b.set_status(PeerStatus(position=np.ones(3)))
    step(clock, [a, b], 2)
    captured, _ = raw.recvfrom(65536)
    assert open_datagram(KEY, captured).sender == 0
    now = clock.now_ns()
    boot = a.endpoint.boot  # an insider speaking as drone 0 uses its boot id
    bad = {
        "bad_hmac": [seal(b"other-team", MsgType.STATUS, 0, 10_000, now, _status_payload()),
                     captured[:-1] + bytes([captured[-1] ^ 1]),  # corrupt tag
                     captured[:40] + bytes([captured[40] ^ 0x55]) + captured[41:]],  # payload
        "bad_length": [captured[:-3], captured + b"xyz"],  # truncated, padded
        "short": [captured[:10], b""],
        "bad_magic": [b"XXXX" + captured[4:]],
        "bad_version": [captured[:4] + b"\x09" + captured[5:]],
        "replay": [captured, captured],  # b already has it from a
        "too_old": [seal(KEY, MsgType.STATUS, 0, 10_001, now - 5_000_000_000,
                         _status_payload(), boot=boot)],
        "bad_payload": [seal(KEY, MsgType.STATUS, 0, 10_002, now, b"\x00\x01", boot=boot)],
        "bad_type": [seal(KEY, 77, 0, 10_003, now, b"")],
        "self": [seal(KEY, MsgType.STATUS, 1, 10_004, now, _status_payload())],
    }
    for datagrams in bad.values():
        for d in datagrams:
            raw.sendto(d, b.address)
    got = step(clock, [a, b], 2)[1]
    dropped = b.dropped()
    for reason, datagrams in bad.items():
        assert dropped[reason] == len(datagrams), (reason, dropped)
    assert all(m.kind is PeerKind.STATUS for m in got if m.sender == 0)
    # still working: a's fresh status arrives and is used
    assert b.peers[0].status.position.tolist() == [0.0, 0.0, 0.0]
    assert b.stats()[-1].peer == "unauthenticated"


def test_unsynchronised_clocks_are_fine_but_held_back_datagrams_are_too_old(make_team, raw):
    clock, (a, b) = make_team(2)
    now = clock.now_ns()
    skew = 3_600_000_000_000  # the sender's clock runs an hour ahead
    for seq, stamp in ((1, now + skew), (2, now + skew), (3, now + skew - 3_000_000_000)):
        raw.sendto(seal(KEY, MsgType.STATUS, 0, seq, stamp, _status_payload()), b.address)
    got = step(clock, [b], 1)[0]
    assert sum(m.kind is PeerKind.STATUS for m in got) == 2
    assert b.dropped() == {"too_old": 1}


def test_bad_delta_and_incomplete_chunks_are_counted(make_team, raw):
    cfg = CommsConfig(reassembly_timeout_s=0.5)
    clock, (a, b) = make_team(2, config=cfg)
    for c in (a, b):
        c.set_status(PeerStatus(position=np.zeros(3)))
    step(clock, [a, b], 2)
    now = clock.now_ns()
    # authentic sender id and key (an insider gone wrong): a delta that is not a delta
    junk = encode_chunk(ChunkHead(kind=BlobKind.DELTA, blob_id=999, part=0, n_parts=1, index=0,
                                  count=1, base=0, cut=5), b"not a delta")
    part = encode_chunk(ChunkHead(kind=BlobKind.DELTA, blob_id=1000, part=0, n_parts=1,
                                  index=0, count=3, base=0, cut=5), b"x" * 100)
    seq0 = a.endpoint.seq + 500  # an insider ahead of a, inside the replay window
    for seq, payload in ((seq0, junk), (seq0 + 1, part)):
        raw.sendto(seal(KEY, MsgType.CHUNK, 0, seq, now, payload, boot=a.endpoint.boot),
                   b.address)
    step(clock, [a, b], 1)
    assert b.dropped()["bad_delta"] == 1
    clock.advance(int(0.6e9))
    step(clock, [a, b], 1)
    assert b.dropped()["incomplete"] == 1
    # and real deltas still flow
    fly(a.map, np.random.default_rng(0), np.array([0.0, 0.0, 1.5]))
    step(clock, [a, b], 20)
    np.testing.assert_array_equal(states(a.map), states(b.map))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_open_datagram_never_raises(data):
    r = open_datagram(KEY, data)
    assert isinstance(r, DropReason)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 200), st.integers(0, 255))
def test_any_bit_flip_is_rejected(pos, flip):
    d = seal(KEY, MsgType.TARGET, 3, 7, 123, b"payload-bytes" * 3)
    pos %= len(d)
    mutated = d[:pos] + bytes([d[pos] ^ (flip or 1)]) + d[pos + 1:]
    assert isinstance(open_datagram(KEY, mutated), DropReason)
    assert open_datagram(KEY, d).seq == 7


def test_replay_window_accepts_each_sequence_once_and_reordering_within_it():
    w = ReplayWindow(8)
    assert w.accept(5) and w.accept(3) and w.accept(10)
    assert not w.accept(5) and not w.accept(10) and not w.accept(0)
    assert w.accept(4)  # late but inside the window
    assert not w.accept(2)  # older than the window (10 - 8)
    assert w.accept(100) and not w.accept(92) and w.accept(93)
    assert HEADER.size == 32
