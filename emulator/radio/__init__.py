"""Radio model of the WiFi-style links between drones: range, loss, latency and bandwidth
from the true positions, applied by a UDP relay between the agents' real sockets.

Lockstep::

    relay = RadioRelay(ids, RadioModel(range_m=20.0, seed=seed))
    # drone i: TeamComms(i, key, ("127.0.0.1", 0), relay.peers_of(i), clock, budget, map)
    relay.set_endpoint(i, comms_i.address)
    every tick: step agents; relay.step(clock.now_ns(), {i: true_position(i)})

Real time: ``RelayThread(relay, ScaledWallClock(), positions_fn).start()``.
"""

from emulator.radio.model import RadioModel
from emulator.radio.relay import RadioRelay, RelayLinkStats, RelayThread

__all__ = ["RadioModel", "RadioRelay", "RelayLinkStats", "RelayThread"]
