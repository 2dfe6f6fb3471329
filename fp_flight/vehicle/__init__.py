"""MAVLink link to the autopilot: PX4 OFFBOARD, ArduCopter GUIDED.

The only part of fp_flight that sees NED; everything it exposes is world ENU.

:class:`VehicleLink` (``link``) runs the flight and joins one module per capability:
``channel`` (pymavlink encoder, addressing, counters, events), ``telemetry`` (messages ->
:class:`VehicleState`), ``params`` (parameter sync), ``commands`` (command retry and
ACKs), ``offboard`` (setpoint stream). ``flavors/`` holds each autopilot's rules
(PX4, ArduCopter); ``frames`` the ENU <-> NED conversions; ``transport`` the byte links.
"""

from fp_flight.vehicle.config import LinkConfig
from fp_flight.vehicle.link import VehicleLink
from fp_flight.vehicle.state import LinkEvent, Phase, VehicleLinkStats, VehicleState
from fp_flight.vehicle.transport import PipeTransport, Transport, open_transport, parse_url

__all__ = ["LinkConfig", "LinkEvent", "Phase", "PipeTransport", "Transport", "VehicleLink",
           "VehicleLinkStats", "VehicleState", "open_transport", "parse_url"]
