"""``fp-flight review LOG.mcap [LOG2.mcap ...] [--out DIR]``.

Writes ``DIR/summary.json`` (one entry per flight, plus a comparison with several logs)
and a self-contained ``DIR/report.html``, and prints a short summary. Without ``--out``,
DIR is ``<log folder>/<log name>.review`` (first readable log). A truncated log is
reviewed up to its last complete chunk and flagged. A log that cannot be reviewed (not
MCAP, missing, or truncated garbage without one readable message) is a bad input: the
others are still reviewed, the bad one is named in the report (``summary.json``:
``unreadable``) and on stderr (one line each), and the CLI exits 2 ("bad input") after
writing the report; with no readable log at all it writes nothing.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from fp_flight.errors import BadInput
from fp_flight.logging.encode import to_json
from fp_flight.logging.reader import check_mcap
from fp_flight.review.load import Flight, load_flight
from fp_flight.review.metrics import summarise
from fp_flight.review.report import COMPARE_KEYS, render_html, text_summary

Unreadable = tuple[Path, str]
"""A log that could not be reviewed and why (one line naming it)."""


def out_dir(logs: list[Path], out: str | None) -> Path:
    """Where the report goes (created)."""
    d = Path(out) if out else logs[0].with_name(logs[0].stem + ".review")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise BadInput(f"--out {d}: cannot create folder: {err.strerror or err}") from None
    return d


def read_logs(logs: list[str | Path]) -> tuple[list[Flight], list[Unreadable]]:
    """The flights of the logs that can be reviewed, and the ones that cannot."""
    flights: list[Flight] = []
    bad: list[Unreadable] = []
    for p in logs:
        try:
            f = load_flight(check_mcap(p))
        except BadInput as err:
            bad.append((Path(p), str(err)))
            continue
        if not f.topic_counts and (f.truncated or f.damaged_chunks):
            bad.append((Path(p), f"{p}: no readable message ({f.problem})"))
            continue
        flights.append(f)
    return flights, bad


def review_logs(logs: list[str | Path], out: str | None = None
                ) -> tuple[Path, list[dict], list[Unreadable]]:
    """Review ``logs``; returns (output folder, per-flight summaries of the readable logs,
    the unreadable ones). ``BadInput`` if none can be read (nothing is written)."""
    flights, bad = read_logs(logs)
    if not flights:
        raise BadInput("; ".join(msg for _p, msg in bad))
    d, summaries = write_review(flights, bad, out)
    return d, summaries, bad


def write_review(flights: list[Flight], bad: list[Unreadable], out: str | None
                 ) -> tuple[Path, list[dict]]:
    """Write ``summary.json`` and ``report.html`` of ``flights`` (at least one), naming
    the ``bad`` logs; returns (output folder, per-flight summaries)."""
    summaries = [summarise(f) for f in flights]
    d = out_dir([f.path for f in flights], out)
    doc: dict[str, object] = {"flights": summaries}
    if len(summaries) > 1:
        doc["comparison"] = {key: [s.get(key) for s in summaries] for key, _ in COMPARE_KEYS}
    if bad:
        doc["unreadable"] = [{"log": str(p), "problem": msg} for p, msg in bad]
    try:
        clean = json.loads(to_json(doc)[0])          # NaN/inf -> null: always valid JSON
        (d / "summary.json").write_text(json.dumps(clean, indent=2) + "\n", encoding="utf-8")
        (d / "report.html").write_text(render_html(flights, summaries, bad), encoding="utf-8")
    except OSError as err:
        raise BadInput(f"--out {d}: cannot write the report: {err.strerror or err}") from None
    return d, summaries


def review(args: argparse.Namespace) -> int:
    """Entry point of ``fp-flight review``: 0 on success, 2 if a log could not be read
    (one line each on stderr, the others still reported). BadInput (``--out``) propagates."""
    flights, bad = read_logs(list(args.logs))
    for _p, msg in bad:
        print(f"fp-flight review: {msg}", file=sys.stderr)
    if not flights:
        return 2
    d, summaries = write_review(flights, bad, args.out)
    for s in summaries:
        print(text_summary(s))
    print(f"report: {d / 'report.html'}  summary: {d / 'summary.json'}")
    return 2 if bad else 0
