"""The scan watchdog's state machine on its own (issue 16 item 4; the whole missions:
tests/test_scan_watchdog.py): hold after ``scan_timeout_s`` in flight, resume on a valid
scan, then land / RTL / hold on ``land_after_s`` after the hold began."""

from __future__ import annotations

import pytest

from fp_flight.mission import WatchdogConfig
from fp_flight.scan_watchdog import ScanWatchdog

S = 1_000_000_000


def _dog(**kw) -> ScanWatchdog:
    return ScanWatchdog(WatchdogConfig(**{"scan_timeout_s": 1.0, "land_after_s": 10.0, **kw}))


def _tick(dog: ScanWatchdog, t: float, flying: bool = True) -> str | None:
    ev = dog.update(int(t * S), flying)
    return None if ev is None else ev.action


def test_watchdog_transitions():
    dog = _dog()
    assert _tick(dog, 0.0) is None  # flying, no scan yet: the grace runs from here
    assert _tick(dog, 0.99) is None and _tick(dog, 1.0) == "hold"
    dog.scan_ok(int(1.5 * S))
    assert _tick(dog, 1.5) == "resume" and dog.state == "ok"
    assert _tick(dog, 2.4) is None and _tick(dog, 2.5) == "hold"
    assert _tick(dog, 12.4) is None and _tick(dog, 12.5) == "land"
    dog.scan_ok(13 * S)
    assert _tick(dog, 13.0) is None and dog.state == "landing"  # landing is final
    assert dog.trips == 2


@pytest.mark.parametrize("action,state", [("rtl", "rtl"), ("hold", "holding on")])
def test_watchdog_actions(action, state):
    dog = _dog(action=action, land_after_s=2.0)
    _tick(dog, 0.0)
    assert _tick(dog, 1.0) == "hold"
    assert _tick(dog, 3.0) == ("rtl" if action == "rtl" else "hold_on") and dog.state == state
    dog.scan_ok(4 * S)
    assert _tick(dog, 4.0) == (None if action == "rtl" else "resume")


def test_watchdog_sleeps_on_the_ground_and_a_link_loss_is_no_resume():
    dog = _dog()
    for t in range(100):  # not flying (on the ground, a pilot flies): never trips
        assert _tick(dog, t, flying=False) is None
    _tick(dog, 100.0)
    assert _tick(dog, 101.0) == "hold"
    _tick(dog, 102.0, flying=False)  # the autopilot link drops, comes back in READY
    assert _tick(dog, 103.0) is None and dog.holding  # no scan came: still holding
