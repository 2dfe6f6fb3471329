"""``fp-emulator bench ablation``: the missions it builds, K from the DP-GMM run's log,
resume from the CSV, the table, and FP steps read back from a real MCAP log (no mission
is flown here: a run takes minutes; the runner is replaced by one that writes rows)."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from emulator.cli import main
from emulator.harness.bench_ablation import (
    AblationJob,
    _spawned,
    append_row,
    fp_steps,
    markdown_table,
    read_rows,
    run_batch,
)
from fp_flight.logging import messages, topics
from fp_flight.logging.writer import LogWriter


def test_missions_keep_the_forest_and_fix_k() -> None:
    dp = AblationJob("dense", 3, "dpgmm", None, "lidar", "/tmp/x").mission()
    km = AblationJob("dense", 3, "kmeans", 7, "lidar", "/tmp/x").mission()
    for m in (dp, km):
        assert m.team.count == 2 and m.planner.kind == "fame" and m.planner.fp
        assert m.world.seed + m.seed == 1000 and m.world.density == "dense"
        assert m.sensor.model == "lidar" and m.sensor.fov_h == 360 and m.sensor.range == 10
    assert (dp.planner.clustering, dp.planner.max_components) == ("dpgmm", None)
    assert (km.planner.clustering, km.planner.max_components) == ("kmeans", 7)
    depth = AblationJob("sparse", 0, "dpgmm", None, "depth", "/tmp/x").mission()
    assert depth.sensor.model == "depth"
    hall = AblationJob("hall", 2, "kmeans", 4, "lidar", "/tmp/x").mission()
    assert hall.name == "hall_pair" and hall.seed == 2 and hall.map.axis_range is not None
    assert hall.planner.max_components == 4
    with pytest.raises(ValueError, match="needs K"):
        AblationJob("hall", 0, "kmeans", None, "lidar", "/tmp/x").overrides()


def _fake(ran: list[AblationJob], fail: set[tuple[str, str]] = frozenset()):  # type: ignore[assignment]
    def runner(job: AblationJob) -> dict:
        ran.append(job)
        if (job.env, job.clustering) in fail:
            return {"env": job.env, "seed": job.seed, "clustering": job.clustering,
                    "k": job.k, "sensor": job.sensor, "success": False,
                    "reason": "error: RuntimeError: boom"}
        t95 = 100.0 if job.clustering == "dpgmm" else 130.0
        return {"env": job.env, "seed": job.seed, "clustering": job.clustering,
                "k": job.k if job.k else 5, "sensor": "lidar", "success": True,
                "reason": "coverage reached", "time_to_95": t95, "collisions": 0,
                "fp_latency_ms_p95": 9.0, "components_max": 5 + job.seed,
                "components_median": 3}
    return runner


def test_kmeans_takes_k_from_the_dpgmm_row_and_the_batch_resumes(tmp_path: Path) -> None:
    csv_path, ran = tmp_path / "a.csv", []
    quiet = tmp_path / "quiet"  # absent
    n = run_batch(["hall", "sparse"], [0, 1], "lidar", tmp_path, csv_path, _fake(ran),
                  log=lambda _s: None, quiet=quiet)
    assert n == 8
    assert [(j.env, j.seed, j.clustering) for j in ran[:4]] == [
        ("hall", 0, "dpgmm"), ("hall", 0, "kmeans"), ("sparse", 0, "dpgmm"),
        ("sparse", 0, "kmeans")]
    assert [j.k for j in ran if j.clustering == "kmeans"] == [5, 5, 6, 6]
    assert run_batch(["hall", "sparse"], [0, 1], "lidar", tmp_path, csv_path, _fake(ran),
                     log=lambda _s: None, quiet=quiet) == 0
    table = markdown_table(read_rows(csv_path))
    assert "| hall | 2 / 2 | 100.0 +- 0.0 (2) | 130.0 +- 0.0 (2) | 5, 6 | +23.1 % (2)" in table
    assert "| sparse (lidar) |" in table and "| 0/0 / 0/0 |" in table


def test_error_rows_are_retried_and_kmeans_waits_for_a_count(tmp_path: Path) -> None:
    csv_path, ran = tmp_path / "a.csv", []
    msgs: list[str] = []
    run_batch(["hall"], [0], "lidar", tmp_path, csv_path, _fake(ran, {("hall", "dpgmm")}),
              log=msgs.append, quiet=tmp_path / "q")
    assert [j.clustering for j in ran] == ["dpgmm"]
    assert any("K-means skipped" in m for m in msgs)
    run_batch(["hall"], [0], "lidar", tmp_path, csv_path, _fake(ran), log=msgs.append,
              quiet=tmp_path / "q")
    assert [j.clustering for j in ran] == ["dpgmm", "dpgmm", "kmeans"]
    assert len(read_rows(csv_path)) == 3  # the error row stays, as history


def test_fp_steps_pairs_each_step_with_the_team_coverage(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with LogWriter(path) as log:
        for k in range(10):
            t = k * 1_000_000_000
            log.message(topics.TRUTH_COVERAGE, t, {"team": k / 10, "per_drone": [k / 20] * 2})
            for i in (0, 1):
                w = np.full(k % 3 + 1, 1.0 / (k % 3 + 1))
                log.message(topics.uav(i, "fp"), t + 500_000_000, messages.fp_step(
                    50 + k, np.zeros((len(w), 3)), w, 0, 2.0 + k + i, 0, 0.1))
    s = fp_steps(path)
    assert len(s["latency_ms"]) == 20 and set(s["drone"]) == {0, 1}
    assert s["n_components"].max() == 3 and s["n_viewpoints"][-1] == 59
    assert s["coverage"][0] == 0.0 and s["coverage"][-1] == pytest.approx(0.9)
    assert s["t"][-1] == pytest.approx(9.5)


def test_cli_table_and_bad_options(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    csv_path = tmp_path / "a.csv"
    append_row(csv_path, {"env": "mid", "seed": 0, "clustering": "dpgmm", "k": 4,
                          "sensor": "lidar", "success": True, "reason": "coverage reached",
                          "time_to_95": 300.0, "collisions": 1})
    assert main(["bench", "ablation", "--csv", str(csv_path), "--table"]) == 0
    assert "| mid (lidar) | 1 / 0 | 300.0 (1) | - (0) |" in capsys.readouterr().out
    assert main(["bench", "ablation", "--envs", "gym", "--csv", str(csv_path)]) == 2
    assert main(["bench", "ablation", "--jobs", "2", "--csv", str(csv_path)]) == 2
    assert main(["bench", "ablation", "--set", "planner.kappa_fp=2",
                 "--csv", str(csv_path)]) == 2


def test_spawned_run_returns_its_row_and_is_paused_while_quiet(tmp_path: Path) -> None:
    """A real spawned run (a mission that fails validation: seconds, not minutes) sends its
    row back; while the quiet file exists the process is stopped, then continued."""
    quiet = tmp_path / "quiet"
    quiet.touch()
    msgs: list[str] = []
    threading.Timer(3.0, quiet.unlink).start()
    row = _spawned(AblationJob("gym", 0, "dpgmm", None, "lidar", str(tmp_path)), quiet,
                   msgs.append, poll_s=0.2)
    assert row["reason"].startswith("error: MissionError") and row["success"] is False
    assert any("run paused" in m for m in msgs) and any("run continued" in m for m in msgs)
