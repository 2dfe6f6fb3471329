"""Builders of the project messages of the topic catalogue (JSON dicts that match their
``fp_flight.*`` schemas). Log them with ``LogWriter.message(topic, t_ns, msg)``, which
takes the schema from the catalogue:

    log.message(topics.uav(i, "setpoint"), t_ns, messages.setpoint(p, v, yaw, limited))

Positions world ENU metres, velocities m/s, accelerations m/s^2, yaw radians ENU.
Arrays are copied into plain lists here, so callers may reuse their buffers.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

Vec = Sequence[float] | np.ndarray


def _v(x: Vec) -> list[float]:
    return [float(a) for a in np.asarray(x, dtype=float).reshape(3)]


def _m(x: Any) -> list[list[float]]:
    a = np.asarray(x, dtype=float)
    return a.reshape(a.shape[0] if a.ndim else 0, -1).tolist() if a.size else []


def setpoint(position: Vec, velocity: Vec, yaw: float, limited: bool,
             acceleration: Vec | None = None) -> dict[str, Any]:
    """``/uav{i}/setpoint``: what was commanded; ``limited`` if clipped by v_max/a_max."""
    msg = {"position": _v(position), "velocity": _v(velocity), "yaw": float(yaw),
           "limited": bool(limited)}
    if acceleration is not None:
        msg["acceleration"] = _v(acceleration)
    return msg


def state(position: Vec, velocity: Vec, yaw: float, mode: str, armed: bool, landed: bool,
          in_control: bool) -> dict[str, Any]:
    """``/uav{i}/state``: what the autopilot reports (mode as the autopilot names it,
    e.g. OFFBOARD, POSCTL, GUIDED, LAND, RTL); ``in_control``: our setpoints are obeyed."""
    return {"position": _v(position), "velocity": _v(velocity), "yaw": float(yaw),
            "mode": str(mode), "armed": bool(armed), "landed": bool(landed),
            "in_control": bool(in_control)}


def map_stats(known: int, free: int, occupied: int, frontiers: int,
              coverage_estimate: float) -> dict[str, Any]:
    """``/uav{i}/map_stats``: voxel counts and the onboard coverage estimate (0..1)."""
    return {"known": int(known), "free": int(free), "occupied": int(occupied),
            "frontiers": int(frontiers), "coverage_estimate": float(coverage_estimate)}


def fp_step(n_viewpoints: int, means: Any, weights: Any, component: int, latency_ms: float,
            best: int, joint_best: float) -> dict[str, Any]:
    """``/uav{i}/fp``: one FP step. ``means`` (K, 3) and ``weights`` (K,) of the DP-GMM
    components, ``component`` = k_c (the drone's own component), ``best`` = index of the
    chosen viewpoint, ``joint_best`` = its P(k_c, I | xi), ``latency_ms`` of the step."""
    w = np.asarray(weights, dtype=float).reshape(-1)
    return {"n_viewpoints": int(n_viewpoints), "n_components": int(w.size),
            "component": int(component), "means": _m(means), "weights": w.tolist(),
            "latency_ms": float(latency_ms), "best": int(best),
            "joint_best": float(joint_best)}


def responsibility(positions: Any, responsibilities: Any, means: Any = (),
                   weights: Any = ()) -> dict[str, Any]:
    """``/uav{i}/fp/responsibility``: a soft-clustering frame, viewpoint ``positions``
    (N, 3) and ``responsibilities`` (N, K)."""
    return {"positions": _m(positions), "responsibilities": _m(responsibilities),
            "means": _m(means), "weights": np.asarray(weights, dtype=float).ravel().tolist()}


def comms_link(peer: str, bytes_tx: int, bytes_rx: int, packets_tx: int, packets_rx: int,
               dropped: int, reason: str = "") -> dict[str, Any]:
    """``/uav{i}/comms``: cumulative counters of one link since the start."""
    return {"peer": str(peer), "bytes_tx": int(bytes_tx), "bytes_rx": int(bytes_rx),
            "packets_tx": int(packets_tx), "packets_rx": int(packets_rx),
            "dropped": int(dropped), "reason": str(reason)}


def mavlink(msg: Any) -> dict[str, Any]:
    """``/uav{i}/mavlink/tx|rx`` from a pymavlink message (anything with ``get_msgId()``,
    ``get_type()`` and ``to_dict()``); bytes fields are logged as base64 text."""
    fields: Mapping[str, Any] = msg.to_dict()
    return {"msgid": int(msg.get_msgId()), "name": str(msg.get_type()),
            "fields": {k: v for k, v in fields.items() if k != "mavpackettype"}}
