"""Fuzz a live team link with hostile datagrams (issue 16, the team link's third).

Two :class:`~fp_flight.comms.TeamComms` on 127.0.0.1 with the real team key and real
clocks: drone 0 keeps mapping and sends its status, targets and map deltas to drone 1
(the victim), as in flight. An attacker on the same channel hears drone 0's datagrams
(it is one of drone 0's addresses, as on a shared radio) and sends drone 1, in phases of
one kind each and then all kinds mixed:

- ``random``: random bytes, 0..1500 of them;
- ``bitflip``: captured genuine datagrams with 1..8 bits flipped;
- ``replay``: captured genuine datagrams, unchanged;
- ``resized``: captured datagrams truncated or padded;
- ``forged``: well-formed headers as drone 0 with a random tag, or sealed with another key;
- ``insider``: sealed with the real key, as drone 0 (its boot id) or as other drones:
  absurd sequence numbers (0, 2**31, 2**63, 2**64 - 1, far jumps, random u64), absurd
  stamps (+-2**63, a day ahead, an hour behind), foreign boot ids, unknown types, garbage
  payloads of every type (0..65000 bytes).

Sending is paced (the victim polls between batches) so the kernel drops none. Prints the
datagrams sent per phase, what drone 1 counted per drop reason, hostile datagrams it
admitted, crashes (exceptions out of ``poll``: must be 0), the slowest ``poll``, and
whether genuine traffic still flowed: drone 0's datagrams admitted, the longest gap
between its status messages, LOST events, and whether drone 1's copy of drone 0's map
equals drone 0's at the end.

Usage: .venv/bin/python benchmarks/fuzz_team.py [--datagrams N] [--seed S]
"""

from __future__ import annotations

import argparse
import random
import socket
import sys
import time
from collections import Counter
from collections.abc import Callable

import numpy as np

from fp_flight.clock import NS_PER_S, MonotonicClock
from fp_flight.comms import PeerKind, PeerStatus, TeamComms
from fp_flight.comms.payloads import encode_status
from fp_flight.comms.wire import HEADER, MAGIC, TAG_BYTES, WIRE_VERSION, MsgType, seal
from fp_flight.perception.voxel_map import VoxelMap

KEY = b"fuzz-team-key-0123456789abcdef"
BOUNDS = (np.array([-12.0, -12.0, -2.0]), np.array([24.0, 12.0, 6.0]))
BATCH = 40
"""Hostile datagrams sent between two polls of the victim."""
TICK_S = 0.01
KINDS = ("random", "bitflip", "replay", "resized", "forged", "insider")
AFTER_ADMISSION = ("bad_payload", "bad_delta", "incomplete")
"""Drop reasons of datagrams (or blobs) already admitted: not counted again."""


class Attacker:
    """Makes hostile datagrams; ``captured`` holds genuine ones heard from drone 0."""

    def __init__(self, rng: random.Random, genuine: TeamComms) -> None:
        self.rng = rng
        self.genuine = genuine
        self.captured: list[bytes] = []

    def make(self, kind: str) -> bytes:
        return getattr(self, f"_{kind}")()

    def _pick(self) -> bytes:
        return self.rng.choice(self.captured)

    def _random(self) -> bytes:
        return self.rng.randbytes(self.rng.randint(0, 1500))

    def _bitflip(self) -> bytes:
        d = bytearray(self._pick())
        for _ in range(self.rng.randint(1, 8)):
            d[self.rng.randrange(len(d))] ^= 1 << self.rng.randrange(8)
        return bytes(d)

    def _replay(self) -> bytes:
        return self._pick()

    def _resized(self) -> bytes:
        d = self._pick()
        if self.rng.random() < 0.5:
            return d[: self.rng.randrange(len(d))]
        return d + self.rng.randbytes(self.rng.randint(1, 64))

    def _forged(self) -> bytes:
        g = self.genuine.endpoint
        payload = encode_status(PeerStatus(position=np.array([9.0, 9.0, 9.0])))
        seq = g.seq + self.rng.randint(1, 100)
        if self.rng.random() < 0.5:
            head = HEADER.pack(MAGIC, WIRE_VERSION, MsgType.STATUS, 0, g.boot, seq,
                               time.monotonic_ns(), len(payload))
            return head + payload + self.rng.randbytes(TAG_BYTES)
        return seal(b"not-the-team-key-at-all", MsgType.STATUS, 0, seq, 0, payload,
                    boot=g.boot)

    def _insider(self) -> bytes:
        r, g = self.rng, self.genuine
        now = g.clock.now_ns()
        status = encode_status(PeerStatus(position=np.array([9.0, 9.0, 9.0])))
        sender, boot, seq, stamp, type_, payload = 0, g.endpoint.boot, 0, now, 1, status
        what = r.randrange(5)
        if what == 0:  # absurd sequence numbers as drone 0
            seq = r.choice([0, 2**31, 2**63, 2**64 - 1, g.endpoint.seq + 2**21,
                            g.endpoint.seq + 2**40, r.getrandbits(64)])
        elif what == 1:  # absurd stamps, fresh sequence numbers
            seq = g.endpoint.seq + r.randint(1, 10)
            stamp = r.choice([-2**63, 2**63 - 1, now + 86_400 * NS_PER_S,
                              now - 3600 * NS_PER_S, r.getrandbits(63)])
        elif what == 2:  # another life of drone 0
            boot, seq = r.getrandbits(32), r.randint(1, 100)
            boot = boot if boot != g.endpoint.boot else boot ^ 1
        else:  # garbage payloads (any type) from drones that are not in the team
            sender, boot, seq = r.randint(2, 65535), r.getrandbits(32), r.randint(1, 2**20)
            type_ = r.choice([1, 2, 3, 0, 4, 255])
            payload = r.randbytes(r.choice([0, 1, 7, 40, 300, 1400, r.randint(0, 65000)]))
        return seal(KEY, type_, sender, seq, stamp, payload, boot=boot)


def run(datagrams: int, seed: int) -> int:
    rng = random.Random(seed)
    nprng = np.random.default_rng(seed)
    clock_a, clock_b = MonotonicClock(), MonotonicClock()
    b = TeamComms(1, KEY, ("127.0.0.1", 0), [], clock_b, 1e6,
                  VoxelMap(0.2, BOUNDS, source_id=1))
    a = TeamComms(0, KEY, ("127.0.0.1", 0), [b.address], clock_a, 1e6,
                  VoxelMap(0.2, BOUNDS, source_id=0))
    b.add_peer(a.address)
    tap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tap.bind(("127.0.0.1", 0))
    tap.setblocking(False)
    a.add_peer(tap.getsockname())
    attacker = Attacker(rng, a)
    crashes: list[str] = []
    slowest = [0.0]
    status_ns: list[int] = []
    lost = [0]

    def tick(scan: bool) -> None:
        if scan:
            c = np.array([rng.uniform(-6, 18), rng.uniform(-6, 6), 1.5])
            d = nprng.normal(size=(400, 3))
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            a.map.integrate(c, c + d * nprng.uniform(2.0, 6.0, (400, 1)), 10.0)
        a.set_status(PeerStatus(position=np.zeros(3)))
        b.set_status(PeerStatus(position=np.ones(3)))
        a.poll()
        t0 = time.perf_counter()
        try:
            got = b.poll()
        except Exception as err:  # noqa: BLE001 - what we are looking for
            crashes.append(f"{type(err).__name__}: {err}")
            got = []
        slowest[0] = max(slowest[0], time.perf_counter() - t0)
        for m in got:
            if m.sender == 0 and m.kind is PeerKind.STATUS:
                status_ns.append(m.received_ns)
            lost[0] += m.sender == 0 and m.kind is PeerKind.LOST
        while True:
            try:
                attacker.captured.append(tap.recv(65536))
            except BlockingIOError:
                break
        del attacker.captured[:-2000]

    def quiet(seconds: float, mapping: bool = True) -> None:
        end = time.monotonic() + seconds
        k = 0
        while time.monotonic() < end:
            tick(mapping and k % 10 == 0)
            k += 1
            time.sleep(TICK_S)

    quiet(1.0)  # the team is up: statuses and a first map (and numba compiled)
    slowest[0] = 0.0
    sent: Counter[str] = Counter()
    per = max(1, datagrams // (2 * len(KINDS)))
    plan: list[Callable[[], str]] = [lambda k=k: k for k in KINDS for _ in range(per)]
    mixed = datagrams - len(plan)
    plan += [lambda: rng.choice(KINDS) for _ in range(mixed)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
        out.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        for i, pick in enumerate(plan):
            kind = pick()
            out.sendto(attacker.make(kind), b.address)
            sent[kind] += 1
            if i % BATCH == BATCH - 1:
                tick(i % (10 * BATCH) == BATCH - 1)
                time.sleep(TICK_S / 4)
    attack_slowest = slowest[0]
    quiet(2.0)  # drone 0 maps on, unattacked
    quiet(3.0, mapping=False)  # and stops: its last deltas land

    tx = sum(s.packets_tx for s in a.stats() if s.peer == "uav1")
    links = {s.peer: s for s in b.stats()}
    rx_genuine = links["uav0"].packets_rx
    counted = b.dropped()
    after = sum(counted[k] for k in AFTER_ADMISSION)  # of admitted datagrams, not extra
    phantom = {k: s for k, s in links.items() if k not in ("uav0", "unauthenticated")}
    admitted_hostile = sum(s.packets_rx for s in phantom.values())
    gaps = np.diff(np.array(status_ns)) / NS_PER_S if len(status_ns) > 1 else np.array([0.0])
    lo, hi = BOUNDS
    same = bool(np.array_equal(a.map.dense(lo, hi)[1], b.map.dense(lo, hi)[1]))
    total = sum(sent.values())
    print(f"hostile datagrams sent to drone 1: {total} (seed {seed})")
    for k in KINDS:
        print(f"  {k:8s} {sent[k]:7d}")
    print(f"counted by drone 1 per drop reason: {sum(counted.values())}")
    for reason, n in sorted(counted.items()):
        note = "  (after admission)" if reason in AFTER_ADMISSION else ""
        print(f"  {reason:12s} {n:7d}{note}")
    print(f"hostile datagrams admitted: {admitted_hostile}, all from {len(phantom)} sender ids "
          "outside the team (insiders with the key); as drone 0: "
          f"{max(0, rx_genuine - tx)}")
    missing = total + tx - (sum(counted.values()) - after) - admitted_hostile - rx_genuine
    print(f"every datagram (hostile + genuine) admitted or counted: {missing == 0} "
          f"(difference {missing})")
    print(f"crashes: {len(crashes)}" + (f" (first: {crashes[0]})" if crashes else ""))
    print(f"slowest poll of drone 1 under attack: {attack_slowest * 1e3:.1f} ms "
          f"(up to {BATCH} hostile datagrams and drone 0's traffic each)")
    print(f"genuine traffic: drone 0 sent {tx} datagrams to drone 1, {rx_genuine} admitted; "
          f"longest gap between its status messages {gaps.max():.2f} s; "
          f"LOST events {lost[0]}; drone 1's copy of drone 0's map equals drone 0's: {same}")
    for c in (a, b):
        c.close()
    tap.close()
    ok = not crashes and same and lost[0] == 0
    return 0 if ok else 1


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--datagrams", type=int, default=20_000)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()
    sys.exit(run(args.datagrams, args.seed))


if __name__ == "__main__":
    main()
