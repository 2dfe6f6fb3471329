"""Benchmark: the voxel map under a real mission's load, replayed.

Flies ``MISSION`` in lockstep for ``--seconds`` sim seconds recording every
``VoxelMap.integrate`` / ``merge`` call of every drone (scans at the odometry's world
poses, peers' deltas as merged), then replays them into fresh maps and reports CPU
seconds of integrate and merge (best of ``--reps``), the median ms of ``dense``,
``known_centers`` and of the harness's ground-truth coverage on the final maps, and a
digest of the final maps (layers, versions, dense states, centres, integrate stats):
equal digests mean bit-identical maps, e.g. before and after a change (run this script
from two checkouts with ``PYTHONPATH=<checkout>``).

    .venv/bin/python benchmarks/map_replay.py [MISSION] [--seconds 30] [--reps 2]
"""

from __future__ import annotations

import argparse
import hashlib
import tempfile
import time
from pathlib import Path

import numpy as np

from emulator.harness.lockstep import Lockstep
from fp_flight.mission import load_mission
from fp_flight.perception import UNKNOWN
from fp_flight.perception import voxel_map as vm

ROOT = Path(__file__).resolve().parents[1]


def record(mission_path: Path, seconds: float):
    """Run the mission; returns (ops [(source, 'i'|'m', args)], maps' bounds, voxel, truth)."""
    ops: list = []
    integrate, merge = vm.VoxelMap.integrate, vm.VoxelMap.merge

    def rec_integrate(self, o, p, r):
        ops.append((self.source_id, "i", (np.array(o), np.array(p), float(r))))
        return integrate(self, o, p, r)

    def rec_merge(self, d):
        ops.append((self.source_id, "m", d))
        return merge(self, d)

    vm.VoxelMap.integrate, vm.VoxelMap.merge = rec_integrate, rec_merge
    try:
        with tempfile.TemporaryDirectory() as out:
            ls = Lockstep(load_mission(mission_path), Path(out))
            while ls.clock.now_ns() < seconds * 1e9 and ls.step() is None:
                pass
            bounds = {d.id: d.agent.bounds for d in ls.drones}
            voxel, truth = ls.drones[0].agent.map.voxel, ls.truth
            ls.close()
    finally:
        vm.VoxelMap.integrate, vm.VoxelMap.merge = integrate, merge
    return ops, bounds, voxel, truth


def replay(ops, bounds, voxel):
    maps: dict[int, vm.VoxelMap] = {}
    cpu = {"i": 0.0, "m": 0.0}
    stats = []
    for source, kind, args in ops:
        m = maps.get(source)
        if m is None:
            m = maps[source] = vm.VoxelMap(voxel, bounds[source], source_id=source)
        c = time.process_time()
        out = m.integrate(*args) if kind == "i" else m.merge(args)
        cpu[kind] += time.process_time() - c
        stats.append(out.voxel_visits if kind == "i" else out)
    return maps, cpu, stats


def digest(maps, stats) -> str:
    h = hashlib.sha256(repr(stats).encode())
    for s in sorted(maps):
        m = maps[s]
        for layer in m.delta_since(-1).layers:
            order = np.lexsort(layer.coords.T[::-1])
            for a in (layer.coords, layer.versions, layer.values):
                h.update(np.ascontiguousarray(a[order]).tobytes())
        corner, states = m.dense(*m.bounds)
        h.update(corner.tobytes() + states.tobytes())
        h.update(m.known_centers(*m.bounds).tobytes() + m.occupied_centers().tobytes())
    return h.hexdigest()[:16]


def _median_ms(fn, n: int = 5) -> float:
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return 1e3 * float(np.median(out))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mission", nargs="?", default=ROOT / "missions/table1/sparse_n4_fame_fp.toml")
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--reps", type=int, default=2)
    a = ap.parse_args()
    ops, bounds, voxel, truth = record(Path(a.mission), a.seconds)
    n_scans = sum(1 for o in ops if o[1] == "i")
    best = None
    for _ in range(a.reps):
        maps, cpu, stats = replay(ops, bounds, voxel)
        best = cpu if best is None else {k: min(best[k], cpu[k]) for k in cpu}
    ms = list(maps.values())

    def coverage() -> float:
        known = []
        for m in ms:
            corner, states = m.dense(*m.bounds)
            known.append(truth.aligned(states != UNKNOWN, np.round(corner / m.voxel)))
        return truth.coverage_of_mask(np.logical_or.reduce(known))

    print(f"{n_scans} scans, {len(ops) - n_scans} merges, {len(ms)} maps, "
          f"{sum(m.n_blocks for m in ms)} blocks")
    print(f"integrate {best['i']:.2f} s CPU ({1e3 * best['i'] / max(n_scans, 1):.2f} ms/scan), "
          f"merge {best['m']:.2f} s CPU")
    print(f"dense {np.median([_median_ms(lambda m=m: m.dense(*m.bounds)) for m in ms]):.2f} ms, "
          f"known_centers "
          f"{np.median([_median_ms(lambda m=m: m.known_centers(*m.bounds)) for m in ms]):.2f} ms, "
          f"team coverage {_median_ms(coverage):.1f} ms ({coverage():.4f})")
    print(f"digest {digest(maps, stats)}")


if __name__ == "__main__":
    main()
