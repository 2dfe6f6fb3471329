"""Replaying /uav{i}/scan foxglove.PointCloud messages from MCAP logs."""

from __future__ import annotations

import base64
import json
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer

from fp_flight.errors import BadInput
from fp_flight.perception.scan_source import McapScanSource, open_scan_source


class _Clock:
    def __init__(self) -> None:
        self.t = 0

    def now_ns(self) -> int:
        return self.t


def _cloud(stamp_ns: int, drone: int, pts: np.ndarray, times: np.ndarray) -> bytes:
    packed = np.column_stack([pts, times]).astype("<f4").tobytes()
    msg = {
        "timestamp": {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000},
        "frame_id": f"uav{drone}/lidar",
        "pose": {"position": {"x": 0, "y": 0, "z": 0},
                 "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}},
        "point_stride": 16,
        "fields": [{"name": n, "offset": 4 * k, "type": 7} for k, n in enumerate("xyzt")],
        "data": base64.b64encode(packed).decode(),
    }
    return json.dumps(msg).encode()


def _write_log(path: Path, scans: int = 5, chunk_size: int = 1 << 20) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    sent = []
    with path.open("wb") as f:
        w = Writer(f, chunk_size=chunk_size)
        w.start()
        schema = w.register_schema("foxglove.PointCloud", "jsonschema", b"{}")
        ch = {i: w.register_channel(f"/uav{i}/scan", "json", schema) for i in (0, 1)}
        for k in range(scans):
            t = 100_000_000 * k
            pts = rng.uniform(-5, 5, (1000 + k, 3)).astype(np.float32)
            times = np.linspace(0, 0.099, len(pts), dtype=np.float32)
            w.add_message(ch[1], t, _cloud(t, 1, pts, times), t)
            w.add_message(ch[0], t, _cloud(t, 0, pts[:10], times[:10]), t)
            sent.append(pts)
            if k == 2:  # a corrupt message among good ones
                w.add_message(ch[1], t + 1, b'{"timestamp": {"sec": 0, "nsec": 0}, "data": "!!"}',
                              t + 1)
        w.finish()
    return sent


def test_replays_one_drones_scans_one_per_poll(tmp_path: Path) -> None:
    sent = _write_log(tmp_path / "run.mcap")
    src = McapScanSource(tmp_path / "run.mcap", drone=1)
    got = []
    while not src.exhausted:
        batch = src.poll()
        assert len(batch) <= 1
        got += batch
    src.close()
    assert len(got) == 5
    for k, (scan, pts) in enumerate(zip(got, sent, strict=True)):
        assert scan.stamp_ns == 100_000_000 * k and scan.sensor_id == 1
        np.testing.assert_array_equal(scan.points, pts)
        assert scan.times[-1] == pytest.approx(0.099)
    assert src.stats.scans == 5 and src.stats.corrupt == 1


def test_replay_is_paced_by_a_clock(tmp_path: Path) -> None:
    _write_log(tmp_path / "run.mcap")
    clock = _Clock()
    with open_scan_source(f"mcap://{tmp_path}/run.mcap?drone=1", clock=clock) as src:
        assert [s.stamp_ns for s in src.poll()] == [0]
        assert src.poll() == []
        clock.t = 250_000_000
        assert [s.stamp_ns for s in src.poll()] == [100_000_000, 200_000_000]
        clock.t = 10**12
        assert len(src.poll()) == 2


def test_truncated_log_replays_what_it_holds(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    sent = _write_log(path, scans=40, chunk_size=40_000)
    data = path.read_bytes()
    cut = tmp_path / "killed.mcap"
    cut.write_bytes(data[: len(data) // 2])
    src = McapScanSource(cut, drone=1)
    got = []
    while not src.exhausted:
        got += src.poll()
    assert 5 < len(got) < 40  # the chunks before the cut replay; nothing raises
    for scan, pts in zip(got, sent, strict=False):
        np.testing.assert_array_equal(scan.points, pts)
    assert src.stats.corrupt == 2  # the bad message and the truncated tail
    src.close()
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not an mcap file at all")
    src = McapScanSource(garbage, drone=0)
    assert src.poll() == [] and src.exhausted and src.stats.corrupt == 1


def test_reads_the_logging_rooms_writer(tmp_path: Path) -> None:
    """Compatibility with fp_flight.logging's LogWriter.point_cloud."""
    from fp_flight.logging.writer import LogWriter

    pts = np.random.default_rng(1).uniform(-3, 3, (500, 3)).astype(np.float32)
    times = np.linspace(0, 0.09, 500, dtype=np.float32)
    with LogWriter(tmp_path / "log.mcap") as log:
        log.point_cloud("/uav2/scan", 1_500_000_000, "uav2/lidar", pts, channels={"t": times})
    src = McapScanSource(tmp_path / "log.mcap", drone=2)
    (scan,) = src.poll()
    assert scan.stamp_ns == 1_500_000_000
    np.testing.assert_array_equal(scan.points, pts)
    np.testing.assert_array_equal(scan.times, times)


def test_missing_log_is_bad_input(tmp_path: Path) -> None:
    with pytest.raises(BadInput, match="missing.mcap"):
        McapScanSource(tmp_path / "missing.mcap")
