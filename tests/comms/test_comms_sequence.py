"""Issue 16 item 3: no authenticated datagram can cost more than O(window) or stop a link.
Absurd sequence numbers (``bad_seq``, ``seq_jump``) and stamps (``bad_stamp``) are dropped
and counted without moving anything, and a drone whose process restarts (new boot, its
sequence numbers and clock from the start) is taken back once its old life is quiet."""

from __future__ import annotations

import socket
import time
import tracemalloc

import numpy as np
import pytest
from comms_helpers import BOUNDS, KEY, TICK_NS, fly, sealed_as, states, step

from fp_flight.clock import ManualClock
from fp_flight.comms import CommsConfig, PeerKind, PeerStatus, TeamComms
from fp_flight.comms.payloads import encode_status
from fp_flight.comms.replay import MAX_SEQ_JUMP, ReplayWindow
from fp_flight.comms.wire import MsgType
from fp_flight.perception.voxel_map import VoxelMap


@pytest.fixture
def raw():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    yield s
    s.close()


def _status(x: float) -> PeerStatus:
    return PeerStatus(position=np.array([x, 0.0, 1.0]))


@pytest.mark.parametrize(("seq", "reason"), [(2**63, "bad_seq"), (2**64 - 1, "bad_seq"),
                                             (2**31, "seq_jump")])
def test_absurd_sequence_number_is_dropped_cheaply_and_the_peer_still_heard(
        make_team, raw, seq, reason):
    clock, (a, b) = make_team(2)
    a.set_status(_status(1.0))
    b.set_status(_status(2.0))
    step(clock, [a, b], 3)
    assert b.peers[0].status.position[0] == 1.0
    raw.sendto(sealed_as(a, MsgType.STATUS, seq, clock.now_ns(), encode_status(_status(9.0))),
               b.address)
    time.sleep(0.05)  # the datagram is in b's socket
    tracemalloc.start()
    try:
        t0 = time.perf_counter()
        b.poll()
        took = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert b.dropped() == {reason: 1}
    assert took < 0.1 and peak < 4_000_000, (took, peak)
    assert b.peers[0].status.position[0] == 1.0  # the forged status was not used
    rx = {s.peer: s.packets_rx for s in b.stats()}["uav0"]
    a.set_status(_status(3.0))
    step(clock, [a, b], 3)
    assert b.peers[0].status.position[0] == 3.0  # a's next genuine datagrams flow
    assert {s.peer: s.packets_rx for s in b.stats()}["uav0"] > rx
    assert b.dropped() == {reason: 1}


def test_window_refuses_absurd_numbers_in_constant_time_and_stays_put():
    w = ReplayWindow(1024)
    assert w.accept(1) and w.accept(5)
    for seq in (0, 2**63, 2**64 - 1, 2**200, 5 + MAX_SEQ_JUMP + 1, 2**31):
        t0 = time.perf_counter()
        assert not w.accept(seq)
        assert time.perf_counter() - t0 < 0.01
    assert w.highest == 5
    assert [getattr(w.refusal(s), "value", None) for s in (0, 2**63, 2**31, 5, 6)] == [
        "bad_seq", "bad_seq", "seq_jump", "replay", None]
    assert w.accept(5 + MAX_SEQ_JUMP)  # the largest jump allowed at once
    assert w.accept(5 + MAX_SEQ_JUMP - 1000)  # inside the moved window


def test_allowed_jump_grows_while_the_sender_is_not_heard(make_team, raw):
    """A peer out of our range for long may come back far ahead: the jump allowed grows
    by 1e6 per second not heard, so it is taken back."""
    clock, (a, b) = make_team(2, config=CommsConfig(max_age_s=None))
    a.set_status(_status(1.0))
    step(clock, [a, b], 2)
    far = a.endpoint.seq + 2 * MAX_SEQ_JUMP
    raw.sendto(sealed_as(a, MsgType.STATUS, far, clock.now_ns(), encode_status(_status(4.0))),
               b.address)
    step(clock, [b], 1)
    assert b.dropped() == {"seq_jump": 1}
    clock.advance(2 * 10**9)  # two seconds not heard
    raw.sendto(sealed_as(a, MsgType.STATUS, far, clock.now_ns(), encode_status(_status(4.0))),
               b.address)
    step(clock, [b], 1)
    assert b.dropped() == {"seq_jump": 1} and b.peers[0].status.position[0] == 4.0


def test_absurd_future_stamp_is_dropped_and_does_not_make_genuine_datagrams_old(make_team, raw):
    clock, (a, b) = make_team(2)
    a.set_status(_status(1.0))
    step(clock, [a, b], 3)
    for k, stamp in enumerate((2**63 - 1, clock.now_ns() + 3600 * 10**9)):
        raw.sendto(sealed_as(a, MsgType.STATUS, a.endpoint.seq + 10 + k, stamp,
                             encode_status(_status(9.0))), b.address)
    step(clock, [b], 1)
    assert b.dropped() == {"bad_stamp": 2}
    a.set_status(_status(3.0))
    step(clock, [a, b], 3)
    assert b.peers[0].status.position[0] == 3.0 and b.dropped() == {"bad_stamp": 2}


def test_a_held_back_first_datagram_delays_the_peer_by_quiet_s_at_most(make_team, raw):
    """The first datagram heard of a peer was a capture 10 s old (so the peer's clock looks
    10 s behind): its live datagrams look 10 s ahead and are refused while that estimate
    was heard within lost_after_s; then the estimate follows them."""
    clock, (b,) = make_team(1, config=CommsConfig(lost_after_s=1.0))
    clock.advance(20 * 10**9)

    def send(seq: int, stamp: int) -> None:
        from fp_flight.comms import seal

        raw.sendto(seal(KEY, MsgType.STATUS, 4, seq, stamp, encode_status(_status(seq)),
                        boot=77), b.address)

    send(1, clock.now_ns() - 10 * 10**9)
    step(clock, [b], 1)
    for seq in range(2, 40):  # 50 ms apart, the peer's clock = ours
        send(seq, clock.now_ns())
        step(clock, [b], 1)
    refused = b.dropped()["bad_stamp"]
    assert 15 <= refused <= 21  # about 1 s of them
    assert b.peers[4].status.position[0] == 39.0


def test_a_restarted_peer_is_taken_back_after_quiet_s_and_gets_the_map_again():
    cfg = CommsConfig(lost_after_s=1.0)
    clock_b = ManualClock()
    b = TeamComms(1, KEY, ("127.0.0.1", 0), [], clock_b, 1e6,
                  VoxelMap(0.2, BOUNDS, source_id=1), cfg)
    clock_a = ManualClock()
    a = TeamComms(0, KEY, ("127.0.0.1", 0), [b.address], clock_a, 1e6,
                  VoxelMap(0.2, BOUNDS, source_id=0), cfg)
    port = a.address[1]
    b.add_peer(a.address)
    rng = np.random.default_rng(3)
    fly(b.map, rng, np.array([0.0, 0.0, 1.5]))
    events: list[PeerKind] = []

    def run(link: TeamComms, clock: ManualClock, ticks: int) -> None:
        for _ in range(ticks):
            clock.advance(TICK_NS)
            clock_b.advance(TICK_NS)
            link.poll()
            events.extend(m.kind for m in b.poll() if m.sender == 0)

    for c, x in ((a, 1.0), (b, 2.0)):
        c.set_status(_status(x))
    run(a, clock_a, 60)  # 3 s: a has b's map
    np.testing.assert_array_equal(states(a.map), states(b.map))
    a.close()  # the process dies and restarts at once, same port, new boot, clock from 0
    clock_a = ManualClock()
    a = TeamComms(0, KEY, ("127.0.0.1", port), [b.address], clock_a, 1e6,
                  VoxelMap(0.2, BOUNDS, source_id=0), cfg)
    a.set_status(_status(5.0))
    try:
        run(a, clock_a, 60)
        assert b.dropped()["restart"] > 0  # refused while its old life was heard < 1 s ago
        assert b.peers[0].status.position[0] == 5.0  # then taken as the peer's new life
        assert PeerKind.BACK in events
        np.testing.assert_array_equal(states(a.map), states(b.map))  # b's map sent again
        assert set(b.dropped()) == {"restart"}
    finally:
        a.close()
        b.close()


def test_old_life_cannot_come_back_while_the_new_one_talks(make_team, raw):
    clock, (a, b) = make_team(2)
    a.set_status(_status(1.0))
    step(clock, [a, b], 3)
    old_boot = a.endpoint.boot
    a.endpoint.boot ^= 0x5A5A  # a restarted in place (same socket, new boot)
    a.endpoint.seq = 0
    clock.advance(4 * 10**9)  # quiet for longer than lost_after_s
    step(clock, [a, b], 3)
    assert b.peers[0].boot == a.endpoint.boot
    from fp_flight.comms import seal

    raw.sendto(seal(KEY, MsgType.STATUS, 0, 1000, clock.now_ns(), encode_status(_status(9.0)),
                    boot=old_boot), b.address)
    step(clock, [a, b], 1)
    assert b.dropped() == {"restart": 1} and b.peers[0].status.position[0] == 1.0
