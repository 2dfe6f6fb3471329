"""``fp-emulator serve``: N emulated autopilots on real sockets, in (scaled) real time.

Each flavour names its SITL port convention (``FlavorRules.base_port``, ``port_stride``,
``transport``). PX4 (udp): vehicle i owns a UDP socket on 127.0.0.1 (ephemeral port),
sends to 127.0.0.1:(base_port + i) (default 14540 + i, where MAVSDK's
``udpin://0.0.0.0:14540`` listens) and replies to whoever last talked to it; each datagram
it receives is parsed on its own (``Vehicle.receive_datagram``). ArduPilot
(tcp): vehicle i is a TCP server on 127.0.0.1:(base_port + 10 i) (default 5760 + 10 i);
several clients may connect, each gets the full telemetry and has its own parser.

One thread, one ``selectors`` loop: sockets are drained as data arrives, and every tick
(default 50 Hz wall) the fleet steps by the elapsed scaled time and queued bytes are sent.
"""

from __future__ import annotations

import argparse
import selectors
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from emulator.autopilot.config import Flavor, VehicleConfig
from emulator.autopilot.flavors import FlavorRules, rules_for
from emulator.autopilot.fleet import Fleet
from emulator.autopilot.vehicle import Vehicle
from emulator.clock import ScaledWallClock

MAX_DATAGRAM = 1400
MAX_DATAGRAMS_PER_READ = 256
MAX_TCP_BACKLOG_BYTES = 1 << 20


@dataclass(frozen=True, kw_only=True)
class ServeOptions:
    """Options of one server process (see ``fp-emulator serve --help``)."""

    vehicles: int = 1
    flavor: Flavor = "px4"
    speedup: float = 1.0
    duration: float | None = None
    """Stop after this many simulated seconds (None: run until stopped)."""
    base_port: int | None = None
    signing_key: str | None = None
    seed: int = 0
    tick_hz: float = 50.0
    status_interval: float = 5.0
    """Wall seconds between status lines (<= 0: none)."""
    host: str = "127.0.0.1"
    quiet: bool = False

    def __post_init__(self) -> None:
        if not 1 <= self.vehicles <= 250:
            raise ValueError(f"--vehicles must be 1..250, not {self.vehicles}")
        if not self.speedup > 0:
            raise ValueError(f"--speedup must be > 0, not {self.speedup}")
        if self.duration is not None and not self.duration > 0:
            raise ValueError(f"--duration must be > 0, not {self.duration}")
        if not self.tick_hz > 0:
            raise ValueError("tick rate must be > 0")
        span = self.rules.port_stride * (self.vehicles - 1) + 1
        if not 1 <= self.port_base <= 65535 - span:
            raise ValueError(f"--base-port {self.port_base} leaves no room for "
                             f"{self.vehicles} vehicles")

    @property
    def rules(self) -> FlavorRules:
        """The flavour's rules (its port convention and transport)."""
        return rules_for(self.flavor)

    @property
    def port_base(self) -> int:
        return self.rules.base_port if self.base_port is None else self.base_port

    def port(self, i: int) -> int:
        """The UDP destination (PX4) or TCP listen port (ArduPilot) of vehicle i (0-based)."""
        return self.rules.port(self.port_base, i)


class UdpLink:
    """PX4 convention: send to a fixed port, answer whoever talks to us."""

    def __init__(self, v: Vehicle, host: str, remote_port: int) -> None:
        self.v = v
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, 0))
        self.sock.setblocking(False)
        self.remote: tuple[str, int] = (host, remote_port)
        self.tx_errors = 0

    def readable(self) -> None:
        """Drain up to MAX_DATAGRAMS_PER_READ datagrams, each parsed on its own (a flood
        cannot starve the tick loop; the kernel drops what overflows the socket buffer,
        as on any UDP link)."""
        for _ in range(MAX_DATAGRAMS_PER_READ):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # ICMP port unreachable surfaces here on Linux
                self.tx_errors += 1
                return
            self.remote = addr
            self.v.receive_datagram(data)

    def flush(self) -> None:
        frames = self.v.outgoing_frames()
        dgram = bytearray()
        for f in frames:
            if dgram and len(dgram) + len(f) > MAX_DATAGRAM:
                self._send(bytes(dgram))
                dgram.clear()
            dgram += f
        if dgram:
            self._send(bytes(dgram))

    def _send(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.remote)
        except OSError:
            self.tx_errors += 1

    def close(self) -> None:
        self.sock.close()

    def fileobjs(self) -> list[socket.socket]:
        return [self.sock]


class _TcpClient:
    def __init__(self, sock: socket.socket, link_id: int) -> None:
        self.sock = sock
        self.link_id = link_id
        self.out = bytearray()


class TcpLink:
    """ArduPilot SITL convention: a TCP server per vehicle; every client is served."""

    def __init__(self, v: Vehicle, host: str, port: int, sel: selectors.BaseSelector) -> None:
        self.v = v
        self.sel = sel
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind((host, port))
        self.listener.listen(8)
        self.listener.setblocking(False)
        self.clients: dict[socket.socket, _TcpClient] = {}
        self._next_link = 1
        self.tx_errors = 0

    def accept(self) -> None:
        try:
            sock, _ = self.listener.accept()
        except (BlockingIOError, InterruptedError):
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.clients[sock] = _TcpClient(sock, self._next_link)
        self._next_link += 1
        self.sel.register(sock, selectors.EVENT_READ, (self, "client"))

    def client_readable(self, sock: socket.socket) -> None:
        c = self.clients.get(sock)
        if c is None:
            return
        try:
            data = sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop(sock)
            return
        self.v.receive(data, link=c.link_id)

    def flush(self) -> None:
        data = self.v.outgoing()
        for sock, c in list(self.clients.items()):
            c.out += data
            if len(c.out) > MAX_TCP_BACKLOG_BYTES:  # a client that never reads
                self.tx_errors += 1
                self._drop(sock)
                continue
            try:
                n = sock.send(c.out)
                del c.out[:n]
            except (BlockingIOError, InterruptedError):
                pass
            except OSError:
                self._drop(sock)

    def _drop(self, sock: socket.socket) -> None:
        c = self.clients.pop(sock, None)
        if c is not None:
            self.v.forget_link(c.link_id)
        try:
            self.sel.unregister(sock)
        except (KeyError, ValueError):
            pass
        sock.close()

    def close(self) -> None:
        for sock in list(self.clients):
            self._drop(sock)
        self.listener.close()

    def fileobjs(self) -> list[socket.socket]:
        return [self.listener]


@dataclass
class ServerStats:
    """Loop health: ticks run, ticks that started late by more than a period, the time
    spent working (receiving, stepping, sending; not waiting), the worst lag (s) behind
    the tick schedule."""

    ticks: int = 0
    overruns: int = 0
    busy_s: float = 0.0
    wall_s: float = 0.0
    max_lag_s: float = 0.0

    @property
    def load(self) -> float:
        return self.busy_s / self.wall_s if self.wall_s > 0 else 0.0


class Server:
    """The serve loop; ``fleet.callbacks`` is where worlds and LiDARs attach."""

    def __init__(self, opts: ServeOptions, out: Callable[[str], None] | None = None,
                 configs: list[VehicleConfig] | None = None) -> None:
        self.opts = opts
        self.clock = ScaledWallClock(opts.speedup)
        if configs is not None:  # vehicles placed by a world/mission (emulator.lidar_service)
            if len(configs) != opts.vehicles:
                raise ValueError(f"{len(configs)} vehicle configs for {opts.vehicles} vehicles")
            self.fleet = Fleet([Vehicle(c, self.clock) for c in configs], self.clock)
        else:
            self.fleet = Fleet.build(opts.vehicles, opts.flavor, self.clock, seed=opts.seed,
                                     signing_key=opts.signing_key)
        self.sel = selectors.DefaultSelector()
        self.links: list[UdpLink | TcpLink] = []
        self.stats = ServerStats()
        self._stop = threading.Event()
        self._out = out or (lambda s: print(s, flush=True))
        udp = opts.rules.transport == "udp"
        try:
            for i, v in enumerate(self.fleet.vehicles):
                if udp:
                    link: UdpLink | TcpLink = UdpLink(v, opts.host, opts.port(i))
                    self.sel.register(link.sock, selectors.EVENT_READ, (link, "udp"))
                else:
                    link = TcpLink(v, opts.host, opts.port(i), self.sel)
                    self.sel.register(link.listener, selectors.EVENT_READ, (link, "listen"))
                self.links.append(link)
        except OSError:
            self.close()
            raise

    def stop(self) -> None:
        """Ask the loop to end (thread-safe)."""
        self._stop.set()

    def run(self) -> int:
        """Serve until ``duration`` simulated seconds, ``stop()`` or SIGINT/SIGTERM."""
        o = self.opts
        period = 1.0 / o.tick_hz
        t0 = time.monotonic()
        next_tick = t0
        next_status = t0 + o.status_interval if o.status_interval > 0 else float("inf")
        last_ns = self.clock.now_ns()
        self._say(f"serving {o.vehicles} {o.flavor} vehicle(s), "
                  + ("udp to " if o.rules.transport == "udp" else "tcp on ")
                  + f"{o.host}:{o.port(0)}" + (f"..{o.port(o.vehicles - 1)}"
                                                if o.vehicles > 1 else "")
                  + f", speedup {o.speedup:g}")
        while not self._stop.is_set():
            timeout = max(0.0, next_tick - time.monotonic())
            events = self.sel.select(timeout)
            r0 = time.perf_counter()
            for key, _ in events:
                link, kind = key.data
                if kind == "udp":
                    link.readable()
                elif kind == "listen":
                    link.accept()
                else:
                    link.client_readable(key.fileobj)
            self.stats.busy_s += time.perf_counter() - r0
            now_wall = time.monotonic()
            if now_wall < next_tick:
                continue
            lag = now_wall - next_tick
            self.stats.max_lag_s = max(self.stats.max_lag_s, lag)
            if lag > period:
                self.stats.overruns += 1
                next_tick = now_wall
            next_tick += period
            w0 = time.perf_counter()
            now_ns = self.clock.now_ns()
            self.fleet.step((now_ns - last_ns) / 1e9)
            last_ns = now_ns
            for link in self.links:
                link.flush()
            self._print_events()
            self.stats.ticks += 1
            self.stats.busy_s += time.perf_counter() - w0
            self.stats.wall_s = time.monotonic() - t0
            if now_wall >= next_status:
                next_status += o.status_interval
                self._status()
            if o.duration is not None and now_ns >= o.duration * 1e9:
                break
        self._status()
        return 0

    def close(self) -> None:
        for link in self.links:
            link.close()
        self.sel.close()

    def _say(self, line: str) -> None:
        if not self.opts.quiet:
            self._out(line)

    def _print_events(self) -> None:
        for v in self.fleet.vehicles:
            for e in v.pop_events():
                self._say(f"[t={e.t_ns / 1e9:8.2f}s] sys{e.system_id} {e.kind}: {e.text}")

    def _status(self) -> None:
        s = self.stats
        self._say(f"[t={self.clock.now_ns() / 1e9:8.2f}s] loop {s.ticks} ticks, "
                  f"load {s.load * 100:.0f}%, overruns {s.overruns}, "
                  f"max lag {s.max_lag_s * 1000:.0f} ms")
        for v in self.fleet.vehicles:
            self._say("  " + v.status_line())


def options_from_args(args: argparse.Namespace) -> ServeOptions:
    return ServeOptions(
        vehicles=args.vehicles, flavor=args.flavor, speedup=args.speedup,
        duration=args.duration, base_port=getattr(args, "base_port", None),
        signing_key=args.signing_key, seed=args.seed,
        status_interval=getattr(args, "status_interval", 5.0),
        quiet=getattr(args, "quiet", False))


def serve(args: argparse.Namespace, setup: Callable[[Server], None] | None = None,
          configs: list[VehicleConfig] | None = None) -> int:
    """Entry point of ``fp-emulator serve``; ``setup`` may add fleet callbacks (worlds),
    ``configs`` place the vehicles (default: ``Fleet.build``'s row)."""
    try:
        opts = options_from_args(args)
    except ValueError as err:
        print(f"fp-emulator serve: {err}", file=sys.stderr)
        return 2
    if (getattr(args, "world", None) or getattr(args, "forest", None)) and setup is None:
        print("fp-emulator serve: note: --world/--forest are not wired to the autopilot "
              "server yet; serving without obstacles", file=sys.stderr)
    try:
        server = Server(opts, configs=configs)
    except OSError as err:
        print(f"fp-emulator serve: cannot open port: {err}", file=sys.stderr)
        return 2
    if setup is not None:
        setup(server)
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: server.stop())
    try:
        return server.run()
    finally:
        server.close()
