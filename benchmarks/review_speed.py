"""Review time of a synthetic 10-minute 4-drone log (20k-point scans at 1 Hz, map
snapshots every 2 s, every catalogue topic at its default rate), and log size.

    .venv/bin/python benchmarks/review_speed.py [--drones 4] [--minutes 10] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from fp_flight.review.cli import review_logs

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.fixtures
from tests.fixtures.synthetic_log import SyntheticFlight, write_synthetic_log  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--drones", type=int, default=4)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        log = Path(d) / "ten_minutes.mcap"
        t0 = time.perf_counter()
        stats = write_synthetic_log(log, SyntheticFlight(drones=args.drones,
                                                         duration_s=args.minutes * 60))
        gen_s = time.perf_counter() - t0
        size = log.stat().st_size
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            review_logs([log], str(Path(d) / "review"))
            times.append(time.perf_counter() - t0)
    print(f"log: {args.drones} drones x {args.minutes:g} min, {stats.written} messages, "
          f"{size / 1e6:.1f} MB ({size / 1e6 / args.drones / args.minutes:.2f} MB per "
          f"drone-minute), dropped {stats.dropped_full}; written in {gen_s:.1f} s")
    print(f"review: median {statistics.median(times):.2f} s over {args.repeat} runs "
          f"({', '.join(f'{t:.2f}' for t in times)})")


if __name__ == "__main__":
    main()
