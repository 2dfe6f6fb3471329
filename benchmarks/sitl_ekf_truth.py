"""How far a real SITL's estimate stayed from the simulator's truth in a ``--sitl`` run.

    .venv/bin/fp-emulator run missions/hall_pair.toml --sitl ../shared/sitl/arducopter \
        --set team.count=1 --out logs/gpsd
    .venv/bin/python benchmarks/sitl_ekf_truth.py logs/gpsd/hall_pair-truth.mcap

For each drone: the autopilot's position as the agent logged it (``/uav{i}/state``: its
EKF, on our external navigation when GPS-denied) and the agent's map pose (``/uav{i}/pose``,
KISS-ICP) against the follower's truth (``/truth/uav{i}/pose``: SIM_STATE or PX4's
HIL_STATE_QUATERNION, 1 Hz), on the logs' common UTC timeline, while the truth is airborne
(z > 0.3 m). World ENU, metres.

Two figures: the raw gap, and the gap left after one rigid 2-D transform fitted on the
first ``--fit-s`` seconds airborne. A GPS-denied map starts at the mission's start pose, so
a heading error picked up early (during take-off and the first turns) rotates the whole
map and grows with the distance flown; the fitted rotation says how large it is, the
residual what drifted after it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from fp_flight.logging import LogReader, topics


def _series(reader: LogReader, topic: str, position) -> np.ndarray:
    """(N, 4): UTC ns and world ENU position of every message on ``topic``."""
    rows = [(m.log_time_ns + reader.epoch_ns, *position(m.json()))
            for m in reader.messages({topic})]
    return np.array(rows, dtype=float).reshape(-1, 4)


def _at(a: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t, a[:, 0], a[:, c]) for c in (1, 2, 3)], axis=1)


def _rigid_2d(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R, t with b ~ R a + t in the least-squares sense (Kabsch, no reflection)."""
    ca, cb = a.mean(0), b.mean(0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, d]) @ u.T
    return r, cb - r @ ca


def report(truth_path: Path, fit_s: float) -> list[str]:
    truth = LogReader(truth_path)
    name = truth_path.name.removesuffix("-truth.mcap")
    lines = []
    for i in range(64):
        agent_path = truth_path.with_name(f"{name}-uav{i}.mcap")
        if not agent_path.exists():
            break
        agent = LogReader(agent_path)
        tr = _series(truth, topics.truth_pose(i),
                     lambda j: [j["pose"]["position"][k] for k in "xyz"])
        ekf = _series(agent, topics.uav(i, "state"), lambda j: j["position"])
        mp = _series(agent, topics.uav(i, "pose"),
                     lambda j: [j["pose"]["position"][k] for k in "xyz"])
        tr = tr[(tr[:, 3] > 0.3) & (tr[:, 0] > max(ekf[0, 0], mp[0, 0]))
                & (tr[:, 0] < min(ekf[-1, 0], mp[-1, 0]))]
        if len(tr) < 3:
            lines.append(f"uav{i}: fewer than 3 airborne truth samples")
            continue
        first = (tr[:, 0] - tr[0, 0]) < fit_s * 1e9
        out = [f"uav{i}: {len(tr)} airborne s"]
        for label, series in (("EKF", ekf), ("map", mp)):
            est = _at(series, tr[:, 0])
            h = np.hypot(*(est[:, :2] - tr[:, 1:3]).T)
            v = np.abs(est[:, 2] - tr[:, 3])
            r, t = _rigid_2d(est[first, :2], tr[first, 1:3])
            res = np.hypot(*((est[:, :2] @ r.T + t) - tr[:, 1:3]).T)
            rot = np.degrees(np.arctan2(r[1, 0], r[0, 0]))
            out.append(f"  {label}-truth horizontal median {np.median(h):.2f} / p95 "
                       f"{np.percentile(h, 95):.2f} / max {h.max():.2f} m, vertical median "
                       f"{np.median(v):.2f} / max {v.max():.2f} m; after a rigid fit on the "
                       f"first {fit_s:g} s (rotation {rot:+.1f} deg): {np.median(res):.2f} / "
                       f"{np.percentile(res, 95):.2f} / {res.max():.2f} m")
        lines.extend(out)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("truth", type=Path, help="the run's <mission>-truth.mcap")
    ap.add_argument("--fit-s", type=float, default=30.0,
                    help="seconds airborne the frame fit uses (default 30)")
    args = ap.parse_args()
    print("\n".join(report(args.truth, args.fit_s)))


if __name__ == "__main__":
    main()
