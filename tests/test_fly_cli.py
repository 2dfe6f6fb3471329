"""``fp-flight fly`` as a separate process against ``fp-emulator serve`` with a forest.

Both run as subprocesses over real sockets (MAVLink on UDP, scans on UDP) on free ports,
as on a bench: the agent takes off, flies in OFFBOARD within the mission's limits, and
on SIGTERM lands, disarms and exits with its log complete.
"""

from __future__ import annotations

import os
import selectors
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from fp_flight.agent_cli import (
    LINK_LOST_GIVE_UP_S,
    FlyEnding,
    registration_summary,
    vehicle_left,
)
from fp_flight.agent_status import AgentStatus
from fp_flight.clock import NS_PER_S, ManualClock
from fp_flight.errors import BadInput
from fp_flight.logging import LogReader
from fp_flight.vehicle import Phase, VehicleState

ROOT = Path(__file__).resolve().parents[1]
MISSION = """\
name = "fly-cli"
[world]
kind = "forest"
density = "sparse"
size = [12.0, 12.0]
[sensor]
points = 4000
[success]
time_limit = 60.0
"""


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _fly(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "fp_flight.cli", "fly", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _states(log: Path) -> list[dict]:
    return [m.json() for m in LogReader(log).messages({"/uav0/state"})]


@pytest.mark.timeout(120)
def test_fly_takes_off_in_offboard_and_lands_on_sigterm(tmp_path: Path) -> None:
    mission = tmp_path / "fly-cli.toml"
    mission.write_text(MISSION)
    mav, scan = _free_udp_port(), _free_udp_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "emulator.cli", "serve", "--mission", str(mission),
         "--forest", "sparse", "--base-port", str(mav), "--scan-base-port", str(scan),
         "--status-interval", "0"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    agent = _fly("--connect", f"udpin://127.0.0.1:{mav}", "--lidar", f"udp://127.0.0.1:{scan}",
                 "--id", "0", "--mission", str(mission), "--out", str(tmp_path),
                 "--peers", f"127.0.0.1:{_free_udp_port()}",
                 env={**os.environ, "FP_FLIGHT_TEAM_KEY": "a-team-key-of-32-bytes-for-tests"})
    log = tmp_path / "fly-cli-uav0.mcap"
    try:
        deadline = time.monotonic() + 75.0
        flying = False
        while time.monotonic() < deadline and not flying:
            time.sleep(1.0)
            assert agent.poll() is None, agent.communicate()
            assert server.poll() is None, server.communicate()
            if log.is_file():
                flying = any(s["mode"] == "OFFBOARD" and s["position"][2] > 0.5
                             for s in _states(log))
        assert flying, "the agent never flew in OFFBOARD above 0.5 m"
        time.sleep(3.0)  # explore a little
        agent.send_signal(signal.SIGTERM)
        _, err = agent.communicate(timeout=40)
        assert agent.returncode in (0, 1), err  # ended by itself, not killed
    finally:
        for p in (agent, server):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.communicate(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.communicate()
    reader = LogReader(log)
    msgs = list(reader.messages({"/uav0/state", "/uav0/setpoint", "/uav0/scan",
                                 "/uav0/comms", "/mission"}))
    assert not reader.truncated
    assert any(m.topic == "/mission" for m in msgs)  # one wiring: fly logs the mission too
    assert any(m.topic == "/uav0/comms" for m in msgs), "--peers with a key: no team link"
    states = [m.json() for m in msgs if m.topic == "/uav0/state"]
    last = states[-1]
    assert last["landed"] and not last["armed"], last
    assert any(m.topic == "/uav0/scan" for m in msgs), "no scans reached the agent"
    v = np.array([m.json()["velocity"] for m in msgs if m.topic == "/uav0/setpoint"])
    assert len(v) > 40  # >= 20 Hz while exploring
    assert np.linalg.norm(v[:, :2], axis=1).max() <= 1.0 + 1e-6  # the mission's v_max
    assert np.abs(v[:, 2]).max() <= 0.5 + 1e-6  # vz_max


@pytest.mark.timeout(60)
def test_fly_with_peers_refuses_to_start_without_a_team_key(tmp_path: Path) -> None:
    mission = tmp_path / "m.toml"
    mission.write_text(MISSION)
    env = {k: v for k, v in os.environ.items() if k != "FP_FLIGHT_TEAM_KEY"}
    p = _fly("--connect", "udpin://127.0.0.1:0", "--lidar", "udp://127.0.0.1:0",
             "--peers", "127.0.0.1:7601", "--id", "0", "--mission", str(mission),
             "--out", str(tmp_path), env=env)
    _, err = p.communicate(timeout=50)
    assert p.returncode == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--team-key-file" in lines[0], err


@pytest.mark.timeout(60)
def test_fly_setup_failure_closes_what_it_opened(tmp_path: Path) -> None:
    """A team link that cannot bind (its port taken) is bad input, and the log opened
    before it is closed whole (readable to the end), not left unfinished."""
    mission = tmp_path / "m.toml"
    mission.write_text(MISSION)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        p = _fly("--connect", "udpin://127.0.0.1:0", "--lidar", "udp://127.0.0.1:0",
                 "--peers", "127.0.0.1:7601", "--listen", f"127.0.0.1:{port}", "--id", "0",
                 "--mission", str(mission), "--out", str(tmp_path),
                 env={**os.environ, "FP_FLIGHT_TEAM_KEY": "a-team-key-of-32-bytes-for-tests"})
        _, err = p.communicate(timeout=50)
    assert p.returncode == 2 and len(err.strip().splitlines()) == 1 and "--listen" in err, err
    reader = LogReader(tmp_path / "fly-cli-uav0.mcap")
    assert [m.topic for m in reader.messages({"/mission"})] == ["/mission"]
    assert not reader.truncated


@pytest.mark.timeout(60)
@pytest.mark.parametrize("args, names", [
    (["--connect", "bogus://nowhere", "--lidar", "udp://127.0.0.1:0"], "bogus://nowhere"),
    (["--connect", "udpin://127.0.0.1:0", "--lidar", "ftp://x"], "ftp://x"),
    (["--connect", "udpin://127.0.0.1:0", "--lidar", "udp://127.0.0.1:0",
      "--peers", "127.0.0.1:notaport"], "127.0.0.1:notaport"),
])
def test_fly_bad_urls_exit_2_with_one_line(tmp_path: Path, args: list[str], names: str) -> None:
    mission = tmp_path / "m.toml"
    mission.write_text(MISSION)
    p = _fly(*args, "--id", "0", "--mission", str(mission), "--out", str(tmp_path))
    out, err = p.communicate(timeout=50)
    assert p.returncode == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and names in lines[0] and "Traceback" not in err, err


@pytest.mark.timeout(60)
def test_fly_missing_mission_exits_2_with_one_line(tmp_path: Path) -> None:
    missing = tmp_path / "nope.toml"
    p = _fly("--connect", "udpin://127.0.0.1:0", "--lidar", "udp://127.0.0.1:0", "--id", "0",
             "--mission", str(missing), "--out", str(tmp_path))
    _, err = p.communicate(timeout=50)
    assert p.returncode == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(missing) in lines[0], err


def _serve(mission: Path, mav: int, scan: int) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "emulator.cli", "serve", "--mission", str(mission),
         "--forest", "sparse", "--base-port", str(mav), "--scan-base-port", str(scan),
         "--status-interval", "0"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_flying(agent: subprocess.Popen, server: subprocess.Popen, log: Path) -> None:
    deadline = time.monotonic() + 75.0
    while time.monotonic() < deadline:
        time.sleep(1.0)
        assert agent.poll() is None, agent.communicate()
        assert server.poll() is None, server.communicate()
        try:
            states = _states(log)
        except BadInput:  # not there yet, or opened and its magic bytes not yet flushed
            continue
        if any(s["mode"] == "OFFBOARD" and s["position"][2] > 0.5 for s in states):
            return
    raise AssertionError("the agent never flew in OFFBOARD above 0.5 m")


def _stop_all(*procs: subprocess.Popen) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
            try:
                p.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.communicate()


def _exit_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fp-flight fly: "), err
    return lines[0]


@pytest.mark.timeout(150)
def test_fly_sigterm_exit_says_why_and_that_it_landed(tmp_path: Path) -> None:
    """Issue 16 item 5: the exit line names the reason and what the vehicle was left doing."""
    mission = tmp_path / "fly-cli.toml"
    mission.write_text(MISSION)
    mav, scan = _free_udp_port(), _free_udp_port()
    server = _serve(mission, mav, scan)
    agent = _fly("--connect", f"udpin://127.0.0.1:{mav}", "--lidar", f"udp://127.0.0.1:{scan}",
                 "--id", "0", "--mission", str(mission), "--out", str(tmp_path))
    try:
        _wait_flying(agent, server, tmp_path / "fly-cli-uav0.mcap")
        agent.send_signal(signal.SIGTERM)
        _, err = agent.communicate(timeout=40)
    finally:
        _stop_all(agent, server)
    assert agent.returncode == 1
    assert _exit_line(err) == "fp-flight fly: stopped by SIGTERM; landed and disarmed"


class _GroundStation:
    """A MAVLink relay between the emulated PX4 and the agent (as mavlink-router would be),
    through which a pilot's ground station (system 255) talks to the vehicle too."""

    def __init__(self, vehicle_side: int, agent_port: int) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        self.mavlink = mavlink
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.a.bind(("127.0.0.1", vehicle_side))
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.b.bind(("127.0.0.1", 0))
        self.agent = ("127.0.0.1", agent_port)
        self.vehicle: tuple[str, int] | None = None
        self.gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.modes: list[int] = []  # HEARTBEAT.custom_mode of the vehicle
        self.acks: list[int] = []  # DO_SET_MODE results to us
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        mav = self.mavlink
        sel = selectors.DefaultSelector()
        sel.register(self.a, selectors.EVENT_READ)
        sel.register(self.b, selectors.EVENT_READ)
        while not self._stop.is_set():
            for key, _ in sel.select(timeout=0.1):
                data, addr = key.fileobj.recvfrom(65536)
                if key.fileobj is self.b:
                    if self.vehicle is not None:
                        self.a.sendto(data, self.vehicle)
                    continue
                self.vehicle = addr
                self.b.sendto(data, self.agent)
                for m in self.parser.parse_buffer(data) or ():
                    if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                        self.modes.append(m.custom_mode)
                    elif (m.get_type() == "COMMAND_ACK" and m.target_system == 255
                          and m.command == mav.MAV_CMD_DO_SET_MODE):
                        self.acks.append(m.result)

    def set_mode(self, main: int, sub: int) -> None:
        mav = self.mavlink
        assert self.vehicle is not None
        msg = self.gcs.command_long_encode(1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, main, sub,
                                           0, 0, 0, 0)
        self.a.sendto(msg.pack(self.gcs), self.vehicle)

    def wait_mode(self, custom_mode: int, timeout_s: float = 5.0) -> None:
        n = len(self.modes)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if custom_mode in self.modes[n:]:
                return
            time.sleep(0.1)
        raise AssertionError(f"vehicle never reported mode {custom_mode:#x}: {self.modes[-3:]}"
                             f", DO_SET_MODE results {self.acks}")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.a.close()
        self.b.close()


PX4_LOITER_MODE, PX4_OFFBOARD_MODE = (4 << 16) | (3 << 24), 6 << 16


@pytest.mark.timeout(150)
def test_fly_pilot_hand_back_then_exit_leaves_the_pilot_in_charge(tmp_path: Path) -> None:
    """Issue 16 item 5: a pilot takes PX4 into AUTO.LOITER and hands OFFBOARD back (the
    agent kept the offboard signal alive, so PX4 accepts it) and the agent flies on; the
    pilot takes over again, and on SIGTERM the agent exits saying it left the vehicle armed,
    airborne, in the pilot's mode."""
    mission = tmp_path / "fly-cli.toml"
    mission.write_text(MISSION)
    mav, agent_port, scan = _free_udp_port(), _free_udp_port(), _free_udp_port()
    server = _serve(mission, mav, scan)
    gcs = _GroundStation(mav, agent_port)
    agent = _fly("--connect", f"udpin://127.0.0.1:{agent_port}", "--lidar",
                 f"udp://127.0.0.1:{scan}", "--id", "0", "--mission", str(mission),
                 "--out", str(tmp_path))
    log = tmp_path / "fly-cli-uav0.mcap"
    try:
        _wait_flying(agent, server, log)
        gcs.set_mode(4, 3)  # AUTO.LOITER
        gcs.wait_mode(PX4_LOITER_MODE)
        time.sleep(3.0)  # the pilot flies a while
        gcs.set_mode(6, 0)  # OFFBOARD handed back
        gcs.wait_mode(PX4_OFFBOARD_MODE)
        assert gcs.acks[-1] == 0, gcs.acks  # MAV_RESULT_ACCEPTED
        time.sleep(3.0)  # the agent flies again
        assert gcs.modes[-1] == PX4_OFFBOARD_MODE
        gcs.set_mode(4, 3)
        gcs.wait_mode(PX4_LOITER_MODE)
        time.sleep(1.0)
        agent.send_signal(signal.SIGTERM)
        _, err = agent.communicate(timeout=40)
    finally:
        _stop_all(agent, server)
        gcs.close()
    assert agent.returncode == 1
    line = _exit_line(err)
    assert line.startswith("fp-flight fly: stopped by SIGTERM while the pilot had control"
                           " (AUTO.LOITER); vehicle left armed, airborne "), line
    assert line.endswith(" in AUTO.LOITER"), line
    ours = [s["in_control"] for s in _states(log)]  # flying on our setpoints
    runs = [c for i, c in enumerate(ours) if i == 0 or c != ours[i - 1]]
    assert runs[-4:] == [True, False, True, False], runs


class _Link:
    """What FlyEnding reads of a VehicleLink."""

    def __init__(self, phase: str, mode: str, armed: bool, z: float, connected: bool = True,
                 error: str | None = None) -> None:
        self.state = VehicleState(position=np.array([1.0, 2.0, z]), velocity=np.zeros(3),
                                  yaw_deg=0.0, armed=armed, mode=mode, landed=z < 0.05,
                                  connected=connected, phase=Phase(phase), system_id=1,
                                  error=error)
        self.flight = SimpleNamespace(ground_z=0.0)
        self.flavor_control_mode = "OFFBOARD"
        self.telemetry = SimpleNamespace(last_alert=None)

    @property
    def phase(self) -> Phase:
        return self.state.phase


def _ending(link: _Link, clock: ManualClock) -> tuple[FlyEnding, list[str]]:
    finished: list[str] = []
    agent = SimpleNamespace(link=link, status=SimpleNamespace(exploring_done=False, watchdog="ok",
                                                            worker_error=None),
                            finish=lambda: finished.append(link.state.phase))
    return FlyEnding(agent, clock, 60.0), finished


def test_fly_ending_pilot_landed_and_disarmed() -> None:
    clock = ManualClock()
    link = _Link("READY", "OFFBOARD", True, 1.5)
    end, finished = _ending(link, clock)
    assert not end.tick(None)
    link.state.phase, link.state.mode = Phase.PILOT, "POSCTL"
    assert not end.tick(None)  # waiting for a hand-back
    link.state.position[2], link.state.landed, link.state.armed = 0.0, True, False
    assert end.tick(None) and not finished  # the pilot stays in charge
    assert end.summary() == ("pilot took control (POSCTL); vehicle left disarmed, on the "
                             "ground, in POSCTL")


def test_fly_ending_names_the_autopilot_failsafe_that_took_control() -> None:
    clock = ManualClock()
    link = _Link("READY", "OFFBOARD", True, 1.5)
    end, _ = _ending(link, clock)
    assert not end.tick(None)
    clock.set(10 * NS_PER_S)
    link.telemetry.last_alert = (9_700_000_000, "Failsafe: position estimate lost, land")
    link.state.phase, link.state.mode = Phase.PILOT, "AUTO.LAND"
    assert not end.tick(None)
    link.state.position[2], link.state.landed, link.state.armed = 0.0, True, False
    assert end.tick(None)
    assert end.summary().startswith(
        'pilot or autopilot failsafe took control (AUTO.LAND, 0.3 s after the autopilot\'s '
        '"Failsafe: position estimate lost, land"); vehicle left disarmed'), end.summary()
    link.telemetry.last_alert = (0, "an old warning")  # 10 s before: a pilot's doing
    end, _ = _ending(link, clock)
    end.tick(None)
    assert end.summary().startswith("pilot took control (AUTO.LAND)"), end.summary()


def test_fly_ending_link_lost_while_landing_gives_up() -> None:
    clock = ManualClock()
    link = _Link("READY", "OFFBOARD", True, 1.5)
    end, finished = _ending(link, clock)
    clock.set(61 * NS_PER_S)
    link.state.phase, link.state.connected = Phase.LINK_LOST, False
    assert not end.tick(None) and finished == [Phase.LINK_LOST]
    clock.advance(int(LINK_LOST_GIVE_UP_S * NS_PER_S))
    assert not end.tick(None)
    clock.advance(NS_PER_S)
    assert end.tick(None)
    assert end.summary() == ("time limit; autopilot link lost for 30 s, could not land; "
                             "vehicle last seen armed, airborne 1.5 m above its start, "
                             "in OFFBOARD")


def test_fly_ending_start_refused() -> None:
    clock = ManualClock()
    link = _Link("PREFLIGHT", "AUTO.LOITER", False, 0.0,
                 error="MAV_CMD_COMPONENT_ARM_DISARM failed after 5 tries")
    end, finished = _ending(link, clock)
    assert not end.tick(None) and finished
    link.state.phase = Phase.DONE
    assert end.tick(None)
    assert end.summary() == ("could not start (MAV_CMD_COMPONENT_ARM_DISARM failed after 5 "
                             "tries); never took off; vehicle disarmed on the ground")


def test_fly_ending_names_the_scan_watchdog() -> None:
    clock = ManualClock()
    link = _Link("READY", "OFFBOARD", True, 1.5)
    end, finished = _ending(link, clock)
    end.agent.mission = SimpleNamespace(watchdog=SimpleNamespace(land_after_s=10.0))
    assert not end.tick(None) and not finished
    end.agent.status.watchdog = "landing"  # no valid scans: the watchdog lands the drone
    assert not end.tick(None)
    assert end.cause == "no valid LiDAR scan for 10 s of holding (scan watchdog: landing)"


def test_vehicle_left_no_autopilot() -> None:
    st = VehicleState(position=np.zeros(3), velocity=np.zeros(3), yaw_deg=0.0)
    assert vehicle_left(st, 0.0, flew=False) == "no autopilot heard; nothing flown"


def test_registration_summary_reports_wall_cpu_and_pose_age() -> None:
    st = AgentStatus()
    assert registration_summary(st) == "registration: 0 scans, none accepted"
    st.registration_ms = [float(v) for v in range(1, 101)]
    st.icp_ms = [float(v) for v in range(1, 101)]
    st.icp_cpu_ms = [v / 2 for v in st.icp_ms]
    st.scan_age_ms = [v + 100 for v in st.registration_ms]
    assert registration_summary(st) == (
        "registration: 100 scans, wall ms median 51 / p95 96 / max 100 (accepted scans' "
        "KISS-ICP median 51 / p95 96 / max 100, its CPU median 26 / p95 48 / max 50), pose "
        "age ms median 151 / p95 196 / max 200")
