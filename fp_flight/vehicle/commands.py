"""Commands to the autopilot: COMMAND_LONG sent, re-sent until it takes effect, ACKs read.

The start and landing sequences call :meth:`Commands.ensure` every tick with the command
they need; it goes out once, again every ``command_retry_s`` while the vehicle state does
not show its effect, and after ``command_tries`` sends the sequence stops with an error.
One command is in flight at a time (:attr:`Commands.current`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from fp_flight.clock import NS_PER_S
from fp_flight.vehicle.channel import MavChannel
from fp_flight.vehicle.config import LinkConfig


@dataclass
class Command:
    """One command in flight: MAV_CMD, its params, when it last went out (ns)."""

    command: int
    params: tuple[float, ...]
    sent_ns: int
    tries: int = 1
    result: int | None = None  # MAV_RESULT of the last ACK


class Commands:
    """The command in flight and its retries; ``on_give_up`` runs when one fails for good."""

    def __init__(self, channel: MavChannel, config: LinkConfig,
                 on_give_up: Callable[[], None]) -> None:
        self.channel = channel
        self.config = config
        self.on_give_up = on_give_up
        self.current: Command | None = None

    def clear(self) -> None:
        """Forget the command in flight (its effect showed, or the sequence moved on)."""
        self.current = None

    def ensure(self, command: int, params: tuple[float, ...], now: int) -> Command:
        """Send a command once, re-send it every ``command_retry_s`` until the vehicle state
        shows its effect; after ``command_tries`` sends give up with an error."""
        cmd = self.current
        same = cmd is not None and cmd.command == command and cmd.params == params
        if same and cmd is not None:
            if now - cmd.sent_ns < self.config.command_retry_s * NS_PER_S:
                return cmd
            if cmd.tries >= self.config.command_tries:
                name = mav.enums["MAV_CMD"][command].name
                state = self.channel.state
                state.error = f"{name} failed after {cmd.tries} tries"
                self.channel.event("error", state.error + ": stopping the start sequence")
                self.on_give_up()
                self.current = None
                return cmd
            cmd.tries += 1
            cmd.sent_ns = now
            cmd.result = None
        else:
            cmd = self.current = Command(command=command, params=params, sent_ns=now)
        self.channel.command_long(command, params)
        return cmd

    def on_ack(self, msg: Any, now: int) -> None:
        """COMMAND_ACK to us for the command in flight: its result; refusals are events."""
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.channel.mav.srcSystem):
            return
        cmd = self.current
        if cmd is None or msg.command != cmd.command:
            return
        cmd.result = msg.result
        if msg.result not in (mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_IN_PROGRESS):
            self.channel.stats.commands_denied += 1
            name = mav.enums["MAV_CMD"][cmd.command].name
            result = mav.enums["MAV_RESULT"][msg.result].name if msg.result in mav.enums[
                "MAV_RESULT"] else str(msg.result)
            self.channel.event("warning", f"{name} refused: {result}")
