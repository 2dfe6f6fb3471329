"""COMMAND_ACK results and the one way a command is refused (counted, STATUSTEXT, event)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from emulator.autopilot.mav import mavlink

if TYPE_CHECKING:
    from emulator.autopilot.vehicle import Vehicle

M = mavlink
ACCEPTED = M.MAV_RESULT_ACCEPTED
UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
DENIED = M.MAV_RESULT_DENIED
FAILED = M.MAV_RESULT_FAILED


def refuse(v: Vehicle, text: str, result: int | None = None) -> int:
    """Count a refused command, tell the client why (STATUSTEXT) and log it; returns
    ``result`` (default: the flavour's ``denied_result``)."""
    v.counters.commands_denied += 1
    v.statustext(M.MAV_SEVERITY_CRITICAL, text)
    v.event("denied", text)
    return v.rules.denied_result if result is None else result
