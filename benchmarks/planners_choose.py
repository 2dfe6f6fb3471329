"""Wall time of one ``choose`` per planner (greedy/FroShe/FAME, +-FP) on synthetic rounds.

    .venv/bin/python benchmarks/planners_choose.py [--n 50 200 800] [--repeats 15]

Viewpoints are scattered over a 50 m x 50 m forest-sized square at flight height with random
gains, distances 1.0-1.4x euclidean, 20 % unreachable, 3 peers; one BLAS/OpenMP thread as
in the agent's planning thread. Prints the median ms per call.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from threadpoolctl import threadpool_limits

from fp_flight.fp import FrontierPrioritizer
from fp_flight.mission import LimitsConfig, PlannerConfig
from fp_flight.planners import PeerInfo, PlanningContext, make_planner


def round_of(n: int, rng: np.random.Generator, fp: FrontierPrioritizer) -> PlanningContext:
    """A synthetic planning round with n viewpoints and real FP priorities."""
    pos = np.c_[rng.uniform(0, 50, (n, 2)), np.full(n, 1.2)]
    own = np.array([25.0, 25.0, 1.2])
    gains = rng.uniform(0, 200, n)
    d = np.linalg.norm(pos - own, axis=1) * rng.uniform(1.0, 1.4, n)
    d[rng.uniform(size=n) < 0.2] = np.inf
    def spot() -> np.ndarray:
        return np.r_[rng.uniform(0, 50, 2), 1.2]

    peers = [PeerInfo(k, spot(), target=spot()) for k in (1, 2, 3)]
    return PlanningContext(drone_id=0, position=own, velocity=np.array([0.7, 0.7, 0.0]),
                           viewpoints_positions=pos, viewpoint_yaws=np.zeros(n), gains=gains,
                           distances=d, priorities=fp.prioritize(pos, gains, own), peers=peers)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[50, 200, 800])
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    prioritizer = FrontierPrioritizer()
    limit = threadpool_limits(limits=1)  # as in the agent's planning thread (entered once)
    print(f"{'N':>5} {'planner':>10} {'median ms':>10}")
    for n in args.n:
        ctx = round_of(n, rng, prioritizer)
        for kind in ("greedy", "froshe", "fame"):
            for fp in (False, True):
                planner = make_planner(PlannerConfig(kind=kind, fp=fp), LimitsConfig())
                times = []
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    planner.choose(ctx)
                    times.append((time.perf_counter() - t0) * 1e3)
                name = kind + ("+fp" if fp else "")
                print(f"{n:>5} {name:>10} {statistics.median(times):>10.2f}")
    limit.restore_original_limits()


if __name__ == "__main__":
    main()
