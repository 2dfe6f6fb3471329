"""``fp-emulator run --sitl ../shared/px4/run_px4_sih.sh --set team.count=2``: a two-drone
team against two real PX4 SITL instances (-i 0, -i 1). Both instances' GCS links send to
UDP 14550 (PX4 ``ROMFS/px4fmu_common/init.d-posix/px4-rc.mavlink``), told apart by
system id 1 and 2 (``init.d-posix/rcS``): the run must boot both, wait until both are
armable, have both agents take OFFBOARD and arm, follow both drones on SIH's ground truth
(HIL_STATE_QUATERNION; tests/test_followed_px4_truth.py checks the follower takes it over
the estimate), name px4-sitl in its summary and leave no child process
behind. A short time limit: this checks the harness, not the flight. That the vehicles
rise is not asserted: measured against SIH's truth, take-offs in OFFBOARD often stay on
the ground for 15-60 s while EKF2's height climbs (issue 12; px4_takeoff_height.md); the
follower on the estimate used to hide it. Skipped with the finder's reason when PX4 is
absent."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from emulator.real_sitl.px4 import find_px4
from fp_flight.logging import LogReader, topics

FOUND = find_px4()
pytestmark = pytest.mark.skipif(isinstance(FOUND, str), reason=str(FOUND))


def _processes_naming(text: str) -> list[str]:
    """Command lines of live processes that mention ``text`` (a run's output folder)."""
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmd:
            found.append(f"{proc.name}: {cmd}")
    return found


def test_px4_team_of_two_flies(tmp_path: Path) -> None:
    assert not isinstance(FOUND, str)
    out = tmp_path / "out"
    res = subprocess.run(
        [sys.executable, "-m", "emulator.cli", "run", "missions/ci_small.toml", "--quiet",
         "--sitl", str(FOUND.source / "run_px4_sih.sh"), "--out", str(out),
         "--set", "team.count=2", "--set", "map.odometry=autopilot",
         "--set", "success.time_limit=12"],
        capture_output=True, text=True, timeout=150)
    assert res.returncode in (0, 1), res.stdout + res.stderr
    assert _processes_naming(str(out)) == []  # every PX4 and agent stopped
    s = json.loads((out / "ci_small.summary.json").read_text())
    assert s["autopilot"] == "px4-sitl"
    assert len(s["path_length_m"]) == 2, s["path_length_m"]
    reader = LogReader(out / "ci_small-truth.mcap")
    for i in (0, 1):
        poses = [m.json() for m in reader.messages({topics.truth_pose(i)})]
        assert len(poses) >= 5, f"uav{i} not followed"
        # (where the follower puts the truth's 0 m is not asserted: the first pose read
        # +0.026 m in one run, -0.113 m in another, its height reference being PX4's home)
        agent = LogReader(out / f"ci_small-uav{i}.mcap")
        events = [m.json()["message"] for m in agent.messages({topics.uav(i, "events")})]
        assert any(e.endswith("-> OFFBOARD") for e in events), events
        assert any(m.json()["armed"] for m in agent.messages({topics.uav(i, "state")}))
        assert (out / f"sitl-uav{i}" / "px4.out").is_file()
