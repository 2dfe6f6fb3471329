"""JSON schemas of every message type in an fp-flight MCAP log.

Foxglove well-known types (``foxglove.PointCloud``, ``foxglove.VoxelGrid``,
``foxglove.PoseInFrame``,
``foxglove.FrameTransform``, ``foxglove.SceneUpdate``, ``foxglove.Log``) follow the field
names, types and enums of the foxglove/schemas JSON schemas, so Foxglove recognises them by
name and shows them in its 3D, plot and log panels. ``foxglove.SceneUpdate`` is spelled out
for the primitives fp-flight uses (arrows, cubes, spheres, lines, texts).
Project messages are ``fp_flight.*`` JSON schemas. Times inside messages are
``{"sec", "nsec"}`` since the mission start; positions are world ENU metres unless a
``frame_id`` says otherwise.
"""

from __future__ import annotations

import json
from typing import Any

Json = dict[str, Any]

NUMBER: Json = {"type": "number"}
NUMBER_OR_NULL: Json = {"type": ["number", "null"]}
INTEGER: Json = {"type": "integer"}
STRING: Json = {"type": "string"}
BOOLEAN: Json = {"type": "boolean"}


def _obj(props: Json, required: list[str] | None = None, title: str | None = None) -> Json:
    out: Json = {"type": "object", "properties": props}
    if title:
        out["title"] = title
    if required:
        out["required"] = required
    return out


def _enum(title: str, names: list[str]) -> Json:
    return {"title": title, "oneOf": [{"title": n, "const": i} for i, n in enumerate(names)]}


def _array(items: Json) -> Json:
    return {"type": "array", "items": items}


TIME = _obj({"sec": {"type": "integer", "minimum": 0},
             "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}, title="time")
DURATION = _obj({"sec": INTEGER,
                 "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}},
                title="duration")
VECTOR3 = _obj({"x": NUMBER_OR_NULL, "y": NUMBER_OR_NULL, "z": NUMBER_OR_NULL},
               title="foxglove.Vector3")
POINT3 = _obj({"x": NUMBER_OR_NULL, "y": NUMBER_OR_NULL, "z": NUMBER_OR_NULL},
              title="foxglove.Point3")
QUATERNION = _obj({"x": NUMBER_OR_NULL, "y": NUMBER_OR_NULL, "z": NUMBER_OR_NULL,
                   "w": NUMBER_OR_NULL}, title="foxglove.Quaternion")
POSE = _obj({"position": VECTOR3, "orientation": QUATERNION}, title="foxglove.Pose")
COLOR = _obj({"r": NUMBER, "g": NUMBER, "b": NUMBER, "a": NUMBER}, title="foxglove.Color")
NUMERIC_TYPE = _enum("foxglove.NumericType",
                     ["UNKNOWN", "UINT8", "INT8", "UINT16", "INT16", "UINT32", "INT32",
                      "FLOAT32", "FLOAT64"])
PACKED_ELEMENT_FIELD = _obj({"name": STRING, "offset": {"type": "integer", "minimum": 0},
                             "type": NUMERIC_TYPE}, title="foxglove.PackedElementField")

POINT_CLOUD = _obj({
    "timestamp": TIME,
    "frame_id": STRING,
    "pose": POSE,
    "point_stride": {"type": "integer", "minimum": 0},
    "fields": _array(PACKED_ELEMENT_FIELD),
    "data": {"type": "string", "contentEncoding": "base64"},
}, required=["timestamp", "frame_id", "pose", "point_stride", "fields", "data"],
    title="foxglove.PointCloud")

VOXEL_GRID = _obj({
    "timestamp": TIME,
    "frame_id": STRING,
    "pose": POSE,
    "row_count": {"type": "integer", "minimum": 0},
    "column_count": {"type": "integer", "minimum": 0},
    "cell_size": VECTOR3,
    "depth_stride": {"type": "integer", "minimum": 0},
    "row_stride": {"type": "integer", "minimum": 0},
    "cell_stride": {"type": "integer", "minimum": 0},
    "fields": _array(PACKED_ELEMENT_FIELD),
    "data": {"type": "string", "contentEncoding": "base64"},
}, required=["timestamp", "frame_id", "pose", "row_count", "column_count", "cell_size",
             "depth_stride", "row_stride", "cell_stride", "fields", "data"],
    title="foxglove.VoxelGrid")

POSE_IN_FRAME = _obj({"timestamp": TIME, "frame_id": STRING, "pose": POSE},
                     required=["timestamp", "frame_id", "pose"], title="foxglove.PoseInFrame")

FRAME_TRANSFORM = _obj({
    "timestamp": TIME, "parent_frame_id": STRING, "child_frame_id": STRING,
    "translation": VECTOR3, "rotation": QUATERNION,
}, required=["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
    title="foxglove.FrameTransform")

LOG = _obj({
    "timestamp": TIME,
    "level": _enum("foxglove.LogLevel", ["UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR",
                                         "FATAL"]),
    "message": STRING, "name": STRING, "file": STRING,
    "line": {"type": "integer", "minimum": 0},
}, required=["timestamp", "level", "message", "name"], title="foxglove.Log")

_ARROW = _obj({"pose": POSE, "shaft_length": NUMBER, "shaft_diameter": NUMBER,
               "head_length": NUMBER, "head_diameter": NUMBER, "color": COLOR},
              title="foxglove.ArrowPrimitive")
_CUBE = _obj({"pose": POSE, "size": VECTOR3, "color": COLOR}, title="foxglove.CubePrimitive")
_SPHERE = _obj({"pose": POSE, "size": VECTOR3, "color": COLOR},
               title="foxglove.SpherePrimitive")
_LINE = _obj({
    "type": _enum("foxglove.LineType", ["LINE_STRIP", "LINE_LOOP", "LINE_LIST"]),
    "pose": POSE, "thickness": NUMBER, "scale_invariant": BOOLEAN,
    "points": _array(POINT3), "color": COLOR, "colors": _array(COLOR),
    "indices": _array({"type": "integer", "minimum": 0}),
}, title="foxglove.LinePrimitive")
_TEXT = _obj({"pose": POSE, "billboard": BOOLEAN, "font_size": NUMBER,
              "scale_invariant": BOOLEAN, "color": COLOR, "text": STRING},
             title="foxglove.TextPrimitive")
SCENE_ENTITY = _obj({
    "timestamp": TIME, "frame_id": STRING, "id": STRING, "lifetime": DURATION,
    "frame_locked": BOOLEAN,
    "metadata": _array(_obj({"key": STRING, "value": STRING}, title="foxglove.KeyValuePair")),
    "arrows": _array(_ARROW), "cubes": _array(_CUBE), "spheres": _array(_SPHERE),
    "lines": _array(_LINE), "texts": _array(_TEXT),
}, required=["timestamp", "frame_id", "id"], title="foxglove.SceneEntity")
SCENE_UPDATE = _obj({
    "deletions": _array(_obj({
        "timestamp": TIME,
        "type": _enum("foxglove.SceneEntityDeletionType", ["MATCHING_ID", "ALL"]),
        "id": STRING,
    }, title="foxglove.SceneEntityDeletion")),
    "entities": _array(SCENE_ENTITY),
}, title="foxglove.SceneUpdate")

# ---- project messages -------------------------------------------------------------------

_XYZ = {"type": "array", "items": NUMBER_OR_NULL, "minItems": 3, "maxItems": 3}
_MATRIX = _array(_array(NUMBER_OR_NULL))

MISSION = _obj({
    "name": STRING, "team_size": {"type": "integer", "minimum": 1},
    "flavor": STRING, "v_max": NUMBER, "a_max": NUMBER, "vz_max": NUMBER,
    "min_separation": NUMBER, "bounds_min": _XYZ, "bounds_max": _XYZ,
    "planner": STRING, "fp": BOOLEAN, "coverage_target": NUMBER, "time_limit": NUMBER,
}, required=["name", "team_size", "v_max", "a_max"], title="fp_flight.Mission")

SETPOINT = _obj({"position": _XYZ, "velocity": _XYZ, "yaw": NUMBER_OR_NULL,
                 "acceleration": _XYZ, "limited": BOOLEAN},
                required=["position", "velocity", "yaw", "limited"], title="fp_flight.Setpoint")

STATE = _obj({"position": _XYZ, "velocity": _XYZ, "yaw": NUMBER_OR_NULL, "mode": STRING,
              "armed": BOOLEAN, "landed": BOOLEAN, "in_control": BOOLEAN},
             required=["position", "velocity", "yaw", "mode", "armed", "landed", "in_control"],
             title="fp_flight.VehicleState")

MAP_STATS = _obj({"known": INTEGER, "free": INTEGER, "occupied": INTEGER,
                  "frontiers": INTEGER, "coverage_estimate": NUMBER_OR_NULL},
                 required=["known", "free", "occupied", "frontiers", "coverage_estimate"],
                 title="fp_flight.MapStats")

FP = _obj({
    "n_viewpoints": INTEGER, "n_components": INTEGER, "component": INTEGER,
    "means": _MATRIX, "weights": _array(NUMBER_OR_NULL), "latency_ms": NUMBER_OR_NULL,
    "best": INTEGER, "joint_best": NUMBER_OR_NULL,
}, required=["n_viewpoints", "n_components", "latency_ms"], title="fp_flight.FpStep")

FP_RESPONSIBILITY = _obj({
    "positions": _MATRIX, "responsibilities": _MATRIX, "means": _MATRIX,
    "weights": _array(NUMBER_OR_NULL),
}, required=["positions", "responsibilities"], title="fp_flight.FpResponsibility")

COMMS = _obj({
    "peer": STRING, "bytes_tx": INTEGER, "bytes_rx": INTEGER, "packets_tx": INTEGER,
    "packets_rx": INTEGER, "dropped": INTEGER, "reason": STRING,
}, required=["peer", "bytes_tx", "bytes_rx", "packets_tx", "packets_rx", "dropped"],
    title="fp_flight.CommsLink")

MAVLINK = _obj({"msgid": INTEGER, "name": STRING, "fields": {"type": "object"}},
               required=["msgid", "name", "fields"], title="fp_flight.Mavlink")

COVERAGE = _obj({"team": NUMBER_OR_NULL, "per_drone": _array(NUMBER_OR_NULL)},
                required=["team", "per_drone"], title="fp_flight.Coverage")

GENERIC = {"type": "object", "title": "fp_flight.Json"}

SCHEMAS: dict[str, Json] = {
    "foxglove.PointCloud": POINT_CLOUD,
    "foxglove.VoxelGrid": VOXEL_GRID,
    "foxglove.PoseInFrame": POSE_IN_FRAME,
    "foxglove.FrameTransform": FRAME_TRANSFORM,
    "foxglove.SceneUpdate": SCENE_UPDATE,
    "foxglove.Log": LOG,
    "fp_flight.Mission": MISSION,
    "fp_flight.Setpoint": SETPOINT,
    "fp_flight.VehicleState": STATE,
    "fp_flight.MapStats": MAP_STATS,
    "fp_flight.FpStep": FP,
    "fp_flight.FpResponsibility": FP_RESPONSIBILITY,
    "fp_flight.CommsLink": COMMS,
    "fp_flight.Mavlink": MAVLINK,
    "fp_flight.Coverage": COVERAGE,
    "fp_flight.Json": GENERIC,
}
"""Schema name -> JSON schema. Every name here can be passed to ``LogWriter.write``."""


def schema_bytes(name: str) -> bytes:
    """The JSON schema registered in the MCAP file for ``name`` (UTF-8 JSON)."""
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode()
