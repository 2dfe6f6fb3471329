"""A UDP relay between real sockets that applies the :class:`RadioModel`.

Addressing (no routing header): drone ``j`` is reached at ``relay.address_for(j)``, one
relay socket per drone. A datagram arriving at the socket of ``j`` from drone ``i``'s
endpoint (the address its own socket is bound to, given as ``endpoints[i]``) is traffic
``i -> j``; if the model delivers it, the relay sends it on to ``endpoints[j]`` from the
socket of ``i``, so the receiver sees each peer at ``address_for(peer)``: give drone
``i`` the peers ``relay.peers_of(i)``. Endpoints can be given at construction or
later with :meth:`RadioRelay.set_endpoint` (the relay's ports exist first, so the
drones can be configured with them before they bind their own sockets). Datagrams
from unknown addresses or addressed to their own sender are dropped and counted. The
relay never looks inside a datagram (it authenticates nothing; the drones do).

Stepping: :meth:`RadioRelay.step` takes the time (ns, any clock) and the true positions,
reads every pending datagram (stamped as sent at that time), applies the model and sends
what is due. In lockstep call it once per tick after the agents have stepped: delivery
times are then quantised to ticks, and the same traffic and seed give the same outcome.
For real time, :class:`RelayThread` steps it on a wall clock.
"""

from __future__ import annotations

import heapq
import select
import socket
import threading
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from emulator.radio.links import Positions, RadioLinks, RelayLinkStats
from emulator.radio.model import NS_PER_S, RadioModel

Address = tuple[str, int]


class RadioRelay:
    """See the module docstring. ``drones``: the ids, or id -> the (host, port) the drone's
    socket is bound to. ``base_port``: relay socket of drone j on ``base_port + j``
    (0: ephemeral ports)."""

    def __init__(self, drones: Iterable[int] | Mapping[int, Address], model: RadioModel,
                 host: str = "127.0.0.1", base_port: int = 0, rcvbuf: int = 1 << 22) -> None:
        self.model = model
        self.endpoints: dict[int, Address] = {}
        self._by_addr: dict[Address, int] = {}
        ids = sorted(int(i) for i in drones)
        self._socks: dict[int, socket.socket] = {}
        try:
            for i in ids:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self._socks[i] = s
                s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
                s.bind((host, base_port + i if base_port else 0))
                s.setblocking(False)
        except OSError:
            self.close()
            raise
        if isinstance(drones, Mapping):
            for i, a in drones.items():
                self.set_endpoint(int(i), a)
        self._links = RadioLinks(model)
        self._pending: list[tuple[int, int, int, int, bytes]] = []  # (due, n, src, dst, data)
        self._n = 0
        self.unknown_sender = 0
        self.tx_errors = 0

    def set_endpoint(self, drone: int, address: Sequence[Any]) -> None:
        """The (host, port) drone ``drone``'s socket is bound to."""
        if drone not in self._socks:
            raise ValueError(f"drone {drone} has no relay socket")
        old = self.endpoints.get(drone)
        if old is not None:
            self._by_addr.pop(old, None)
        a = (str(address[0]), int(address[1]))
        self.endpoints[drone] = a
        self._by_addr[a] = drone

    def address_for(self, drone: int) -> Address:
        """Where to send datagrams for ``drone`` (and where its datagrams come from)."""
        host, port = self._socks[drone].getsockname()[:2]
        return host, port

    def peers_of(self, drone: int) -> list[Address]:
        """The peer list to give drone ``drone``."""
        return [self.address_for(j) for j in sorted(self._socks) if j != drone]

    def sockets(self) -> list[socket.socket]:
        return [self._socks[i] for i in sorted(self._socks)]

    def close(self) -> None:
        for s in self._socks.values():
            s.close()

    def __enter__(self) -> RadioRelay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def in_flight(self) -> int:
        """Datagrams accepted by the model and not yet delivered."""
        return len(self._pending)

    def next_due_ns(self) -> int | None:
        """When the next accepted datagram is due (None: nothing in flight)."""
        return self._pending[0][0] if self._pending else None

    def stats(self) -> list[RelayLinkStats]:
        """Per-link counters, by (src, dst)."""
        return self._links.stats()

    def dropped(self) -> Counter[str]:
        total = self._links.dropped()
        if self.unknown_sender:
            total["unknown_sender"] += self.unknown_sender
        return total

    def step(self, now_ns: int, positions: Positions) -> int:
        """Read pending datagrams, apply the model at ``now_ns`` with ``positions``, send
        what is due; returns the number of datagrams delivered."""
        for dst in sorted(self._socks):
            sock = self._socks[dst]
            while True:
                try:
                    data, addr = sock.recvfrom(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    continue
                src = self._by_addr.get((addr[0], addr[1]))
                if src is None:
                    self.unknown_sender += 1
                    continue
                self._admit(src, dst, data, int(now_ns), positions)
        return self._deliver(int(now_ns))

    def _admit(self, src: int, dst: int, data: bytes, now: int, positions: Positions) -> None:
        due = self._links.admit(src, dst, len(data), now, positions)
        if due is not None:
            self._n += 1
            heapq.heappush(self._pending, (due, self._n, src, dst, data))

    def _deliver(self, now: int) -> int:
        n = 0
        while self._pending and self._pending[0][0] <= now:
            _, _, src, dst, data = heapq.heappop(self._pending)
            st = self._links.stats_of(src, dst)
            dest = self.endpoints.get(dst)
            if dest is None:
                st.dropped["no_endpoint"] += 1
                continue
            try:
                self._socks[src].sendto(data, dest)
            except OSError:
                self.tx_errors += 1
                st.dropped["tx_error"] += 1
                continue
            st.forwarded += 1
            st.bytes_forwarded += len(data)
            n += 1
        return n


class RelayThread:
    """Steps a relay in real time: waits on its sockets (at most ``period_s``, or until the
    next delivery is due) and, when a datagram arrived or one is due, calls
    ``step(clock.now_ns(), positions())``. ``clock``: any object with ``now_ns()`` (e.g.
    ``emulator.clock.ScaledWallClock``). (Stepping every 2 ms whether or not anything
    happened kept 0.14 of a core busy in a real-time hall_pair run, py-spy.)"""

    def __init__(self, relay: RadioRelay, clock: Any, positions: Callable[[], Positions],
                 period_s: float = 0.05) -> None:
        self.relay = relay
        self.clock = clock
        self.positions = positions
        self.period_s = float(period_s)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="radio-relay", daemon=True)
        self.error: BaseException | None = None

    def start(self) -> RelayThread:
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        self._thread.join(timeout)

    def __enter__(self) -> RelayThread:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        socks: Sequence[socket.socket] = self.relay.sockets()
        try:
            while not self._stop.is_set():
                wait = self.period_s
                due = self.relay.next_due_ns()
                if due is not None:
                    speed = getattr(self.clock, "speedup", 1.0)
                    wait = min(wait, max(0.0, (due - self.clock.now_ns()) / NS_PER_S / speed))
                readable, _, _ = select.select(socks, [], [], wait)
                now = self.clock.now_ns()
                due = self.relay.next_due_ns()
                if readable or (due is not None and due <= now):
                    self.relay.step(now, self.positions())
        except BaseException as exc:  # surfaced to the owner through .error
            self.error = exc
