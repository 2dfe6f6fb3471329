"""``fp-flight fly`` as a separate process against ``fp-emulator serve`` with a forest.

Both run as subprocesses over real sockets (MAVLink on UDP, scans on UDP) on free ports,
as on a bench: the agent takes off, flies in OFFBOARD within the mission's limits, and
on SIGTERM lands, disarms and exits with its log complete.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fp_flight.logging import LogReader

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
                 "--id", "0", "--mission", str(mission), "--out", str(tmp_path))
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
    msgs = list(reader.messages({"/uav0/state", "/uav0/setpoint", "/uav0/scan"}))
    assert not reader.truncated
    states = [m.json() for m in msgs if m.topic == "/uav0/state"]
    last = states[-1]
    assert last["landed"] and not last["armed"], last
    assert any(m.topic == "/uav0/scan" for m in msgs), "no scans reached the agent"
    v = np.array([m.json()["velocity"] for m in msgs if m.topic == "/uav0/setpoint"])
    assert len(v) > 40  # >= 20 Hz while exploring
    assert np.linalg.norm(v[:, :2], axis=1).max() <= 1.0 + 1e-6  # the mission's v_max
    assert np.abs(v[:, 2]).max() <= 0.5 + 1e-6  # vz_max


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
