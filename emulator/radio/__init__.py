"""Radio model of the WiFi-style links between drones: range, loss, latency and bandwidth
from the true positions, applied by a UDP relay between the agents' real sockets.

Lockstep::

    relay = RadioRelay({i: comms[i].address for i in ids}, RadioModel(range_m=20, seed=s))
    # drone i: TeamComms(..., listen=addr_i, peers=relay.peers_of(i))
    every tick: step agents; relay.step(clock.now_ns(), {i: true_position(i)})

Real time: ``RelayThread(relay, ScaledWallClock(), positions_fn).start()``.
"""

from emulator.radio.model import RadioModel
from emulator.radio.relay import RadioRelay, RelayLinkStats, RelayThread

__all__ = ["RadioModel", "RadioRelay", "RelayLinkStats", "RelayThread"]
