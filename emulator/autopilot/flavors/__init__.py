"""Autopilot flavours: PX4 and ArduCopter."""

from emulator.autopilot.flavors.ardupilot import ArduCopterRules
from emulator.autopilot.flavors.base import FlavorRules, ModeSpec
from emulator.autopilot.flavors.px4 import PX4Rules


def rules_for(flavor: str) -> FlavorRules:
    """The rules object of a flavour name ("px4" or "ardupilot")."""
    return PX4Rules() if flavor == "px4" else ArduCopterRules()


__all__ = ["ArduCopterRules", "FlavorRules", "ModeSpec", "PX4Rules", "rules_for"]
