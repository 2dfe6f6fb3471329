"""MAVLink link to the autopilot: PX4 OFFBOARD, ArduCopter GUIDED.

The only part of fp_flight that sees NED; everything it exposes is world ENU.
"""

from fp_flight.vehicle.link import (
           LinkConfig,
           LinkEvent,
           Phase,
           VehicleLink,
           VehicleLinkStats,
           VehicleState,
)
from fp_flight.vehicle.transport import PipeTransport, Transport, open_transport, parse_url

__all__ = ["LinkConfig", "LinkEvent", "VehicleLinkStats", "Phase", "PipeTransport", "Transport",
           "VehicleLink", "VehicleState", "open_transport", "parse_url"]
