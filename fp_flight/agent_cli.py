"""``fp-flight fly``: the onboard agent alone, as deployed on a companion computer.

Connects to one autopilot (PX4 or ArduPilot, detected from its heartbeat), reads scans
from a scan source, explores with the mission's planner, and lands when nothing reachable
is left to explore, when the mission's time limit passes, when the start sequence fails
for good, or on Ctrl-C / SIGTERM. The control loop runs at the mission's setpoint rate on
the wall clock; planning runs on a worker thread beside it.

If a pilot takes the vehicle into another mode, the agent stops commanding and waits: it
flies again when the pilot hands the control mode back (see
:mod:`fp_flight.vehicle.link`), and exits, leaving the pilot in charge, when it was asked
to end meanwhile or the pilot has landed and disarmed. Every exit prints one line on
stderr, ``fp-flight fly: <why>; <what the vehicle was left doing>`` (:class:`FlyEnding`),
also logged as an event.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import time
import traceback
from pathlib import Path
from typing import TYPE_CHECKING

from fp_flight.clock import NS_PER_S, Clock, MonotonicClock
from fp_flight.errors import BadInput
from fp_flight.logging.live import LiveView, parse_hostport
from fp_flight.mission import load_mission
from fp_flight.vehicle import Phase, VehicleState, open_transport

if TYPE_CHECKING:
    from fp_flight.agent import Agent
    from fp_flight.agent_status import AgentStatus

COMMS_PORT_BASE = 7600
"""Drone I listens for its peers on UDP 7600+I unless ``--listen`` says otherwise."""
ALERT_BEFORE_TAKEOVER_S = 3.0
"""An autopilot warning this close (s) before it left our control is named in the exit line
(PX4's "Failsafe: position estimate lost, land" before AUTO.LAND was reported as a pilot)."""
LINK_LOST_GIVE_UP_S = 30.0
"""Once asked to end, how long (s) a lost autopilot link may keep ``fly`` waiting to land."""


def _hostport(text: str, flag: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise BadInput(f"{flag} {text!r}: expected host:port, e.g. 192.168.1.12:7601")
    return (host or "0.0.0.0", int(port))


class LoopTiming:
    """The control loop's pace: the wall-clock gaps (s) between the starts of its ticks.
    A gap over two periods is a late tick (setpoints and the autopilot link waited)."""

    def __init__(self, period: float) -> None:
        self.period = period
        self.gaps: list[float] = []
        self.late = 0
        self._last: float | None = None

    def tick(self, now: float) -> None:
        if self._last is not None:
            gap = now - self._last
            self.gaps.append(gap)
            self.late += gap > 2.0 * self.period
        self._last = now

    def summary(self) -> str:
        """``control loop: N ticks at R Hz, gaps median/p99/max ... ms, K late``."""
        if not self.gaps:
            return "control loop: no ticks"
        g = sorted(self.gaps)
        p99 = g[min(len(g) - 1, int(0.99 * len(g)))]
        return (f"control loop: {len(g) + 1} ticks at {1.0 / self.period:g} Hz, gaps median "
                f"{g[len(g) // 2] * 1e3:.0f} / p99 {p99 * 1e3:.0f} / max {g[-1] * 1e3:.0f} ms, "
                f"{self.late} late (> {2e3 * self.period:.0f} ms)")


def registration_summary(status: AgentStatus) -> str:
    """``registration: N scans, wall ms median/p95/max (KISS-ICP ...), pose age ms ...``:
    how long a registration took (and of that, KISS-ICP's own calls) and how old a sweep was
    (from its start) when its pose was known: what a GPS-denied autopilot's estimator gets."""
    if not status.icp_ms:
        return f"registration: {len(status.registration_ms)} scans, none accepted"

    def stats(values: list[float]) -> str:
        v = sorted(values)
        return (f"median {v[len(v) // 2]:.0f} / p95 {v[min(len(v) - 1, int(0.95 * len(v)))]:.0f}"
                f" / max {v[-1]:.0f}")

    return (f"registration: {len(status.registration_ms)} scans, wall ms "
            f"{stats(status.registration_ms)} (accepted scans' KISS-ICP {stats(status.icp_ms)}, "
            f"its CPU {stats(status.icp_cpu_ms)}), pose age ms {stats(status.scan_age_ms)}")


def vehicle_left(state: VehicleState, ground_z: float, flew: bool) -> str:
    """What the vehicle was left doing, for the exit line: ``landed and disarmed`` after
    our landing, else armed or not, on the ground or how high above the start (world ENU
    z, m), and in which mode (``last seen`` when the autopilot link is lost)."""
    if state.system_id is None:
        return "no autopilot heard; nothing flown"
    if state.phase == Phase.DONE and state.landed and not state.armed:
        return "landed and disarmed" if flew else "never took off; vehicle disarmed on the ground"
    seen = "vehicle left" if state.connected else "vehicle last seen"
    armed = "armed" if state.armed else "disarmed"
    height = float(state.position[2]) - ground_z
    where = "on the ground" if state.landed else f"airborne {height:.1f} m above its start"
    return f"{seen} {armed}, {where}, in {state.mode or 'an unknown mode'}"


class FlyEnding:
    """Why ``fly`` ends and what it leaves the vehicle doing.

    :meth:`tick` runs after every ``agent.step()``: it asks the agent to finish (land) once
    a reason to end comes (a stop signal, everything explored, the time limit, a start
    sequence that failed for good) and says when the loop is over: the link is DONE; or a
    pilot has control and we were asked to end, or the pilot landed and disarmed; or we
    were asked to end and the autopilot link stayed lost ``LINK_LOST_GIVE_UP_S``.
    :meth:`summary` is the exit line after ``fp-flight fly: ``.
    """

    def __init__(self, agent: Agent, clock: Clock, limit_s: float) -> None:
        self.agent = agent
        self.clock = clock
        self.limit_ns = int(limit_s * NS_PER_S)
        self.cause: str | None = None
        """Why we began to end (None: not yet)."""
        self.crash: str | None = None
        """The exception that ended the loop, if one did."""
        self.pilot_mode: str | None = None
        """The mode a pilot (or the autopilot itself) took the vehicle into."""
        self.pilot_alert: tuple[float, str] | None = None
        """(s before, text) of the autopilot's alert just before it left our control."""
        self.flew = False
        self._lost_since: int | None = None

    def tick(self, signal_name: str | None) -> bool:
        """Note the vehicle's state, begin to end when due; True when the loop is over."""
        link = self.agent.link
        st, phase, now = link.state, link.phase, self.clock.now_ns()
        self.flew = self.flew or not st.landed
        if phase == Phase.PILOT:
            if self.pilot_mode is None:
                self.pilot_mode, self.pilot_alert = st.mode, self._recent_alert()
        elif phase in (Phase.TAKEOFF, Phase.READY):
            self.pilot_mode = self.pilot_alert = None  # handed back
        self._lost_since = (self._lost_since or now) if phase == Phase.LINK_LOST else None
        if self.cause is None:
            self.cause = self._reason_to_end(signal_name, now)
            if self.cause is not None:
                self.agent.finish()
        if phase == Phase.DONE:
            return True
        if phase == Phase.PILOT:
            return self.cause is not None or (st.landed and not st.armed)
        if phase == Phase.LINK_LOST and self.cause is not None:
            assert self._lost_since is not None
            return now - self._lost_since > LINK_LOST_GIVE_UP_S * NS_PER_S
        return False

    def _recent_alert(self) -> tuple[float, str] | None:
        """The autopilot's last warning-or-worse STATUSTEXT if it came within
        ``ALERT_BEFORE_TAKEOVER_S`` (a failsafe announces itself, then switches modes)."""
        alert = self.agent.link.telemetry.last_alert  # stamped on the link's clock, ours
        if alert is None:
            return None
        ago = (self.clock.now_ns() - alert[0]) / NS_PER_S
        return (ago, alert[1]) if ago <= ALERT_BEFORE_TAKEOVER_S else None

    def _reason_to_end(self, signal_name: str | None, now: int) -> str | None:
        st = self.agent.link.state
        if signal_name is not None:
            return f"stopped by {signal_name}"
        if self.agent.status.worker_error is not None:
            return f"perception/planning failed ({self.agent.status.worker_error})"
        if self.agent.status.exploring_done:
            return "explored everything reachable"
        if self.agent.status.watchdog in ("landing", "rtl"):
            return (f"no valid LiDAR scan for {self.agent.mission.watchdog.land_after_s:g} s "
                    f"of holding (scan watchdog: {self.agent.status.watchdog})")
        if now > self.limit_ns:
            return "time limit"
        if self.agent.link.phase == Phase.PREFLIGHT and st.error:
            return f"could not start ({st.error})"
        return None

    def summary(self) -> str:
        """``<why>; <what the vehicle was left doing>``, one line."""
        link = self.agent.link
        phase = link.phase
        if self.crash is not None:
            why = f"internal error ({self.crash})"
        elif phase == Phase.PILOT:
            mode = self.pilot_mode or link.state.mode
            if mode == link.flavor_control_mode:  # left our control without a mode change
                why = "the vehicle disarmed in flight"
                if self.cause is not None:
                    why = f"{self.cause} after {why}"
            elif self.cause is None and self.pilot_alert is not None:
                ago, text = self.pilot_alert
                why = (f"pilot or autopilot failsafe took control ({mode}, {ago:.1f} s after "
                       f"the autopilot's \"{text}\")")
            elif self.cause is None:
                why = f"pilot took control ({mode})"
            else:
                why = f"{self.cause} while the pilot had control ({mode})"
        elif phase == Phase.LINK_LOST:
            why = (f"{self.cause}; autopilot link lost for {LINK_LOST_GIVE_UP_S:.0f} s,"
                   " could not land")
        else:
            why = self.cause or "ended"
        return f"{why}; {vehicle_left(link.state, link.flight.ground_z, self.flew)}"


class _StopSignal:
    """SIGTERM / SIGINT noted (by name) instead of raised; installed before anything opens,
    so a stop at any time after that ends the flight the same way."""

    def __init__(self) -> None:
        self.name: str | None = None
        signal.signal(signal.SIGTERM, self._note)
        signal.signal(signal.SIGINT, self._note)

    def _note(self, signum: int, _frame: object) -> None:
        self.name = self.name or signal.Signals(signum).name


def fly(args: argparse.Namespace) -> int:
    """Run the agent until done; exit 0 when it explored everything reachable, else 1.
    The last stderr line says why it ended and what it left the vehicle doing.

    The agent's own modules (scikit-learn, Open3D, the compiled kernels: ~5 s to import)
    are imported after the mission, the ids and the URLs are checked, so a wrong command
    line is answered at once."""
    stop = _StopSignal()
    mission = load_mission(args.mission, args.overrides)
    if not 0 <= args.id < mission.team.count:
        raise BadInput(f"--id {args.id}: the mission has drones 0..{mission.team.count - 1}")
    listen = _hostport(args.listen or f"0.0.0.0:{COMMS_PORT_BASE + args.id}", "--listen")
    peers = [_hostport(p, "--peers") for p in args.peers]
    team_key = None
    if peers:
        from fp_flight.comms import team_key_from
        team_key = team_key_from(args.team_key_file, os.environ)
    clock = MonotonicClock()
    with contextlib.ExitStack() as opened:  # closed at once if setting up fails
        transport = open_transport(args.connect)
        opened.callback(transport.close)
        from fp_flight.perception.scan_source import open_scan_source
        scans = open_scan_source(args.lidar, clock)  # stamps onto our clock (UDP), pace (MCAP)
        opened.callback(scans.close)
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        from fp_flight.comms import comms_for_mission
        from fp_flight.perception.open3d_interop import save_ply
        from fp_flight.wiring import build_agent, open_log
        live = LiveView.start(*parse_hostport(args.foxglove)) if args.foxglove else None
        if live is not None:
            print(f"fp-flight fly: live view {live.url}", file=sys.stderr, flush=True)
        log = open_log(out / f"{mission.name}-uav{args.id}.mcap", mission, "fly",
                       Path(args.mission).read_text(encoding="utf-8"), drone=args.id,
                       connect=args.connect, overrides=" ".join(args.overrides), live=live,
                       epoch_ns=time.time_ns() - clock.now_ns())  # log time = our clock
        opened.callback(log.close)
        agent = build_agent(mission, args.id, transport, scans, clock, log, background=True,
                            signing_key=getattr(args, "signing_key", None))
        if team_key is not None:
            try:
                comms = comms_for_mission(mission, args.id, team_key, listen, peers, clock,
                                          agent.map)
            except OSError as err:
                raise BadInput(f"--listen {listen[0]}:{listen[1]}: {err.strerror}") from None
            opened.callback(comms.close)
            agent.attach_comms(comms)
        resources = opened.pop_all()

    end = FlyEnding(agent, clock, mission.success.time_limit)
    period = 1.0 / mission.limits.setpoint_rate
    next_tick = time.monotonic()
    ticks = LoopTiming(period)
    line = "fp-flight fly: internal error; vehicle state unknown"
    try:
        try:
            while True:
                ticks.tick(time.monotonic())
                agent.step()
                if end.tick(stop.name):
                    break
                next_tick += period
                time.sleep(max(0.0, next_tick - time.monotonic()))
        except Exception as err:  # noqa: BLE001 - reported in one line, traceback in the log
            end.crash = f"{type(err).__name__}: {err}"
            log.text(clock.now_ns(), "error", "fly", traceback.format_exc(), drone=args.id)
        log.text(clock.now_ns(), "warning" if ticks.late else "info", "fly", ticks.summary(),
                 drone=args.id)
        log.text(clock.now_ns(), "info", "fly", registration_summary(agent.status),
                 drone=args.id)
        line = f"fp-flight fly: {end.summary()}"
        log.text(clock.now_ns(), "error" if end.crash else "info", "fly", line, drone=args.id)
    finally:
        try:
            agent.close()
            resources.close()  # the team link, the log, the scan source, the transport
            save_ply(agent.map, out / f"{mission.name}-uav{args.id}", agent.frontiers.frontiers)
        finally:
            print(line, file=sys.stderr)
    return 0 if agent.status.exploring_done and end.crash is None else 1
