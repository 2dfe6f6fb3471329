"""The MAVLink link to one autopilot (PX4 OFFBOARD or ArduCopter GUIDED), non-blocking.

:class:`VehicleLink` is steppable: call :meth:`VehicleLink.update` every control tick; it
reads all pending bytes, runs the flight state machine, sends our heartbeat, and returns
at once. Positions are world ENU (metres, z up, mission origin); the autopilot's
LOCAL_NED frame has its origin at the vehicle's home = the drone's start pose
(``LinkConfig.start_enu``). Time comes from the clock object given (ns since start).

Phases (:class:`Phase`): CONNECTING (no autopilot heartbeat yet) -> PREFLIGHT (connected,
on the ground; :meth:`start` begins: message rates, PX4: stream setpoints ~1 s, OFFBOARD,
arm, climb; ArduCopter: GUIDED, arm, MAV_CMD_NAV_TAKEOFF) -> TAKEOFF -> READY (flying
under our control: :meth:`send_setpoint` goes out) -> LANDING (after :meth:`finish`:
land or RTL, disarm) -> DONE. PILOT: the vehicle left OFFBOARD/GUIDED because someone
else changed the mode; we stop commanding and report (and take over again only if the
mode is handed back to OFFBOARD/GUIDED). LINK_LOST: no autopilot heartbeat for
``heartbeat_timeout_s``; we keep streaming a hold at the last commanded position and
resume when heartbeats return (to PILOT if the mode changed meanwhile).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Literal

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from fp_flight.clock import NS_PER_S, Clock
from fp_flight.control.limiter import LimitedSetpoint
from fp_flight.vehicle.flavors import Flavor, flavor_from_heartbeat
from fp_flight.vehicle.frames import (
    LocalFrame,
    enu_to_ned_vector,
    enu_yaw_to_ned_rad,
    ned_to_enu_vector,
    ned_yaw_rad_to_enu_deg,
)
from fp_flight.vehicle.transport import Transport

# position + velocity + yaw; acceleration and yaw rate ignored
TYPE_MASK_POS_VEL_YAW = (
    mav.POSITION_TARGET_TYPEMASK_AX_IGNORE | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE | mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
_NON_VEHICLE_TYPES = {mav.MAV_TYPE_GCS, mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_TYPE_GIMBAL,
                      mav.MAV_TYPE_CAMERA, mav.MAV_TYPE_ADSB}


class Phase(StrEnum):
    """Where the flight stands (see the module doc)."""

    CONNECTING = "CONNECTING"
    PREFLIGHT = "PREFLIGHT"
    TAKEOFF = "TAKEOFF"
    READY = "READY"
    LANDING = "LANDING"
    DONE = "DONE"
    PILOT = "PILOT"
    LINK_LOST = "LINK_LOST"


@dataclass(frozen=True)
class LinkConfig:
    """How the link flies. Positions world ENU (m); yaw deg (ENU); durations s; rates Hz.

    ``takeoff_altitude`` is above the start position. ``climb_rate`` (m/s) is how fast
    PX4's takeoff setpoint rises; keep it at or below the mission's ``vz_max``.
    ``target_system``: the autopilot's system id (None: the first autopilot heard).
    ``source_system``: our system id (None: the autopilot's, as companions do).
    ``retake_after_failsafe``: when heartbeats return after a loss and the vehicle sits in
    its offboard-loss failsafe hold (PX4 AUTO.LOITER), armed and airborne, take control
    back. Off by default: a pilot may have chosen that mode during the outage, and we never
    fight a pilot; with it off the link reports PILOT instead.
    ``speed_limits``: (v_max m/s, a_max m/s^2, vz_max m/s) to write into the autopilot's
    own controller limits before arming (PX4 MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP/DN,
    MPC_ACC_HOR (its minimum is 2 m/s^2); ArduCopter WPNAV_SPEED, WPNAV_SPEED_UP/DN,
    WPNAV_ACCEL, WPNAV_ACCEL_Z), so the vehicle itself cannot exceed them even while
    catching up with a setpoint. None (default) leaves the parameters alone: they persist
    on a real vehicle.
    """

    start_enu: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_yaw_deg: float = 0.0
    takeoff_altitude: float = 1.5
    end_action: Literal["land", "rtl"] = "land"
    target_system: int | None = None
    source_system: int | None = None
    source_component: int = mav.MAV_COMP_ID_ONBOARD_COMPUTER
    heartbeat_period_s: float = 1.0
    heartbeat_timeout_s: float = 3.0
    offboard_warmup_s: float = 1.0
    setpoint_period_s: float = 0.05
    command_retry_s: float = 1.0
    command_tries: int = 5
    climb_rate: float = 0.5
    takeoff_tolerance: float = 0.15
    telemetry_hz: float = 30.0
    retake_after_failsafe: bool = False
    speed_limits: tuple[float, float, float] | None = None


@dataclass
class VehicleState:
    """What the link knows about the vehicle (world ENU, m, m/s, deg)."""

    position: np.ndarray
    velocity: np.ndarray
    yaw_deg: float
    armed: bool = False
    mode: str = ""
    flavor: str | None = None
    landed: bool = True
    connected: bool = False
    in_control: bool = False
    phase: Phase = Phase.CONNECTING
    system_id: int | None = None
    error: str | None = None


@dataclass
class VehicleLinkStats:
    """Counters: what came in, what was dropped, what went out."""

    rx_messages: int = 0
    bad_messages: int = 0
    unknown_messages: int = 0
    foreign_messages: int = 0
    tx_messages: int = 0
    setpoints_sent: int = 0
    setpoints_ignored: int = 0
    commands_sent: int = 0
    commands_denied: int = 0
    link_losses: int = 0


@dataclass(frozen=True)
class LinkEvent:
    """Something the operator should know (pilot took over, link lost, a refusal)."""

    t_ns: int
    level: Literal["info", "warning", "error"]
    text: str


@dataclass
class _Command:
    command: int
    params: tuple[float, ...]
    sent_ns: int
    tries: int = 1
    result: int | None = None  # MAV_RESULT of the last ACK


class _FileShim:
    """pymavlink's MAVLink.send() writes to ``file``; this forwards to the transport."""

    def __init__(self, transport: Transport) -> None:
        self.transport = transport

    def write(self, data: bytes) -> None:
        self.transport.send(bytes(data))


class VehicleLink:
    """One autopilot over one transport; see the module doc for the phases."""

    def __init__(self, transport: Transport, clock: Clock, config: LinkConfig | None = None):
        self.transport = transport
        self.clock = clock
        self.config = cfg = config or LinkConfig()
        self.frame = LocalFrame(tuple(float(c) for c in cfg.start_enu))
        self.mav = mav.MAVLink(_FileShim(transport), srcSystem=cfg.source_system or
                               cfg.target_system or 1, srcComponent=cfg.source_component)
        self.mav.robust_parsing = True
        self.stats = VehicleLinkStats()
        self.events: deque[LinkEvent] = deque(maxlen=200)
        self.on_message: Callable[[str, Any], None] | None = None
        self.on_event: Callable[[LinkEvent], None] | None = None
        self.state = VehicleState(position=np.array(cfg.start_enu, float), velocity=np.zeros(3),
                                  yaw_deg=float(cfg.start_yaw_deg))
        self.flavor: Flavor | None = None
        self._target_component = 1
        self._last_hb_rx: int | None = None
        self._last_hb_tx: int | None = None
        self._last_sp_tx: int | None = None
        self._last_user_sp: int | None = None
        self._land_mode_seen = False
        self._started = False
        self._finish_requested = False
        self._control_mode_seen = False
        self._rates_sent = False
        self._cmd: _Command | None = None
        self._warmup_since: int | None = None
        self._climb_since: int | None = None
        self._ground_z = float(cfg.start_enu[2])
        self._hold_p = np.array(cfg.start_enu, float)
        self._hold_yaw = float(cfg.start_yaw_deg)
        self._last_target_p = np.array(cfg.start_enu, float)
        self._lost_from: Phase | None = None
        self._landed_state = mav.MAV_LANDED_STATE_UNDEFINED
        self._landed_since: int | None = None
        self._params_wanted: dict[str, float] = {}
        self._param_sent_ns: int | None = None
        self._param_tries = 0

    # ------------------------------------------------------------ public API
    @property
    def phase(self) -> Phase:
        """The current :class:`Phase`."""
        return self.state.phase

    @property
    def pending_params(self) -> tuple[str, ...]:
        """Autopilot parameters (``speed_limits``) written but not yet confirmed."""
        return tuple(sorted(self._params_wanted))

    def start(self) -> None:
        """Begin the flight: take off and hand control to the caller (phase READY)."""
        self._started = True
        self._finish_requested = False
        self.state.error = None

    def finish(self) -> None:
        """End the flight: land (or RTL, per ``end_action``) and disarm. In PILOT the pilot
        stays in charge and nothing is sent."""
        self._finish_requested = True
        if self.phase in (Phase.PREFLIGHT, Phase.TAKEOFF, Phase.READY):
            if self.state.armed or not self.state.landed:
                self._set_phase(Phase.LANDING)
            else:
                self._set_phase(Phase.DONE)
        elif self.phase == Phase.CONNECTING:
            self._set_phase(Phase.DONE)
        elif self.phase == Phase.LINK_LOST and self._lost_from in (
                Phase.PREFLIGHT, Phase.TAKEOFF, Phase.READY):
            self._lost_from = Phase.LANDING

    def send_setpoint(self, sp: LimitedSetpoint) -> bool:
        """Send a limited setpoint (world ENU) if we are flying under our control (READY).
        Returns whether it went out; otherwise it is counted in ``stats.setpoints_ignored``.
        Only the limiter's output type is accepted."""
        if not isinstance(sp, LimitedSetpoint):
            raise TypeError("send_setpoint() takes a LimitedSetpoint (SetpointLimiter.apply)")
        if self.phase != Phase.READY:
            self.stats.setpoints_ignored += 1
            return False
        self._hold_p = np.array(sp.position, float)
        self._hold_yaw = sp.yaw_deg
        self._last_user_sp = self.clock.now_ns()
        self._send_target(sp.position, sp.velocity, sp.yaw_deg)
        return True

    def close(self) -> None:
        """Close the transport."""
        self.transport.close()

    def update(self) -> None:
        """Read everything pending, advance the state machine, send what is due."""
        now = self.clock.now_ns()
        data = self.transport.recv()
        if data:
            for msg in self.mav.parse_buffer(data) or ():
                self._handle(msg, now)
        self._check_link(now)
        self._heartbeat(now)
        self._run(now)

    # ------------------------------------------------------------- receiving
    def _handle(self, msg: Any, now: int) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            if "unknown MAVLink message" in reason:
                self.stats.unknown_messages += 1
            else:
                self.stats.bad_messages += 1
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype == "HEARTBEAT":
            ours = self._adopt_autopilot(msg, src)
        else:
            ours = src == (self.state.system_id, self._target_component)
        if not ours:
            self.stats.foreign_messages += 1
            return
        self.stats.rx_messages += 1
        if self.on_message is not None:
            self.on_message("rx", msg)
        handler = getattr(self, f"_on_{mtype.lower()}", None)
        if handler is not None:
            handler(msg, now)

    def _adopt_autopilot(self, msg: Any, src: tuple[int, int]) -> bool:
        """True if this heartbeat comes from the autopilot we fly (locking onto it)."""
        if self.state.system_id is not None:
            return src == (self.state.system_id, self._target_component)
        flavor = flavor_from_heartbeat(msg.autopilot)
        if flavor is None or msg.type in _NON_VEHICLE_TYPES:
            return False
        want = self.config.target_system
        if want is not None and src[0] != want:
            return False
        self.flavor = flavor
        self.state.flavor = flavor.name
        self.state.system_id, self._target_component = src
        if self.config.source_system is None:
            self.mav.srcSystem = src[0]
        if self.config.speed_limits is not None:
            self._params_wanted = flavor.speed_params(self.config.speed_limits)
        self._event("info", f"autopilot {flavor.name} system {src[0]} component {src[1]}")
        return True

    def _on_heartbeat(self, msg: Any, now: int) -> None:
        assert self.flavor is not None
        self._last_hb_rx = now
        self.state.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        mode = self.flavor.mode_name(msg.custom_mode)
        if mode != self.state.mode and self.state.mode:
            self._event("info", f"mode {self.state.mode} -> {mode}")
        self.state.mode = mode
        if mode == self.flavor.control_mode:
            self._control_mode_seen = True

    def _on_local_position_ned(self, msg: Any, now: int) -> None:
        p = np.array([msg.x, msg.y, msg.z])
        v = np.array([msg.vx, msg.vy, msg.vz])
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(v))):
            self.stats.bad_messages += 1  # out-of-range telemetry: keep the last good state
            return
        self.state.position = self.frame.to_enu(p)
        self.state.velocity = ned_to_enu_vector(v)

    def _on_attitude(self, msg: Any, now: int) -> None:
        if not math.isfinite(msg.yaw):
            self.stats.bad_messages += 1
            return
        self.state.yaw_deg = ned_yaw_rad_to_enu_deg(msg.yaw)

    def _on_extended_sys_state(self, msg: Any, now: int) -> None:
        self._landed_state = msg.landed_state

    def _on_command_ack(self, msg: Any, now: int) -> None:
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.mav.srcSystem):
            return
        cmd = self._cmd
        if cmd is None or msg.command != cmd.command:
            return
        cmd.result = msg.result
        if msg.result not in (mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_IN_PROGRESS):
            self.stats.commands_denied += 1
            name = mav.enums["MAV_CMD"][cmd.command].name
            result = mav.enums["MAV_RESULT"][msg.result].name if msg.result in mav.enums[
                "MAV_RESULT"] else str(msg.result)
            self._event("warning", f"{name} refused: {result}")

    def _on_param_value(self, msg: Any, now: int) -> None:
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(
            errors="replace")
        name = name.rstrip("\x00")
        want = self._params_wanted.get(name)
        if want is not None and abs(msg.param_value - want) <= 1e-3 * max(1.0, abs(want)):
            del self._params_wanted[name]
            self._event("info", f"autopilot {name} = {msg.param_value:g}")

    def _sync_params(self, now: int) -> bool:
        """Send PARAM_SET for the limits not yet confirmed (retrying); True when settled."""
        if not self._params_wanted:
            return True
        if self._param_tries >= self.config.command_tries:
            if self._param_tries == self.config.command_tries:
                self._param_tries += 1
                self._event("warning", "autopilot did not confirm "
                            + ", ".join(sorted(self._params_wanted)) + ": flying without")
            return True
        retry = self.config.command_retry_s * NS_PER_S
        if self._param_sent_ns is None or now - self._param_sent_ns >= retry:
            assert self.state.system_id is not None
            self._param_sent_ns = now
            self._param_tries += 1
            for name, value in self._params_wanted.items():
                self._send(self.mav.param_set_encode(
                    self.state.system_id, self._target_component, name.encode(), value,
                    mav.MAV_PARAM_TYPE_REAL32))
        return False

    def _on_statustext(self, msg: Any, now: int) -> None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
        level = "error" if msg.severity <= mav.MAV_SEVERITY_ERROR else "info"
        self._event(level, f"autopilot: {text.rstrip(chr(0))}")

    # ------------------------------------------------------------- the loop
    def _check_link(self, now: int) -> None:
        if self._last_hb_rx is None:
            return
        alive = now - self._last_hb_rx <= self.config.heartbeat_timeout_s * NS_PER_S
        was = self.state.connected
        self.state.connected = alive
        if was and not alive and self.phase not in (Phase.DONE, Phase.CONNECTING):
            self.stats.link_losses += 1
            self._lost_from = self.phase
            self._set_phase(Phase.LINK_LOST)
            self._event("warning", "autopilot heartbeat lost: holding last position")
        elif alive and not was:
            if self.phase == Phase.CONNECTING:
                self._set_phase(Phase.PREFLIGHT)
            elif self.phase == Phase.LINK_LOST:
                self._resume_after_loss()

    def _resume_after_loss(self) -> None:
        assert self.flavor is not None and self._lost_from is not None
        back, self._lost_from = self._lost_from, None
        self._rates_sent = False
        st = self.state
        if back in (Phase.TAKEOFF, Phase.READY) and st.mode != self.flavor.control_mode:
            if (self.config.retake_after_failsafe and st.mode in self.flavor.failsafe_modes
                    and st.armed and not st.landed):
                self._event("warning", f"link back in failsafe {st.mode}: taking control back")
                self._cmd, self._warmup_since, self._started = None, None, True
                self._set_phase(Phase.PREFLIGHT)
                return
            self._event("warning", f"link back; the mode changed to {st.mode} meanwhile:"
                                   " not taking control back")
            self._set_phase(Phase.PILOT)
            return
        self._event("info", f"autopilot heartbeat back: resuming {back}")
        self._cmd = None
        self._warmup_since = None
        self._set_phase(back)

    def _heartbeat(self, now: int) -> None:
        period = self.config.heartbeat_period_s * NS_PER_S
        if self._last_hb_tx is None or now - self._last_hb_tx >= period:
            self._last_hb_tx = now
            self._send(self.mav.heartbeat_encode(
                mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0,
                mav.MAV_STATE_ACTIVE))

    def _run(self, now: int) -> None:
        st = self.state
        st.landed = self._is_landed()
        st.in_control = self.phase in (Phase.TAKEOFF, Phase.READY)
        if self.phase in (Phase.CONNECTING, Phase.DONE):
            return
        if self.phase == Phase.LINK_LOST:
            # hold where we last told it to be; a takeoff the autopilot flies runs on its own
            streamed_takeoff = (self._lost_from == Phase.TAKEOFF and self.flavor is not None
                                and self.flavor.streams_takeoff)
            if self._lost_from == Phase.READY or streamed_takeoff:
                self._hold_p = self._last_target_p.copy()
                self._stream_hold(now)
            return
        if not self._rates_sent:
            self._request_rates()
        if self.phase == Phase.PREFLIGHT:
            if self._started:
                self._preflight(now)
        elif self.phase in (Phase.TAKEOFF, Phase.READY):
            if self._control_mode_seen and st.mode != self.flavor_control_mode:
                self._event("warning", f"pilot took over (mode {st.mode}): we stop commanding")
                self._set_phase(Phase.PILOT)
                return
            if not st.armed:
                self._event("warning", "the vehicle disarmed in flight: we stop commanding")
                self._set_phase(Phase.PILOT)
                return
            if self.phase == Phase.TAKEOFF:
                self._takeoff(now)
            elif self._agent_stalled(now):
                self._stream_hold(now)
        elif self.phase == Phase.LANDING:
            self._landing(now)
        elif self.phase == Phase.PILOT:
            if st.mode == self.flavor_control_mode and st.armed and not st.landed:
                self._event("info", f"control handed back ({st.mode}): holding here")
                self._hold_p = st.position.copy()
                self._hold_yaw = st.yaw_deg
                self._set_phase(Phase.LANDING if self._finish_requested else Phase.READY)

    @property
    def flavor_control_mode(self) -> str:
        """The mode we fly in (OFFBOARD or GUIDED; empty before detection)."""
        return self.flavor.control_mode if self.flavor is not None else ""

    def _is_landed(self) -> bool:
        if self._landed_state == mav.MAV_LANDED_STATE_ON_GROUND:
            return True
        if self._landed_state in (mav.MAV_LANDED_STATE_IN_AIR, mav.MAV_LANDED_STATE_TAKEOFF,
                                  mav.MAV_LANDED_STATE_LANDING):
            return False
        return bool(self.state.position[2] - self._ground_z < 0.1)

    def _preflight(self, now: int) -> None:
        assert self.flavor is not None
        st = self.state
        airborne = st.armed and not st.landed
        if self.flavor.name == "px4":
            if self._warmup_since is None:
                self._warmup_since = now
                if not airborne:
                    self._ground_z = float(st.position[2])
                self._hold_p = st.position.copy()
                self._hold_yaw = st.yaw_deg
            self._stream_hold(now)
            settled = self._sync_params(now)
            if not settled or now - self._warmup_since < self.config.offboard_warmup_s * NS_PER_S:
                return
            if st.mode != "OFFBOARD":
                self._ensure_mode("OFFBOARD", now)
            elif not st.armed:
                self._ensure(mav.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), now)
            else:
                self._cmd = None
                if airborne:
                    self._set_phase(Phase.READY)
                else:
                    self._climb_since = now
                    self._set_phase(Phase.TAKEOFF)
            return
        if not self._sync_params(now):
            return
        if st.mode != "GUIDED":
            if not airborne:
                self._ground_z = float(st.position[2])
            self._ensure_mode("GUIDED", now)
        elif not st.armed:
            self._ensure(mav.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), now)
        elif airborne:
            self._cmd = None
            self._hold_p, self._hold_yaw = st.position.copy(), st.yaw_deg
            self._set_phase(Phase.READY)
        else:
            alt = self._ground_z + self.config.takeoff_altitude - self.frame.home_enu[2]
            cmd = self._ensure(mav.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, 0, 0, alt), now)
            if cmd.result == mav.MAV_RESULT_ACCEPTED:
                self._cmd = None
                self._set_phase(Phase.TAKEOFF)

    def _takeoff(self, now: int) -> None:
        cfg = self.config
        target_z = self._ground_z + cfg.takeoff_altitude
        if self.flavor is not None and self.flavor.name == "px4":
            t = (now - (self._climb_since or now)) / NS_PER_S
            z = min(self._ground_z + cfg.climb_rate * t, target_z)
            vz = cfg.climb_rate if z < target_z else 0.0
            p = np.array([self._hold_p[0], self._hold_p[1], z])
            if self._due(now):
                self._send_target(p, np.array([0.0, 0.0, vz]), self._hold_yaw)
        if self.state.position[2] >= target_z - cfg.takeoff_tolerance:
            self._hold_p = np.array([self._hold_p[0], self._hold_p[1], target_z])
            self._set_phase(Phase.LANDING if self._finish_requested else Phase.READY)

    def _landing(self, now: int) -> None:
        assert self.flavor is not None
        st = self.state
        mode = self.flavor.land_mode if self.config.end_action == "land" else self.flavor.rtl_mode
        if not st.armed and st.landed:
            self._cmd = None
            self._event("info", "landed and disarmed")
            self._set_phase(Phase.DONE)
            return
        if st.landed:
            self._landed_since = self._landed_since or now
            if now - self._landed_since >= 1.0 * NS_PER_S:
                self._ensure(mav.MAV_CMD_COMPONENT_ARM_DISARM, (0.0,), now)
            return
        self._landed_since = None
        if st.mode in (self.flavor.land_mode, self.flavor.rtl_mode):
            self._land_mode_seen = True
        elif self._land_mode_seen:  # someone else changed the mode while we landed
            self._event("warning", f"pilot took over the landing (mode {st.mode})")
            self._set_phase(Phase.PILOT)
        else:
            self._ensure_mode(mode, now)

    # --------------------------------------------------------------- sending
    def _agent_stalled(self, now: int) -> bool:
        """No setpoint from the caller for two periods: we keep the stream alive."""
        return (self._last_user_sp is None
                or now - self._last_user_sp > 2 * self.config.setpoint_period_s * NS_PER_S)

    def _due(self, now: int) -> bool:
        return (self._last_sp_tx is None
                or now - self._last_sp_tx >= self.config.setpoint_period_s * NS_PER_S * 0.999)

    def _stream_hold(self, now: int) -> None:
        """Keep the autopilot's setpoint stream alive: hold the last commanded position."""
        if self._due(now):
            self._send_target(self._hold_p, np.zeros(3), self._hold_yaw)

    def _send_target(self, p_enu: np.ndarray, v_enu: np.ndarray, yaw_deg: float) -> None:
        assert self.state.system_id is not None
        now = self.clock.now_ns()
        p = self.frame.to_ned(p_enu)
        v = enu_to_ned_vector(v_enu)
        self._last_sp_tx = now
        self._last_target_p = np.array(p_enu, float)
        self.stats.setpoints_sent += 1
        self._send(self.mav.set_position_target_local_ned_encode(
            (now // 1_000_000) & 0xFFFFFFFF, self.state.system_id, self._target_component,
            mav.MAV_FRAME_LOCAL_NED, TYPE_MASK_POS_VEL_YAW,
            float(p[0]), float(p[1]), float(p[2]), float(v[0]), float(v[1]), float(v[2]),
            0.0, 0.0, 0.0, enu_yaw_to_ned_rad(yaw_deg), 0.0))

    def _send(self, msg: Any) -> None:
        self.mav.send(msg)
        self.stats.tx_messages += 1
        if self.on_message is not None:
            self.on_message("tx", msg)

    def _command(self, command: int, params: tuple[float, ...]) -> None:
        assert self.state.system_id is not None
        p = (tuple(float(x) for x in params) + (0.0,) * 7)[:7]
        self.stats.commands_sent += 1
        self._send(self.mav.command_long_encode(
            self.state.system_id, self._target_component, command, 0, *p))

    def _ensure(self, command: int, params: tuple[float, ...], now: int) -> _Command:
        """Send a command once, re-send it every ``command_retry_s`` until the vehicle state
        shows its effect; after ``command_tries`` sends give up with an error."""
        cmd = self._cmd
        same = cmd is not None and cmd.command == command and cmd.params == params
        if same and cmd is not None:
            if now - cmd.sent_ns < self.config.command_retry_s * NS_PER_S:
                return cmd
            if cmd.tries >= self.config.command_tries:
                name = mav.enums["MAV_CMD"][command].name
                self.state.error = f"{name} failed after {cmd.tries} tries"
                self._event("error", self.state.error + ": stopping the start sequence")
                self._started = False
                self._cmd = None
                return cmd
            cmd.tries += 1
            cmd.sent_ns = now
            cmd.result = None
        else:
            cmd = self._cmd = _Command(command, params, now)
        self._command(command, params)
        return cmd

    def _ensure_mode(self, mode: str, now: int) -> None:
        assert self.flavor is not None
        self._ensure(mav.MAV_CMD_DO_SET_MODE, self.flavor.set_mode_params(mode), now)

    def _request_rates(self) -> None:
        interval_us = 1e6 / self.config.telemetry_hz
        for msg_id, us in ((mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, interval_us),
                           (mav.MAVLINK_MSG_ID_ATTITUDE, interval_us),
                           (mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 2e5)):
            self._command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, us))
        self._rates_sent = True

    def _set_phase(self, phase: Phase) -> None:
        if phase != self.state.phase:
            self.state.phase = phase
            self.state.in_control = phase in (Phase.TAKEOFF, Phase.READY)

    def _event(self, level: Literal["info", "warning", "error"], text: str) -> None:
        ev = LinkEvent(self.clock.now_ns(), level, text)
        self.events.append(ev)
        if self.on_event is not None:
            self.on_event(ev)

