"""``fp-flight review LOG.mcap [LOG2.mcap ...] [--out DIR]``.

Writes ``DIR/summary.json`` (one entry per flight, plus a comparison with several logs)
and a self-contained ``DIR/report.html``, and prints a short summary. Without ``--out``,
DIR is ``<log folder>/<log name>.review`` (first log). A file that is not MCAP raises
``BadInput`` (the CLI prints one line and exits 2); a truncated log is reviewed up to its
last complete chunk and flagged.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from fp_flight.errors import BadInput
from fp_flight.logging.encode import to_json
from fp_flight.logging.reader import check_mcap
from fp_flight.review.load import load_flight
from fp_flight.review.metrics import summarise
from fp_flight.review.report import COMPARE_KEYS, render_html, text_summary


def out_dir(logs: list[Path], out: str | None) -> Path:
    """Where the report goes (created)."""
    d = Path(out) if out else logs[0].with_name(logs[0].stem + ".review")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise BadInput(f"--out {d}: cannot create folder: {err.strerror or err}") from None
    return d


def review_logs(logs: list[str | Path], out: str | None = None) -> tuple[Path, list[dict]]:
    """Review ``logs``; returns (output folder, per-flight summaries)."""
    paths = [check_mcap(p) for p in logs]
    flights = [load_flight(p) for p in paths]
    summaries = [summarise(f) for f in flights]
    d = out_dir(paths, out)
    doc: dict[str, object] = {"flights": summaries}
    if len(summaries) > 1:
        doc["comparison"] = {key: [s.get(key) for s in summaries] for key, _ in COMPARE_KEYS}
    try:
        clean = json.loads(to_json(doc)[0])          # NaN/inf -> null: always valid JSON
        (d / "summary.json").write_text(json.dumps(clean, indent=2) + "\n", encoding="utf-8")
        (d / "report.html").write_text(render_html(flights, summaries), encoding="utf-8")
    except OSError as err:
        raise BadInput(f"--out {d}: cannot write the report: {err.strerror or err}") from None
    return d, summaries


def review(args: argparse.Namespace) -> int:
    """Entry point of ``fp-flight review``: 0 on success (BadInput propagates)."""
    d, summaries = review_logs(list(args.logs), args.out)
    for s in summaries:
        print(text_summary(s))
    print(f"report: {d / 'report.html'}  summary: {d / 'summary.json'}")
    return 0
