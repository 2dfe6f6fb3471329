"""Load one MCAP log into arrays for the review (times in seconds since mission start,
positions world ENU metres). Scans are counted but not decoded; of the map snapshots only
the last per drone is decoded. Messages that do not parse are skipped and counted."""

from __future__ import annotations

import json
import math
import tomllib
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fp_flight.logging import topics
from fp_flight.logging.encode import OCCUPANCY_OCCUPIED, unpack_points, unpack_voxel_grid
from fp_flight.logging.reader import LogReader
from fp_flight.mission import Mission, MissionError, mission_from_dict

_SKIP = {"scan", "frontiers", "viewpoints", "target", "path", "tf", "events"}


def _num(v: Any) -> float:
    """A JSON number (or null -> NaN) as float; ``ValueError`` for anything else."""
    if v is None:
        return math.nan
    if isinstance(v, int | float):
        return float(v)
    raise ValueError(f"not a number: {v!r}")


def _vec(v: Any) -> tuple[float, float, float]:
    """A JSON 3-vector as floats; ``ValueError`` unless it is a list of 3 numbers."""
    if not isinstance(v, list) or len(v) != 3:
        raise ValueError(f"not a 3-vector: {v!r}")
    return _num(v[0]), _num(v[1]), _num(v[2])


def drop_reasons(text: Any) -> dict[str, int]:
    """The ``reason`` field of a ``/uav{i}/comms`` record (``"bad_hmac=1 too_old=3"``) as
    counts by reason; ``ValueError`` unless it is such a text."""
    if not isinstance(text, str):
        raise ValueError(f"not a reason list: {text!r}")
    out: dict[str, int] = {}
    for item in text.split():
        key, sep, n = item.partition("=")
        if not sep or not key or not n.isdigit():
            raise ValueError(f"not a reason=count pair: {item!r}")
        out[key] = int(n)
    return out


def _arr(rows: list[tuple[float, ...]], width: int) -> np.ndarray:
    """Rows of floats to an (N, width) array."""
    return np.array(rows, dtype=float).reshape(len(rows), width) if rows else \
        np.zeros((0, width))


@dataclass
class Limits:
    """Limits and targets the review checks against (m, m/s, m/s^2, world ENU bounds) and
    where they came from: the log's ``/mission`` message (every log written by the
    lockstep, real-time and ``fp-flight fly`` runs), else the mission in the metadata record
    (``fly`` logs written before ``fly`` logged ``/mission``), else the mission model's
    defaults (:func:`Limits.of`)."""

    v_max: float
    a_max: float
    min_separation: float
    coverage_target: float
    bounds_min: tuple[float, ...]
    bounds_max: tuple[float, ...]
    planner: str
    fp: bool | None
    source: str

    @classmethod
    def of(cls, mission: Mission, source: str) -> Limits:
        """The limits of a mission model."""
        lo, hi = mission.world.bounds()
        return cls(v_max=mission.limits.v_max, a_max=mission.limits.a_max,
                   min_separation=mission.limits.min_separation,
                   coverage_target=mission.success.coverage, bounds_min=tuple(lo),
                   bounds_max=tuple(hi), planner=mission.planner.kind, fp=mission.planner.fp,
                   source=source)


@dataclass
class Drone:
    """Everything the log says about one drone. ``*_t``: (N,) seconds. ``comms``: per
    link, its ``/comms`` records (t, bytes tx, bytes rx, packets tx, packets rx, dropped);
    ``comms_drops``: per link, the drops by reason of its last record. Links of a peer's
    address folded into its label once heard (:func:`adopted`) are left out."""

    index: int
    pose_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pose: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    truth_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    truth: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    state_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    state_pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    state_vel: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    modes: list[tuple[float, float, str]] = field(default_factory=list)
    sp_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sp_vel: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    sp_limited: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    cov_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cov: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fp_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fp_latency_ms: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fp_components: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fp_effective: np.ndarray = field(default_factory=lambda: np.zeros(0))
    fp_viewpoints: np.ndarray = field(default_factory=lambda: np.zeros(0))
    responsibility: dict[str, Any] | None = None
    responsibility_t: float = math.nan
    comms: dict[str, np.ndarray] = field(default_factory=dict)
    comms_drops: dict[str, dict[str, int]] = field(default_factory=dict)
    mavlink: Counter[str] = field(default_factory=Counter)
    map_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    scans: int = 0


@dataclass
class Flight:
    """One reviewed log."""

    path: Path
    name: str
    metadata: dict[str, dict[str, str]]
    limits: Limits
    truncated: bool
    problem: str
    duration_s: float
    drones: dict[int, Drone]
    truth_cov_t: np.ndarray
    truth_team: np.ndarray
    truth_per_drone: np.ndarray
    log_lines: list[tuple[float, int, str, str]]
    topic_counts: Counter[str]
    bad_messages: int
    damaged_chunks: int = 0

    @property
    def has_truth(self) -> bool:
        return any(d.truth_t.size for d in self.drones.values())


def _effective(weights: list[Any]) -> float:
    w = np.asarray([x for x in weights if x is not None], dtype=float)
    w = w[np.isfinite(w) & (w > 0)]
    if not w.size:
        return math.nan
    w = w / w.sum()
    return float(np.exp(-(w * np.log(w)).sum()))


def _metadata_mission(meta: dict[str, str]) -> Mission | None:
    """The mission in the ``fp-flight`` metadata record (TOML text or JSON), if readable."""
    text = meta.get("mission", "").strip()
    if not text:
        return None
    try:
        data = json.loads(text) if text.startswith("{") else tomllib.loads(text)
        return mission_from_dict(data, "log metadata") if isinstance(data, dict) else None
    except (ValueError, MissionError):   # TOMLDecodeError and JSONDecodeError are ValueErrors
        return None


def _defaults(source: str) -> Limits:
    lim = Limits.of(Mission(), source)
    lim.planner, lim.fp = "", None
    return lim


def _limits(mission_msg: dict[str, Any] | None, meta: dict[str, str]) -> Limits:
    """The limits of the ``/mission`` message, else the metadata mission, else the mission
    model's defaults (planner and FP then unknown: "" and None)."""
    if not mission_msg:
        m = _metadata_mission(meta)
        return Limits.of(m, "metadata mission") if m is not None else _defaults("defaults")
    lim = Limits.of(Mission(), "/mission")
    try:
        for key in ("v_max", "a_max", "min_separation", "coverage_target"):
            if mission_msg.get(key) is not None:
                setattr(lim, key, _num(mission_msg[key]))
        for key in ("bounds_min", "bounds_max"):
            if mission_msg.get(key):
                setattr(lim, key, _vec(mission_msg[key]))
    except (ValueError, TypeError):
        return _defaults("defaults (unreadable /mission)")
    lim.planner = str(mission_msg.get("planner", ""))
    lim.fp = bool(mission_msg["fp"]) if "fp" in mission_msg else None
    return lim


def load_flight(path: str | Path) -> Flight:
    """Read ``path`` (tolerating truncation). Raises ``BadInput`` if it is not MCAP."""
    reader = LogReader(path)
    rows: dict[tuple[int, str], list[Any]] = defaultdict(list)
    modes: dict[int, list[tuple[float, str]]] = defaultdict(list)
    resp: dict[int, list[tuple[float, bytes]]] = defaultdict(list)
    last_map: dict[tuple[int, str], bytes] = {}
    mav: dict[int, Counter[str]] = defaultdict(Counter)
    scans: Counter[int] = Counter()
    counts: Counter[str] = Counter()
    cov_rows: list[Any] = []
    logs: list[tuple[float, int, str, str]] = []
    mission_msg: dict[str, Any] | None = None
    route: dict[str, tuple[str, int | None]] = {}
    drops: dict[tuple[int | None, str], tuple[float, dict[str, int]]] = {}
    bad = 0
    t_end = 0
    for m in reader.messages():
        counts[m.topic] += 1
        t_end = max(t_end, m.log_time_ns)
        r = route.get(m.topic)
        if r is None:
            found = topics.match(m.topic)
            leaf = m.topic.rsplit("/uav", 1)[-1].split("/", 1)[-1] if found else ""
            if found and m.topic.startswith("/truth/uav"):
                leaf = "truth"
            r = (leaf if found else "", found[1] if found else None)
            route[m.topic] = r
        leaf, i = r
        if leaf in _SKIP or not leaf:
            if leaf == "scan" and i is not None:
                scans[i] += 1
            continue
        t = m.log_time_ns * 1e-9
        try:
            if leaf in ("map", "map_grid") and i is not None:
                last_map[(i, leaf)] = m.data
                continue
            if leaf == "fp/responsibility" and i is not None:
                resp[i].append((t, m.data))
                continue
            msg = json.loads(m.data)
            if leaf in ("pose", "truth"):
                p = msg["pose"]["position"]
                rows[(i, leaf)].append((t, _num(p["x"]), _num(p["y"]), _num(p["z"])))
            elif leaf == "state":
                rows[(i, "state")].append((t, *_vec(msg["position"]), *_vec(msg["velocity"])))
                mode = str(msg.get("mode", ""))
                if not modes[i] or modes[i][-1][1] != mode:
                    modes[i].append((t, mode))
            elif leaf == "setpoint":
                rows[(i, "setpoint")].append((t, *_vec(msg["velocity"]),
                                              float(bool(msg.get("limited")))))
            elif leaf == "map_stats":
                rows[(i, "cov")].append((t, _num(msg.get("coverage_estimate"))))
            elif leaf == "fp":
                rows[(i, "fp")].append((t, _num(msg.get("latency_ms")),
                                        _num(msg.get("n_components")),
                                        _effective(msg.get("weights") or []),
                                        _num(msg.get("n_viewpoints"))))
            elif leaf == "comms":
                peer, reasons = str(msg.get("peer", "?")), drop_reasons(msg.get("reason", ""))
                rows[(i, "comms:" + peer)].append(
                    (t, *(_num(msg[k]) for k in ("bytes_tx", "bytes_rx", "packets_tx",
                                                 "packets_rx", "dropped"))))
                if t >= drops.get((i, peer), (-math.inf, {}))[0]:
                    drops[(i, peer)] = (t, reasons)
            elif leaf in ("mavlink/tx", "mavlink/rx") and i is not None:
                mav[i][f"{leaf[-2:]} {msg.get('name', '?')}"] += 1
            elif m.topic == topics.TRUTH_COVERAGE:
                cov_rows.append((t, _num(msg.get("team")),
                                 [_num(v) for v in msg.get("per_drone") or []]))
            elif m.topic == topics.LOG:
                logs.append((t, int(msg.get("level", 0)), str(msg.get("name", "")),
                             str(msg.get("message", ""))))
            elif m.topic == topics.MISSION:
                mission_msg = msg
        except (ValueError, KeyError, TypeError, AttributeError):
            bad += 1
    meta = reader.metadata.get("fp-flight", {})
    limits = _limits(mission_msg, meta)
    try:
        n_team = min(int((mission_msg or {}).get("team_size") or 0), 64)
    except (TypeError, ValueError):
        n_team = 0
    meta_mission = _metadata_mission(meta)
    if not n_team and meta_mission is not None:
        n_team = meta_mission.team.count
    indices = sorted({i for (i, _k) in rows if i is not None} | set(scans)
                     | {i for i, _leaf in last_map}
                     | set(resp) | set(mav) | set(range(n_team)))
    drones = {i: _drone(i, rows, modes.get(i, []), t_end * 1e-9) for i in indices}
    for i, frames in resp.items():
        if frames:
            t, data = frames[len(frames) // 2]
            try:
                drones[i].responsibility = json.loads(data)
                drones[i].responsibility_t = t
            except ValueError:
                bad += 1
    for (i, leaf), data in sorted(last_map.items(), key=lambda kv: kv[0][1] == "map"):
        try:   # the point cloud (sorted last) wins over the grid when both exist
            drones[i].map_points = (unpack_points(json.loads(data))[0] if leaf == "map"
                                    else _grid_occupied(json.loads(data)))
        except (ValueError, KeyError, TypeError):
            bad += 1
    for i, c in mav.items():
        drones[i].mavlink = c
    for (i, peer), (_t, reasons) in drops.items():
        if i in drones:
            drones[i].comms_drops[peer] = reasons
    for d in drones.values():
        for peer in adopted({p: a[-1, 0] for p, a in d.comms.items() if len(a)}):
            del d.comms[peer]
            d.comms_drops.pop(peer, None)
    for i, n in scans.items():
        drones[i].scans = n
    ct, team, per = _coverage(cov_rows, len(indices))
    name = (meta.get("mission_name") or (mission_msg or {}).get("name")
            or (meta_mission.name if meta_mission else "") or Path(path).stem)
    return Flight(Path(path), str(name), reader.metadata, limits, reader.truncated,
                  reader.problem, t_end * 1e-9, drones, ct, team, per, logs, counts, bad,
                  reader.damaged_chunks)


LINK_COUNTS = ("packets_tx", "packets_rx", "bytes_tx", "bytes_rx")
"""The cumulative counters of a ``/uav{i}/comms`` record besides its drops."""


def adopted(last_t: dict[str, float]) -> set[str]:
    """The links, of one drone's ``/comms`` records (link label -> time of its last
    record), kept under a peer's address until the peer was heard and then folded into
    its ``uav{j}`` label (``LinkCounters.adopt``): address labels (``host:port``) that
    the drone's last records no longer list."""
    latest = max(last_t.values(), default=0.0)
    return {peer for peer, t in last_t.items() if ":" in peer and t < latest}


def last_comms(path: str | Path, drone: int) -> dict[str, dict[str, Any]]:
    """The last ``/uav{drone}/comms`` record of each link in the log at ``path`` (records
    that do not parse and :func:`adopted` links are left out): peer label ->
    :data:`LINK_COUNTS` and ``dropped`` (counts by reason). ``BadInput`` if not MCAP."""
    out: dict[str, tuple[float, dict[str, Any]]] = {}
    for m in LogReader(path).messages({topics.uav(drone, "comms")}):
        try:
            msg = m.json()
            rec = {k: int(msg[k]) for k in LINK_COUNTS}
            rec["dropped"] = drop_reasons(msg.get("reason", ""))
            peer = str(msg["peer"])
        except (ValueError, KeyError, TypeError, AttributeError):
            continue
        if peer not in out or m.log_time_ns >= out[peer][0]:
            out[peer] = (m.log_time_ns, rec)
    gone = adopted({peer: t for peer, (t, _rec) in out.items()})
    return {peer: rec for peer, (_t, rec) in sorted(out.items()) if peer not in gone}


def _grid_occupied(message: dict[str, Any]) -> np.ndarray:
    """World centres (N, 3) of the occupied cells (value 2) of a ``foxglove.VoxelGrid``."""
    grid, origin, cell = unpack_voxel_grid(message)
    z, y, x = np.nonzero(grid == OCCUPANCY_OCCUPIED)
    return origin + (np.column_stack([x, y, z]) + 0.5) * cell


def _coverage(rows: list[Any], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if not rows:
        return np.zeros(0), np.zeros(0), np.zeros((0, n))
    t = np.array([r[0] for r in rows])
    team = np.array([r[1] for r in rows], dtype=float)
    per = np.full((len(rows), n), np.nan)
    for k, r in enumerate(rows):
        vals = r[2][:n]
        per[k, :len(vals)] = vals
    order = np.argsort(t, kind="stable")
    return t[order], team[order], per[order]


def _sorted(a: np.ndarray) -> np.ndarray:
    return a[np.argsort(a[:, 0], kind="stable")] if a.size else a


def _drone(i: int, rows: dict[tuple[int, str], list[Any]],
           mode_changes: list[tuple[float, str]], t_end: float) -> Drone:
    d = Drone(i)
    pose = _sorted(_arr(rows.get((i, "pose"), []), 4))
    d.pose_t, d.pose = pose[:, 0], pose[:, 1:4]
    truth = _sorted(_arr(rows.get((i, "truth"), []), 4))
    d.truth_t, d.truth = truth[:, 0], truth[:, 1:4]
    st = _sorted(_arr(rows.get((i, "state"), []), 7))
    d.state_t, d.state_pos, d.state_vel = st[:, 0], st[:, 1:4], st[:, 4:7]
    sp = _sorted(_arr(rows.get((i, "setpoint"), []), 5))
    d.sp_t, d.sp_vel, d.sp_limited = sp[:, 0], sp[:, 1:4], sp[:, 4] > 0.5
    cov = _sorted(_arr(rows.get((i, "cov"), []), 2))
    d.cov_t, d.cov = cov[:, 0], cov[:, 1]
    fp = _sorted(_arr(rows.get((i, "fp"), []), 5))
    d.fp_t, d.fp_latency_ms, d.fp_components, d.fp_effective, d.fp_viewpoints = fp.T
    for (j, key), vals in rows.items():
        if j == i and key.startswith("comms:"):
            d.comms[key[6:]] = _sorted(_arr(vals, 6))
    d.modes = [(t0, (mode_changes[k + 1][0] if k + 1 < len(mode_changes) else t_end), mode)
               for k, (t0, mode) in enumerate(mode_changes)]
    if not d.pose_t.size and d.state_t.size:
        d.pose_t, d.pose = d.state_t, d.state_pos
    return d

