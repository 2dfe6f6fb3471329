"""``fp-emulator bench ablation``: the paper's hard K-means ablation (Sec. III, "To isolate
the performance gains of soft clustering ..."), one lockstep mission at a time, resumable.

Per environment and seed two runs of the same mission: DP-GMM FP (the paper's method), then
K-means FP with K fixed to the largest DP-GMM component count that DP-GMM run logged
(``n_components`` of every ``/uav{i}/fp`` step, both drones), and P(k_c | xi) hard: 1 / |k_c|
inside the robot's cluster, 0 outside (``FrontierPrioritizer(clustering="kmeans")``; FAME
divides the clusters' summed priority by its maximum, so 1 and 1 / |k_c| rank alike).

Environments (2 drones, FAME-like + FP, as the paper's ablation):

* ``hall``: ``missions/hall_pair.toml`` as it is (the paper's basketball court stand-in:
  GPS-denied, KISS-ICP odometry, map 10 m along x);
* ``sparse``, ``mid``, ``dense``, ``multi``: the paper setup's 50 m forests (the fixed forest
  of world seed :data:`~emulator.harness.bench_grid.PAPER_FOREST_SEED`, the run seed varying
  everything else), team of 2. FAME's sensor there: ``--forest-sensor lidar`` (default) the
  360 deg LiDAR of ``benchmarks/results/paper_part1.md``'s "FAME with the LiDAR" runs
  (:data:`FOREST_LIDAR`), or ``depth`` the paper's 80 x 60 deg camera (the grid's own).

Every finished run is appended to the CSV (``--csv``, one :data:`FIELDS` row); a run whose
(environment, seed, clustering, sensor) already has a row that is not an error is skipped,
so an interrupted batch resumes (a K-means run takes its K from the CSV's DP-GMM row). Logs:
``DIR/runs/<env>_<clustering>/seed<k>/``. Each run is its own process (spawned), one at a
time; none starts while ``/tmp/fp_quiet`` exists, and a running one is stopped (SIGSTOP)
until it is gone. ``--table`` prints the markdown table of the CSV (mean +- std per environment).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from emulator.errors import UsageError
from emulator.harness.bench_ablation_args import ENVIRONMENTS, ROOT
from emulator.harness.bench_grid import PAPER_FOREST_SEED, Cell
from emulator.harness.lockstep import run_mission
from fp_flight.logging import topics
from fp_flight.logging.reader import LogReader
from fp_flight.mission import Mission, load_mission, mission_from_dict

HALL_MISSION = ROOT / "missions" / "hall_pair.toml"
QUIET_FILE = Path("/tmp/fp_quiet")
CLUSTERINGS = ("dpgmm", "kmeans")
TEAM = 2
FOREST_LIDAR = ("sensor.model=lidar", "sensor.fov_h=360", "sensor.fov_v_min=-7",
                "sensor.fov_v_max=52", "sensor.mount_pitch=30", "sensor.range=10")
"""The FroShe runs' 360 deg LiDAR given to FAME (``paper_part1.md``, "FAME with the LiDAR")."""
PAPER_PERCENT = {"hall": 23.3, "sparse": 22.5, "mid": 32.0, "dense": 23.5, "multi": 30.3}
"""DP-GMM faster than K-means, % of the K-means time (the paper; hall = basketball court)."""
FIELDS = ("env", "seed", "clustering", "k", "sensor", "success", "reason", "time_to_95",
          "coverage", "collisions", "fp_steps", "fp_latency_ms_median", "fp_latency_ms_p95",
          "components_max", "components_median", "viewpoints_median", "sim_time_s",
          "wall_time_s", "commit", "log")


@dataclass(frozen=True)
class AblationJob:
    """One run: environment, seed, clustering, K (K-means only), FAME's forest sensor."""

    env: str
    seed: int
    clustering: str
    k: int | None
    sensor: str
    out_root: str

    @property
    def out_dir(self) -> Path:
        return Path(self.out_root) / "runs" / f"{self.env}_{self.clustering}" / f"seed{self.seed}"

    def overrides(self) -> list[str]:
        """``--set`` items of this run (clustering, K, seed; the forest kept fixed)."""
        out = [f"planner.clustering={self.clustering}", f"seed={self.seed}"]
        if self.clustering == "kmeans":
            if self.k is None:
                raise ValueError("a K-means run needs K")
            out.append(f"planner.max_components={self.k}")
        if self.env != "hall":
            out.append(f"world.seed={PAPER_FOREST_SEED - self.seed}")
            if self.sensor == "lidar":
                out += FOREST_LIDAR
        return out

    def mission(self) -> Mission:
        if self.env == "hall":
            return load_mission(HALL_MISSION, self.overrides())
        cell = Cell(self.env, TEAM, "fame", True, paper=True)
        return mission_from_dict(cell.mission_dict(), origin=cell.name,
                                 overrides=self.overrides())


def fp_steps(log: str | Path) -> dict[str, np.ndarray]:
    """Every FP step of a log (all drones, in log order): ``t`` (s), ``drone``,
    ``latency_ms``, ``n_components``, ``n_viewpoints``, and ``coverage`` (0..1: the team's
    true coverage last logged at or before the step; NaN before the first)."""
    fp_topics = {topics.uav(i, "fp"): i for i in range(64)}
    rows: list[tuple[float, int, float, float, float]] = []
    cov_t: list[float] = []
    cov: list[float] = []
    for m in LogReader(log).messages(lambda t: t in fp_topics or t == topics.TRUTH_COVERAGE):
        t = m.log_time_ns * 1e-9
        msg = m.json()
        if m.topic == topics.TRUTH_COVERAGE:
            cov_t.append(t)
            cov.append(float(msg.get("team", math.nan)))
        else:
            rows.append((t, fp_topics[m.topic], float(msg["latency_ms"]),
                         float(msg["n_components"]), float(msg["n_viewpoints"])))
    a = np.array(rows, dtype=float).reshape(-1, 5)
    ct, cv = np.array(cov_t), np.array(cov)
    order = np.argsort(ct, kind="stable")
    ct, cv = ct[order], cv[order]
    idx = np.searchsorted(ct, a[:, 0], side="right") - 1
    coverage = np.where(idx >= 0, cv[np.clip(idx, 0, None)] if cv.size else np.nan, np.nan)
    return {"t": a[:, 0], "drone": a[:, 1].astype(int), "latency_ms": a[:, 2],
            "n_components": a[:, 3], "n_viewpoints": a[:, 4], "coverage": coverage}


def _commit() -> str:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, check=True, timeout=10)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def run_ablation_job(job: AblationJob) -> dict[str, Any]:
    """Run one mission (in a worker process) and return its CSV row; an exception becomes a
    row whose reason starts with ``error:`` (retried on resume)."""
    row: dict[str, Any] = {"env": job.env, "seed": job.seed, "clustering": job.clustering,
                           "k": job.k, "sensor": "lidar" if job.env == "hall" else job.sensor,
                           "commit": _commit()}
    try:
        job.out_dir.mkdir(parents=True, exist_ok=True)
        s = run_mission(job.mission(), job.out_dir, progress=False)
        steps = fp_steps(s.log)
        lat, comp = steps["latency_ms"], steps["n_components"]
        row |= {
            "success": s.success, "reason": s.reason, "time_to_95": s.time_to_target_s,
            "coverage": round(s.coverage, 4), "collisions": s.collisions,
            "fp_steps": len(lat),
            "fp_latency_ms_median": round(float(np.median(lat)), 2) if lat.size else None,
            "fp_latency_ms_p95": round(float(np.percentile(lat, 95)), 2) if lat.size else None,
            "components_max": int(comp.max()) if comp.size else None,
            "components_median": float(np.median(comp)) if comp.size else None,
            "viewpoints_median": float(np.median(steps["n_viewpoints"])) if lat.size else None,
            "sim_time_s": s.sim_time_s, "wall_time_s": round(s.wall_time_s, 1),
            "log": str(Path(s.log).relative_to(ROOT)) if Path(s.log).is_relative_to(ROOT)
            else s.log,
        }
        if job.clustering == "dpgmm":
            row["k"] = row["components_max"]
    except Exception as err:  # noqa: BLE001 - one broken run must not stop the batch
        text = str(err).splitlines()[0] if str(err) else ""
        row |= {"success": False, "reason": f"error: {type(err).__name__}: {text}"}
    return row


def read_rows(path: Path) -> list[dict[str, str]]:
    """The CSV's rows (strings), [] when it does not exist."""
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def append_row(path: Path, row: dict[str, Any]) -> None:
    """Append one run's row (header first when the file is new)."""
    new = not path.exists() or path.stat().st_size == 0
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(FIELDS))
        if new:
            w.writeheader()
        w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in FIELDS})


def done_rows(rows: list[dict[str, str]]) -> dict[tuple[str, int, str, str], dict[str, str]]:
    """The last non-error row per (env, seed, clustering, sensor)."""
    out = {}
    for r in rows:
        if not r.get("reason", "").startswith("error:"):
            out[(r["env"], int(r["seed"]), r["clustering"], r["sensor"])] = r
    return out


def wait_quiet(quiet: Path, log: Callable[[str], None], poll_s: float = 15.0) -> None:
    """Wait while ``quiet`` exists (the lead timing real-time runs: start nothing new)."""
    if quiet.exists():
        log(f"{quiet} exists: waiting")
        while quiet.exists():
            time.sleep(poll_s)


def commit_row(csv_path: Path, row: dict[str, Any]) -> None:
    """``git add`` + ``git commit`` of the CSV alone (only that path), naming the run."""
    msg = (f"ablation run: {row.get('env')} seed {row.get('seed')} {row.get('clustering')} "
           f"K={row.get('k')}: {row.get('reason')}, t95 {row.get('time_to_95')} s, collisions "
           f"{row.get('collisions')}, FP p95 {row.get('fp_latency_ms_p95')} ms "
           "(fp-emulator bench ablation)")
    for cmd in (["git", "-C", str(ROOT), "add", "--", str(csv_path)],
                ["git", "-C", str(ROOT), "commit", "-q", "-m", msg, "--", str(csv_path)]):
        subprocess.run(cmd, check=False, timeout=60)


def run_batch(envs: Sequence[str], seeds: Sequence[int], sensor: str, out: Path,
              csv_path: Path, runner: Callable[[AblationJob], dict[str, Any]] | None = None,
              log: Callable[[str], None] = print, quiet: Path = QUIET_FILE,
              commit: bool = False) -> int:
    """Run every missing (env, seed) pair, DP-GMM then K-means, seed by seed (a batch cut
    short has every environment at its first seeds); rows appended as runs end (and
    committed, ``commit``); no run starts while ``quiet`` exists. ``runner``: run a job in
    this process (tests); default one spawned process per run. The number of runs made."""
    made = 0
    for seed in seeds:
        for env in envs:
            sens = "lidar" if env == "hall" else sensor
            for clustering in CLUSTERINGS:
                done = done_rows(read_rows(csv_path))
                if (env, seed, clustering, sens) in done:
                    continue
                k = None
                if clustering == "kmeans":
                    dp = done.get((env, seed, "dpgmm", sens))
                    if dp is None or not dp.get("components_max"):
                        log(f"{env} seed {seed}: no DP-GMM component count, K-means skipped")
                        continue
                    k = int(dp["components_max"])
                job = AblationJob(env, seed, clustering, k, sensor, str(out))
                wait_quiet(quiet, log)
                log(f"{env} seed {seed} {clustering}" + (f" K={k}" if k else "") + " ...")
                t0 = time.perf_counter()
                row = runner(job) if runner is not None else _spawned(job, quiet, log)
                append_row(csv_path, row)
                if commit:
                    commit_row(csv_path, row)
                made += 1
                log(f"  {row.get('reason')}: t95 {row.get('time_to_95')} s, collisions "
                    f"{row.get('collisions')}, K/components {row.get('k')}, FP p95 "
                    f"{row.get('fp_latency_ms_p95')} ms ({time.perf_counter() - t0:.0f} s)")
    return made


def _child(job: AblationJob, conn: Any) -> None:
    conn.send(run_ablation_job(job))
    conn.close()


def _spawned(job: AblationJob, quiet: Path = QUIET_FILE, log: Callable[[str], None] = print,
             poll_s: float = 2.0) -> dict[str, Any]:
    """Run ``job`` in a spawned process; while ``quiet`` exists the process is stopped
    (SIGSTOP) and continued when it goes (the lead's timed runs get the cores; simulated
    time does not notice, an FP step caught mid-call counts the pause in its latency)."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        # one mission on one core: no OpenMP/BLAS pools (K-means' OpenMP threads spinning on
        # a shared 2-core machine took 100-300 ms a call). Set before the spawn: the child's
        # OpenMP runtime reads them when scikit-learn loads it, before any code of ours runs
        os.environ.setdefault(var, "1")
    ctx = get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(job, send), daemon=True)
    proc.start()
    send.close()
    stopped = False
    try:
        while True:
            if recv.poll(poll_s):
                try:
                    return recv.recv()
                except EOFError:
                    break
            if not proc.is_alive() and not recv.poll(0):
                break
            if quiet.exists() != stopped and proc.pid is not None:
                stopped = not stopped
                os.kill(proc.pid, signal.SIGSTOP if stopped else signal.SIGCONT)
                log(f"  {quiet} {'appeared: run paused' if stopped else 'gone: run continued'}")
    finally:
        if stopped and proc.pid is not None and proc.is_alive():
            os.kill(proc.pid, signal.SIGCONT)
        proc.join(timeout=60)
    return {"env": job.env, "seed": job.seed, "clustering": job.clustering, "k": job.k,
            "sensor": job.sensor, "success": False,
            "reason": f"error: the run's process ended (exit code {proc.exitcode})"}


def _f(v: str) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _ms(xs: list[float]) -> str:
    if not xs:
        return "-"
    if len(xs) == 1:
        return f"{xs[0]:.1f}"
    return f"{statistics.mean(xs):.1f} +- {statistics.stdev(xs):.1f}"


def markdown_table(rows: list[dict[str, str]]) -> str:
    """Per environment (and sensor): DP-GMM vs K-means time to 95 % (mean +- std over the
    seeds that reached it, n of seeds run), K, collisions, FP latency p95 (worst run), and
    DP-GMM's gain in % of the K-means time (paired seeds only) next to the paper's."""
    done = done_rows(rows)
    head = ("| environment | seeds | DP-GMM t95 (s) | K-means t95 (s) | K | DP-GMM faster "
            "(paired) | paper | collisions DP / KM | FP p95 DP / KM (ms) | components "
            "median (DP) |\n|---|---|---|---|---|---|---|---|---|---|")
    out = [head]
    keys = sorted({(e, s) for (e, _seed, _c, s) in done},
                  key=lambda k: (ENVIRONMENTS.index(k[0]) if k[0] in ENVIRONMENTS else 99, k[1]))
    for env, sens in keys:
        by = {c: {seed: r for (e, seed, cc, s), r in done.items()
                  if e == env and s == sens and cc == c} for c in CLUSTERINGS}
        t = {c: [x for r in by[c].values() if r["success"] == "True"
                 and (x := _f(r["time_to_95"])) is not None] for c in CLUSTERINGS}
        pairs = [(_f(by["dpgmm"][k]["time_to_95"]), _f(by["kmeans"][k]["time_to_95"]))
                 for k in by["dpgmm"] if k in by["kmeans"]
                 and by["dpgmm"][k]["success"] == by["kmeans"][k]["success"] == "True"]
        gain = "-"
        if pairs:
            dp, km = sum(p[0] for p in pairs), sum(p[1] for p in pairs)
            gain = f"{100 * (km - dp) / km:+.1f} % ({len(pairs)})"
        ks = sorted({r["k"] for r in by["kmeans"].values()})
        coll = ["/".join(r["collisions"] or "?" for r in by[c].values()) or "-"
                for c in CLUSTERINGS]
        p95 = [max((x for r in by[c].values() if (x := _f(r["fp_latency_ms_p95"]))
                    is not None), default=None) for c in CLUSTERINGS]
        comp = [x for r in by["dpgmm"].values() if (x := _f(r["components_median"]))
                is not None]
        n = f"{len(by['dpgmm'])} / {len(by['kmeans'])}"
        label = env if env == "hall" else f"{env} ({sens})"
        out.append(
            f"| {label} | {n} | {_ms(t['dpgmm'])} ({len(t['dpgmm'])}) | {_ms(t['kmeans'])} "
            f"({len(t['kmeans'])}) | {', '.join(ks) or '-'} | {gain} | "
            f"{PAPER_PERCENT.get(env, math.nan):.1f} % | {coll[0]} / {coll[1]} | "
            + " / ".join("-" if v is None else f"{v:.1f}" for v in p95)
            + f" | {_ms(comp)} |")
    return "\n".join(out) + "\n"


def ablation_cli(args: argparse.Namespace) -> int:
    """``fp-emulator bench ablation``: 0 when every run made reached its target, else 1."""
    envs = args.envs or list(ENVIRONMENTS)
    bad = [e for e in envs if e not in ENVIRONMENTS]
    if bad:
        raise UsageError(f"--envs {bad[0]!r}: choose from {', '.join(ENVIRONMENTS)}")
    if args.jobs not in (None, 1):
        raise UsageError("--jobs: the ablation runs one mission at a time (--jobs 1)")
    if args.overrides or args.time_limit is not None or args.scheduler:
        raise UsageError("ablation: no --set, --time-limit or --scheduler (the missions are "
                         "the hall's and the paper setup's, untuned, one at a time)")
    csv_path = Path(args.csv)
    if args.table:
        sys.stdout.write(markdown_table(read_rows(csv_path)))
        return 0
    if args.seeds < 1 or args.seeds > PAPER_FOREST_SEED:
        raise UsageError(f"--seeds: 1 .. {PAPER_FOREST_SEED}")
    seeds = list(range(args.seeds))
    before = len(read_rows(csv_path))
    made = run_batch(envs, seeds, args.forest_sensor, Path(args.out), csv_path,
                     commit=args.commit)
    new = read_rows(csv_path)[before:]
    failed = sum(r["success"] != "True" for r in new)
    print(f"{made} runs ({failed} did not reach the target): {csv_path}")
    sys.stdout.write(markdown_table(read_rows(csv_path)))
    return 0 if failed == 0 else 1


__all__ = ["CLUSTERINGS", "ENVIRONMENTS", "FIELDS", "FOREST_LIDAR", "AblationJob",
           "ablation_cli", "append_row", "done_rows", "fp_steps",
           "markdown_table", "read_rows", "run_ablation_job", "run_batch"]
