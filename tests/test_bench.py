"""``fp-emulator bench table1``: grid expansion, real lockstep runs in a process pool, CSV
and markdown output, FP improvement arithmetic, failures recorded, resume, bad arguments."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pytest

from emulator.cli import main
from emulator.harness.bench_grid import Cell, expand_grid, fig6_cells, mission_toml, table1_cells
from emulator.harness.bench_tables import cell_stats, improvement_pct, markdown_table, read_csv
from fp_flight.mission import load_mission

TINY = ["--set", "world.size=[12,12]", "sensor.points=3000", "--time-limit", "40"]
REPO = Path(__file__).resolve().parent.parent


def test_grid_expansion_counts_and_names() -> None:
    cells = expand_grid(["sparse", "dense"], [1, 3, 4, 6], ["fame", "froshe"])
    assert len(cells) == 2 * 4 * 2 * 2
    assert len({c.name for c in cells}) == len(cells)
    assert cells[0].name == "sparse_n1_fame_std" and cells[1].name == "sparse_n1_fame_fp"
    assert len(expand_grid(["mid"], [3], ["fame"], fp="on")) == 1
    assert expand_grid(["mid"], [3], ["fame"], fp="off")[0].fp is False
    assert len(table1_cells()) == 4 * 6 * 2 * 2
    assert len(fig6_cells()) == 5 * 2 * 2 * 3
    assert Cell("dense", 4, "froshe", False, 20.0).name == "dense_n4_froshe_std_r20"


def test_committed_mission_files_match_the_generator(tmp_path: Path) -> None:
    for sub, cells in (("table1", table1_cells()), ("fig6", fig6_cells())):
        files = sorted((REPO / "missions" / sub).glob("*.toml"))
        assert {f.stem for f in files} == {c.name for c in cells}
        for c in cells:
            path = REPO / "missions" / sub / f"{c.name}.toml"
            assert path.read_text() == mission_toml(c)
    m = load_mission(REPO / "missions" / "fig6" / "dense_n6_fame_fp_r30.toml")
    assert (m.world.density, m.team.count, m.planner.kind, m.planner.fp, m.radio.range) == (
        "dense", 6, "fame", True, 30.0)
    assert m.world.size == (50.0, 50.0) and m.success.coverage == 0.95


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_grid_runs_writes_csv_and_markdown_and_resumes(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "b"
    args = ["bench", "table1", "--densities", "sparse", "--teams", "1", "--planners",
            "greedy", "--seeds", "1", "--jobs", "2", "--out", str(out), "--quiet", *TINY]
    assert main(args) == 0
    rows = _rows(out / "table1.csv")
    assert [r["cell"] for r in rows] == ["sparse_n1_greedy_std", "sparse_n1_greedy_fp"]
    for r in rows:
        assert r["success"] == "True" and float(r["time_to_95"]) <= 40
        assert float(r["coverage"]) >= 0.95 and float(r["path_sum_m"]) > 0
        assert r["collisions"] == "0"
        summary = out / "runs" / r["cell"] / "seed0" / f"{r['cell']}.summary.json"
        assert json.loads(summary.read_text())["success"] is True
        assert (summary.parent / f"{r['cell']}.mcap").stat().st_size > 0
    assert rows[1]["fp_latency_ms_median"] != ""
    md = (out / "table1.md").read_text()
    lines = [ln for ln in md.splitlines() if ln.startswith("|")]
    assert lines[0] == "| n_r | planner | sparse Standard | sparse +FP |"
    cells = [c.strip() for c in lines[2].strip("|").split("|")]
    assert cells[:2] == ["1", "greedy"]
    assert re.fullmatch(r"(\*\*)?[\d.]+(\*\*)? ± [\d.]+", cells[2])
    assert re.fullmatch(r"(\*\*)?[\d.]+(\*\*)? ± [\d.]+ \([+-][\d.]+ %\)", cells[3])
    assert "mean FP improvement, greedy:" in md
    # Resume: the summaries exist, so nothing runs again (the summary stays untouched).
    summary = out / "runs" / "sparse_n1_greedy_fp" / "seed0" / "sparse_n1_greedy_fp.summary.json"
    stamp = summary.stat().st_mtime_ns
    capsys.readouterr()
    assert main(args) == 0
    assert summary.stat().st_mtime_ns == stamp
    assert _rows(out / "table1.csv") == rows


def test_failing_run_is_recorded_not_fatal(tmp_path: Path) -> None:
    out = tmp_path / "f"
    # 100 % coverage in 3 s cannot be reached: both runs fail their criterion.
    code = main(["bench", "table1", "--densities", "sparse", "--teams", "1", "--planners",
                 "greedy", "--seeds", "1", "--jobs", "2", "--out", str(out), "--quiet",
                 "--set", "world.size=[12,12]", "sensor.points=3000", "success.coverage=1.0",
                 "--time-limit", "3"])
    assert code == 1
    rows = _rows(out / "table1.csv")
    assert len(rows) == 2
    assert all(r["success"] == "False" and r["reason"] == "time limit" for r in rows)
    assert all(r["time_to_95"] == "" for r in rows)
    md = (out / "table1.md").read_text()
    assert md.count("[1 failed]") == 2 and "greedy: n/a" in md


def test_crashing_run_becomes_a_failed_row(tmp_path: Path) -> None:
    from emulator.harness.bench import RunJob, run_job

    # A mesh world whose file does not exist: the harness raises, the row records it.
    job = RunJob(Cell("sparse", 1, "greedy", True), 0,
                 ("world.kind=mesh", f"world.mesh={tmp_path / 'none.ply'}",
                  "world.bounds_min=[0,0,0]", "world.bounds_max=[5,5,2]"),
                 str(tmp_path / "run"))
    row = run_job(job)
    assert row.success is False and row.reason.startswith("error: ")
    assert not job.summary_path.exists()


def _hand_rows() -> list[dict[str, str]]:
    base = {"density": "sparse", "radio_range": "unlimited", "team": "3", "reason": ""}

    def row(planner: str, fp: bool, t: float | None) -> dict[str, str]:
        return {**base, "planner": planner, "fp": str(fp), "success": str(t is not None),
                "time_to_95": "" if t is None else str(t)}

    return [row("fame", False, 100.0), row("fame", False, 120.0), row("fame", False, None),
            row("fame", True, 80.0), row("fame", True, 90.0),
            row("froshe", False, 60.0), row("froshe", False, 64.0),
            row("froshe", True, 57.0), row("froshe", True, 57.0)]


def test_improvement_and_table_from_a_hand_made_csv(tmp_path: Path) -> None:
    rows = _hand_rows()
    path = tmp_path / "t.csv"
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    rows = read_csv(path)
    s = cell_stats([r for r in rows if r["planner"] == "fame" and r["fp"] == "False"])
    assert (s.mean, s.ok, s.failed) == (110.0, 2, 1)
    assert s.std == pytest.approx(14.1421356, rel=1e-6)
    assert improvement_pct(110.0, 85.0) == pytest.approx(22.7272727, rel=1e-6)
    assert improvement_pct(100.0, 110.0) == pytest.approx(-10.0)
    assert improvement_pct(None, 3.0) is None
    md = markdown_table(rows)
    assert "| 3 | fame | 110.0 ± 14.1 [1 failed] | 85.0 ± 7.1 (+22.7 %) |" in md
    # froshe +FP is the lowest mean (bold) and the lowest std (underlined) for n_r = 3.
    assert "| 3 | froshe | 62.0 ± 2.8 | **57.0** ± <u>0.0</u> (+8.1 %) |" in md
    assert "mean FP improvement, fame: +22.7 % over 1 cells" in md
    assert "mean FP improvement, froshe: +8.1 % over 1 cells" in md
    assert "lower std with FP, fame: 1 of 1 cells" in md  # 7.1 < 14.1
    assert "lower std with FP, froshe: 1 of 1 cells" in md  # 0.0 < 2.8
    assert "runs with a collision: 0 of 9" in md
    assert "| 3 | fame | — / — | — / — |" in md  # the hand rows have no overlaps or paths


@pytest.mark.parametrize("extra, message", [
    (["--densities", "jungle"], "--densities 'jungle'"),
    (["--teams", "0"], "--teams"),
    (["--seeds", "0"], "--seeds"),
    (["--jobs", "0"], "--jobs"),
    (["--time-limit", "-1"], "--time-limit"),
    (["--set", "team.count=zero"], "team.count"),
    (["--set", "nonsense"], "expected key=value"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture,
                                            extra: list[str], message: str) -> None:
    code = main(["bench", "table1", "--out", str(tmp_path / "x"), "--quiet", *extra])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and message in err
    assert not (tmp_path / "x").exists()


def test_jobs_go_seed_by_seed_and_rows_are_reported_as_they_finish(tmp_path: Path) -> None:
    from emulator.harness.bench import make_jobs, run_grid

    cells = expand_grid(["sparse"], [1], ["greedy"], "both")
    jobs = make_jobs(cells, 2, tmp_path, ["world.size=[12,12]", "sensor.points=3000",
                                          "success.time_limit=2"])
    assert [(j.cell.fp, j.seed) for j in jobs] == [(False, 0), (True, 0), (False, 1), (True, 1)]
    seen: list[int] = []
    rows = run_grid(jobs[:2], 2, progress=False, on_row=lambda done: seen.append(len(done)))
    assert seen == [1, 2] and [r.fp for r in rows] == [False, True]


def test_grid_runs_on_a_dask_cluster(tmp_path: Path) -> None:
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        out = tmp_path / "d"
        code = main(["bench", "table1", "--densities", "sparse", "--teams", "1", "--planners",
                     "greedy", "--seeds", "1", "--out", str(out), "--quiet",
                     "--scheduler", cluster.scheduler_address, *TINY])
    rows = _rows(out / "table1.csv")
    assert code == 0 and len(rows) == 2 and all(r["success"] == "True" for r in rows)
    assert all((out / "runs" / r["cell"] / "seed0" / f"{r['cell']}.mcap").exists() for r in rows)


def test_unreachable_scheduler_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    code = main(["bench", "table1", "--densities", "sparse", "--teams", "1", "--planners",
                 "greedy", "--seeds", "1", "--out", str(tmp_path / "u"), "--quiet",
                 "--scheduler", "tcp://127.0.0.1:9", *TINY])
    assert code == 2 and "cannot reach a Dask scheduler" in capsys.readouterr().err
