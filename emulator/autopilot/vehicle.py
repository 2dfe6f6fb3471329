"""One emulated multicopter autopilot (PX4 or ArduCopter flavour) behind a MAVLink byte API.

Feed client bytes with :meth:`Vehicle.receive`, advance with :meth:`Vehicle.step` (after
advancing the clock), drain replies and telemetry with :meth:`Vehicle.outgoing`. All
timeouts (offboard loss, GUID_TIMEOUT, failsafe delays, auto-disarm) read the clock given
at construction, so lockstep and ``--speedup`` runs never fire them falsely.

Frames: the vehicle's LOCAL_NED origin is its home; ``truth`` reports the world ENU frame
(world = home_enu + (y_ned, x_ned, -z_ned)), yaw in ENU degrees (0 = east, CCW).
"""

from __future__ import annotations

import math
import random
import struct
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from emulator.autopilot import commands, protocols
from emulator.autopilot.config import VehicleConfig
from emulator.autopilot.counters import Counters
from emulator.autopilot.flavors import ModeSpec, rules_for
from emulator.autopilot.geo import enu_to_geodetic
from emulator.autopilot.kinematics import Demand, Limits, State, Wind, integrate, substeps, wrap_pi
from emulator.autopilot.mav import (
    SIGNING_EPOCH_UNIX_S,
    FrameSink,
    field_packer,
    mavlink,
    new_mavlink,
    pack_unsigned,
    signing_secret,
)
from emulator.autopilot.params import ParamStore
from emulator.autopilot.setpoints import Target
from emulator.autopilot.telemetry import StreamScheduler, TelemetryBuilder
from emulator.clock import NS_PER_S

M = mavlink
CRASH_IMPACT_M_S = 3.0
"""Vertical speed (m/s) at ground contact above which a falling vehicle is wrecked."""
ARMED_GROUND_CURRENT_A = 4.0
IDLE_CURRENT_A = 0.4

LANDED = M.MAV_LANDED_STATE_ON_GROUND
MAX_EVENTS = 1000
BRAKED_M_S = 0.1
"""Speed (m/s) below which a braking vehicle takes its position as the hold point."""


@dataclass(frozen=True)
class Truth:
    """True state in the world frame: ENU metres, m/s, yaw in ENU degrees."""

    t_ns: int
    position_enu: np.ndarray
    velocity_enu: np.ndarray
    yaw_deg: float
    armed: bool
    mode: str
    landed: bool
    crashed: bool
    battery: float


@dataclass(frozen=True)
class VehicleEvent:
    """Something worth logging: mode changes, failsafes, crashes, refusals."""

    t_ns: int
    system_id: int
    kind: str
    text: str


class Vehicle:
    """An emulated autopilot; see the module docstring for the byte API and frames."""

    def __init__(self, config: VehicleConfig, clock) -> None:
        self.config = config
        self.clock = clock
        self.rules = rules_for(config.flavor)
        self.params = ParamStore(self.rules.params, self.rules.bytewise_params)
        self.params.set(self.rules.sysid_param, config.system_id)
        for name, value in config.params.items():
            if name not in self.params or not self.params.set(name, float(value)):
                raise ValueError(f"vehicle {config.system_id}: bad parameter override "
                                 f"{name}={value!r}")
        self.counters = Counters()
        self.rc_connected = config.rc_connected if config.rc_connected is not None \
            else self.rules.rc_connected_default
        self._sink = FrameSink()
        self._mav = new_mavlink(self._sink, config.system_id, config.component_id)
        self._parsers: dict[int, M.MAVLink] = {}
        self._epoch_unix_s = config.epoch_unix_s if config.epoch_unix_s is not None \
            else time.time()
        self._secret = signing_secret(config.signing_key) if config.signing_key else None
        if self._secret:
            self._mav.signing.secret_key = self._secret
            self._mav.signing.sign_outgoing = True
            self._mav.signing.link_id = 0
            self._mav.signing.timestamp = self._signing_ts()
        self.state = State(yaw=wrap_pi(math.radians(90.0 - config.home_yaw_deg)))
        e, n, u = config.wind_enu
        self.wind = Wind((n, e, -u), config.wind_gust_std, config.seed)
        self._rng = random.Random(config.seed + 7919)
        self.home_geodetic = enu_to_geodetic(config.geodetic_origin, *config.home_enu)
        self.battery = self.rules.make_battery(self.params)
        self.battery.remaining = config.battery_initial
        self.battery_level = 0
        self.mode: ModeSpec = self.rules.by_name[self.rules.initial_mode]
        self.armed = False
        self.crashed = False
        self.landed = True
        self.took_off = False
        self.failsafe_active = False
        self._armed_since_ns: int | None = None
        self._landed_since_ns: int | None = self.clock.now_ns()
        self.hold_pos = [0.0, 0.0, 0.0]
        self.braking = False
        self.hold_yaw = self.state.yaw
        self.land_xy = (0.0, 0.0)
        self.takeoff_alt = 0.0
        self.rtl_phase = "climb"
        self.cruise_override: float | None = None
        self.target: Target | None = None
        self._sp_first_ns: int | None = None
        self._sp_last_ns: int | None = None
        self._pending_failsafe: tuple[int, str] | None = None
        self._collision: Callable[[np.ndarray], bool] | None = None
        self._events: deque[VehicleEvent] = deque(maxlen=MAX_EVENTS)
        self.last_gcs_heartbeat_ns: int | None = None
        self.gcs_lost = False
        self.reported_pos = list(self.state.pos)
        self.reported_vel = [0.0, 0.0, 0.0]
        self.telemetry = TelemetryBuilder(self)
        self._limits_key: tuple | None = None
        self._limits: Limits | None = None
        rates = {getattr(M, f"MAVLINK_MSG_ID_{name}"): hz
                 for name, hz in self.rules.default_rates_hz.items()}
        rates[M.MAVLINK_MSG_ID_HEARTBEAT] = 1.0
        self.streams = StreamScheduler(rates)

    # ------------------------------------------------------------------ public API --
    def receive(self, data: bytes, link: int = 0) -> None:
        """Feed raw MAVLink bytes from a client (any chunking). ``link`` separates clients
        (one parser each). Bad input is dropped and counted; this never raises."""
        self.counters.rx_bytes += len(data)
        parser = self._parsers.get(link)
        if parser is None:
            parser = self._parsers[link] = self._new_parser()
        try:
            msgs = parser.parse_buffer(data) or ()
        except Exception:  # noqa: BLE001 - robust parsing should not raise; never let it out
            self.counters.malformed += 1
            return
        for m in msgs:
            try:
                self._dispatch(m)
            except Exception as err:  # noqa: BLE001 - one bad message must not stop the loop
                self.counters.handler_errors += 1
                self.event("error", f"handling {m.get_type()}: {err!r}")

    def step(self, dt_s: float) -> None:
        """Advance kinematics, timers, failsafes and telemetry by ``dt_s`` seconds.

        Call after the clock has been advanced to the end of the step."""
        if not (dt_s >= 0.0 and math.isfinite(dt_s)):
            raise ValueError(f"dt_s must be finite and >= 0, not {dt_s}")
        now = self.clock.now_ns()
        if dt_s > 0.0:
            self._fly(dt_s, now)
            self._battery_step(dt_s)
        self._timers(now)
        self._report(now)
        for mid in self.streams.due(now):
            build = self.telemetry.builders.get(mid)
            fields = build() if build else None
            if fields is not None:
                self.send_fields(*fields)

    def outgoing(self) -> bytes:
        """Drain the MAVLink bytes queued for the client(s)."""
        return b"".join(self._sink.drain())

    def outgoing_frames(self) -> list[bytes]:
        """Drain queued bytes as whole frames (for datagram links)."""
        return self._sink.drain()

    @property
    def truth(self) -> Truth:
        s, h = self.state, self.config.home_enu
        return Truth(
            t_ns=self.clock.now_ns(),
            position_enu=np.array([h[0] + s.pos[1], h[1] + s.pos[0], h[2] - s.pos[2]]),
            velocity_enu=np.array([s.vel[1], s.vel[0], -s.vel[2]]),
            yaw_deg=(90.0 - math.degrees(s.yaw) + 180.0) % 360.0 - 180.0,
            armed=self.armed, mode=self.mode.name, landed=self.landed, crashed=self.crashed,
            battery=self.battery.remaining)

    def set_collision_check(self, fn: Callable[[np.ndarray], bool] | None) -> None:
        """``fn(position_enu) -> True`` means the airborne vehicle hit something: crash."""
        self._collision = fn

    def pop_events(self) -> list[VehicleEvent]:
        """Drain the events (mode changes, failsafes, crashes) since the last call; the
        newest MAX_EVENTS are kept if nobody drains them."""
        out = list(self._events)
        self._events.clear()
        return out

    def forget_link(self, link: int) -> None:
        """Drop the parser of a client that went away (TCP disconnect)."""
        self._parsers.pop(link, None)

    def status_line(self) -> str:
        c, t = self.counters, self.truth
        return (f"sys{self.config.system_id} {self.mode.name:<12} "
                f"{'ARMED' if self.armed else 'disarmed'}{' CRASHED' if self.crashed else ''} "
                f"alt={t.position_enu[2] - self.config.home_enu[2]:6.1f}m "
                f"bat={self.battery.remaining * 100:5.1f}% rx={c.rx_messages} "
                f"tx={c.tx_messages} dropped={c.dropped} junk_bytes={c.junk_bytes} "
                f"ignored_sp={c.setpoints_ignored}")

    # ------------------------------------------------------------- used by handlers --
    def send(self, msg: M.MAVLink_message) -> None:
        """Queue one message (signed when a key is set)."""
        mav = self._mav
        try:
            if self._secret:
                mav.send(msg)
                frame = self._sink.frames[-1]
            else:
                frame = pack_unsigned(msg, mav.seq, mav.srcSystem, mav.srcComponent)
                mav.seq = (mav.seq + 1) & 0xFF
                self._sink.frames.append(frame)
        except (struct.error, ValueError, TypeError) as err:  # a field out of its wire range
            self.counters.tx_errors += 1
            self.event("error", f"cannot pack {msg.get_type()}: {err}")
            return
        self.counters.tx_messages += 1
        self.counters.tx_bytes += len(frame)

    def send_fields(self, cls: type, values: tuple) -> None:
        """Queue a message given as class and field values (the telemetry fast path)."""
        if self._secret:
            self.send(cls(*values))
            return
        mav = self._mav
        try:
            frame = field_packer(cls).frame(values, mav.seq, mav.srcSystem, mav.srcComponent)
        except (struct.error, ValueError, TypeError) as err:
            self.counters.tx_errors += 1
            self.event("error", f"cannot pack {cls.__name__}: {err}")
            return
        mav.seq = (mav.seq + 1) & 0xFF
        self._sink.frames.append(frame)
        self.counters.tx_messages += 1
        self.counters.tx_bytes += len(frame)

    def statustext(self, severity: int, text: str) -> None:
        self.send(M.MAVLink_statustext_message(severity, text[:50].encode()))

    def event(self, kind: str, text: str) -> None:
        self._events.append(VehicleEvent(self.clock.now_ns(), self.config.system_id, kind, text))

    def boot_ms(self) -> int:
        return (self.clock.now_ns() // 1_000_000) & 0xFFFFFFFF

    def time_usec(self) -> int:
        return self.clock.now_ns() // 1000

    def unix_usec(self) -> int:
        return int(self._epoch_unix_s * 1e6) + self.clock.now_ns() // 1000

    def armed_since_unix_usec(self) -> int:
        if self._armed_since_ns is None:
            return 0
        return int(self._epoch_unix_s * 1e6) + self._armed_since_ns // 1000

    def local_to_geodetic(self, pos_ned: list[float]) -> tuple[float, float, float]:
        h = self.config.home_enu
        return enu_to_geodetic(self.config.geodetic_origin, h[0] + pos_ned[1],
                               h[1] + pos_ned[0], h[2] - pos_ned[2])

    def system_status(self) -> int:
        if self.crashed:
            return M.MAV_STATE_EMERGENCY
        if self.failsafe_active:
            return M.MAV_STATE_CRITICAL
        return M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY

    def landed_state(self) -> int:
        b = self.mode.behaviour
        if self.landed:
            return LANDED
        if not self.armed:
            return M.MAV_LANDED_STATE_IN_AIR
        if self.taking_off:
            return M.MAV_LANDED_STATE_TAKEOFF
        if b == "land" or (b == "rtl" and self.rtl_phase == "land"):
            return M.MAV_LANDED_STATE_LANDING
        return M.MAV_LANDED_STATE_IN_AIR

    def arm_refusal(self) -> str | None:
        """Why arming would be refused now (pre-arm checks), or None."""
        return commands.arm_refusal(self)

    def target_echo(self) -> tuple | None:
        if self.target is None or self.mode.behaviour not in ("offboard", "guided"):
            return None
        return self.target.echo()

    def offboard_signal_ok(self, now: int) -> bool:
        """Setpoints fresh (PX4: within COM_OF_LOSS_T) and streaming long enough."""
        if self._sp_last_ns is None or self._sp_first_ns is None:
            return False
        fresh = now - self._sp_last_ns <= self.rules.setpoint_loss_s(self.params) * NS_PER_S
        long_enough = now - self._sp_first_ns >= self.config.offboard_min_stream_s * NS_PER_S
        return fresh and long_enough

    def setpoint_received(self, now: int) -> None:
        """Track the setpoint stream (for OFFBOARD entry and loss detection)."""
        gap = self.rules.setpoint_loss_s(self.params) * NS_PER_S
        if self._sp_last_ns is None or now - self._sp_last_ns > gap:
            self._sp_first_ns = now
        self._sp_last_ns = now

    def set_mode(self, spec: ModeSpec, cause: str) -> None:
        """Enter a mode (already validated) and set up its behaviour."""
        old = self.mode
        self.mode = spec
        if cause != "failsafe":
            self._pending_failsafe = None
            self.failsafe_active = False
        b = spec.behaviour
        s = self.state
        self.hold_here()
        if b == "guided" and old.behaviour != "guided":
            self.target = None
            self.takeoff_alt = 0.0
        if b == "land":
            self.land_xy = (s.pos[0], s.pos[1])
        if b == "takeoff" and self.takeoff_alt <= 0.0:
            self.takeoff_alt = self.rules.default_takeoff_alt(self.params)
        if b == "rtl":
            self.rtl_phase = "climb"
        if old.name != spec.name:
            self.event("mode", f"{old.name} -> {spec.name} ({cause})")

    def arm(self) -> None:
        self.armed = True
        self.took_off = False
        now = self.clock.now_ns()
        self._armed_since_ns = now
        self._landed_since_ns = now
        self.hold_at(self.state.pos, self.state.yaw)
        if self.mode.behaviour == "takeoff" and self.takeoff_alt <= 0.0:
            self.takeoff_alt = self.rules.default_takeoff_alt(self.params)
        self.event("arm", "armed")

    def disarm(self, cause: str) -> None:
        if self.armed:
            self.event("disarm", f"disarmed ({cause})")
        self.armed = False
        self.takeoff_alt = 0.0

    def crash(self, why: str) -> None:
        if self.crashed:
            return
        self.crashed = True
        self.disarm("crash")
        self.state.vel = [0.0, 0.0, 0.0]
        self.state.acc = [0.0, 0.0, 0.0]
        self.statustext(M.MAV_SEVERITY_EMERGENCY, f"Crash detected: {why}")
        self.event("crash", why)

    @property
    def taking_off(self) -> bool:
        b = self.mode.behaviour
        return b == "takeoff" or (b == "guided" and self.takeoff_alt > 0.0)

    def limits(self) -> Limits:
        """Motion limits of the current mode from the current parameters (cached)."""
        key = (self.params.version, self.mode.behaviour, self.taking_off, self.cruise_override)
        if self._limits_key == key:
            return self._limits
        lim = self.rules.limits(self.params, self.mode.behaviour)
        if self.taking_off:
            lim.vz_up = min(lim.vz_up, self.rules.takeoff_speed(self.params))
        if self.cruise_override and self.mode.behaviour in ("hold", "rtl"):
            lim.vxy = min(lim.vxy, self.cruise_override)
        self._limits_key, self._limits = key, lim
        return lim

    # ---------------------------------------------------------------------- inside --
    def _signing_ts(self) -> int:
        unix = self._epoch_unix_s + self.clock.now_ns() / NS_PER_S
        return int((unix - SIGNING_EPOCH_UNIX_S) * 100_000)

    def _new_parser(self) -> M.MAVLink:
        p = new_mavlink(None, self.config.system_id, self.config.component_id)
        if self._secret:
            p.signing.secret_key = self._secret
            p.signing.timestamp = self._signing_ts()
            p.signing.allow_unsigned_callback = (
                lambda _mav, msg_id: msg_id == M.MAVLINK_MSG_ID_RADIO_STATUS)
        return p

    def _dispatch(self, m: M.MAVLink_message) -> None:
        c = self.counters
        mid = m.get_msgId()
        if mid == M.MAVLINK_MSG_ID_BAD_DATA:
            reason = str(getattr(m, "reason", ""))
            if reason.startswith("Bad prefix"):
                c.junk_bytes += len(m.get_msgbuf())
            elif "CRC" in reason:
                c.bad_crc += 1
            elif "signature" in reason:
                buf = m.get_msgbuf()
                signed = len(buf) > 2 and buf[0] == 0xFD and buf[2] & 0x01
                if signed:
                    c.bad_signature += 1
                else:
                    c.unsigned_rejected += 1
            else:
                c.malformed += 1
            return
        if mid == M.MAVLINK_MSG_ID_UNKNOWN:
            c.unknown_message += 1
            return
        c.rx_messages += 1
        ts = getattr(m, "target_system", None)
        if ts is not None and ts not in (0, self.config.system_id):
            c.wrong_target += 1
            return
        tc = getattr(m, "target_component", None)
        if tc is not None and tc not in (0, self.config.component_id):
            c.wrong_target += 1
            return
        handler = _HANDLERS.get(mid)
        if handler is None:
            c.unsupported_message += 1
            return
        handler(self, m)

    def _demand(self, now: int) -> Demand:
        """What the current mode asks of the airframe (may advance mode phases)."""
        s, b = self.state, self.mode.behaviour
        if self.taking_off:
            if abs(s.pos[2] + self.takeoff_alt) < 0.1:
                self._takeoff_done()
                return self._demand(now)
            return Demand(pos=[self.hold_pos[0], self.hold_pos[1], -self.takeoff_alt],
                          yaw=self.hold_yaw)
        if b == "land" or (b == "rtl" and self.rtl_phase == "land"):
            return Demand(pos=[self.land_xy[0], self.land_xy[1], None],
                          vel=[None, None, self.rules.land_speed(self.params)],
                          yaw=self.hold_yaw)
        if b == "rtl":
            return self._rtl_demand()
        if b == "offboard" and self.target is not None:
            return self.target.demand()
        if b == "guided" and self.target is not None:
            return self.target.demand()
        if self.braking:
            if math.hypot(*s.vel) > BRAKED_M_S:
                return Demand(vel=[0.0, 0.0, 0.0], yaw=self.hold_yaw)
            self.braking = False
            self.hold_pos = list(s.pos)
        return Demand(pos=list(self.hold_pos), yaw=self.hold_yaw)

    def hold_here(self) -> None:
        """Hold where the vehicle comes to rest: brake first, then hold that point."""
        self.hold_pos = list(self.state.pos)
        self.hold_yaw = self.state.yaw
        self.braking = not self.landed

    def hold_at(self, pos_ned: list[float], yaw: float | None = None) -> None:
        """Hold (fly to) a given LOCAL_NED point."""
        self.hold_pos = list(pos_ned)
        if yaw is not None:
            self.hold_yaw = yaw
        self.braking = False

    def _takeoff_done(self) -> None:
        hold = [self.hold_pos[0], self.hold_pos[1], -self.takeoff_alt]
        self.takeoff_alt = 0.0
        if self.mode.behaviour == "takeoff":
            self.set_mode(self.rules.mode_for("hold"), "takeoff complete")
        self.hold_at(hold)
        self.event("takeoff", f"takeoff complete at {-hold[2]:.1f} m")

    def _rtl_demand(self) -> Demand:
        s = self.state
        alt = max(self.rules.rtl_altitude(self.params), -s.pos[2])
        if self.rtl_phase == "climb":
            if -s.pos[2] >= alt - 0.2 or self.landed:
                self.rtl_phase = "return" if not self.landed else "land"
                self.land_xy = (0.0, 0.0) if not self.landed else (s.pos[0], s.pos[1])
            return Demand(pos=[self.hold_pos[0], self.hold_pos[1], -alt], yaw=self.hold_yaw)
        if math.hypot(s.pos[0], s.pos[1]) < 0.5:
            self.rtl_phase = "land"
            self.land_xy = (0.0, 0.0)
        return Demand(pos=[0.0, 0.0, s.pos[2]])

    def _fly(self, dt: float, now: int) -> None:
        s = self.state
        if not self.armed and self.landed:
            s.vel = [0.0, 0.0, 0.0]
            s.acc = [0.0, 0.0, 0.0]
            s.yaw_rate = 0.0
            return
        d = self._demand(now)
        lim = self.limits()
        n, h = substeps(dt)
        for _ in range(n):
            integrate(s, d, lim, h, self.wind, flying=self.armed)
            if s.pos[2] >= 0.0:
                impact = s.vel[2]
                s.pos[2] = 0.0
                s.vel = [0.0, 0.0, 0.0]
                if not self.armed and impact > CRASH_IMPACT_M_S:
                    self.crash(f"ground impact at {impact:.1f} m/s")
                    break
        was = self.landed
        self.landed = s.pos[2] >= -0.01 and s.vel[2] >= -0.05
        if -s.pos[2] > 0.3:
            self.took_off = True
        if self.landed and not was:
            self.event("landed", "touchdown")
        if not self.landed and self._collision is not None and not self.crashed:
            p = self.truth.position_enu
            try:
                hit = bool(self._collision(p))
            except Exception as err:  # noqa: BLE001 - the world's bug must not stop the loop
                self.counters.handler_errors += 1
                self.event("error", f"collision check failed: {err!r}")
                hit = False
            if hit:
                self.crash("collision with obstacle at "
                           f"({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f})")

    def _battery_step(self, dt: float) -> None:
        if not self.armed:
            cur = IDLE_CURRENT_A
        elif self.landed:
            cur = ARMED_GROUND_CURRENT_A
        else:
            v = self.state.vel
            cur = self.config.hover_current_a * (1.0 + 0.02 * (v[0] ** 2 + v[1] ** 2))
        self.battery.capacity_mah = self.params[self.rules.battery_capacity_param]
        self.battery.step(dt, cur)

    def _timers(self, now: int) -> None:
        p, b = self.params, self.mode.behaviour
        # PX4 offboard loss -> hold, then the COM_OBL_RC_ACT action after COM_FAIL_ACT_T
        if b == "offboard":
            loss_ns = self.rules.setpoint_loss_s(p) * NS_PER_S
            if self._sp_last_ns is None or now - self._sp_last_ns > loss_ns:
                self.counters.offboard_losses += 1
                self.failsafe_active = True
                self.set_mode(self.rules.mode_for("hold"), "failsafe")
                self.statustext(M.MAV_SEVERITY_WARNING, "Failsafe activated: no offboard")
                self.event("failsafe", "offboard control signal lost: holding")
                act = self.rules.offboard_loss_action(p)
                if act != "hold":
                    self._pending_failsafe = (now + int(p["COM_FAIL_ACT_T"] * NS_PER_S), act)
        # ArduCopter GUID_TIMEOUT: velocity/acceleration targets expire, the vehicle stops
        if b == "guided" and self.target is not None and self.target.is_rate_target:
            if now - self.target.t_ns > self.rules.guided_timeout_s(p) * NS_PER_S:
                self.counters.guided_timeouts += 1
                self.target = None
                self.hold_here()
                self.event("guided_timeout", "velocity target timed out: stopping")
        if self._pending_failsafe is not None and now >= self._pending_failsafe[0]:
            act = self._pending_failsafe[1]
            self._pending_failsafe = None
            commands.run_failsafe_action(self, act, "offboard loss")
        self._battery_failsafe()
        self._gcs_failsafe(now)
        # auto-disarm on the ground
        if self.armed and self.landed:
            if self._landed_since_ns is None:
                self._landed_since_ns = now
            limit = self.rules.auto_disarm_s(p, b, self.took_off)
            if limit > 0 and now - self._landed_since_ns >= limit * NS_PER_S:
                self.disarm("auto-disarm after landing" if self.took_off
                            else "auto-disarm: no takeoff")
        elif not self.landed:
            self._landed_since_ns = None

    def _gcs_failsafe(self, now: int) -> None:
        """NAV_DLL_ACT / FS_GCS_ENABLE: only once a GCS has been heard, only in the air."""
        last = self.last_gcs_heartbeat_ns
        if last is None or self.gcs_lost or not self.armed or self.landed:
            return
        timeout, act = self.rules.gcs_loss_rule(self.params)
        if act is not None and now - last > timeout * NS_PER_S:
            self.gcs_lost = True
            commands.run_failsafe_action(self, act, "GCS link lost")

    def gcs_heartbeat(self) -> None:
        """A ground-station heartbeat arrived (link regained if it was lost)."""
        if self.gcs_lost:
            self.event("link", "GCS link regained")
        self.gcs_lost = False
        self.last_gcs_heartbeat_ns = self.clock.now_ns()

    def _battery_failsafe(self) -> None:
        level = self.rules.battery_level(self.battery, self.params)
        if level <= self.battery_level:
            return
        self.battery_level = level
        names = ("ok", "low", "critical", "emergency")
        self.statustext(M.MAV_SEVERITY_CRITICAL if level >= 2 else M.MAV_SEVERITY_WARNING,
                        f"Battery {names[level]}: {self.battery.remaining * 100:.0f}% remaining")
        self.event("battery", f"battery {names[level]}")
        if self.armed and not self.landed:
            act = self.rules.battery_action(self.params, level)
            if act:
                commands.run_failsafe_action(self, act, f"battery {names[level]}")

    def _report(self, now: int) -> None:
        s, cfg = self.state, self.config
        if self._secret:
            self._mav.signing.timestamp = max(self._mav.signing.timestamp, self._signing_ts())
        if cfg.position_noise_std > 0.0 or cfg.velocity_noise_std > 0.0:
            g = self._rng.gauss
            self.reported_pos = [x + g(0.0, cfg.position_noise_std) for x in s.pos]
            self.reported_vel = [x + g(0.0, cfg.velocity_noise_std) for x in s.vel]
        else:
            self.reported_pos = s.pos
            self.reported_vel = s.vel


_HANDLERS: dict[int, Callable[[Vehicle, M.MAVLink_message], None]] = {
    **commands.HANDLERS,
    **protocols.HANDLERS,
}
