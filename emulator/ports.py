"""Free port ranges on 127.0.0.1, for served fleets, harness runs, tests and benchmarks."""

from __future__ import annotations

import random
import socket

PORT_RANGE = (20_000, 60_000)
"""Where free ranges are looked for (above the stacks' own 14540/5760/7400/7600)."""


def free_port_base(n: int, stride: int = 1, kind: int = socket.SOCK_DGRAM) -> int:
    """A port P such that P + stride * i (i < n) are all free on 127.0.0.1 for ``kind``
    sockets (``socket.SOCK_DGRAM`` or ``SOCK_STREAM``) when checked; OSError if none is
    found in 200 random tries."""
    rng = random.Random()
    for _ in range(200):
        base = rng.randrange(PORT_RANGE[0], PORT_RANGE[1] - stride * n)
        socks = []
        try:
            for i in range(n):
                s = socket.socket(socket.AF_INET, kind)
                socks.append(s)
                s.bind(("127.0.0.1", base + stride * i))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise OSError("no free port range on 127.0.0.1")
