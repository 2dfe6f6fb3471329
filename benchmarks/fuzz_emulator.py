"""Fuzz the served emulated autopilots with hostile input (issue 16, the emulator's third).

PX4 (UDP): N datagrams from several source ports, in phases of one kind each (random
bytes, truncated frames, bit-flipped frames, well-formed frames with absurd field values,
oversized datagrams, empty datagrams), then all kinds mixed. Sending is paced on the
vehicle's datagram counter so the kernel drops none and every datagram is accounted for.
After each phase one valid command comes from the ground station's own port: answered or
not, and how long it took (wall ms).

ArduPilot (TCP): garbage streams on one connection, then valid commands on the same
connection (a stream: a frame left open by the garbage may swallow the bytes behind it,
so the ground station repeats until answered) and on a new connection.

Prints, per phase: datagrams, bytes and whole valid frames sent, the messages the vehicle
dropped as bad input (``Counters.dropped``; junk bytes apart) and its counter increments
(what it dropped and why, what it did with the rest: a hostile but well-formed command is
still executed or refused with an ACK), then handler errors and crashes of the serve loop
(both must be 0).

Usage: .venv/bin/python benchmarks/fuzz_emulator.py [--datagrams N] [--seed S]
"""

from __future__ import annotations

import argparse
import math
import random
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

from emulator.autopilot import Vehicle
from emulator.autopilot.commands import _COMMANDS
from emulator.autopilot.counters import Counters
from emulator.autopilot.mav import FrameSink, mavlink, new_mavlink
from emulator.autopilot.server import ServeOptions, Server

M = mavlink
ABSURD = [math.nan, math.inf, -math.inf, 1e30, -1e30, 3.4e38, 0.0, 1.0]
SHOWN = ("rx_datagrams", "rx_messages", "junk_bytes", "bad_crc", "malformed", "truncated",
         "unknown_message", "wrong_target", "out_of_range", "unknown_param",
         "unsupported_message", "commands", "commands_denied", "commands_unsupported",
         "setpoints", "handler_errors")
PORTS = 8
PROBE_COMPONENT = 191
BATCH = 50
BATCH_BYTES = 64_000
"""Sent before waiting for the vehicle to read them (its socket buffer is ~200 KB)."""


@dataclass
class Served:
    """A server running in a thread; ``crash`` holds what killed its loop, if anything."""

    server: Server
    crash: list[BaseException] = field(default_factory=list)
    thread: threading.Thread | None = None

    @property
    def vehicle(self) -> Vehicle:
        return self.server.fleet.vehicles[0]

    @property
    def alive(self) -> bool:
        return self.thread is not None and self.thread.is_alive() and not self.crash


@contextmanager
def served(flavor: str) -> Iterator[Served]:
    srv = Server(ServeOptions(vehicles=1, flavor=flavor, base_port=_free_port(flavor),
                              quiet=True))
    s = Served(server=srv)

    def run() -> None:
        try:
            srv.run()
        except BaseException as err:  # noqa: BLE001 - what we are looking for
            s.crash.append(err)
    s.thread = threading.Thread(target=run, daemon=True)
    s.thread.start()
    try:
        yield s
    finally:
        srv.stop()
        s.thread.join(5)
        srv.close()


def _free_port(flavor: str) -> int:
    kind = socket.SOCK_DGRAM if flavor == "px4" else socket.SOCK_STREAM
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- what is sent ------------------------------------------------------------------------
class Frames:
    """Valid and absurd MAVLink 2 frames to vehicle 1: the fuzz's from 255/190, the
    ground station's probe from 255/PROBE_COMPONENT (its ACK names it as the target)."""

    def __init__(self, rng: random.Random) -> None:
        self.rng = rng
        self.sink = FrameSink()
        self.mav = new_mavlink(self.sink, 255, 190)
        self.probe_mav = new_mavlink(self.sink, 255, PROBE_COMPONENT)

    def take(self) -> bytes:
        return b"".join(self.sink.drain())

    def good(self) -> bytes:
        """A harmless valid command of the fuzz's own (MAV_CMD_GET_MESSAGE_INTERVAL)."""
        self.mav.command_long_send(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0,
                                   M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        return self.take()

    def probe(self) -> bytes:
        """The ground station's MAV_CMD_REQUEST_MESSAGE(AUTOPILOT_VERSION)."""
        self.probe_mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                         M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        return self.take()

    def absurd(self) -> bytes:
        """One well-formed frame with absurd values: a setpoint, a command, a parameter."""
        r, c = self.rng, self.rng.choice
        kind = r.randrange(3)
        if kind == 0:
            self.mav.set_position_target_local_ned_send(
                0, 1, 1, c([1, 7, 8, 9, 0, 12, 255]), r.randrange(65536),
                *[c(ABSURD) for _ in range(11)])
        elif kind == 1:
            cmd = c([*_COMMANDS, 0, 31000, 65535])
            self.mav.command_long_send(1, 1, cmd, r.randrange(256),
                                       *[c(ABSURD) for _ in range(7)])
        else:
            name = c([b"MPC_XY_VEL_MAX", b"COM_OF_LOSS_T", b"WPNAV_SPEED", b"NO_SUCH_PARAM",
                      b"\xff" * 16, b""])
            self.mav.param_set_send(1, 1, name, c(ABSURD), r.randrange(256))
        return self.take()


def hostile(kind: str, fr: Frames) -> tuple[bytes, int]:
    """A datagram of ``kind`` and the number of whole valid frames in it."""
    r = fr.rng
    good = fr.good()
    if kind == "random":
        return bytes(r.randrange(256) for _ in range(r.randrange(1, 300))), 0
    if kind == "truncated":
        return good[:r.randrange(1, len(good))], 0
    if kind == "bitflip":
        b = bytearray(good)
        for bit in r.sample(range(8 * len(b)), r.randrange(1, 4)):  # 1..3 distinct bits
            b[bit // 8] ^= 1 << bit % 8
        return bytes(b), 0
    if kind == "absurd":
        n = r.randrange(1, 6)
        return b"".join(fr.absurd() for _ in range(n)), n
    if kind == "oversized":  # frame starts and junk, up to the largest UDP payload
        size = r.choice([1500, 4000, 9000, 65507]) if r.random() < 0.05 else \
            r.randrange(1401, 3000)
        raw = bytearray(r.randbytes(size))
        for _ in range(size // 64):
            raw[r.randrange(size)] = 0xFD
        return bytes(raw), 0
    return b"", 0


KINDS = ("random", "truncated", "bitflip", "absurd", "oversized", "empty")


# -- PX4 over UDP --------------------------------------------------------------------------
def _udp() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.02)
    return s


def _ack_ms(recv: Callable[[], bytes], within_s: float,
            parser: M.MAVLink | None = None) -> float | None:
    """Wall ms until the COMMAND_ACK of the probe arrives, or None (``parser``: the
    stream's own, to keep frames split across calls)."""
    parser = parser or new_mavlink(None, 255, 190)
    t0 = time.monotonic()
    while time.monotonic() - t0 < within_s:
        try:
            data = recv()
        except (TimeoutError, BlockingIOError):
            continue
        if not data:
            return None
        for m in parser.parse_buffer(data) or ():
            if (m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_REQUEST_MESSAGE
                    and m.target_component == PROBE_COMPONENT):
                return (time.monotonic() - t0) * 1000
    return None


def _delta(after: Counters, before: dict[str, int]) -> dict[str, int]:
    now = after.as_dict()
    return {k: now[k] - before[k] for k in SHOWN if now[k] != before[k]}


def fuzz_px4(n: int, rng: random.Random) -> bool:
    """Returns whether everything held (no crash, no handler error, every command
    answered within 1 s)."""
    ok = True
    with served("px4") as s:
        v, addr = s.vehicle, s.server.links[0].sock.getsockname()
        senders = [_udp() for _ in range(PORTS)]
        gcs = _udp()
        fr = Frames(rng)
        per_phase = max(1, n // (2 * len(KINDS)))
        phases = [(k, [k], per_phase) for k in KINDS] + [("mixed", list(KINDS), n // 2)]
        print(f"PX4 over UDP: {sum(p[2] for p in phases)} hostile datagrams from {PORTS} "
              "ports, then one MAV_CMD_REQUEST_MESSAGE from the ground station's port")
        print(f"{'phase':<10}{'datagrams':>10}{'bytes':>10}{'whole':>7}{'dropped':>9}"
              "  answered  counted by the vehicle (increments)")
        total = [0, 0, 0]
        for name, kinds, count in phases:
            before = v.counters.as_dict()
            sent = n_bytes = frames = unwaited = 0
            for i in range(count):
                data, nf = hostile(rng.choice(kinds), fr)
                rng.choice(senders).sendto(data, addr)
                sent, n_bytes, frames = sent + 1, n_bytes + len(data), frames + nf
                unwaited += len(data) + 1000  # about what the kernel holds per datagram
                if unwaited > BATCH_BYTES or (i + 1) % BATCH == 0 or i + 1 == count:
                    _wait(lambda b=before, k=sent:
                          v.counters.rx_datagrams - b["rx_datagrams"] >= k)
                    unwaited = 0
            time.sleep(0.05)  # the last datagram's messages handled
            d = _delta(v.counters, before)
            dropped = v.counters.dropped - before["dropped"]
            gcs.sendto(fr.probe(), addr)
            ms = _ack_ms(lambda: gcs.recv(65536), within_s=1.0)
            got = f"{ms:5.0f} ms" if ms is not None else "     NO "
            ok &= ms is not None and d.get("rx_datagrams", 0) == sent
            print(f"{name:<10}{sent:>10}{n_bytes:>10}{frames:>7}{dropped:>9}  {got}  "
                  + " ".join(f"{k}={x}" for k, x in d.items()))
            total = [total[0] + sent, total[1] + n_bytes, total[2] + frames]
        for sock in (*senders, gcs):
            sock.close()
        c = v.counters
        finite = all(math.isfinite(x) for x in (*v.state.pos, *v.state.vel, v.state.yaw))
        print(f"total     {total[0]:>10}{total[1]:>10}{total[2]:>7}  received "
              f"{c.rx_datagrams - len(phases)} hostile datagrams (+ {len(phases)} probes), "
              f"dropped {c.dropped} messages + {c.junk_bytes} "
              f"junk bytes; handler errors {c.handler_errors}, crashes "
              f"{0 if s.alive else 1}, state finite {finite}; vehicle left "
              f"{v.mode.name}{' armed' if v.armed else ''}{' crashed' if v.crashed else ''}")
        ok &= s.alive and c.handler_errors == 0 and finite
    return ok


def _wait(cond: Callable[[], bool], within_s: float = 20.0) -> None:
    t_end = time.monotonic() + within_s
    while not cond() and time.monotonic() < t_end:
        time.sleep(0.002)


# -- ArduPilot over TCP --------------------------------------------------------------------
def fuzz_ardupilot(n: int, rng: random.Random) -> bool:
    ok = True
    with served("ardupilot") as s:
        v, port = s.vehicle, s.server.opts.port(0)
        fr = Frames(rng)
        print(f"\nArduPilot over TCP: {n} hostile chunks on one connection, then valid "
              "commands on it and on a new one")
        before = v.counters.as_dict()
        bad = socket.create_connection(("127.0.0.1", port))
        bad.settimeout(0.02)
        sent = frames = 0
        for i in range(n):
            data, nf = hostile(rng.choice(KINDS[:-1]), fr)
            bad.sendall(data)
            sent, frames = sent + len(data), frames + nf
            if (i + 1) % BATCH == 0:
                _wait(lambda k=sent: v.counters.rx_bytes - before["rx_bytes"] >= k)
                _drain(bad)
        _wait(lambda: v.counters.rx_bytes - before["rx_bytes"] >= sent)
        _drain(bad)
        tries = 0
        ms = None
        parser = new_mavlink(None, 255, 190)
        while ms is None and tries < 10:  # the stream resynchronises within a frame
            tries += 1
            bad.sendall(fr.probe())
            ms = _ack_ms(lambda: bad.recv(65536), within_s=0.3, parser=parser)
        print(f"garbage stream: {sent} bytes, {frames} whole absurd frames; counted: "
              + " ".join(f"{k}={x}" for k, x in _delta(v.counters, before).items()))
        print(f"same connection: answered {'yes' if ms is not None else 'NO'} after "
              f"{tries} command(s) (a frame left open by the garbage takes up to 280 bytes)")
        ok &= ms is not None
        with socket.create_connection(("127.0.0.1", port)) as new:
            new.settimeout(0.02)
            new.sendall(fr.probe())
            ms = _ack_ms(lambda: new.recv(65536), within_s=1.0)
        print("new connection: first command answered "
              + (f"in {ms:.0f} ms" if ms is not None else "NO"))
        bad.close()
        c = v.counters
        print(f"handler errors {c.handler_errors}, crashes {0 if s.alive else 1}; vehicle "
              f"left {v.mode.name}{' armed' if v.armed else ''}"
              f"{' crashed' if v.crashed else ''}")
        ok &= ms is not None and s.alive and c.handler_errors == 0
    return ok


def _drain(sock: socket.socket) -> None:
    """Read what the vehicle sent (so its backlog never fills)."""
    try:
        while sock.recv(65536):
            pass
    except (TimeoutError, BlockingIOError):
        pass


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datagrams", type=int, default=12000,
                    help="hostile datagrams at the PX4 (half in single-kind phases)")
    ap.add_argument("--chunks", type=int, default=3000, help="hostile chunks at ArduPilot")
    ap.add_argument("--seed", type=int, default=16)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    t0 = time.monotonic()
    ok = fuzz_px4(args.datagrams, rng)
    ok &= fuzz_ardupilot(args.chunks, rng)
    print(f"\n{'all held' if ok else 'FAILED'} ({time.monotonic() - t0:.0f} s wall)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
