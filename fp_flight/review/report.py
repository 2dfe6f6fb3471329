"""The review's outputs: a self-contained HTML report (PNG plots base64-embedded, no
external resources), the text summary printed by the CLI, and the comparison table."""

from __future__ import annotations

import base64
import html
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from fp_flight.review import metrics, plots
from fp_flight.review.load import Flight

COMPARE_KEYS = (
    ("duration_s", "duration (s)"), ("drones", "drones"), ("planner", "planner"),
    ("fp", "FP"), ("coverage_final", "final coverage"), ("coverage_source", "coverage from"),
    ("time_to_target_s", "time to target (s)"), ("overlaps", "overlaps"),
    ("path_length_total_m", "total path (m)"), ("min_separation_m", "min separation (m)"),
    ("truncated", "truncated"),
)

_CSS = """body{font-family:sans-serif;margin:1.5em;max-width:1200px;color:#222}
table{border-collapse:collapse;margin:.5em 0 1.2em}td,th{border:1px solid #ccc;
padding:3px 8px;font-size:13px;text-align:left}th{background:#f2f2f2}
.warn{background:#fff3cd;border:1px solid #e0c060;padding:8px 12px;margin:8px 0}
img{max-width:100%;display:block;margin:4px 0 16px}h2{border-bottom:1px solid #ddd}"""


def _e(x: Any) -> str:
    return html.escape("–" if x is None else str(x))


def _table(rows: list[list[Any]], header: list[str] | None = None) -> str:
    out = ["<table>"]
    if header:
        out.append("<tr>" + "".join(f"<th>{_e(h)}</th>" for h in header) + "</tr>")
    out += ["<tr>" + "".join(f"<td>{_e(c)}</td>" for c in r) + "</tr>" for r in rows]
    return "".join(out) + "</table>"


def _img(png: bytes | None, alt: str) -> str:
    if png is None:
        return f"<p><i>{_e(alt)}: nothing in the log to plot.</i></p>"
    return f'<img alt="{_e(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'


def flight_section(f: Flight, s: dict[str, Any]) -> str:
    """The HTML section of one flight: header table, per-drone table, plots."""
    meta = f.metadata.get("fp-flight", {})
    parts = [f"<h1>Flight review: {_e(f.name)}</h1>"]
    if f.truncated:
        parts.append(f'<div class="warn"><b>Log truncated</b>: {_e(f.problem)}; reviewed '
                     f"up to {s['duration_s']} s (the last complete chunk).</div>")
    elif f.damaged_chunks:
        parts.append(f'<div class="warn"><b>Log damaged</b>: {_e(f.problem)}; the rest was '
                     "reviewed.</div>")
    header = [
        ["flight", f.name], ["log file", f.path.name],
        ["start (UTC)", meta.get("start_time_utc")], ["duration (s)", s["duration_s"]],
        ["drones", s["drones"]], ["flavour", meta.get("flavor")], ["seed", meta.get("seed")],
        ["planner", f"{s['planner']} (FP {'on' if s['fp'] else 'off'})"],
        ["limits", f"v_max {f.limits.v_max} m/s, a_max {f.limits.a_max} m/s², "
                   f"separation {f.limits.min_separation} m ({f.limits.source})"],
        ["coverage", f"{s['coverage_final']} ({s['coverage_source']}); "
                     f"{f.limits.coverage_target:.0%} at {s['time_to_target_s']} s"],
        ["overlaps", s["overlaps"]],
        ["min separation (m)", (f"{s['min_separation_m']} at {s['min_separation_t_s']} s"
                                if s["min_separation_m"] is not None
                                else "n/a (fewer than two drones)")
         + (f"; below the {f.limits.min_separation} m limit for "
            f"{s['separation_below_limit_s']} s" if s["separation_below_limit_s"] else "")],
        ["ground truth", "yes" if s["has_truth"] else "no (real flight)"],
        ["messages", f"{s['messages']} ({s['unparsed_messages']} unparsed; writer dropped "
                     f"{s['writer_dropped']}, sanitised {s['writer_sanitised']})"],
        ["versions", ", ".join(f"{k[8:]} {v}" for k, v in sorted(meta.items())
                               if k.startswith("version."))],
    ]
    parts.append(_table(header))
    cols = ["drone", "path_length_m", "overlaps", "max_speed", "max_commanded_speed",
            "max_acceleration", "speed_over_limit_fraction", "coverage_estimate_final",
            "fp_latency_ms_median", "fp_latency_ms_p95", "drift_final_m", "drift_per_100m",
            "scans_logged"]
    parts.append("<h2>Drones</h2>")
    parts.append(_table([[p[c] for c in cols] for p in s["per_drone"]], cols))
    ov = metrics.overlaps(f)
    figures: list[tuple[str, Callable[[], bytes | None]]] = [
        ("Coverage", lambda: plots.coverage(f)),
        ("Trajectories", lambda: plots.trajectories(f, ov)),
        ("Speed and acceleration vs limits", lambda: plots.speed_accel(f)),
        ("Separation", lambda: plots.separation(f)),
        ("FP latency vs coverage", lambda: plots.fp_latency(f)),
        ("DP-GMM components", lambda: plots.components(f)),
        ("Soft clustering", lambda: plots.soft_clustering(f)),
        ("Comms", lambda: plots.comms(f)),
        ("Odometry drift", lambda: plots.drift(f)),
    ]
    for title, make in figures:
        parts.append(f"<h2>{_e(title)}</h2>{_img(make(), title)}")
    parts += _links(s["per_drone"])
    mav = [[f"uav{p['drone']}", ", ".join(f"{k}: {v}" for k, v in p["mavlink"].items())]
           for p in s["per_drone"] if p["mavlink"]]
    if mav:
        parts.append("<h2>MAVLink (most frequent)</h2>" + _table(mav, ["drone", "messages"]))
    parts.append("<h2>Topics</h2>" + _table([[t, n] for t, n in s["topics"].items()],
                                            ["topic", "messages"]))
    errors = [(t, n, m) for t, lvl, n, m in f.log_lines if lvl >= 3][:50]
    if errors:
        parts.append("<h2>Warnings and errors</h2>")
        parts.append(_table([[f"{t:.1f}", n, m] for t, n, m in errors], ["t (s)", "name",
                                                                          "message"]))
    return "\n".join(parts)


_LINK_COLS = ("bytes_tx", "bytes_rx", "packets_tx", "packets_rx", "dropped")


def _links(per_drone: list[dict[str, Any]]) -> list[str]:
    """The per-link totals table and the drops-by-reason table (one row per drone, link
    and reason; "none" when nothing was dropped)."""
    links = [[f"uav{p['drone']}", peer, *(c[k] for k in _LINK_COLS)] for p in per_drone
             for peer, c in p["comms"].items()]
    if not links:
        return []
    drops = [[f"uav{p['drone']}", peer, reason, n] for p in per_drone
             for peer, c in p["comms"].items() for reason, n in c["drop_reasons"].items()]
    return ["<h2>Links (totals)</h2>",
            _table(links, ["drone", "peer", "bytes tx", "bytes rx", "packets tx",
                           "packets rx", "dropped"]),
            "<h2>Drops by reason</h2>",
            _table(drops, ["drone", "link", "reason", "count"]) if drops
            else "<p>No datagram was dropped on any link.</p>"]


def comparison_rows(summaries: list[dict[str, Any]]) -> list[list[Any]]:
    """One row per metric, one column per flight."""
    return [[label, *(s.get(key) for s in summaries)] for key, label in COMPARE_KEYS]


def render_html(flights: list[Flight], summaries: list[dict[str, Any]],
                unreadable: Sequence[tuple[Path, str]] = ()) -> str:
    """The whole report: the logs that could not be read (path, why), a comparison table
    when there are several flights, then each flight's section."""
    names = ", ".join(f.name for f in flights)
    body = []
    if unreadable:
        body.append('<div class="warn"><b>Not reviewed</b> (unreadable logs):'
                    + _table([[p.name, msg] for p, msg in unreadable], ["log", "problem"])
                    + "</div>")
    if len(flights) > 1:
        body.append("<h1>Comparison</h1>")
        body.append(_table(comparison_rows(summaries),
                           ["metric", *(f"{f.name} ({f.path.name})" for f in flights)]))
    body += [flight_section(f, s) for f, s in zip(flights, summaries, strict=True)]
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>fp-flight review: "
            f"{_e(names)}</title><style>{_CSS}</style></head><body>"
            + "\n".join(body) + "</body></html>\n")


def text_summary(s: dict[str, Any]) -> str:
    """A few lines for the terminal."""
    lines = [f"{s['flight']} ({s['log']}): {s['duration_s']} s, {s['drones']} drones"
             + ("  [log truncated: " + s["problem"] + "]" if s["truncated"] else "")
             + ("  [log damaged: " + s["problem"] + "]" if s["damaged_chunks"]
                and not s["truncated"] else "")]
    lines.append(f"  coverage {s['coverage_final']} ({s['coverage_source']}), "
                 f"target {s['coverage_target']} at {s['time_to_target_s']} s; "
                 f"overlaps {s['overlaps']}; path {s['path_length_total_m']} m; "
                 + (f"min separation {s['min_separation_m']} m" if s["min_separation_m"]
                    is not None else "min separation n/a (fewer than two drones)"))
    for p in s["per_drone"]:
        drops = ", ".join(f"{peer} {k}={n}" for peer, c in p["comms"].items()
                          for k, n in c["drop_reasons"].items())
        lines.append(f"  uav{p['drone']}: path {p['path_length_m']} m, max speed "
                     f"{p['max_speed']} m/s, FP latency median {p['fp_latency_ms_median']} ms"
                     + (f", drift {p['drift_final_m']} m" if p["drift_final_m"] is not None
                        else "") + (f"; link drops: {drops}" if drops else ""))
    return "\n".join(lines)
