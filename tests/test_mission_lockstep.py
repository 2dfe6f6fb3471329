"""Whole lockstep missions: world + emulated autopilot + LiDAR + the real onboard agent.

The CI mission must reach its success criterion; every logged setpoint must respect the
limits and the geofence; same seed, same numbers; a pilot's mode change stops the agent
commanding; a cut autopilot link is held through and resumed; bad input exits 2.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from emulator.harness.lockstep import Lockstep, run_mission
from fp_flight.logging import LogReader
from fp_flight.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
CI_MISSION = ROOT / "missions" / "ci_small.toml"
EPS = 1e-6


@pytest.fixture(scope="module")
def ci_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ci_run")
    mission = load_mission(CI_MISSION)
    summary = run_mission(mission, out, progress=False)
    return mission, summary, out


def test_ci_mission_reaches_its_criterion(ci_run):
    mission, summary, out = ci_run
    assert summary.success, summary.reason
    assert summary.coverage >= mission.success.coverage
    assert summary.collisions == 0
    assert summary.time_to_target_s is not None and summary.time_to_target_s < 200
    assert summary.path_length_m[0] > 5.0
    data = json.loads((out / "ci_small.summary.json").read_text())
    assert data["success"] is True and data["coverage_curve"][-1][1] >= 0.95
    assert data["fp_latency_ms_median"] is not None


def test_logged_setpoints_respect_limits_and_geofence(ci_run):
    mission, summary, out = ci_run
    msgs = [m.json() for m in LogReader(out / "ci_small.mcap").messages({"/uav0/setpoint"})]
    times = np.array([m.log_time_ns for m in LogReader(out / "ci_small.mcap").messages(
        {"/uav0/setpoint"})]) / 1e9
    assert len(msgs) > 200
    pos = np.array([m["position"] for m in msgs])
    vel = np.array([m["velocity"] for m in msgs])
    lim = mission.limits
    assert np.linalg.norm(vel[:, :2], axis=1).max() <= lim.v_max + EPS
    assert np.linalg.norm(vel, axis=1).max() <= np.hypot(lim.v_max, lim.vz_max) + EPS
    assert np.abs(vel[:, 2]).max() <= lim.vz_max + EPS
    dt = np.diff(times)
    ok = dt > 0
    acc = np.linalg.norm(np.diff(vel, axis=0)[ok], axis=1) / dt[ok]
    assert acc.max() <= lim.a_max * 1.01
    lo, hi = (np.asarray(b) for b in mission.world.bounds())
    assert np.all(pos >= lo - lim.geofence_margin - EPS)
    assert np.all(pos <= hi + lim.geofence_margin + EPS)


def test_mission_log_has_the_flight(ci_run):
    _, _, out = ci_run
    seen = {m.topic for m in LogReader(out / "ci_small.mcap").messages()}
    for topic in ("/mission", "/tf", "/uav0/pose", "/truth/uav0/pose", "/truth/coverage",
                  "/uav0/state", "/uav0/setpoint", "/uav0/map_grid", "/uav0/map_stats",
                  "/uav0/frontiers", "/uav0/viewpoints", "/uav0/target", "/uav0/path",
                  "/uav0/fp", "/uav0/scan", "/uav0/mavlink/rx", "/uav0/mavlink/tx"):
        assert topic in seen, topic
    modes = {m.json()["mode"] for m in LogReader(out / "ci_small.mcap").messages({"/uav0/state"})}
    assert "OFFBOARD" in modes


def test_review_reads_the_mission_log(ci_run, tmp_path):
    _, _, out = ci_run
    res = subprocess.run([sys.executable, "-m", "fp_flight.cli", "review",
                          str(out / "ci_small.mcap"), "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "ci_small" in (tmp_path / "report.html").read_text()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary


def _short(tmp_path: Path, name: str, seconds: float, *overrides: str,
           threads: int = 1) -> Lockstep:
    mission = load_mission(CI_MISSION, [f"name={name}", f"success.time_limit={seconds}",
                                        *overrides])
    return Lockstep(mission, tmp_path, threads=threads)


def test_same_seed_same_numbers(tmp_path):
    a = _short(tmp_path, "a", 14).run()
    c = _short(tmp_path, "c", 14, "seed=7").run()
    assert c.coverage_curve != a.coverage_curve
    # the same seed again, the drones stepped on a thread pool: the same numbers (a run of
    # its own on one thread added nothing this one does not show)
    d = _short(tmp_path, "d", 14, threads=2).run()
    assert d.coverage_curve == a.coverage_curve and d.path_length_m == a.path_length_m


class _GroundStation:
    """A pymavlink encoder standing in for QGroundControl (system 255)."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.mav = mavlink.MAVLink(self, srcSystem=255, srcComponent=190)

    def write(self, data: bytes) -> None:
        self.buf += data

    def take(self) -> bytes:
        data, self.buf = bytes(self.buf), bytearray()
        return data


def _fly_until(run: Lockstep, phase: str, limit_s: float) -> None:
    link = run.drones[0].agent.link
    while link.phase != phase:
        assert run.step() is None
        assert run.clock.now_ns() < limit_s * 1e9, f"no {phase} by {limit_s} s: {link.phase}"


def test_pilot_takes_over_and_agent_stops_commanding(tmp_path):
    run = _short(tmp_path, "pilot", 60)
    _fly_until(run, "READY", 20)
    for _ in range(40):
        run.step()
    drone = run.drones[0]
    # a ground station on its own channel switches to POSCTL (PX4 main mode 3), as a pilot
    # taking the sticks would
    gcs = _GroundStation()
    gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 3, 0, 0, 0, 0, 0)
    drone.vehicle.receive(gcs.take(), link=1)
    for _ in range(30):  # the mode reaches the link with the next 1 Hz HEARTBEAT
        run.step()
    link = drone.agent.link
    assert link.phase == "PILOT"
    sent, commands = link.stats.setpoints_sent, link.stats.commands_sent
    held = drone.vehicle.truth.position_enu.copy()
    for _ in range(60):
        run.step()
    # never fights the pilot: no commands, and only the hold stream that keeps PX4's
    # offboard signal alive for a hand-back (PX4 does not fly setpoints outside OFFBOARD)
    assert link.stats.commands_sent == commands
    assert link.stats.setpoints_sent - sent >= 55
    assert drone.vehicle.truth.mode == "POSCTL"
    assert np.linalg.norm(drone.vehicle.truth.position_enu - held) < 1.0
    run.close()


@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
def test_autopilot_link_loss_is_held_through_and_resumed(tmp_path, flavor):
    run = _short(tmp_path, f"linkloss-{flavor}", 60, f"team.flavor={flavor}")
    _fly_until(run, "READY", 25)
    for _ in range(40):
        run.step()
    drone = run.drones[0]
    link = drone.agent.link
    run.linked[0] = False  # the serial cable falls out: no bytes either way
    for _ in range(100):  # 5 s
        run.step()
    assert link.phase == "LINK_LOST"
    run.linked[0] = True
    for _ in range(100):
        run.step()
    truth = drone.vehicle.truth
    assert not truth.crashed
    if flavor == "ardupilot":  # GUIDED holds without setpoints: the agent takes up again
        assert link.phase == "READY" and truth.mode == "GUIDED"
    else:  # PX4's own offboard-loss failsafe changed the mode: the agent must not fight it
        assert link.phase == "PILOT" and truth.mode in ("AUTO.LOITER", "AUTO.LAND", "AUTO.RTL")
    summary = run.close()
    assert summary.collisions == 0


def test_bad_mission_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[team]\ncount = 'three'\n")
    res = subprocess.run([sys.executable, "-m", "emulator.cli", "run", str(bad), "--out",
                          str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "team.count" in lines[0] and "bad.toml" in lines[0]


def test_three_drones_share_maps_over_a_limited_radio(tmp_path):
    from fp_flight.comms import seal
    from fp_flight.comms.wire import MsgType

    run = Lockstep(load_mission(CI_MISSION, ["name=team3", "team.count=3", "radio.range=10",
                                             "success.time_limit=120"]), tmp_path)
    victim = run.drones[0].agent.comms
    forged = seal(b"not-the-team-key", MsgType.STATUS, 1, 1, 0, b"\x00" * 32)
    run.radio.inject(0, forged)  # a stranger's transmitter on the team's radio
    closest = np.inf
    while (reason := run.step()) is None:
        p = np.array([d.vehicle.truth.position_enu for d in run.drones])
        if np.all(p[:, 2] > 0.5):  # all airborne
            gaps = np.linalg.norm(p[:, None] - p[None], axis=2)[np.triu_indices(3, 1)]
            closest = min(closest, float(gaps.min()))
    run.reason = reason
    summary = run.close()
    assert summary.success, summary.reason
    assert summary.collisions == 0
    assert closest >= run.mission.limits.min_separation * 0.9  # kept, within tracking error
    assert victim.dropped()["bad_hmac"] >= 1
    merged = [sum(r["bytes_rx"] for r in d.agent.comms.log_records()) for d in run.drones]
    assert all(b > 0 for b in merged)  # every drone received its peers' deltas and status
    assert len(run.drones[0].agent.map.sources) > 1  # and merged peers' map layers


@pytest.mark.parametrize("kind", ["froshe", "fame"])
def test_froshe_and_fame_planners_fly_the_ci_mission(tmp_path, kind):
    mission = load_mission(CI_MISSION, [f"name={kind}", f"planner.kind={kind}",
                                        "success.time_limit=150"])
    summary = run_mission(mission, tmp_path, progress=False)
    assert summary.success, summary.reason
    assert summary.collisions == 0


def test_a_drone_killed_mid_run_and_the_rest_still_finish(tmp_path):
    run = Lockstep(load_mission(CI_MISSION, ["name=killed", "team.count=3",
                                             "success.time_limit=150"]), tmp_path, threads=2)
    while run.clock.now_ns() < 10e9:
        assert run.step() is None
    run.kill(1)
    summary = run.run()
    assert summary.success, summary.reason
    assert summary.collisions == 0
    assert 1 in run.drones[0].agent.comms.lost_peers()
    assert 1 in run.drones[2].agent.comms.lost_peers()
