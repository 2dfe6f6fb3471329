"""Real-time missions: ``fp-emulator run MISSION.toml --realtime``.

Part of the mission harness (:mod:`emulator.harness`). Everything runs as it would on a
test bench:

- the fleet server of ``fp-emulator serve`` in a thread of this process, with the
  mission's world, start poses, sensor and battery (as the lockstep harness:
  :func:`~emulator.harness.setup.setup_mission`), on free ports by the flavour's
  convention: PX4 vehicle i sends MAVLink to udp 127.0.0.1:P+i, ArduPilot vehicle i
  listens on tcp 127.0.0.1:P+10 i; scans of vehicle i go to udp 127.0.0.1:S+i;
- one ``fp-flight fly`` process per drone (``sys.executable -m fp_flight.cli fly``),
  connected with ``udpin://127.0.0.1:P+i`` (or ``tcp://127.0.0.1:P+10 i``) and
  ``--lidar udp://127.0.0.1:S+i``, given the resolved mission (overrides applied) as
  ``DIR/<name>.mission.toml`` and a random team key of this run in the environment
  (``FP_FLIGHT_TEAM_KEY``: never on a command line, in a file or in a log); each writes
  ``DIR/<name>-uav{i}.mcap`` and its console output to ``DIR/<name>-uav{i}.txt``;
- for a team, the radio relay between the agents' team links (``--listen``/``--peers``
  through :class:`~emulator.radio.RadioRelay`, the mission's radio model on the true
  positions, stepped in real time on the emulator's clock), as ``--sitl`` runs have it;
- ground truth in the emulator: the agents' maps live in other processes, so coverage
  is what the sensors observed (:class:`~emulator.observed_volume.ObservedVolume`, one
  per drone, fed by every sweep on a worker thread), logged at 1 Hz with the true poses
  (``/truth/uav{i}/pose``, ``/truth/coverage``) to ``DIR/<name>-truth.mcap``.

Mission time starts when every agent is up (its scan port is bound); the run ends when
team coverage reaches the target, the time limit passes, a drone crashes or every agent
has exited. The agents are then stopped with SIGTERM (they land and disarm) and
``DIR/<name>.summary.json`` is written like the lockstep one (commanded speed,
acceleration and FP latency read from the agents' logs).
"""

from __future__ import annotations

import os
import secrets
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomli_w

from emulator.autopilot.flavors import rules_for
from emulator.autopilot.server import ServeOptions, Server
from emulator.autopilot.vehicle import Vehicle
from emulator.clock import NS_PER_S
from emulator.harness.coverage import TruthCoverage
from emulator.harness.progress import Progress
from emulator.harness.setup import setup_mission
from emulator.harness.summary import MissionSummary, counters_from_log, latency_stats, log_truth
from emulator.lidar_service import LidarService, WorldSetup
from emulator.ports import free_port_base
from emulator.radio import RadioModel, RadioRelay, RelayThread
from fp_flight.comms import ENV_TEAM_KEY
from fp_flight.logging import LogReader, LogWriter, topics
from fp_flight.mission import Mission
from fp_flight.wiring import open_log

AGENT_START_TIMEOUT_S = 90.0
"""Wall seconds the agents get to import and bind their ports."""
LAND_TIMEOUT_S = 40.0
"""Wall seconds an agent gets after SIGTERM to land, disarm and exit before SIGKILL."""
TRUTH_PERIOD_NS = NS_PER_S
LANDED_GRACE_S = 5
"""Seconds every vehicle may stand landed and disarmed, after flying, with its agent still
running (an autopilot failsafe or a pilot ended the flight) before the run ends."""
TRUTH_BACKLOG_S = 2.0
"""Sweeps queued for truth marking beyond this many seconds' worth are warned about."""


@dataclass
class _Agent:
    """One ``fp-flight fly`` process."""

    id: int
    proc: subprocess.Popen
    log: Path
    console: Path

    @property
    def exited(self) -> bool:
        return self.proc.poll() is not None


class _PathLength:
    """Fleet callback: distance flown by each vehicle (true position, airborne only), m."""

    def __init__(self, vehicles: list[Vehicle]) -> None:
        self.metres = [0.0] * len(vehicles)
        self._last = [np.asarray(v.truth.position_enu, float) for v in vehicles]

    def __call__(self, vehicles: list[Vehicle], t_ns: int) -> None:
        for i, v in enumerate(vehicles):
            t = v.truth
            p = np.asarray(t.position_enu, float)
            if not t.landed:
                self.metres[i] += float(np.linalg.norm(p - self._last[i]))
            self._last[i] = p


def _udp_bound(port: int) -> bool:
    """Whether some socket is bound to UDP ``port`` (Linux: /proc/net/udp)."""
    want = f":{port:04X}"
    try:
        with open("/proc/net/udp", encoding="ascii") as f:
            return any(line.split()[1].endswith(want) for line in f.readlines()[1:])
    except OSError:
        return True  # cannot tell: assume it is


def _write_mission(mission: Mission, path: Path) -> None:
    data = mission.model_dump(mode="python", exclude_none=True)
    path.write_text(tomli_w.dumps(data), encoding="utf-8")


def _spawn(mission: Mission, i: int, connect: str, lidar: str, mission_file: Path,
           out_dir: Path, team_key: str, extra: tuple[str, ...] = ()) -> _Agent:
    """Start drone ``i``'s ``fp-flight fly``, ``team_key`` in its environment; ``extra``:
    more arguments (e.g. ``--listen``/``--peers`` of a radio relay)."""
    console = out_dir / f"{mission.name}-uav{i}.txt"
    cmd = [sys.executable, "-m", "fp_flight.cli", "fly", "--connect", connect,
           "--lidar", lidar, "--id", str(i), "--mission", str(mission_file),
           "--out", str(out_dir), *extra]
    with open(console, "wb") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True,
                                env={**os.environ, ENV_TEAM_KEY: team_key})
    return _Agent(i, proc, out_dir / f"{mission.name}-uav{i}.mcap", console)


def _stop_agents(agents: list[_Agent], each_second: Callable[[], None] | None) -> None:
    """SIGTERM (the agents land and exit), then SIGKILL whoever is still up after
    ``LAND_TIMEOUT_S``; ``each_second`` runs about once a second meanwhile."""
    for a in agents:
        if not a.exited:
            a.proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + LAND_TIMEOUT_S
    while not all(a.exited for a in agents) and time.monotonic() < deadline:
        if each_second is not None:
            each_second()
        for a in agents:
            try:
                a.proc.wait(timeout=1.0 / len(agents))
            except subprocess.TimeoutExpired:
                pass
    for a in agents:
        if not a.exited:
            a.proc.kill()
            a.proc.wait()


class _Emulator:
    """The fleet server with the mission's world, LiDARs, path meters and truth marking,
    each on its own thread once started (mission time = the server's clock)."""

    def __init__(self, setup: WorldSetup, flavor: str, mav_base: int, seed: int,
                 truth: TruthCoverage, configs: list | None = None) -> None:
        n = len(setup.starts)
        self.server = Server(ServeOptions(vehicles=n, flavor=flavor, base_port=mav_base,
                                          seed=seed, status_interval=0, quiet=True),
                             configs=configs or setup.vehicle_configs(flavor))
        self.vehicles = self.server.fleet.vehicles
        self.lidars = LidarService(setup, self.vehicles, self.server.clock, [truth.push])
        self.lidars.attach(self.server.fleet)
        self.path = _PathLength(self.vehicles)
        self.server.fleet.callbacks.append(self.path)
        self.truth = truth
        self._threads = [threading.Thread(target=self.server.run, name="fleet", daemon=True)]

    def now_ns(self) -> int:
        return self.server.clock.now_ns()

    def start(self) -> None:
        for t in self._threads:
            t.start()

    def crashed(self) -> int:
        return sum(int(v.truth.crashed) for v in self.vehicles)

    def close(self) -> None:
        self.server.stop()
        self.truth.close()
        for t in self._threads:
            if t.is_alive():
                t.join(timeout=10.0)
        self.server.close()
        self.lidars.close()


@dataclass
class _Outcome:
    """How the watched mission went (times in mission seconds)."""

    reason: str = "time limit"
    coverage: float = 0.0
    t_target: float | None = None
    now_s: float = 0.0
    curve: list[tuple[float, float]] = field(default_factory=list)


def _watch(mission: Mission, emu: _Emulator, agents: list[_Agent], log: LogWriter,
           bar: Progress) -> _Outcome:
    """Log the truth every second until the mission ends; why it ended."""
    out = _Outcome()
    limit_ns = int(mission.success.time_limit * NS_PER_S)
    next_ns, flown, landed_s, lagging = TRUTH_PERIOD_NS, False, 0, False
    while True:
        while (now := emu.now_ns()) < next_ns:
            time.sleep(min(0.05, (next_ns - now) / NS_PER_S))
        next_ns += TRUTH_PERIOD_NS
        backlog = emu.truth.backlog()
        if backlog > TRUTH_BACKLOG_S * mission.sensor.rate * len(emu.vehicles) and not lagging:
            lagging = True
            log.text(now, "warning", "truth", f"truth coverage lags the sensors by {backlog} "
                     "sweeps (CPU-bound): the coverage logged is behind")
        out.coverage, per = emu.truth.coverage()
        log_truth(log, now, dict(enumerate(emu.vehicles)), out.coverage, per)
        out.now_s = now / NS_PER_S
        out.curve.append((out.now_s, out.coverage))
        bar.update(now, out.coverage)
        if out.coverage >= mission.success.coverage:
            out.t_target, out.reason = out.now_s, "coverage reached"
            return out
        if emu.crashed():
            out.reason = "collision"
            return out
        flown = flown or any(not v.truth.landed for v in emu.vehicles)
        down = flown and all(v.truth.landed and not v.truth.armed for v in emu.vehicles)
        landed_s = landed_s + 1 if down else 0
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


def team_relay(mission: Mission, n: int) -> tuple[RadioRelay | None, list[tuple[str, ...]]]:
    """The radio relay of a team (the mission's radio model) and each agent's
    ``--listen``/``--peers`` through it (none for one drone)."""
    if n < 2:
        return None, [()] * n
    r = mission.radio
    relay = RadioRelay(range(n), RadioModel.of(r.range, r.loss, r.latency, r.bandwidth,
                                               seed=mission.seed))
    base = free_port_base(n)
    extra = []
    for i in range(n):
        relay.set_endpoint(i, ("127.0.0.1", base + i))
        peers = [f"{h}:{p}" for h, p in relay.peers_of(i)]
        extra.append(("--listen", f"127.0.0.1:{base + i}", "--peers", *peers))
    return relay, extra


def run_realtime(mission: Mission, out_dir: Path, progress: bool = True) -> MissionSummary:
    """Run ``mission`` in real time (module doc); writes ``<name>-truth.mcap``, the
    agents' logs and ``<name>.summary.json`` in ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    n, flavor = mission.team.count, mission.team.flavor
    rules = rules_for(flavor)
    ms = setup_mission(mission, free_port_base(n, 1, socket.SOCK_DGRAM))
    mission, setup = ms.mission, ms.emulator
    truth = TruthCoverage(mission, setup.world.ground_truth(mission.map.voxel), n)
    kind = socket.SOCK_DGRAM if rules.transport == "udp" else socket.SOCK_STREAM
    mav_base = free_port_base(n, rules.port_stride, kind)
    mission_file = out_dir / f"{mission.name}.mission.toml"
    _write_mission(mission, mission_file)
    team_key = secrets.token_hex(32)
    relay, extra = team_relay(mission, n)
    agents = [_spawn(mission, i, rules.client_url("127.0.0.1", mav_base + rules.port_stride * i),
                     f"udp://127.0.0.1:{setup.scan_port(i)}", mission_file, out_dir, team_key,
                     extra[i])
              for i in range(n)]
    log_path = out_dir / f"{mission.name}-truth.mcap"
    log = open_log(log_path, mission, "realtime", _text(mission),
                   agents=" ".join(a.log.name for a in agents))
    emu: _Emulator | None = None
    relay_thread: RelayThread | None = None
    outcome = _Outcome()
    wall0 = wall1 = time.perf_counter()
    crashed = 0
    try:
        _await_agents(agents, setup)
        emu = _Emulator(setup, flavor, mav_base, mission.seed, truth,
                        ms.vehicle_configs())  # the mission's [autopilot]: GPS, signing
        emu.start()
        if relay is not None:  # the team links, through the radio model, on true positions
            relay_thread = RelayThread(relay, emu, lambda: {
                i: v.truth.position_enu for i, v in enumerate(emu.vehicles)}).start()
        bar, wall0 = Progress(mission, progress), time.perf_counter()
        try:
            outcome = _watch(mission, emu, agents, log, bar)
        finally:
            wall1 = time.perf_counter()
            bar.close()
    except RuntimeError as err:  # an agent did not start
        outcome.reason = str(err)
    finally:
        _stop_agents(agents, None if emu is None else lambda: log_truth(
            log, emu.now_ns(), dict(enumerate(emu.vehicles)), *truth.coverage()))
        if relay_thread is not None:
            relay_thread.stop()
        if relay is not None:
            relay.close()
        if emu is not None:
            crashed = emu.crashed()
            emu.close()
        log.close()
    wall = wall1 - wall0
    summary = MissionSummary(
        mission=mission.name, seed=mission.seed,
        success=outcome.t_target is not None and crashed == 0, reason=outcome.reason,
        sim_time_s=outcome.now_s, wall_time_s=wall, speed_x=outcome.now_s / max(wall, 1e-9),
        coverage=outcome.coverage, time_to_target_s=outcome.t_target,
        coverage_curve=outcome.curve,
        path_length_m=emu.path.metres if emu is not None else [0.0] * n,
        collisions=crashed, log=str(log_path), **_from_agent_logs(agents),
        counters=[counters_from_log(a.id, a.log, emu.vehicles[a.id] if emu else None)
                  for a in agents])
    summary.write(out_dir)
    return summary


def _text(mission: Mission) -> str:
    try:
        return Path(mission.source).read_text(encoding="utf-8") if mission.source else ""
    except OSError:
        return ""


def _await_agents(agents: list[_Agent], setup: WorldSetup) -> None:
    """Wait until every agent has bound its scan port (it is connected and listening)."""
    deadline = time.monotonic() + AGENT_START_TIMEOUT_S
    waiting = {a.id for a in agents}
    while waiting:
        for a in agents:
            if a.exited:
                last = a.console.read_text(errors="replace").strip().splitlines()
                raise RuntimeError(f"agent uav{a.id} exited with code {a.proc.returncode} "
                                   f"before the mission started: {last[-1] if last else ''}")
        waiting = {i for i in waiting if not _udp_bound(setup.scan_port(i))}
        if time.monotonic() > deadline:
            raise RuntimeError(f"agents {sorted(waiting)} did not start within "
                               f"{AGENT_START_TIMEOUT_S:.0f} s")
        time.sleep(0.1)


def _from_agent_logs(agents: list[_Agent]) -> dict:
    """Max commanded speed and acceleration, FP latency median/p95, from the agents' logs
    (setpoints and FP steps; a missing or damaged log contributes what it holds)."""
    vmax = amax = 0.0
    lat: list[float] = []
    for a in agents:
        if not a.log.is_file():
            continue
        prev: tuple[int, np.ndarray] | None = None
        for m in LogReader(a.log).messages({topics.uav(a.id, "setpoint"), topics.uav(a.id, "fp")}):
            msg = m.json()
            if m.topic.endswith("/fp"):
                lat.append(float(msg["latency_ms"]))
                continue
            v = np.asarray(msg["velocity"], dtype=float)
            vmax = max(vmax, float(np.linalg.norm(v)))
            if prev is not None and m.log_time_ns > prev[0]:
                dt = (m.log_time_ns - prev[0]) / NS_PER_S
                amax = max(amax, float(np.linalg.norm(v - prev[1])) / dt)
            prev = (m.log_time_ns, v)
    return {"max_speed_cmd": vmax, "max_accel_cmd": amax, **latency_stats(lat)}


__all__ = ["run_realtime"]
