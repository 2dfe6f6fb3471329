"""Fixtures for the emulated-autopilot tests (helpers live in ap_helpers.py)."""

from __future__ import annotations

import pytest
from ap_helpers import Gcs

from emulator.autopilot import Vehicle, VehicleConfig
from emulator.clock import SimClock


@pytest.fixture
def lockstep():
    """``make(flavor, **config) -> (vehicle, gcs)`` on a fresh SimClock."""

    def make(flavor: str = "px4", key: bytes | str | None = None, **cfg):
        clock = SimClock()
        cfg.setdefault("epoch_unix_s", 1.8e9)
        v = Vehicle(VehicleConfig(flavor=flavor, signing_key=key, **cfg), clock)
        return v, Gcs(v, clock, key=key)

    return make
