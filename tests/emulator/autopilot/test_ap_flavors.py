"""The flavour registry: every flavour is complete for the behaviours its modes have."""

from __future__ import annotations

import typing

import pytest

from emulator.autopilot.config import Flavor
from emulator.autopilot.flavors import FLAVORS, FlavorRules, rules_for

_BEHAVIOUR_HOOKS = {
    "offboard": ("setpoint_loss_s", "offboard_loss_action", "offboard_loss_delay_s"),
    "guided": ("guided_timeout_s",),
    "takeoff": ("default_takeoff_alt",),
}
_ALWAYS = ("decode_set_mode", "decode_set_mode_message", "limits", "takeoff_speed",
           "land_speed", "rtl_altitude", "cruise_speed", "arming_checks_enabled",
           "pilot_required", "force_arm_overrides", "auto_disarm_s", "takeoff",
           "setpoint_flies", "setpoint_loss_s", "make_battery", "battery_level",
           "battery_action", "gcs_loss_rule")


def test_the_flavor_type_names_the_registry():
    assert set(typing.get_args(Flavor)) == set(FLAVORS)


@pytest.mark.parametrize("name", sorted(FLAVORS))
def test_a_flavor_implements_the_hooks_of_its_behaviours(name):
    rules = rules_for(name)
    assert rules.name == name
    behaviours = {m.behaviour for m in rules.modes}
    needed = set(_ALWAYS)
    for b in behaviours:
        needed |= set(_BEHAVIOUR_HOOKS.get(b, ()))
    for hook in sorted(needed):
        assert getattr(type(rules), hook) is not getattr(FlavorRules, hook), hook
    for behaviour, mode in rules.behaviour_modes.items():
        assert rules.mode_for(behaviour).behaviour == behaviour, mode
    assert rules.initial_mode in rules.by_name
    assert rules.behaviour_modes[rules.reposition_behaviour]
