"""Autopilot flavours: PX4 and ArduCopter. A new flavour (or autopilot version) is one
``FlavorRules`` subclass in this package plus its entry in ``FLAVORS``."""

from emulator.autopilot.flavors.ardupilot import ArduCopterRules
from emulator.autopilot.flavors.base import FlavorRules, ModeSpec
from emulator.autopilot.flavors.px4 import PX4Rules

FLAVORS: dict[str, type[FlavorRules]] = {"px4": PX4Rules, "ardupilot": ArduCopterRules}
"""Flavour name (``VehicleConfig.flavor``, ``--flavor``) -> its rules."""


def rules_for(flavor: str) -> FlavorRules:
    """The rules object of a flavour name (a key of ``FLAVORS``)."""
    return FLAVORS[flavor]()


__all__ = ["FLAVORS", "ArduCopterRules", "FlavorRules", "ModeSpec", "PX4Rules", "rules_for"]
