"""Every numeric field of the mission model refuses inf, -inf, nan and absurd values at load
time, with one line naming the field, and a whole lockstep run of a refused value exits 2
(issue 16: ``limits.v_max=inf`` flew 21 s then died in the trajectory; ``sensor.range=inf``
aborted inside KISS-ICP; ``sensor.points=1e11`` asked for 745 GiB)."""

from __future__ import annotations

import subprocess
import sys
import types
import typing
from pathlib import Path

import pytest
from pydantic import BaseModel

from fp_flight.mission import Mission, MissionError, load_mission, mission_from_dict

ROOT = Path(__file__).resolve().parents[1]
BAD_FLOATS = ("inf", "-inf", "nan", "1e300", "-1e300")
BAD_INTS = ("1e300", "-1e300", "100000000000000000000", "-100000000000000000000")


def _numeric_kinds(tp: object) -> set[str]:
    """'float' / 'int' for the numbers a (possibly Optional/Union/tuple) annotation holds."""
    origin = typing.get_origin(tp)
    if origin is typing.Annotated:
        return _numeric_kinds(typing.get_args(tp)[0])
    if origin in (typing.Union, types.UnionType, tuple):
        return set().union(*(_numeric_kinds(a) for a in typing.get_args(tp) if a is not ...))
    if tp is float:
        return {"float"}
    if tp is int:
        return {"int"}
    return set()


def _tuple_len(tp: object) -> int | None:
    """The length of a fixed tuple in the annotation (Optional unwrapped), else None."""
    origin = typing.get_origin(tp)
    if origin is typing.Annotated:
        return _tuple_len(typing.get_args(tp)[0])
    if origin in (typing.Union, types.UnionType):
        return next((n for a in typing.get_args(tp) if (n := _tuple_len(a))), None)
    if origin is tuple:
        return len(typing.get_args(tp))
    return None


def numeric_fields(model: type[BaseModel] = Mission, prefix: str = ""):
    """(dotted key, kinds, tuple length or None) of every numeric field, sections included."""
    for name, info in model.model_fields.items():
        tp = info.annotation
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            yield from numeric_fields(tp, f"{prefix}{name}.")
            continue
        kinds = _numeric_kinds(tp)
        if kinds and not info.exclude:
            yield f"{prefix}{name}", kinds, _tuple_len(tp)


FIELDS = list(numeric_fields())


def test_the_walk_finds_the_fields_the_issue_names():
    keys = {k for k, _, _ in FIELDS}
    assert {"limits.v_max", "sensor.range", "success.time_limit", "world.size",
            "sensor.points", "planner.lambda_fp", "limits.altitude", "seed",
            "radio.range"} <= keys
    assert len(keys) > 50


@pytest.mark.parametrize("key,kinds,length", FIELDS, ids=[k for k, _, _ in FIELDS])
def test_every_numeric_field_refuses_non_finite_and_absurd_values(key, kinds, length):
    values = BAD_FLOATS if "float" in kinds else BAD_INTS
    for v in values:
        text = "[" + ", ".join([v] * length) + "]" if length else v
        with pytest.raises(MissionError) as err:
            mission_from_dict({}, "m.toml", [f"{key}={text}"])
        msg = str(err.value)
        assert key in msg and "\n" not in msg, msg


def test_start_pose_fields_refuse_nan_and_absurd_values():
    for field in ("x", "y", "z", "yaw"):
        for v in BAD_FLOATS:
            start = {"x": 1.0, "y": 1.0, field: float(v)}
            with pytest.raises(MissionError, match=rf"team\.starts\.0\.{field}"):
                mission_from_dict({"team": {"starts": [start]}}, "m.toml")


def test_shipped_missions_and_defaults_still_load():
    assert Mission().limits.v_max == 1.0
    for path in sorted((ROOT / "missions").rglob("*.toml")):
        load_mission(path)


def test_empty_mission_file_is_refused(tmp_path):
    f = tmp_path / "empty.toml"
    f.write_text("# nothing here\n")
    with pytest.raises(MissionError, match="empty mission file"):
        load_mission(f)


def test_run_with_an_infinite_speed_exits_2_naming_the_field(tmp_path):
    r = subprocess.run([sys.executable, "-m", "emulator.cli", "run",
                        str(ROOT / "missions/ci_small.toml"), "--set", "limits.v_max=inf",
                        "--out", str(tmp_path), "--quiet"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "limits.v_max" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
