"""True clearance to obstacles in lockstep missions: how close drones come to trunks, and why.

    nice -n 10 .venv/bin/python benchmarks/clearance.py MISSION.toml [--set key=value ...]
        [--seeds 0 1 2] [--out DIR]

Steps an :class:`emulator.harness.lockstep.Lockstep` and records, every control tick (world ENU m,
mission time s), for each airborne drone: its true clearance to the nearest obstacle
surface (``world.obstacle_scene`` distance: trunks, branches, walls), the true clearance of
the position setpoint it was just sent, the error of its estimated position
(``agent.position``) against the truth, its true speed, phase and plan target. Near
obstacles (true clearance under ``--near-map`` m) it also records the clearance the agent's
own map shows: the distance from the estimated position to the nearest OCCUPIED voxel
centre.

Per run it prints the minimum clearance, when, and the pose error then; on a collision the
last 3 s of the series, the path being flown (``agent._flying_path``) and whether what is left
of it is clear in the agent's map (the planner's own check) and in truth. Columns:
``Series.COLS`` (``e*`` estimated minus true position, ``s*`` the setpoint, ``*clear`` true
/ map clearances, ``drift`` the pose error at the odometry's own stamp, without the scan
latency). A drone is in
danger below ``drone_radius + 0.1`` m; it crashes below ``drone_radius``. The series of
every run go to ``DIR/<name>-<size>m-<planner>-fp<0|1>-<odometry>-seed<N>.npz``
and a line per run to ``DIR/runs.jsonl``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import open3d as o3d

from emulator.clock import NS_PER_S
from emulator.harness.lockstep import Lockstep
from fp_flight.control.paths import path_blocked, remaining_path
from fp_flight.mission import Mission, load_mission

NEAR_MISS_MARGIN = 0.1
"""A clearance below drone radius + this (m) is a near miss."""
TAIL_S = 3.0
PATH_STEP = 0.05
"""Sampling step (m) along a path for its true clearance."""


@dataclass
class RunResult:
    """One run: what ended it and the closest approach (world ENU m, mission s)."""

    mission: str
    planner: str
    fp: bool
    seed: int
    odometry: str
    size: float
    reason: str
    sim_s: float
    wall_s: float
    coverage: float
    min_clearance: float
    t_min: float
    pose_error_at_min: float
    map_clearance_at_min: float
    setpoint_clearance_at_min: float
    setpoint_map_clearance_at_min: float
    drift_at_min: float
    max_pose_error: float
    max_drift: float
    near_misses: int


class Series:
    """Per-tick columns for one drone, grown in chunks."""

    COLS = ("t", "x", "y", "z", "ex", "ey", "ez", "sx", "sy", "sz", "speed", "clear",
            "sp_clear", "map_clear", "sp_map_clear", "drift", "phase", "tx", "ty", "tz")

    def __init__(self) -> None:
        self.rows: list[list[float]] = []

    def add(self, row: list[float]) -> None:
        self.rows.append(row)

    def array(self) -> np.ndarray:
        return np.asarray(self.rows, float).reshape(-1, len(self.COLS))


PHASES: dict[str, int] = {}


def _phase_code(name: str) -> int:
    return PHASES.setdefault(name, len(PHASES))


def surface_distance(scene: o3d.t.geometry.RaycastingScene, pts: np.ndarray) -> np.ndarray:
    """(M,) distance (m) from world points (M, 3) to the nearest obstacle triangle."""
    q = o3d.core.Tensor(np.asarray(pts, np.float32).reshape(-1, 3))
    return scene.compute_distance(q).numpy().astype(float)


def map_clearance(agent, p: np.ndarray, radius: float = 1.5) -> float:
    """Distance (m) from ``p`` (map frame) to the agent's map's nearest OCCUPIED voxel
    centre within ``radius`` (inf if none): the clearance the agent's map shows there."""
    occ = agent.map.occupied_centers(p - radius, p + radius)
    if len(occ) == 0:
        return float("inf")
    return float(np.min(np.linalg.norm(occ - p, axis=1)))


def path_truth_clearance(scene, path: np.ndarray) -> float:
    """Smallest true obstacle distance (m) along a polyline, sampled every PATH_STEP."""
    pts = np.asarray(path, float).reshape(-1, 3)
    if len(pts) < 2:
        return float(surface_distance(scene, pts).min()) if len(pts) else float("inf")
    seg = [a + np.linspace(0, 1, max(int(np.linalg.norm(b - a) / PATH_STEP), 1) + 1)[:, None]
           * (b - a) for a, b in zip(pts[:-1], pts[1:], strict=True)]
    return float(surface_distance(scene, np.vstack(seg)).min())


def run_one(mission: Mission, out_dir: Path, near_map: float,
            every_s: float = 60.0) -> tuple[RunResult, dict]:
    """Step one mission to its end, recording every drone's clearance every tick; a line
    of progress every ``every_s`` sim seconds. Ctrl-C (SIGINT) ends the run early and
    still reports and saves it."""
    with tempfile.TemporaryDirectory() as tmp:
        ls = Lockstep(mission, Path(tmp))
        scene = ls.world.obstacle_scene
        radius = mission.team.drone_radius
        series = {d.id: Series() for d in ls.drones}
        hist: dict[int, deque] = {d.id: deque(maxlen=20) for d in ls.drones}
        reason = None
        wall0 = time.perf_counter()
        crashed: int | None = None
        next_note = every_s
        try:
            while reason is None:
                try:
                    reason = ls.step()
                except KeyboardInterrupt:
                    reason = "interrupted"
                    break
                now = ls.clock.now_ns() / NS_PER_S
                if now >= next_note:
                    next_note += every_s
                    _progress(mission, now, series)
                air = [d for d in ls.active if not d.vehicle.truth.landed]
                if not air:
                    continue
                true = np.array([d.vehicle.truth.position_enu for d in air])
                sps = np.array([d.agent.limiter.last.position if d.agent.limiter.last is not None
                                else d.vehicle.truth.position_enu for d in air])
                dist = surface_distance(scene, np.vstack([true, sps]))
                for k, d in enumerate(air):
                    a, t = d.agent, d.vehicle.truth
                    err = a.position - t.position_enu
                    mc = smc = float("nan")
                    if dist[k] < near_map:
                        mc, smc = map_clearance(a, a.position), map_clearance(a, sps[k])
                    hist[d.id].append((ls.clock.now_ns(), t.position_enu))
                    drift = _drift(a, hist[d.id])
                    tgt = a.status.target if a.status.target is not None else np.full(3, np.nan)
                    series[d.id].add([now, *t.position_enu, *err, *sps[k],
                                      float(np.linalg.norm(t.velocity_enu)), dist[k],
                                      dist[len(air) + k], mc, smc, drift,
                                      _phase_code(a.status.phase),
                                      *tgt])
                    if t.crashed and crashed is None:
                        crashed = d.id
                if crashed is not None:
                    reason = "collision"
        finally:
            wall = time.perf_counter() - wall0
            crash_info = _crash_report(ls, crashed, series, scene) if crashed is not None else {}
            ls.reason = reason or "interrupted"
            summary = ls.close()
    arrays = {f"uav{i}": s.array() for i, s in series.items()}
    tag = (f"{mission.name}-{mission.world.size[0]:g}m-{mission.planner.kind}"
           f"-fp{int(mission.planner.fp)}-{getattr(mission.map, 'odometry', 'lidar')}"
           f"-seed{mission.seed}")
    np.savez_compressed(out_dir / f"{tag}.npz", **arrays,
                        cols=np.array(Series.COLS))
    allrows = np.vstack([a for a in arrays.values() if len(a)] or [np.zeros((0, len(Series.COLS)))])
    res = _result(mission, reason or "interrupted", summary.coverage, allrows, wall, radius)
    return res, crash_info


def _progress(mission: Mission, now: float, series: dict[int, Series]) -> None:
    c = Series.COLS.index
    parts = []
    for i, s in series.items():
        a = s.array()
        if len(a):
            parts.append(f"uav{i} min clearance {a[:, c('clear')].min():.3f} m, drift now "
                         f"{a[-1, c('drift')]:.3f} (max {np.nanmax(a[:, c('drift')]):.3f}) m")
    print(f"  [{mission.name} {mission.planner.kind} fp={mission.planner.fp} seed="
          f"{mission.seed}] {now:.0f} s: " + "; ".join(parts), flush=True)


def _drift(agent, hist: deque) -> float:
    """Error (m) of the latest odometry pose against the truth at that pose's own stamp
    (mid-sweep), i.e. the pose error without the scan latency; NaN if not in the history."""
    stamp = getattr(agent.odometry, "_last_stamp_ns", None)
    if stamp is None:
        return float("nan")
    for t_ns, p in reversed(hist):
        if t_ns <= stamp:
            return float(np.linalg.norm(agent.position - p))
    return float("nan")


def _result(mission: Mission, reason: str, coverage: float, rows: np.ndarray, wall: float,
            radius: float) -> RunResult:
    c = Series.COLS.index
    err = np.linalg.norm(rows[:, c("ex"):c("ez") + 1], axis=1) if len(rows) else np.zeros(1)
    if len(rows):
        k = int(np.argmin(rows[:, c("clear")]))
        r = rows[k]
        mins = (float(r[c("clear")]), float(r[c("t")]), float(err[k]), float(r[c("map_clear")]),
                float(r[c("sp_clear")]), float(r[c("sp_map_clear")]), float(r[c("drift")]))
        near = rows[:, c("clear")] < radius + NEAR_MISS_MARGIN
        episodes = int(np.count_nonzero(near[1:] & ~near[:-1]) + int(near[0]))
        sim = float(rows[-1, c("t")])
    else:
        mins, episodes, sim = (float("inf"), 0.0, 0.0, *[float("nan")] * 4), 0, 0.0
    return RunResult(mission.name, mission.planner.kind, mission.planner.fp, mission.seed,
                     str(getattr(mission.map, "odometry", "lidar")), float(mission.world.size[0]),
                     reason, sim, wall, coverage, *mins, float(err.max()),
                     float(np.nanmax(rows[:, c("drift")])) if len(rows) else float("nan"),
                     episodes)


def _crash_report(ls: Lockstep, i: int, series: dict[int, Series], scene) -> dict:
    """The last TAIL_S of the crashed drone's series, its path, and whether that path is
    clear in its map and in truth."""
    d = ls.drones[i]
    a = d.agent
    rows = series[i].array()
    tail = rows[rows[:, 0] >= rows[-1, 0] - TAIL_S]
    path = np.asarray(a._flying_path, float)
    ahead = remaining_path(path, a.position) if len(path) else path
    info = {
        "drone": i,
        "tail": tail[::4].round(3).tolist(),
        "path": path.round(3).tolist(),
        "path_blocked_in_map": bool(path_blocked(a.map, ahead, a.clearance,
                                                 allow_unknown=a.mission.limits.fly_unknown))
        if len(ahead) else None,
        "path_truth_clearance": path_truth_clearance(scene, path) if len(path) else None,
        "ahead_truth_clearance": path_truth_clearance(scene, ahead) if len(ahead) else None,
        "trajectory_start_s": a._trajectory.t0_ns / NS_PER_S if a._trajectory is not None else None,
        "map_clearance_now": map_clearance(a, a.position),
    }
    return info


def _print_run(r: RunResult, crash: dict, radius: float) -> None:
    flag = "CRASH" if r.reason == "collision" else (
        "NEAR MISS" if r.min_clearance < radius + NEAR_MISS_MARGIN else "ok")
    print(f"{r.mission} {r.planner} fp={r.fp} seed={r.seed} odometry={r.odometry} "
          f"size={r.size:g}: {r.reason} at {r.sim_s:.1f} s (coverage {100 * r.coverage:.1f} %, "
          f"{r.wall_s:.0f} wall s) | min clearance {r.min_clearance:.3f} m at {r.t_min:.1f} s, "
          f"pose error then {r.pose_error_at_min:.3f} m (max {r.max_pose_error:.3f}), map "
          f"clearance then {r.map_clearance_at_min:.3f} m, setpoint clearance "
          f"{r.setpoint_clearance_at_min:.3f} m (in its map "
          f"{r.setpoint_map_clearance_at_min:.3f}), "
          f"drift then {r.drift_at_min:.3f} m (max {r.max_drift:.3f}), near-miss episodes "
          f"{r.near_misses} [{flag}]",
          flush=True)
    if crash:
        print("  last 3 s (every 0.2 s): " + ", ".join(Series.COLS), flush=True)
        for row in crash["tail"]:
            print("   ", " ".join(f"{v:7.3f}" for v in row))
        print(f"  flying path: {crash['path']}")
        print(f"  trajectory started {crash['trajectory_start_s']} s; rest of path blocked in "
              f"map: {crash['path_blocked_in_map']}; path true clearance "
              f"{crash['path_truth_clearance']}, ahead {crash['ahead_truth_clearance']}; map "
              f"clearance now {crash['map_clearance_now']:.3f}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mission")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--out", default="logs/clearance")
    ap.add_argument("--every", type=float, default=60.0, help="progress line period, sim s")
    ap.add_argument("--near-map", type=float, default=1.0,
                    help="record the map's clearance when the true one is below this, m")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for seed in args.seeds:
        mission = load_mission(args.mission, [*args.overrides, f"seed={seed}"])
        res, crash = run_one(mission, out, args.near_map, args.every)
        _print_run(res, crash, mission.team.drone_radius)
        with (out / "runs.jsonl").open("a") as f:
            f.write(json.dumps({**asdict(res), "overrides": args.overrides,
                                "crash": crash}) + "\n")


if __name__ == "__main__":
    main()
