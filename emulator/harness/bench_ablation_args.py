"""The options of ``fp-emulator bench ablation`` (no heavy imports: the CLI builds its parser
before it knows the command; the runs are in :mod:`emulator.harness.bench_ablation`)."""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ENVIRONMENTS = ("hall", "sparse", "dense", "mid", "multi")
"""The ablation's environments, in the order a batch runs them (the hall first)."""
DEFAULT_CSV = ROOT / "benchmarks" / "results" / "ablation_runs.csv"


def add_ablation_arguments(p: argparse.ArgumentParser) -> None:
    """The ablation's options on the ``bench`` parser (``--envs``, ``--forest-sensor``,
    ``--csv``, ``--table``; it reads ``--seeds N`` as seeds 0..N-1 and ``--out``)."""
    p.add_argument("--envs", nargs="+", default=None,
                   help=f"ablation: environments (default, in order: {' '.join(ENVIRONMENTS)})")
    p.add_argument("--forest-sensor", choices=["lidar", "depth"], default="lidar",
                   help="ablation: FAME's sensor in the forests (default: the 360 deg LiDAR)")
    p.add_argument("--csv", default=str(DEFAULT_CSV),
                   help="ablation: the results file rows are appended to")
    p.add_argument("--commit", action="store_true",
                   help="ablation: git-commit --csv (that file only) after every run")
    p.add_argument("--table", action="store_true",
                   help="ablation: print the markdown table of --csv and exit")


__all__ = ["DEFAULT_CSV", "ENVIRONMENTS", "ROOT", "add_ablation_arguments"]
