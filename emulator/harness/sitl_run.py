"""Missions against real autopilots: ``fp-emulator run MISSION.toml --sitl PATH``.

As ``--realtime`` (:mod:`emulator.harness.realtime`), with a real SITL per drone in place
of the emulated fleet (PATH: the ArduCopter binary, or PX4's ``run_px4_sih.sh``:
:mod:`emulator.real_sitl.px4`, instance ``-i k``, armable once its SYS_STATUS pre-arm bit
is healthy with a 3D fix, followed on its GCS link by its LOCAL_POSITION_NED + ATTITUDE
estimate, there being no SIM_STATE; every instance's GCS link sends to UDP 14550, so a
team's are heard on one socket, split by system id k+1; SIH's physics is PX4's rules, not
an airframe's response; with GPS only):

- the SITLs (:mod:`emulator.harness.sitl_boot`): one per drone, instance ``-I k`` (free),
  working directory ``DIR/sitl-uav{i}``, homed at the drone's start, booted at 10x until
  armable (EKF flags, GPS fix, pre-arm bit, as ArduPilot's autotests wait), then run at
  ``--sitl-speedup`` (default 1: ``fp-flight fly`` is a real-time program on the wall
  clock, so a faster SITL would fly each of its setpoints' velocities that many times
  too fast for the positions it sends);
- one ``fp-flight fly`` per drone on the SITL's SERIAL0 (``tcp://127.0.0.1:5760+10 k``),
  its scans from the sensors follower (:mod:`emulator.harness.follower`, on SERIAL1,
  ``5762+10 k``): the mission's world and LiDAR cast from SIM_STATE truth, collisions
  (crash, force disarm), truth log ``DIR/<name>-truth.mcap``;
- for a team, the radio relay between the agents' team links (the mission's radio model
  applied to the true positions).

Mission time is the follower's clock (from when every agent is up). The run ends as a
realtime run does (coverage reached, collision, time limit, every vehicle landed, every
agent exited) or when a SITL dies: then every child is stopped, the summary written
(``success`` false) and :class:`~emulator.harness.sitl_boot.SitlFault` raised (one line,
exit 2). A SITL that is not armable within its timeout, a wrong binary path or a
GPS-denied PX4 mission are the same kind of error before anything flies.
Every child process (agents, SITLs) is stopped at the end, on Ctrl-C and on failure.
"""

from __future__ import annotations

import secrets
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from emulator.clock import NS_PER_S, ScaledWallClock
from emulator.harness import sitl_boot
from emulator.harness.follower import Follower
from emulator.harness.progress import Progress
from emulator.harness.realtime import (
    LANDED_GRACE_S,
    _Agent,
    _await_agents,
    _from_agent_logs,
    _spawn,
    _stop_agents,
    _text,
    _write_mission,
    team_relay,
)
from emulator.harness.setup import setup_mission
from emulator.harness.sitl_boot import SitlFault
from emulator.harness.summary import MissionSummary, counters_from_log
from emulator.ports import free_port_base
from emulator.radio import RadioRelay, RelayThread
from emulator.real_sitl.arducopter import ArduCopterSitl, SitlProcess, find_arducopter
from emulator.real_sitl.px4 import Px4Install, Px4Sitl, find_px4
from fp_flight.logging import LogReader, LogWriter
from fp_flight.mission import Mission
from fp_flight.vehicle.flavors.ardupilot import ARDUCOPTER
from fp_flight.wiring import open_log

PX4_LAUNCHER = "run_px4_sih.sh"
AGENT_LOG_TIMEOUT_S = 10.0
"""Wall seconds to wait for an agent's log (its clock origin) once it is up."""
ORPHAN_GRACE_S = 3.0
"""Wall seconds an agent whose SITL died gets to exit after SIGTERM."""


def find_sitl(path: str) -> ArduCopterSitl | Px4Install:
    """The ArduCopter SITL binary or the PX4 launcher (``run_px4_sih.sh``) at ``path``;
    SitlFault (one line) otherwise."""
    found = find_px4(path) if Path(path).name == PX4_LAUNCHER else find_arducopter(path)
    if isinstance(found, str):
        raise SitlFault(f"--sitl {path}: {found}")
    return found


Sitls = list[SitlProcess] | list[Px4Sitl]
"""The SITL processes of a run (one per drone): ``alive``, ``pid``, ``returncode``,
``log_path``, ``url``, ``stop``."""


@dataclass
class _Outcome:
    reason: str = "time limit"
    coverage: float = 0.0
    t_target: float | None = None
    now_s: float = 0.0
    curve: list[tuple[float, float]] = field(default_factory=list)
    fault: str | None = None


def _dead(sitls: Sitls) -> str | None:
    for i, s in enumerate(sitls):
        if not s.alive():
            return (f"SITL uav{i} (pid {s.pid}) exited with code {s.returncode} mid-run "
                    f"(log: {s.log_path})")
    return None


def _watch(mission: Mission, fol: Follower, agents: list[_Agent], sitls: Sitls,
           bar: Progress) -> _Outcome:
    """Every second of mission time, until the mission ends; why it ended."""
    out = _Outcome()
    limit_ns = int(mission.success.time_limit * NS_PER_S)
    next_ns, flown, landed_s = NS_PER_S, False, 0
    while True:
        while (now := fol.now_ns()) < next_ns:
            if (fault := _dead(sitls)) is not None:
                out.reason = out.fault = fault
                return out
            time.sleep(min(0.05, (next_ns - now) / NS_PER_S))
        next_ns += NS_PER_S
        out.coverage, _ = fol.coverage()
        out.now_s = now / NS_PER_S
        out.curve.append((out.now_s, out.coverage))
        bar.update(now, out.coverage)
        if out.coverage >= mission.success.coverage:
            out.t_target, out.reason = out.now_s, "coverage reached"
            return out
        if any(fol.crashed):
            out.reason = "collision"
            return out
        flown = flown or any(fol.airborne)
        landed_s = landed_s + 1 if flown and all(fol.landed_disarmed()) else 0
        if landed_s > LANDED_GRACE_S:
            out.reason = "every vehicle landed (autopilot failsafe or pilot)"
            return out
        if all(a.exited for a in agents):
            ok = all(a.proc.returncode == 0 for a in agents)
            out.reason = ("nothing reachable left to explore" if ok
                          else f"agents exited (see {agents[0].console.name})")
            return out
        if now >= limit_ns:
            return out


def _stop_orphans(agents: list[_Agent], sitls: Sitls) -> None:
    """Agents whose SITL is gone cannot land: SIGTERM, and SIGKILL after ORPHAN_GRACE_S."""
    orphans = [a for a in agents if not a.exited and not sitls[a.id].alive()]
    for a in orphans:
        a.proc.terminate()
    for a in orphans:
        try:
            a.proc.wait(ORPHAN_GRACE_S)
        except subprocess.TimeoutExpired:
            a.proc.kill()
            a.proc.wait()


def _agent_epoch(agent: _Agent, timeout_s: float = AGENT_LOG_TIMEOUT_S) -> int | None:
    """UTC epoch ns of the agent's clock zero: its log's ``log_epoch_ns`` (the log opens a
    few ms after the clock starts and writes its metadata at once); None if not there."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not agent.exited:
        if agent.log.is_file():
            try:
                reader = LogReader(agent.log)
                for _ in reader.messages(set()):
                    pass
                if reader.epoch_ns:
                    return int(reader.epoch_ns)
            except ValueError:  # BadInput: not written yet
                pass
        time.sleep(0.05)
    return None


def _gps_denied_defaults(mission: Mission, out_dir: Path) -> tuple[Path, ...]:
    """``[autopilot] gps = false``: a parameter file with the agent's external-navigation
    set (GPS1_TYPE 0, VISO_TYPE 1, EK3_SRC1_* ExternalNav), loaded at boot: GPS1_TYPE and
    VISO_TYPE take effect only then (../shared/sitl/README.md)."""
    if mission.autopilot.gps:
        return ()
    path = out_dir / "gps-denied.parm"
    params = ARDUCOPTER.external_nav_params(mission.autopilot.external_nav_delay_ms)
    path.write_text("".join(f"{k} {v:g}\n" for k, v in params.items()))
    return (path,)


def run_sitl(mission: Mission, out_dir: Path, sitl_path: str, speedup: float = 1.0,
             progress: bool = True) -> MissionSummary:
    """Run ``mission`` against real SITLs (module doc); writes the truth log, the agents'
    logs, the SITLs' folders and ``<name>.summary.json`` in ``out_dir``. SitlFault for a
    SITL that cannot start, become armable or stay up (after writing what there is)."""
    if speedup <= 0:
        raise SitlFault(f"--sitl-speedup {speedup:g}: must be > 0")
    sitl = find_sitl(sitl_path)
    px4 = isinstance(sitl, Px4Install)
    flavor = "px4" if px4 else "ardupilot"
    if px4 and not mission.autopilot.gps:
        raise SitlFault(f"--sitl {sitl_path}: PX4 SITL missions fly with GPS "
                        "([autopilot] gps = false is ArduCopter's external navigation)")
    if speedup != 1.0:
        print(f"warning: --sitl-speedup {speedup:g}: fp-flight fly runs on the wall clock, so "
              f"the SITL flies each setpoint's velocity {speedup:g} times faster than its "
              "position moves", file=sys.stderr)
    if mission.team.flavor != flavor:
        mission = mission.model_copy(update={"team": mission.team.model_copy(
            update={"flavor": flavor})})
    out_dir.mkdir(parents=True, exist_ok=True)
    n = mission.team.count
    ms = setup_mission(mission, free_port_base(n, 1, socket.SOCK_DGRAM))
    mission, setup = ms.mission, ms.emulator
    mission_file = out_dir / f"{mission.name}.mission.toml"
    _write_mission(mission, mission_file)
    sitls = (sitl_boot.launch_px4(sitl, n, out_dir) if isinstance(sitl, Px4Install) else
             sitl_boot.launch(sitl, setup.starts, out_dir, _gps_denied_defaults(mission, out_dir)))
    agents: list[_Agent] = []
    fol: Follower | None = None
    relay: RadioRelay | None = None
    relay_thread: RelayThread | None = None
    log = None
    outcome = _Outcome()
    wall0 = wall1 = time.perf_counter()
    crashed = 0
    try:
        if px4:
            sitl_boot.wait_armable_px4(sitls)
            autopilot = "px4-sitl"
            follow = [f"udpin://127.0.0.1:{sitl_boot.PX4_GCS_PORT}?sysid={s.ports.sysid}"
                      for s in sitls]  # one socket for the team (followed.open_followed)
            homes = None  # its estimate in LOCAL_NED about its home = the start
        else:
            versions = sitl_boot.wait_armable(sitls, speedup, gps=mission.autopilot.gps)
            autopilot = f"arducopter-sitl {versions[0]}"
            follow = [s.follower_url() for s in sitls]
            homes = [sitl_boot.start_geo(s) for s in setup.starts]
        relay, extra = team_relay(mission, n)
        team_key = secrets.token_hex(32)
        agents = [_spawn(mission, i, s.url, f"udp://127.0.0.1:{setup.scan_port(i)}",
                         mission_file, out_dir, team_key, extra[i])
                  for i, s in enumerate(sitls)]
        log_path = out_dir / f"{mission.name}-truth.mcap"

        def truth_log(epoch_ns: int | None = None) -> LogWriter:
            return open_log(log_path, mission, "sitl", _text(mission), autopilot=autopilot,
                            sitl_speedup=f"{speedup:g}", epoch_ns=epoch_ns,
                            agents=" ".join(a.log.name for a in agents))
        try:
            _await_agents(agents, setup)
        except RuntimeError as err:
            outcome.reason = str(err)
            log = truth_log()
        else:
            # the log's time 0 is the follower clock's 0 (mission time starts once every
            # agent is up): a log opened before the agents were up put the truth 2-3 s
            # early against the agents' logs in UTC (measured on hall_pair, ArduCopter)
            clock = ScaledWallClock()
            log = truth_log(time.time_ns() - clock.now_ns())
            fol = Follower(ms, follow, homes, log, clock=clock)
            fol.align([_agent_epoch(a) for a in agents])
            fol.start()
            if relay is not None:
                relay_thread = RelayThread(relay, fol.clock, lambda: {
                    i: d.truth.position_enu for i, d in enumerate(fol.drones)}).start()
            bar, wall0 = Progress(mission, progress), time.perf_counter()
            try:
                outcome = _watch(mission, fol, agents, sitls, bar)
            finally:
                wall1 = time.perf_counter()
                bar.close()
    finally:
        _stop_orphans(agents, sitls)
        _stop_agents(agents, None)
        if relay_thread is not None:
            relay_thread.stop()
        if relay is not None:
            relay.close()
        if fol is not None:
            fol.close()
            fol.log_truth(fol.now_ns())
            crashed = sum(fol.crashed)
        dead = _dead(sitls)
        for s in sitls:
            s.stop()
        if log is not None:
            log.close()
    if outcome.fault is None and dead is not None and outcome.t_target is None:
        outcome.reason = outcome.fault = dead
    wall = wall1 - wall0
    summary = MissionSummary(
        mission=mission.name, seed=mission.seed,
        success=outcome.t_target is not None and crashed == 0 and outcome.fault is None,
        reason=outcome.reason, sim_time_s=outcome.now_s, wall_time_s=wall,
        speed_x=outcome.now_s / max(wall, 1e-9), coverage=outcome.coverage,
        time_to_target_s=outcome.t_target, coverage_curve=outcome.curve,
        path_length_m=fol.path_m if fol is not None else [0.0] * n, collisions=crashed,
        log=str(out_dir / f"{mission.name}-truth.mcap"), autopilot=autopilot,
        **_from_agent_logs(agents),
        counters=[counters_from_log(a.id, a.log, None) for a in agents])
    summary.write(out_dir)
    if outcome.fault is not None:
        raise SitlFault(outcome.fault)
    return summary


__all__ = ["find_sitl", "run_sitl"]
