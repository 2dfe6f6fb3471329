"""Flight metrics for the review: coverage, path lengths, trajectory overlaps, speed and
acceleration vs limits, inter-drone separation, FP latency, comms, odometry drift.

Times in seconds since mission start; positions world ENU metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fp_flight.review.load import Drone, Flight

OVERLAP_STEP_M = 0.5


def path_length(xyz: np.ndarray) -> float:
    """Length (m) of the polyline ``xyz`` (N, 3), ignoring NaN rows."""
    p = xyz[np.isfinite(xyz).all(axis=1)]
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def resample_by_distance(t: np.ndarray, xy: np.ndarray, step: float = OVERLAP_STEP_M
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``step`` metres of travel along ``xy`` (N, 2) and their times."""
    ok = np.isfinite(xy).all(axis=1) & np.isfinite(t)
    t, xy = t[ok], xy[ok]
    if len(xy) < 2:
        return t, xy
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    if cum[-1] < step:
        return t[[0, -1]], xy[[0, -1]]
    s = np.append(np.arange(0.0, cum[-1], step), cum[-1])
    out = np.column_stack([np.interp(s, cum, xy[:, 0]), np.interp(s, cum, xy[:, 1])])
    return np.interp(s, cum, t), out


@dataclass(frozen=True)
class Overlap:
    """Drone ``drone`` crossed the path that ``peer`` had flown at (x, y) at time ``t``."""

    drone: int
    peer: int
    t: float
    x: float
    y: float


def crossings(ta: np.ndarray, a: np.ndarray, tb: np.ndarray, b: np.ndarray,
              block: int = 1024) -> np.ndarray:
    """Crossings of polylines ``a`` (N, 2) and ``b`` (M, 2), top-down (collinear
    overlaps do not count).

    Returns (K, 4) rows (x, y, time on a, time on b) for every pair of crossing segments.
    """
    if len(a) < 2 or len(b) < 2:
        return np.zeros((0, 4))
    b0, b1 = b[:-1], b[1:]
    db = b1 - b0
    out = []
    for s in range(0, len(a) - 1, block):
        a0 = a[s:s + block + 1][:-1][:, None, :]
        a1 = a[s + 1:s + block + 1][:, None, :]
        da = a1 - a0

        def orient(p0: np.ndarray, d: np.ndarray, q: np.ndarray) -> np.ndarray:
            return d[..., 0] * (q[..., 1] - p0[..., 1]) - d[..., 1] * (q[..., 0] - p0[..., 0])

        o1 = orient(b0[None], db[None], a0)
        o2 = orient(b0[None], db[None], a1)
        o3 = orient(a0, da, b0[None])
        o4 = orient(a0, da, b1[None])
        # half-open sign test: a crossing through a vertex counts once, not 0 or 2 times
        hit = ((o1 > 0) != (o2 > 0)) & ((o3 > 0) != (o4 > 0))
        ia, ib = np.nonzero(hit)
        if not ia.size:
            continue
        u = o1[ia, ib] / (o1[ia, ib] - o2[ia, ib])
        v = o3[ia, ib] / (o3[ia, ib] - o4[ia, ib])
        pa = a0[ia, 0] + u[:, None] * da[ia, 0]
        ga = s + ia
        t_a = ta[ga] + u * (ta[ga + 1] - ta[ga])
        t_b = tb[ib] + v * (tb[ib + 1] - tb[ib])
        out.append(np.column_stack([pa, t_a, t_b]))
    return np.vstack(out) if out else np.zeros((0, 4))


def _track(d: Drone) -> tuple[np.ndarray, np.ndarray]:
    """Best available track: truth when present, else the estimate."""
    return (d.truth_t, d.truth) if d.truth_t.size else (d.pose_t, d.pose)


def overlaps(flight: Flight) -> list[Overlap]:
    """Every time a drone crossed a path a peer had flown earlier (as the paper counts
    trajectory overlaps), from top-down tracks resampled every 0.5 m."""
    tracks = {}
    for i, d in flight.drones.items():
        t, p = _track(d)
        tracks[i] = resample_by_distance(t, p[:, :2])
    found: list[Overlap] = []
    ids = sorted(tracks)
    for k, i in enumerate(ids):
        for j in ids[k + 1:]:
            for x, y, t_i, t_j in crossings(tracks[i][0], tracks[i][1], tracks[j][0],
                                            tracks[j][1]):
                later, earlier, t = (i, j, t_i) if t_i >= t_j else (j, i, t_j)
                found.append(Overlap(later, earlier, float(t), float(x), float(y)))
    return sorted(found, key=lambda o: o.t)


def speeds(t: np.ndarray, vel: np.ndarray, rate_hz: float = 10.0
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(grid times, speed m/s, acceleration magnitude m/s^2) of a velocity series, on a
    ``rate_hz`` grid (acceleration by finite differences of the resampled velocity)."""
    ok = np.isfinite(vel).all(axis=1) & np.isfinite(t)
    t, vel = t[ok], vel[ok]
    if len(t) < 2 or t[-1] <= t[0]:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    grid = np.arange(t[0], t[-1], 1.0 / rate_hz)
    v = np.column_stack([np.interp(grid, t, vel[:, k]) for k in range(3)])
    acc = np.linalg.norm(np.gradient(v, grid, axis=0), axis=1) if len(grid) > 1 else \
        np.zeros(len(grid))
    return grid, np.linalg.norm(v, axis=1), acc


def separation(flight: Flight, rate_hz: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """(times, minimum distance between any two drones, m) over the common flight time."""
    tracks = [_track(d) for d in flight.drones.values()]
    tracks = [(t, p) for t, p in tracks if t.size > 1]
    if len(tracks) < 2:
        return np.zeros(0), np.zeros(0)
    t0 = max(t[0] for t, _ in tracks)
    t1 = min(t[-1] for t, _ in tracks)
    if t1 <= t0:
        return np.zeros(0), np.zeros(0)
    grid = np.arange(t0, t1, 1.0 / rate_hz)
    pos = np.stack([np.column_stack([np.interp(grid, t, p[:, k]) for k in range(3)])
                    for t, p in tracks])
    dist = np.linalg.norm(pos[:, None] - pos[None, :], axis=-1)
    n = len(tracks)
    iu = np.triu_indices(n, 1)
    return grid, dist[iu[0], iu[1]].min(axis=0)


def team_coverage(flight: Flight) -> tuple[np.ndarray, np.ndarray, str]:
    """(times, team coverage 0..1, source): ground truth when logged, else the maximum
    of the drones' own estimates (maps are shared)."""
    if flight.truth_cov_t.size:
        return flight.truth_cov_t, flight.truth_team, "truth"
    series = [(d.cov_t, d.cov) for d in flight.drones.values() if d.cov_t.size]
    if not series:
        return np.zeros(0), np.zeros(0), "none"
    grid = np.unique(np.concatenate([t for t, _ in series]))
    vals = np.stack([np.interp(grid, t, np.nan_to_num(c), left=0.0) for t, c in series])
    return grid, vals.max(axis=0), "estimate"


def time_to(t: np.ndarray, values: np.ndarray, target: float) -> float | None:
    """First time ``values`` reaches ``target`` (None if never)."""
    hit = np.nonzero(np.nan_to_num(values) >= target)[0]
    return float(t[hit[0]]) if hit.size else None


def drift(d: Drone) -> tuple[np.ndarray, np.ndarray]:
    """(times, |estimate - truth| m) where both exist."""
    if not d.truth_t.size or d.pose_t.size < 1 or d.truth_t.size < 2:
        return np.zeros(0), np.zeros(0)
    inside = (d.pose_t >= d.truth_t[0]) & (d.pose_t <= d.truth_t[-1])
    t = d.pose_t[inside]
    truth = np.column_stack([np.interp(t, d.truth_t, d.truth[:, k]) for k in range(3)])
    return t, np.linalg.norm(d.pose[inside] - truth, axis=1)


def _f(x: float | None, nd: int = 3) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), nd)


def _pct(a: np.ndarray, q: float) -> float | None:
    a = a[np.isfinite(a)]
    return _f(float(np.percentile(a, q))) if a.size else None


def summarise(flight: Flight) -> dict[str, Any]:
    """The summary.json entry of one flight (plain JSON types)."""
    lim = flight.limits
    ct, cv, csrc = team_coverage(flight)
    ov = overlaps(flight)
    st, sep = separation(flight)
    per_drone = []
    for i, d in sorted(flight.drones.items()):
        _, sp_a, acc_a = speeds(d.state_t, d.state_vel)
        _, sp_c, acc_c = speeds(d.sp_t, d.sp_vel)
        dt_, dr = drift(d)
        own = d.cov[np.isfinite(d.cov)]
        comms = {peer: {**{k: int(a[-1, n + 1]) for n, k in enumerate(
            ("bytes_tx", "bytes_rx", "packets_tx", "packets_rx", "dropped"))},
            "drop_reasons": dict(sorted(d.comms_drops.get(peer, {}).items()))}
            for peer, a in sorted(d.comms.items()) if len(a)}
        travelled = path_length(_track(d)[1])
        per_drone.append({
            "drone": i,
            "path_length_m": _f(travelled, 2),
            "overlaps": sum(1 for o in ov if o.drone == i),
            "max_speed": _f(float(sp_a.max())) if sp_a.size else None,
            "max_commanded_speed": _f(float(sp_c.max())) if sp_c.size else None,
            "max_acceleration": _f(float(acc_a.max())) if acc_a.size else None,
            "max_commanded_acceleration": _f(float(acc_c.max())) if acc_c.size else None,
            "speed_over_limit_fraction": _f(float((sp_a > lim.v_max * 1.05).mean()))
            if sp_a.size else None,
            "coverage_estimate_final": _f(float(own[-1])) if own.size else None,
            "fp_steps": int(d.fp_t.size),
            "fp_latency_ms_median": _pct(d.fp_latency_ms, 50),
            "fp_latency_ms_p95": _pct(d.fp_latency_ms, 95),
            "components_median": _pct(d.fp_components, 50),
            "drift_final_m": _f(float(dr[-1])) if dr.size else None,
            "drift_max_m": _f(float(dr.max())) if dr.size else None,
            "drift_per_100m": _f(float(dr[-1]) / travelled * 100) if dr.size and travelled
            else None,
            "scans_logged": d.scans,
            "modes": sorted({m for _, _, m in d.modes}),
            "comms": comms,
            "mavlink": dict(d.mavlink.most_common(8)),
        })
    writer = flight.metadata.get("fp-flight.stats", {})
    meta = flight.metadata.get("fp-flight", {})
    return {
        "flight": flight.name,
        "log": str(flight.path),
        "truncated": flight.truncated,
        "damaged_chunks": flight.damaged_chunks,
        "problem": flight.problem,
        "duration_s": _f(flight.duration_s, 2),
        "drones": len(flight.drones),
        "start_time_utc": meta.get("start_time_utc"),
        "seed": meta.get("seed"),
        "flavor": meta.get("flavor"),
        "planner": lim.planner,
        "fp": lim.fp,
        "limits": {"v_max": lim.v_max, "a_max": lim.a_max,
                   "min_separation": lim.min_separation, "source": lim.source},
        "has_truth": flight.has_truth,
        "coverage_source": csrc,
        "coverage_final": _f(float(cv[-1])) if cv.size else None,
        "coverage_target": lim.coverage_target,
        "time_to_target_s": _f(time_to(ct, cv, lim.coverage_target), 2) if cv.size else None,
        "overlaps": len(ov),
        "path_length_total_m": _f(sum(p["path_length_m"] or 0 for p in per_drone), 2),
        "min_separation_m": _f(float(sep.min())) if sep.size else None,
        "min_separation_t_s": _f(float(st[int(np.argmin(sep))]), 2) if sep.size else None,
        "separation_below_limit_s": _f(float((sep < lim.min_separation).sum() / 2.0), 2)
        if sep.size else None,
        "messages": int(sum(flight.topic_counts.values())),
        "unparsed_messages": flight.bad_messages,
        "writer_dropped": int(writer.get("dropped_full", 0) or 0)
        + int(writer.get("dropped_bad", 0) or 0) if writer else None,
        "writer_sanitised": int(writer.get("sanitised", 0) or 0) if writer else None,
        "errors_logged": sum(1 for _, lvl, _, _ in flight.log_lines if lvl >= 4),
        "per_drone": per_drone,
        "topics": dict(sorted(flight.topic_counts.items())),
    }
