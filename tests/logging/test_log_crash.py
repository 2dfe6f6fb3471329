"""A writer process killed with SIGKILL leaves a log readable up to its last flush."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fp_flight.logging import LogReader

WRITER = r"""
import sys, time
import numpy as np
from fp_flight.logging import LogWriter
log = LogWriter(sys.argv[1], metadata={"mission_name": "killed"}, flush_period_s=0.5)
heavy = sys.argv[2] == "heavy"
pts = np.random.default_rng(0).normal(size=(20_000, 3))
t0 = time.monotonic()
k = 0
while True:
    now = time.monotonic() - t0
    if heavy:   # a 20k-point scan every step: far more than the default rates
        log.point_cloud("/uav0/scan", int(now * 1e9), "uav0/lidar", pts)
    log.pose("/uav0/pose", int(now * 1e9), (now, 0.0, 1.5))
    log.write("/uav0/state", "fp_flight.VehicleState", {"position": [now, 0, 1.5],
              "velocity": [1, 0, 0], "yaw": 0.0, "mode": "OFFBOARD", "armed": True,
              "landed": False, "in_control": True}, int(now * 1e9))
    k += 1
    if k == 100:
        print("ready", flush=True)
    time.sleep(0.005)
"""


@pytest.mark.parametrize("load", ["light", "heavy"])
def test_sigkilled_writer_leaves_readable_truncated_log(tmp_path: Path, load: str) -> None:
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path), load],
                            stdout=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parents[2])
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        time.sleep(2.0)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    assert proc.returncode == -signal.SIGKILL
    reader = LogReader(path)
    msgs = list(reader.messages())
    assert reader.truncated and not reader.complete
    assert reader.metadata["fp-flight"]["mission_name"] == "killed"
    poses = [m for m in msgs if m.topic == "/uav0/pose"]
    # ran >= 2.5 s with a 0.5 s flush period: at least ~1.5 s of data must be on disk
    assert len(poses) > (100 if load == "light" else 10)
    assert poses[-1].log_time_ns > 1.5e9
    assert all(m.json()["pose"]["position"]["z"] == 1.5 for m in poses)
