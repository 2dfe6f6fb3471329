"""Latency of Frontier Prioritization: one ``prioritize`` call and the information gain.

    .venv/bin/python benchmarks/fp_latency.py [--reps 30] [--paper-budget 20] [--quick]
        [--gain-only] [--sizes N ...]
    .venv/bin/python benchmarks/fp_latency.py --ablation hall [--csv CSV]
    .venv/bin/python benchmarks/fp_latency.py --dpgmm LOG.mcap ... --kmeans LOG.mcap ...

Part 1, one table: median / p95 / first (cold) call of ``FrontierPrioritizer.prioritize`` for
N = 50 ... 5000 viewpoints in a few blobs, for the DP-GMM paper setting (N // 2 bound, cold
every call), the DP-GMM fast setting (adaptive bound, warm starts) and the K-means ablation
(K = the largest DP-GMM count seen by the fast setting at that N). Every setting sees the
same sequence of viewpoint sets, which evolves like a growing map: per call 5 % of the
viewpoints go, 5 % new ones appear near the blobs, all move by 5 cm, and half-way a new blob
appears. The paper setting runs until ``--paper-budget`` seconds per N are spent (at least
one call): at N = 5000 that is one cold fit. The fast setting and K-means take turns call
by call, so the load of a busy machine hits them alike. All fits run on one thread.

Part 2 (alone with ``--gain-only``): routed information gain for N = 500 viewpoints on a
synthetic, partially explored 50 m x 50 m x 2 m forest (0.2 m voxels): the one Dijkstra
(0.4 m blocks) plus the gains, and the stages inside them (pooling, obstacle inflation by
the 0.75 m clearance of the table-1 missions, unknown blocks, visibility), in CPU ms
(process time: a busy shared machine inflates wall time, not this).

Part 3 (``--ablation ENV`` or ``--dpgmm/--kmeans LOGS``, nothing is run): the paper's Fig.
"ComputationLoad" from the K-means ablation's logs (``fp-emulator bench ablation``, whose
CSV names them): every ``/uav{i}/fp`` step's latency (the ``prioritize`` call: clustering +
P(k_c, I | xi)) of both drones, by the team's true coverage at the step (deciles), and by
the step's viewpoint count (bins doubling in size), DP-GMM (fast setting) next to K-means
(K fixed). Latencies are wall ms inside lockstep missions on the shared machine.

Targets (fast setting, one core): <= 25 ms at N = 500, <= 150 ms at N = 5000, <= 2x K-means;
gain at N = 500 <= 50 ms.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from fp_flight.control.search import CostField, _pool, traversable_mask
from fp_flight.fp import FrontierPrioritizer
from fp_flight.fp.gain import SensorModel, _visible, gain_in_crop, unknown_blocks
from fp_flight.fp.viewpoints import viewpoints_in_crop

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.fixtures
from tests.fixtures.synthetic_forest import partial_forest, simple_frontiers  # noqa: E402

SIGMA = np.array([1.5, 1.5, 0.3])


def sequence(n: int, reps: int, seed: int = 0) -> tuple[np.ndarray, list]:
    """A robot position and ``reps`` (positions, gains) sets of about n viewpoints."""
    rng = np.random.default_rng(seed)
    centres = np.column_stack([rng.uniform(0, 50, (6, 2)), rng.uniform(0.5, 2.5, 6)])
    active = 5
    x = centres[rng.integers(0, active, n)] + rng.normal(0, SIGMA, (n, 3))
    g = rng.gamma(2.0, 50.0, n)
    out = []
    for i in range(reps):
        if i == reps // 2:
            active = 6
        keep = rng.random(len(x)) > 0.05
        m = n - int(keep.sum())
        new = centres[rng.integers(0, active, m)] + rng.normal(0, SIGMA, (m, 3))
        x = np.vstack([x[keep] + rng.normal(0, 0.05, (int(keep.sum()), 3)), new])
        g = np.concatenate([g[keep], rng.gamma(2.0, 50.0, m)])
        out.append((x.copy(), g.copy()))
    return centres[0], out


def run_interleaved(settings: dict, robot: np.ndarray, seq: list, budgets: dict) -> dict:
    """Latencies (ms) of each setting's successive calls, the settings taking turns call by
    call (so machine load hits them alike); a setting stops after its budget (s), if any."""
    lat = {name: [] for name in settings}
    spent = dict.fromkeys(settings, 0.0)
    for x, g in seq:
        for name, fp in settings.items():
            if name in budgets and spent[name] > budgets[name]:
                continue
            t0 = time.perf_counter()
            lat[name].append(fp.prioritize(x, g, robot).latency_ms)
            spent[name] += time.perf_counter() - t0
    return {name: np.array(v) for name, v in lat.items()}


def fmt(lat: np.ndarray) -> str:
    if lat.size == 0:
        return f"{'-':>28}"
    return f"{np.median(lat):8.1f} {np.percentile(lat, 95):8.1f} {lat[0]:8.1f}  ({lat.size:2d})"


def prioritize_table(sizes: list[int], reps: int, paper_budget: float) -> None:
    print("prioritize latency, ms: median / p95 / first call (calls); one thread; fast/K-means:"
          " ratio of medians, median of paired per-call ratios; cold: fast-setting cold fits")
    head = f"{'N':>5} | {'K':>3} | " + " | ".join(
        f"{s:^34}" for s in ("DP-GMM paper (N/2, cold)", "DP-GMM fast", "K-means (K fixed)")
    ) + " | fast/K-means | cold"
    print(head)
    print("-" * len(head))
    for n in sizes:
        robot, seq = sequence(n, reps)
        probe = FrontierPrioritizer(seed=0)  # K for K-means: the largest DP-GMM count seen
        for x, g in seq:
            probe.prioritize(x, g, robot)
        k = probe.max_components_seen
        fast = FrontierPrioritizer(seed=0)
        # the paper setting alone (its big allocations would slow the next call down), then
        # the fast setting and K-means taking turns
        lat = {"paper": np.zeros(0)}
        if paper_budget > 0:
            lat = run_interleaved({"paper": FrontierPrioritizer.paper(seed=0)}, robot, seq,
                                  budgets={"paper": paper_budget})
        lat |= run_interleaved(
            {"fast": fast, "kmeans": FrontierPrioritizer("kmeans", n_clusters=k, seed=0)},
            robot, seq, budgets={})
        ratio = np.median(lat["fast"]) / np.median(lat["kmeans"])
        paired = np.median(lat["fast"] / lat["kmeans"])  # adjacent calls: alike load
        print(f"{n:5d} | {k:3d} | {fmt(lat['paper'])} | {fmt(lat['fast'])} | "
              f"{fmt(lat['kmeans'])} | {ratio:5.2f} {paired:6.2f} | {fast.cold_fits:4d}",
              flush=True)


def _cpu_ms(fn: Callable[[], object], reps: int) -> tuple[float, object]:
    """Median CPU ms of ``reps`` calls of ``fn`` and its last result."""
    ts, out = [], None
    for _ in range(reps):
        t = time.process_time()
        out = fn()
        ts.append((time.process_time() - t) * 1e3)
    return float(np.median(ts)), out


def gain_benchmark(n: int = 500, reps: int = 7) -> None:
    forest = partial_forest(size=50.0, voxel=0.2, seed=0)
    o, s, v = forest.origin, forest.states, forest.voxel
    centres, dirs = simple_frontiers(o, s, v)
    t_vp, vp = _cpu_ms(lambda: viewpoints_in_crop(o, s, v, centres, dirs, clearance=0.55,
                                                  altitude=(0.6, 2.4)), 3)
    pick = np.random.default_rng(0).choice(len(vp), n, replace=False)
    pos, yaw = vp.positions[pick], vp.yaws[pick]
    start = forest.flown[-1]
    sensor = SensorModel()
    rows = []
    for coarsen, r in ((2, reps), (1, 2)):
        t_s, cf = _cpu_ms(lambda c=coarsen: CostField.compute(o, s, v, start, clearance=0.55,
                                                              coarsen=c), r)
        t_g, res = _cpu_ms(lambda f=cf: gain_in_crop(f, o, s, v, pos, yaw, sensor), r)
        rows.append((coarsen * v, t_s, t_g, t_s + t_g, np.isfinite(res.distances).mean()))
    print(f"\ninformation gain, N = {n} viewpoints, 50 m forest {s.shape} voxels of {v} m, "
          f"{np.mean(s == 0):.0%} unknown; {len(vp)} viewpoints generated from {len(centres)} "
          f"frontiers in {t_vp:.1f} CPU ms")
    print(f"{'search grid':>12} | {'Dijkstra ms':>11} | {'gains ms':>8} | {'total ms':>8} | "
          "reachable")
    for cell, t_s, t_g, tot, reach in rows:
        print(f"{cell:10.1f} m | {t_s:11.1f} | {t_g:8.1f} | {tot:8.1f} | {reach:.0%}")
    grid = _pool(s, 2)
    blocks, _ = unknown_blocks(o, s, v, 2.0)
    sensors = pos[:300]
    stages = {
        "pool 0.2 -> 0.4 m": lambda: _pool(s, 2),
        "inflate 0.75 m on 0.4 m grid": lambda: traversable_mask(grid, 0.4, 0.75),
        "unknown blocks (2 m)": lambda: unknown_blocks(o, s, v, 2.0),
        f"visibility 300 x {len(blocks)} blocks": lambda: _visible(sensors, yaw[:300], blocks,
                                                                   sensor),
    }
    print("stages (CPU ms, median of 7): " + "; ".join(
        f"{name} {_cpu_ms(fn, 7)[0]:.1f}" for name, fn in stages.items()))


COVERAGE_BINS = np.linspace(0.0, 1.0, 11)
VIEWPOINT_BINS = np.array([0, 25, 50, 100, 200, 400, 800, 1600, 3200, 10**9])


def _stats(x: np.ndarray) -> str:
    if x.size == 0:
        return f"{'-':>5} {'-':>7} {'-':>7}"
    return f"{x.size:5d} {np.median(x):7.1f} {np.percentile(x, 95):7.1f}"


def ablation_logs(env: str, csv_path: Path) -> dict[str, list[Path]]:
    """The logs of ``env``'s runs in the ablation CSV, per clustering (rows not errors)."""
    from emulator.harness.bench_ablation import ROOT, done_rows, read_rows

    out: dict[str, list[Path]] = {"dpgmm": [], "kmeans": []}
    for (e, _seed, clustering, _sensor), r in sorted(done_rows(read_rows(csv_path)).items()):
        if e == env and r.get("log"):
            out[clustering].append(ROOT / r["log"])
    return out


def load_table(logs: dict[str, list[Path]]) -> None:
    """Latency (ms: steps, median, p95) by coverage decile and by viewpoint count, DP-GMM
    next to K-means, from the runs' logs."""
    from emulator.harness.bench_ablation import fp_steps

    steps = {}
    for name, paths in logs.items():
        parts = [fp_steps(p) for p in paths]
        steps[name] = {k: np.concatenate([s[k] for s in parts]) if parts else np.zeros(0)
                       for k in ("latency_ms", "coverage", "n_viewpoints")}
        print(f"{name}: {len(paths)} log(s), {steps[name]['latency_ms'].size} FP steps: "
              + ", ".join(str(p) for p in paths))
    dp, km = steps["dpgmm"], steps["kmeans"]
    head = f"{'':>13} | {'DP-GMM: steps median p95':>25} | {'K-means: steps median p95':>25}"
    print("\nFP latency (ms) by the team's true coverage at the step")
    print(f"{'coverage':>13}" + head[13:])
    for lo, hi in zip(COVERAGE_BINS[:-1], COVERAGE_BINS[1:], strict=True):
        last = hi >= 1.0

        def sel(s: dict, lo: float = lo, hi: float = hi, last: bool = last) -> np.ndarray:
            c = s["coverage"]
            m = (c >= lo) & ((c <= hi) if last else (c < hi))
            return s["latency_ms"][m]
        print(f"{f'{lo:.0%}-{hi:.0%}':>13} | {_stats(sel(dp)):>25} | {_stats(sel(km)):>25}")
    print(f"{'all':>13} | {_stats(dp['latency_ms']):>25} | {_stats(km['latency_ms']):>25}")
    print("\nFP latency (ms) by the step's viewpoint count N; DP-GMM / K-means: ratio of "
          "medians")
    print(f"{'N':>13}" + head[13:] + " | DP/KM")
    for lo, hi in zip(VIEWPOINT_BINS[:-1], VIEWPOINT_BINS[1:], strict=True):
        d = dp["latency_ms"][(dp["n_viewpoints"] >= lo) & (dp["n_viewpoints"] < hi)]
        k = km["latency_ms"][(km["n_viewpoints"] >= lo) & (km["n_viewpoints"] < hi)]
        if d.size == 0 and k.size == 0:
            continue
        ratio = (f"{np.median(d) / np.median(k):5.2f}" if d.size and k.size
                 and np.median(k) > 0 else "    -")
        label = f"{lo}-{hi - 1}" if hi < 10**9 else f">={lo}"
        print(f"{label:>13} | {_stats(d):>25} | {_stats(k):>25} | {ratio}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=30, help="calls per N and setting")
    ap.add_argument("--paper-budget", type=float, default=20.0,
                    help="seconds of paper-setting calls per N (at least one call; 0: none)")
    ap.add_argument("--quick", action="store_true", help="N <= 1000 only, 10 calls")
    ap.add_argument("--gain-only", action="store_true", help="part 2 only")
    ap.add_argument("--sizes", type=int, nargs="+", default=None,
                    help="part 1 only, at these viewpoint counts N (default: 50 200 500 "
                    "1000 2000 5000, then part 2)")
    ap.add_argument("--ablation", default=None, metavar="ENV",
                    help="part 3 only: the ablation CSV's runs of ENV (e.g. hall)")
    ap.add_argument("--csv", type=Path, default=None,
                    help="part 3: the ablation CSV (default benchmarks/results/"
                    "ablation_runs.csv)")
    ap.add_argument("--dpgmm", type=Path, nargs="+", default=[], help="part 3: DP-GMM logs")
    ap.add_argument("--kmeans", type=Path, nargs="+", default=[], help="part 3: K-means logs")
    args = ap.parse_args()
    if args.ablation or args.dpgmm or args.kmeans:
        if args.ablation:
            from emulator.harness.bench_ablation_args import DEFAULT_CSV

            load_table(ablation_logs(args.ablation, args.csv or DEFAULT_CSV))
        else:
            load_table({"dpgmm": args.dpgmm, "kmeans": args.kmeans})
        return
    sizes = [50, 200, 500, 1000, 2000, 5000]
    if args.quick:
        sizes, args.reps = [50, 200, 500, 1000], 10
    if args.sizes:
        sizes = args.sizes
    with threadpool_limits(1):
        if not args.gain_only:
            prioritize_table(sizes, args.reps, args.paper_budget)
        if not args.sizes:
            gain_benchmark()


if __name__ == "__main__":
    main()
