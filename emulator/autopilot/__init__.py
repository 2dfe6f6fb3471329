"""Emulated MAVLink autopilots (PX4 and ArduCopter flavours) for CI and lockstep runs.

In process (lockstep)::

    clock = SimClock()
    v = Vehicle(VehicleConfig(flavor="px4", system_id=1, home_enu=(x, y, z)), clock)
    v.set_collision_check(lambda p_enu: world.collides(p_enu, r))   # optional
    loop: v.receive(client_bytes); clock.advance(dt_ns); v.step(dt_ns / 1e9)
          send(v.outgoing()); log(v.pop_events()); v.truth  # world-frame ground truth

``receive`` takes a byte stream in any chunking (a pipe, a TCP connection); a datagram
link feeds ``v.receive_datagram(d)`` once per datagram (each parsed on its own).

On sockets: ``fp-emulator serve --vehicles N --flavor px4|ardupilot [--speedup X]
[--base-port P]`` (``server.Server``; its ``fleet.callbacks`` take ``cb(vehicles, t_ns)``).

Modules: ``vehicle`` (the airframe, modes, arming; the public ``Vehicle``), ``flight`` (what
the mode demands: hold, takeoff, land, RTL, targets), ``failsafes`` (timers and failsafe
actions), ``endpoint`` (MAVLink parsing, signing, outgoing frames), ``commands``
(COMMAND_LONG/INT, SET_MODE, setpoints), ``acks`` (results, refusals), ``protocols``
(params, mission, timesync), ``setpoints`` (type_mask and frames), ``kinematics`` (point
mass), ``telemetry`` (streams), ``flavors`` (every PX4 / ArduCopter difference), ``params``,
``battery``, ``geo``, ``mav`` (pymavlink setup, packing), ``fleet``, ``server``.
"""

from emulator.autopilot.config import Flavor, VehicleConfig
from emulator.autopilot.counters import Counters
from emulator.autopilot.fleet import Fleet
from emulator.autopilot.vehicle import Truth, Vehicle, VehicleEvent

__all__ = ["Counters", "Fleet", "Flavor", "Truth", "Vehicle", "VehicleConfig", "VehicleEvent"]
