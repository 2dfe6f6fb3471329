"""The paper's hall flights (issue 13): ``missions/hall_pair.toml`` over many seeds.

Each seed is one ``fp-emulator run`` (lockstep by default, ``--realtime`` for the real-time
harness; logs kept in ``logs/hall_pair_<mode>/seed<N>/``), reviewed with ``fp-flight
review``; one row per seed is appended to ``benchmarks/results/hall_pair_<mode>.csv`` as
soon as it ends, so an interrupted batch resumes where it stopped (seeds already in the
file are skipped). ``--table`` prints the markdown table of the file (median and range
next to the paper's 77/83/85 s).

Columns: time to 95 % (sim s), coverage, collisions, min separation (m, from the review),
trajectory overlaps (crossings of a peer's earlier path, as the paper counts them), path
length per drone (m), the largest odometry drift from truth (m, the review's), FP latency
median / p95 (ms), wall time (s), CPU time (s) of the run and every process it waited
for (emulator, agents, their KISS-ICP children; ``os.wait4``): CPU over wall is the cores
the run kept busy, CPU over the mission's sim seconds what it needs per second flown.

Usage: ``.venv/bin/python benchmarks/hall_pair.py --seeds 0-19 [--realtime] [--jobs 2]
[--set KEY=VALUE --tag NAME]``
then ``--table``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "missions" / "hall_pair.toml"
BIN = Path(sys.executable).parent
FIELDS = ["seed", "success", "reason", "time_to_95_s", "coverage", "collisions",
          "min_separation_m", "overlaps", "path_m", "drift_max_m", "fp_ms_median", "fp_ms_p95",
          "wall_s", "cpu_s"]
PAPER_S = (77.0, 83.0, 85.0)


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def run_seed(seed: int, realtime: bool, extra: list[str], tag: str = "") -> dict:
    """One mission and its review; the row of the results file."""
    out = ROOT / "logs" / f"hall_pair_{'realtime' if realtime else 'lockstep'}{tag}" / f"seed{seed}"
    shutil.rmtree(out, ignore_errors=True)
    cmd = [str(BIN / "fp-emulator"), "run", str(MISSION), "--seed", str(seed),
           "--out", str(out), *(["--realtime"] if realtime else []), *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, _, usage = os.wait4(proc.pid, 0)
    proc.returncode = 0  # reaped above; keeps Popen from waiting again
    summary = json.loads((out / "hall_pair.summary.json").read_text())
    logs = sorted(out.glob("*.mcap"))
    review_dir = out / "review"
    subprocess.run([str(BIN / "fp-flight"), "review", *map(str, logs), "--out",
                    str(review_dir)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   check=False)
    flights = json.loads((review_dir / "summary.json").read_text()).get("flights", [])
    seps = [f.get("min_separation_m") for f in flights if f.get("min_separation_m") is not None]
    overlaps = [f.get("overlaps") for f in flights if f.get("overlaps") is not None]
    drifts = [d["drift_max_m"] for f in flights for d in f.get("per_drone", [])
              if d.get("drift_max_m") is not None]
    return {
        "seed": seed, "success": summary["success"], "reason": summary["reason"],
        "time_to_95_s": summary["time_to_target_s"], "coverage": round(summary["coverage"], 4),
        "collisions": summary["collisions"],
        "min_separation_m": min(seps) if seps else None,
        "overlaps": max(overlaps) if overlaps else None,
        "path_m": " ".join(f"{p:.1f}" for p in summary["path_length_m"]),
        "drift_max_m": max(drifts) if drifts else None,
        "fp_ms_median": summary["fp_latency_ms_median"], "fp_ms_p95": summary["fp_latency_ms_p95"],
        "wall_s": round(summary["wall_time_s"], 1),
        "cpu_s": round(usage.ru_utime + usage.ru_stime, 1),
    }


def _done(path: Path) -> set[int]:
    if not path.exists():
        return set()
    with path.open() as f:
        return {int(r["seed"]) for r in csv.DictReader(f)}


def _append(path: Path, row: dict) -> None:
    new = not path.exists()
    fields = FIELDS
    if not new:  # a file begun before a column was added keeps its columns
        with path.open() as f:
            fields = next(csv.reader(f))
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fields, extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerow(row)


def table(path: Path) -> str:
    """Markdown: one line per seed, then the summary against the paper."""
    rows = list(csv.DictReader(path.open()))
    lines = ["| seed | result | time to 95 % (s) | collisions | min sep (m) | overlaps | "
             "path (m) | max drift (m) | FP median / p95 (ms) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['seed']} | {r['reason']} | {r['time_to_95_s'] or '-'} | "
                     f"{r['collisions']} | {r['min_separation_m'] or '-'} | {r['overlaps']} | "
                     f"{r['path_m']} | {r['drift_max_m'] or '-'} | "
                     f"{float(r['fp_ms_median'] or 'nan'):.1f} / "
                     f"{float(r['fp_ms_p95'] or 'nan'):.1f} |")
    times = [float(r["time_to_95_s"]) for r in rows if r["time_to_95_s"]]
    p95 = [float(r["fp_ms_p95"]) for r in rows if r["fp_ms_p95"]]
    seps = [float(r["min_separation_m"]) for r in rows if r["min_separation_m"]]
    lines.append("")
    lines.append(f"runs {len(rows)}, at 95 %: {len(times)}, collisions: "
                 f"{sum(int(r['collisions']) for r in rows)}")
    if times:
        lines.append(f"time to 95 %: median {statistics.median(times):.1f} s, range "
                     f"{min(times):.1f}-{max(times):.1f} s (paper, 3 real flights: "
                     f"{'/'.join(f'{t:.0f}' for t in PAPER_S)} s)")
    if seps:
        lines.append(f"min separation over all runs: {min(seps):.2f} m")
    if p95:
        lines.append(f"FP latency p95: median {statistics.median(p95):.1f} ms, max "
                     f"{max(p95):.1f} ms")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-19")
    ap.add_argument("--realtime", action="store_true")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--table", action="store_true", help="print the results table and stop")
    ap.add_argument("--set", action="append", default=[], help="mission override KEY=VALUE")
    ap.add_argument("--tag", default="", help="results hall_pair_<mode>_<tag>.csv and logs "
                    "(a configuration other than the mission's)")
    args = ap.parse_args()
    mode = "realtime" if args.realtime else "lockstep"
    tag = f"_{args.tag}" if args.tag else ""
    path = ROOT / "benchmarks" / "results" / f"hall_pair_{mode}{tag}.csv"
    if args.table:
        print(table(path))
        return
    todo = [s for s in _seeds(args.seeds) if s not in _done(path)]
    extra = [x for kv in args.set for x in ("--set", kv)]
    with ThreadPoolExecutor(args.jobs) as pool:
        for row in pool.map(lambda s: run_seed(s, args.realtime, extra, tag), todo):
            _append(path, row)
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
