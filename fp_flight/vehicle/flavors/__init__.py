"""Autopilot flavours (:class:`~fp_flight.vehicle.flavors.base.Flavor`): PX4, ArduCopter.

The link finds an autopilot's flavour from its HEARTBEAT.autopilot among :data:`FLAVORS`;
a new autopilot is one module with a ``Flavor`` subclass, added here.
"""

from fp_flight.vehicle.flavors.ardupilot import ARDUCOPTER, ArduCopterFlavor
from fp_flight.vehicle.flavors.base import Flavor
from fp_flight.vehicle.flavors.px4 import PX4, PX4Flavor

FLAVORS: tuple[Flavor, ...] = (PX4, ARDUCOPTER)


def flavor_from_heartbeat(autopilot: int) -> Flavor | None:
    """The flavour a HEARTBEAT.autopilot value names, or None for non-autopilots."""
    for flavor in FLAVORS:
        if flavor.autopilot == autopilot:
            return flavor
    return None


__all__ = ["ARDUCOPTER", "FLAVORS", "PX4", "ArduCopterFlavor", "Flavor", "PX4Flavor",
           "flavor_from_heartbeat"]
