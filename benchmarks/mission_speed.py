"""Lockstep speed and exploration time of a whole mission (default: the paper's single-drone
50 m sparse forest with 20,000-point scans at 10 Hz).

    .venv/bin/python benchmarks/mission_speed.py [MISSION.toml] [--set key=value ...]

Prints simulated seconds per wall second (whole pipeline: emulated autopilot, LiDAR ray
casting, KISS-ICP, voxel map, frontiers, viewpoints, gains, DP-GMM, planning, MCAP
logging), time to the coverage target, path length, FP latency, the process CPU time, and
the odometry drift against ground truth read back from the log. Target (issue 6): >= 5x
real time on one core for one drone.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from emulator.harness.lockstep import run_mission
from fp_flight.logging import LogReader
from fp_flight.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]


def drift(log: Path, drone: int = 0) -> tuple[float, float]:
    """(final, max) distance between the estimated and the true position, metres."""
    est, tru = {}, {}
    for m in LogReader(log).messages({f"/uav{drone}/pose", f"/truth/uav{drone}/pose"}):
        p = m.json()["pose"]["position"]
        (est if m.topic.startswith("/uav") else tru)[m.log_time_ns] = (p["x"], p["y"], p["z"])
    t_est = np.array(sorted(est))
    if len(t_est) == 0 or not tru:
        return float("nan"), float("nan")
    errs = []
    for t, p in sorted(tru.items()):
        i = int(np.clip(np.searchsorted(t_est, t), 0, len(t_est) - 1))
        errs.append(np.linalg.norm(np.subtract(est[t_est[i]], p)))
    return float(errs[-1]), float(max(errs))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mission", nargs="?", default=str(ROOT / "missions" / "paper_sparse_1.toml"))
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--threads", type=int, default=1, help="lockstep threads (drones per tick)")
    args = ap.parse_args()
    mission = load_mission(args.mission, args.overrides)
    with tempfile.TemporaryDirectory() as tmp:
        cpu0 = time.process_time()
        s = run_mission(mission, Path(tmp), progress=True, threads=args.threads)
        cpu = time.process_time() - cpu0
        final, worst = drift(Path(s.log))
        size = Path(s.log).stat().st_size
    print(f"mission            {s.mission} ({mission.team.count} drone(s), "
          f"{mission.sensor.points} points/scan at {mission.sensor.rate:g} Hz)")
    print(f"result             {'SUCCESS' if s.success else 'FAILED'} ({s.reason}), "
          f"coverage {s.coverage * 100:.1f} %")
    print(f"time to target     {s.time_to_target_s} s (sim)")
    print(f"lockstep speed     {s.speed_x:.2f}x real time on {args.threads} thread(s) "
          f"({s.sim_time_s:.0f} sim s in {s.wall_time_s:.0f} wall s)")
    print(f"CPU                {cpu:.0f} s process CPU -> {s.sim_time_s / cpu:.2f} sim s per CPU s")
    print(f"path length        {', '.join(f'{p:.1f}' for p in s.path_length_m)} m")
    print(f"odometry drift     final {final:.2f} m, max {worst:.2f} m "
          f"({100 * final / max(s.path_length_m[0], 1e-9):.2f} % of distance)")
    print(f"FP latency         median {s.fp_latency_ms_median} ms, p95 {s.fp_latency_ms_p95} ms")
    print(f"log                {size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
