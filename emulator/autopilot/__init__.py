"""Emulated MAVLink autopilots (PX4 and ArduCopter flavours) for CI and lockstep runs.

``Vehicle`` is one autopilot behind a byte API (``receive`` / ``step`` / ``outgoing``);
``Fleet`` steps several on one clock; ``server.serve`` puts them on real UDP/TCP ports.
"""

from emulator.autopilot.config import Flavor, VehicleConfig
from emulator.autopilot.counters import Counters
from emulator.autopilot.fleet import Fleet
from emulator.autopilot.vehicle import Truth, Vehicle, VehicleEvent

__all__ = ["Counters", "Fleet", "Flavor", "Truth", "Vehicle", "VehicleConfig", "VehicleEvent"]
