"""What differs between autopilot flavours, as data plus a few rule hooks.

A flavour maps its mode names to one of the emulator's flight behaviours:
``hold`` (hold / go to a point), ``takeoff``, ``land``, ``rtl``, ``offboard`` (PX4
OFFBOARD), ``guided`` (ArduCopter GUIDED) and ``mission`` (refused: the mission is empty).
"""

from __future__ import annotations

from dataclasses import dataclass

from emulator.autopilot.kinematics import Limits
from emulator.autopilot.params import ParamSpec, ParamStore


@dataclass(frozen=True)
class ModeSpec:
    """One flight mode: its name, HEARTBEAT custom_mode, behaviour and base_mode flags.

    ``needs_pilot``: arming in this mode needs manual control input (an RC receiver, see
    ``VehicleConfig.rc_connected``); sticks are always centred, so these modes hold.
    """

    name: str
    custom_mode: int
    behaviour: str
    base_flags: int
    needs_pilot: bool = False
    armable: bool = True


class FlavorRules:
    """Interface every flavour implements (see ``px4.py`` and ``ardupilot.py``)."""

    name: str
    autopilot: int
    modes: tuple[ModeSpec, ...]
    initial_mode: str
    params: tuple[ParamSpec, ...]
    bytewise_params: bool
    default_rates_hz: dict[str, float]
    capabilities: int
    flight_sw_version: int
    denied_result: int
    arm_statustext_prefix: str
    set_position_frames: frozenset[int]
    battery_capacity_param: str
    """The parameter that sets the pack's capacity (mAh)."""
    base_port: int
    """Vehicle 0's MAVLink port by the stack's SITL convention."""
    port_stride: int
    """Vehicle i's port is ``base_port + port_stride * i``."""
    transport: str
    """``"udp"``: the vehicle sends to its port and answers whoever talks to it (PX4);
    ``"tcp"``: the vehicle listens on its port (ArduPilot SITL)."""

    def __init__(self) -> None:
        self.by_name = {m.name: m for m in self.modes}
        self.by_custom = {m.custom_mode: m for m in self.modes}

    def client_url(self, host: str, port: int) -> str:
        """The ``fp-flight fly --connect`` URL of a vehicle served on ``host:port``."""
        return f"udpin://{host}:{port}" if self.transport == "udp" else f"tcp://{host}:{port}"

    def decode_set_mode(self, base_mode: float, p2: float, p3: float) -> ModeSpec | None:
        """The mode a MAV_CMD_DO_SET_MODE / SET_MODE asks for, or None if unknown."""
        raise NotImplementedError

    def limits(self, params: ParamStore, behaviour: str) -> Limits:
        """Motion limits in SI units for the given behaviour."""
        raise NotImplementedError

    def takeoff_speed(self, params: ParamStore) -> float:
        raise NotImplementedError

    def land_speed(self, params: ParamStore) -> float:
        raise NotImplementedError

    def rtl_altitude(self, params: ParamStore) -> float:
        raise NotImplementedError

    def cruise_speed(self, params: ParamStore) -> float:
        raise NotImplementedError

    def auto_disarm_s(self, params: ParamStore, behaviour: str, took_off: bool) -> float:
        """Seconds landed-and-armed before auto-disarm (<= 0: never)."""
        raise NotImplementedError
