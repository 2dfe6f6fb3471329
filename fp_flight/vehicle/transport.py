"""Transports to an autopilot: UDP, TCP, serial, and an in-memory pipe.

Every transport is non-blocking. Byte streams (TCP, serial, pipe: :class:`StreamTransport`)
have ``recv()``: whatever bytes are pending (``b""`` when none). UDP (:class:`UdpTransport`)
hands over whole datagrams with their sender (``recv_datagrams()``), so that a datagram is
parsed on its own, and replies to the address its user ``adopt()``-ed. ``send(data)`` never
blocks and never raises for I/O trouble (failures are counted in ``stats``). Connection
strings are the ones PX4/MAVSDK users know:

- ``udpin://0.0.0.0:14540`` (also ``udp://``, MAVSDK's older spelling): listen on a local
  port and answer the sender the link adopts (the autopilot it follows; PX4 SITL sends to
  14540).
- ``udpout://host:port``: send to a remote port, read replies on our ephemeral port.
- ``tcp://127.0.0.1:5760``: TCP client (ArduPilot SITL); reconnects when the server drops.
- ``serial:///dev/ttyACM0:921600``: a serial device (raw, 8N1) at the given baud rate.

Bad connection strings raise :class:`fp_flight.errors.BadInput` with a one-line message.
"""

from __future__ import annotations

import errno
import os
import select
import socket
import termios
import tty
from collections import deque
from dataclasses import dataclass
from typing import Literal, Protocol

from fp_flight.clock import NS_PER_S, Clock, MonotonicClock
from fp_flight.errors import BadInput

_MAX_DATAGRAM = 65_535
_MAX_DATAGRAMS_PER_READ = 256  # a flood cannot hold one recv_datagrams() call forever
_READ_CHUNK = 65_536
DEFAULT_BAUD = 57_600


@dataclass
class TransportStats:
    """Counters of one transport."""

    bytes_in: int = 0
    bytes_out: int = 0
    send_errors: int = 0
    dropped_no_peer: int = 0
    reconnects: int = 0


Address = tuple[str, int]


class StreamTransport(Protocol):
    """What :class:`~fp_flight.vehicle.link.VehicleLink` needs from a byte stream."""

    url: str
    stats: TransportStats

    def recv(self) -> bytes: ...

    def send(self, data: bytes) -> None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string."""

    kind: Literal["udpin", "udpout", "tcp", "serial"]
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_BAUD


def _host_port(url: str, rest: str, default_host: str, lowest: int = 1) -> tuple[str, int]:
    host, sep, port_text = rest.rpartition(":")
    if not sep:
        raise BadInput(f"connection {url!r}: expected host:port, e.g. udpin://0.0.0.0:14540")
    try:
        port = int(port_text)
    except ValueError:
        raise BadInput(f"connection {url!r}: port {port_text!r} is not a number") from None
    if not lowest <= port < 65_536:
        raise BadInput(f"connection {url!r}: port {port} is outside {lowest}..65535")
    return host.strip("[]") or default_host, port


def parse_url(url: str) -> Endpoint:
    """Parse a connection string (see the module doc); raises BadInput on anything else."""
    scheme, sep, rest = url.partition("://")
    scheme = scheme.lower()
    if not sep:
        raise BadInput(
            f"connection {url!r}: expected scheme://..., e.g. udpin://0.0.0.0:14540, "
            "tcp://127.0.0.1:5760 or serial:///dev/ttyACM0:921600"
        )
    if scheme in ("udp", "udpin"):
        host, port = _host_port(url, rest, "0.0.0.0", lowest=0)  # 0: any free port
        return Endpoint("udpin", host, port)
    if scheme == "udpout":
        host, port = _host_port(url, rest, "127.0.0.1")
        return Endpoint("udpout", host, port)
    if scheme == "tcp":
        host, port = _host_port(url, rest, "127.0.0.1")
        return Endpoint("tcp", host, port)
    if scheme == "serial":
        device, sep, baud_text = rest.rpartition(":")
        if not sep:
            device, baud_text = rest, str(DEFAULT_BAUD)
        if not device.startswith("/"):
            raise BadInput(f"connection {url!r}: expected serial:///dev/NAME[:BAUD]")
        try:
            baud = int(baud_text)
        except ValueError:
            raise BadInput(f"connection {url!r}: baud {baud_text!r} is not a number") from None
        if baud not in _BAUDS:
            raise BadInput(f"connection {url!r}: unsupported baud rate {baud}")
        return Endpoint("serial", device=device, baud=baud)
    raise BadInput(f"connection {url!r}: unknown scheme {scheme!r} "
                   "(use udpin, udp, udpout, tcp or serial)")


def open_transport(url: str, clock: Clock | None = None) -> Transport:
    """Open the transport a connection string names. Raises BadInput on bad strings and
    on ports/devices that cannot be opened (the message names the URL)."""
    ep = parse_url(url)
    try:
        if ep.kind == "udpin":
            return UdpInTransport(url, ep.host, ep.port)
        if ep.kind == "udpout":
            return UdpOutTransport(url, ep.host, ep.port)
        if ep.kind == "tcp":
            return TcpTransport(url, ep.host, ep.port, clock or MonotonicClock())
        return SerialTransport(url, ep.device, ep.baud)
    except OSError as err:
        raise BadInput(f"connection {url!r}: cannot open: {err.strerror or err}") from None


class PipeTransport:
    """One end of an in-memory byte pipe (lockstep runs): what one end sends, the other
    end receives, unchanged and in order."""

    def __init__(self, url: str = "pipe://") -> None:
        self.url = url
        self.stats = TransportStats()
        self._inbox: deque[bytes] = deque()
        self._peer: PipeTransport | None = None
        self.closed = False

    @classmethod
    def pair(cls) -> tuple[PipeTransport, PipeTransport]:
        """Two connected ends."""
        a, b = cls("pipe://a"), cls("pipe://b")
        a._peer, b._peer = b, a
        return a, b

    def recv(self) -> bytes:
        data = b"".join(self._inbox)
        self._inbox.clear()
        self.stats.bytes_in += len(data)
        return data

    def send(self, data: bytes) -> None:
        if self.closed or self._peer is None or self._peer.closed:
            self.stats.send_errors += 1
            return
        self._peer._inbox.append(bytes(data))
        self.stats.bytes_out += len(data)

    def close(self) -> None:
        self.closed = True


class UdpTransport:
    """A UDP socket: datagrams in with their senders, out to one adopted peer."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.stats = TransportStats()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.peer: Address | None = None

    def recv_datagrams(self) -> list[tuple[bytes, Address]]:
        """The pending datagrams (at most 256), oldest first, each with its sender. Does not
        change where we send: see :meth:`adopt`."""
        got: list[tuple[bytes, Address]] = []
        while len(got) < _MAX_DATAGRAMS_PER_READ:
            try:
                data, addr = self.sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ECONNREFUSED reported for an earlier datagram
                continue
            self.stats.bytes_in += len(data)
            got.append((data, addr))
        return got

    def adopt(self, addr: Address) -> None:
        """Send to ``addr`` from now on (udpin; udpout keeps its fixed remote)."""
        self.peer = addr

    def send(self, data: bytes) -> None:
        if self.peer is None:
            self.stats.dropped_no_peer += 1
            return
        try:
            self.sock.sendto(data, self.peer)
            self.stats.bytes_out += len(data)
        except OSError:
            self.stats.send_errors += 1

    def close(self) -> None:
        self.sock.close()

    @property
    def local_port(self) -> int:
        """The local UDP port (useful with port 0 in tests)."""
        return int(self.sock.getsockname()[1])


class UdpInTransport(UdpTransport):
    """Listen on ``host:port``; reply to the address adopted (none until then)."""

    def __init__(self, url: str, host: str, port: int) -> None:
        super().__init__(url)
        try:
            self.sock.bind((host, port))  # no SO_REUSEADDR: a busy port is an error, not a
        except OSError:                   # silent split of the autopilot's datagrams
            self.sock.close()
            raise


class UdpOutTransport(UdpTransport):
    """Send to ``host:port`` from an ephemeral port; read whatever comes back."""

    def __init__(self, url: str, host: str, port: int) -> None:
        super().__init__(url)
        self.sock.bind(("0.0.0.0", 0))
        self.peer = (socket.gethostbyname(host), port)

    def adopt(self, addr: Address) -> None:
        """The remote is fixed: replies never redirect our output."""


@dataclass
class _TcpState:
    sock: socket.socket | None = None
    connected: bool = False
    next_attempt_ns: int = 0


class TcpTransport:
    """TCP client to ``host:port``; connects without blocking and reconnects every
    ``retry_s`` seconds (on ``clock``) after the server goes away. Bytes sent while not
    connected are dropped and counted (MAVLink streams are periodic; stale commands are
    worse than lost ones)."""

    def __init__(self, url: str, host: str, port: int, clock: Clock, retry_s: float = 1.0):
        self.url = url
        self.stats = TransportStats()
        self.addr = (socket.gethostbyname(host), port)
        self.clock = clock
        self.retry_ns = int(retry_s * NS_PER_S)
        self._s = _TcpState()
        self._attempt()

    @property
    def connected(self) -> bool:
        """True while the TCP connection is up."""
        self._poll_connect()
        return self._s.connected

    def _attempt(self) -> None:
        if self._s.sock is not None:
            self._s.sock.close()
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._s = _TcpState(sock=sock, next_attempt_ns=self.clock.now_ns() + self.retry_ns)
        code = sock.connect_ex(self.addr)
        if code == 0:
            self._s.connected = True
        elif code not in (errno.EINPROGRESS, errno.EWOULDBLOCK, errno.EALREADY):
            self._drop()

    def _drop(self) -> None:
        if self._s.sock is not None:
            self._s.sock.close()
        self._s.sock = None
        self._s.connected = False

    def _poll_connect(self) -> None:
        s = self._s
        if s.sock is None:
            if self.clock.now_ns() >= s.next_attempt_ns:
                self.stats.reconnects += 1
                self._attempt()
            return
        if s.connected:
            return
        _, writable, _ = select.select([], [s.sock], [], 0)
        if writable:
            if s.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR) == 0:
                s.connected = True
            else:
                self._drop()
        elif self.clock.now_ns() >= s.next_attempt_ns:
            self._drop()

    def recv(self) -> bytes:
        self._poll_connect()
        if not self._s.connected or self._s.sock is None:
            return b""
        chunks = []
        while True:
            try:
                data = self._s.sock.recv(_READ_CHUNK)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self._drop()
                break
            if not data:  # orderly shutdown by the server
                self._drop()
                break
            chunks.append(data)
        data = b"".join(chunks)
        self.stats.bytes_in += len(data)
        return data

    def send(self, data: bytes) -> None:
        self._poll_connect()
        if not self._s.connected or self._s.sock is None:
            self.stats.send_errors += 1
            return
        try:
            sent = self._s.sock.send(data)
            self.stats.bytes_out += sent
            if sent < len(data):
                self.stats.send_errors += 1
        except (BlockingIOError, InterruptedError):
            self.stats.send_errors += 1
        except OSError:
            self.stats.send_errors += 1
            self._drop()

    def close(self) -> None:
        self._drop()


_BAUDS = {
    b: getattr(termios, f"B{b}")
    for b in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600,
              1000000, 1500000, 2000000, 3000000)
    if hasattr(termios, f"B{b}")
}


class SerialTransport:
    """A serial device in raw mode (8N1, no flow control), non-blocking."""

    def __init__(self, url: str, device: str, baud: int) -> None:
        self.url = url
        self.stats = TransportStats()
        self.fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            tty.setraw(self.fd)
            attrs = termios.tcgetattr(self.fd)
            attrs[4] = attrs[5] = _BAUDS[baud]  # ispeed, ospeed
            attrs[2] = (attrs[2] | termios.CLOCAL | termios.CREAD) & ~termios.CRTSCTS
            termios.tcsetattr(self.fd, termios.TCSANOW, attrs)
        except (termios.error, OSError) as err:
            os.close(self.fd)
            raise OSError(f"{device} is not a serial device: {err}") from None

    def recv(self) -> bytes:
        chunks = []
        while True:
            try:
                data = os.read(self.fd, _READ_CHUNK)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
            if not data:
                break
            chunks.append(data)
        data = b"".join(chunks)
        self.stats.bytes_in += len(data)
        return data

    def send(self, data: bytes) -> None:
        try:
            sent = os.write(self.fd, data)
            self.stats.bytes_out += sent
            if sent < len(data):
                self.stats.send_errors += 1
        except OSError:
            self.stats.send_errors += 1

    def close(self) -> None:
        os.close(self.fd)


Transport = StreamTransport | UdpTransport
"""Any transport :func:`open_transport` returns (or a :class:`PipeTransport`)."""
