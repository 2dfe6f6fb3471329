"""fp-flight review: outputs, truncated and damaged logs, non-MCAP input, comparisons."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fp_flight.errors import BadInput
from fp_flight.logging import LogWriter
from fp_flight.review.cli import review_logs
from tests.fixtures.synthetic_log import SyntheticFlight, write_synthetic_log

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("flights")
    out = {}
    for name, cfg in {
        "fp": SyntheticFlight(drones=2, duration_s=40, scan_points=300, name="forest-fp"),
        "std": SyntheticFlight(drones=2, duration_s=40, scan_points=300, name="forest-std",
                               fp=False, seed=3),
        "real": SyntheticFlight(drones=2, duration_s=20, scan_points=300, name="real-flight",
                                truth=False, seed=5),
    }.items():
        out[name] = d / f"{name}.mcap"
        write_synthetic_log(out[name], cfg, chunk_size=64 * 1024)
    return out


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "fp_flight.cli", "review", *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)


def test_cli_writes_summary_and_self_contained_report(logs, tmp_path: Path) -> None:
    res = _cli(str(logs["fp"]), "--out", str(tmp_path / "r"))
    assert res.returncode == 0, res.stderr
    assert "forest-fp" in res.stdout and "coverage" in res.stdout
    html = (tmp_path / "r" / "report.html").read_text()
    assert "<title>fp-flight review: forest-fp</title>" in html
    assert "Flight review: forest-fp" in html
    assert len(re.findall(r'src="data:image/png;base64,', html)) == 9
    assert not re.search(r'(src|href)="https?:', html)      # opens offline
    s = json.loads((tmp_path / "r" / "summary.json").read_text())["flights"][0]
    assert s["flight"] == "forest-fp" and not s["truncated"] and s["has_truth"]
    assert s["coverage_source"] == "truth" and s["coverage_final"] > 0.95
    assert 0 < s["time_to_target_s"] < 40
    assert s["drones"] == 2 and len(s["per_drone"]) == 2
    for p in s["per_drone"]:
        assert 25 < p["path_length_m"] < 45          # ~1 m/s for 40 s
        assert p["max_speed"] <= 1.0 + 1e-6
        assert p["drift_final_m"] is not None and p["fp_steps"] > 30
        assert p["scans_logged"] == 41
    assert s["writer_dropped"] == 0 and s["min_separation_m"] > 0


def test_default_out_dir_is_next_to_log(logs) -> None:
    res = _cli(str(logs["real"]))
    assert res.returncode == 0, res.stderr
    assert (logs["real"].with_name("real.review") / "report.html").exists()


def test_review_without_truth_uses_estimates(logs, tmp_path: Path) -> None:
    _, (s,), _ = review_logs([logs["real"]], str(tmp_path))
    assert not s["has_truth"] and s["coverage_source"] == "estimate"
    assert s["coverage_final"] is not None
    assert all(p["drift_final_m"] is None for p in s["per_drone"])
    assert "no (real flight)" in (tmp_path / "report.html").read_text()


def test_several_logs_give_a_comparison(logs, tmp_path: Path) -> None:
    res = _cli(str(logs["fp"]), str(logs["std"]), "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    doc = json.loads((tmp_path / "summary.json").read_text())
    assert [f["flight"] for f in doc["flights"]] == ["forest-fp", "forest-std"]
    assert doc["comparison"]["fp"] == [True, False]
    html = (tmp_path / "report.html").read_text()
    assert "<h1>Comparison</h1>" in html and "forest-std (std.mcap)" in html


@pytest.mark.parametrize("fraction", [0.5, 0.93])
def test_truncated_copy_is_reviewed_and_flagged(logs, tmp_path: Path, fraction: float) -> None:
    data = logs["fp"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    res = _cli(str(cut), "--out", str(tmp_path / "r"))
    assert res.returncode == 0, res.stderr
    assert "log truncated" in res.stdout
    s = json.loads((tmp_path / "r" / "summary.json").read_text())["flights"][0]
    assert s["truncated"] and s["problem"]
    assert 0 < s["duration_s"] < 40 and s["messages"] > 0
    assert "Log truncated" in (tmp_path / "r" / "report.html").read_text()


def _chunk_data_offsets(path: Path) -> list[tuple[int, int]]:
    """(offset, length) of the compressed data of every chunk, from the chunk index."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return [(c.chunk_start_offset + c.chunk_length - c.compressed_size, c.compressed_size)
            for c in summary.chunk_indexes]


def test_damaged_chunk_is_skipped_and_the_rest_reviewed(logs, tmp_path: Path) -> None:
    data = bytearray(logs["fp"].read_bytes())
    chunks = _chunk_data_offsets(logs["fp"])
    off, size = chunks[len(chunks) // 2]
    data[off + size // 2: off + size // 2 + 64] = bytes(64)   # damage one chunk's payload
    bad = tmp_path / "damaged.mcap"
    bad.write_bytes(bytes(data))
    _, (whole,), _ = review_logs([logs["fp"]], str(tmp_path / "whole"))
    _, (s,), _ = review_logs([bad], str(tmp_path))
    assert s["damaged_chunks"] == 1 and not s["truncated"] and "damaged" in s["problem"]
    assert s["duration_s"] == whole["duration_s"]                 # read past the damage
    assert 0.8 * whole["messages"] < s["messages"] < whole["messages"]
    assert "Log damaged" in (tmp_path / "report.html").read_text()


@pytest.mark.parametrize("content", [b"hello, not a log\n", b"", b"\x89MCAP"])
def test_non_mcap_file_exits_2_with_one_line(tmp_path: Path, content: bytes) -> None:
    f = tmp_path / "notes.txt"
    f.write_bytes(content)
    res = _cli(str(f))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "notes.txt" in lines[0] and "not an MCAP file" in lines[0]
    assert "Traceback" not in res.stderr


def test_missing_file_is_bad_input(tmp_path: Path) -> None:
    with pytest.raises(BadInput, match="no such file"):
        review_logs([tmp_path / "nope.mcap"], str(tmp_path))
    res = _cli(str(tmp_path / "nope.mcap"))
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1


def test_malformed_and_nan_messages_do_not_break_review(tmp_path: Path) -> None:
    path = tmp_path / "odd.mcap"
    with LogWriter(path) as log:
        for k in range(40):
            t = k * 100_000_000
            x = float("nan") if k == 7 else k * 0.1
            log.pose("/uav0/pose", t, (x, 0.0, 1.0))
            log.write("/uav0/state", "fp_flight.VehicleState", {
                "position": [x, 0, 1], "velocity": [1, float("inf"), 0], "yaw": 0,
                "mode": "OFFBOARD", "armed": True, "landed": False, "in_control": True}, t)
        log.write("/uav0/state", "fp_flight.VehicleState", {"position": "garbage"}, 10**9)
        log.write("/uav0/fp", "fp_flight.FpStep", {"n_viewpoints": "x", "latency_ms": None,
                                                   "n_components": 2}, 10**9)
        log.write("/uav0/fp/responsibility", "fp_flight.FpResponsibility",
                  {"positions": [[1, 2]], "responsibilities": "no"}, 10**9)
        log.point_cloud("/uav0/map", 10**9, "world", np.array([[1, 2, 3]]))
    res = _cli(str(path), "--out", str(tmp_path / "r"))
    assert res.returncode == 0, res.stderr

    def no_nan(c: str) -> None:
        raise AssertionError(f"summary.json has {c}")

    text = (tmp_path / "r" / "summary.json").read_text()
    s = json.loads(text, parse_constant=no_nan)["flights"][0]
    assert s["unparsed_messages"] >= 1
    assert s["per_drone"][0]["path_length_m"] == pytest.approx(3.9, abs=0.3)


def test_limits_and_name_come_from_metadata_mission_json(tmp_path: Path) -> None:
    from fp_flight.mission import mission_from_dict

    mission = mission_from_dict({"name": "hall-run", "limits": {"v_max": 0.7},
                                 "team": {"count": 3}}, "test")
    path = tmp_path / "lead.mcap"
    with LogWriter(path, metadata={"mission": json.dumps(mission.to_toml_dict()),
                                   "seed": "4"}) as log:
        for k in range(30):
            log.pose("/uav0/pose", k * 100_000_000, (k * 0.05, 0, 1))
    _, (s,), _ = review_logs([path], str(tmp_path))
    assert s["flight"] == "hall-run" and s["drones"] == 3 and s["seed"] == "4"
    assert s["limits"]["v_max"] == 0.7 and s["limits"]["source"] == "metadata mission"


@pytest.mark.parametrize("content", [b"hello, not a log\n",
                                     b"\x89MCAP0\r\n" + bytes(range(256)) * 3])
def test_good_log_is_reported_beside_a_bad_one(logs, tmp_path: Path, content: bytes) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(content)
    res = _cli(str(logs["fp"]), str(bad), "--out", str(tmp_path / "r"))
    assert res.returncode == 2                                   # one input was bad
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad.mcap" in lines[0] and "Traceback" not in res.stderr
    assert "forest-fp" in res.stdout
    html = (tmp_path / "r" / "report.html").read_text()
    assert "Flight review: forest-fp" in html
    assert "Not reviewed" in html and "bad.mcap" in html
    doc = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert [f["flight"] for f in doc["flights"]] == ["forest-fp"]
    assert [u["log"] for u in doc["unreadable"]] == [str(bad)]
    assert "comparison" not in doc


def test_only_bad_logs_exit_2_with_one_line_each(tmp_path: Path) -> None:
    bad = [tmp_path / "a.mcap", tmp_path / "b.mcap"]
    for p in bad:
        p.write_bytes(b"not a log")
    res = _cli(*map(str, bad), "--out", str(tmp_path / "r"))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 2 and "a.mcap" in lines[0] and "b.mcap" in lines[1]
    assert not (tmp_path / "r" / "report.html").exists()


def test_one_drone_review_says_separation_does_not_apply(tmp_path: Path) -> None:
    log = tmp_path / "solo.mcap"
    write_synthetic_log(log, SyntheticFlight(drones=1, duration_s=10, scan_points=100,
                                             name="solo"))
    res = _cli(str(log), "--out", str(tmp_path / "r"))
    assert res.returncode == 0, res.stderr
    html = (tmp_path / "r" / "report.html").read_text()
    for text in (res.stdout, html):
        assert "n/a (fewer than two drones)" in text and "None" not in text
