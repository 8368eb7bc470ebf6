"""Write a review: the PNG panels, ``summary.json`` and one self-contained ``report.html``.

The HTML page embeds the PNGs as base64 data URIs and has no external resources, so it can be
mailed or archived with the flight.
"""

from __future__ import annotations

import base64
import html
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from companiond.tools.review import plots
from companiond.tools.review.reader import FlightLog
from companiond.tools.review.summary import format_summary, rounded

MAX_TABLE_ROWS = 20
PANELS = (
    ("state", "System state over time"),
    ("control", "Horizontal control: requested vs applied"),
    ("path", "Flight path from above"),
    ("side", "Side view: height against range to the pole"),
    ("range", "Range to the pole"),
    ("recording", "Detector re-run on the depth recording"),
)


@dataclass(frozen=True, slots=True)
class ReviewFiles:
    """Where a review was written."""

    out_dir: Path
    html: Path
    summary_json: Path
    pngs: dict[str, Path]


def write_review(
    flight: FlightLog, summary: dict[str, Any], out_dir: Path, recording: Any = None
) -> ReviewFiles:
    """Draw the panels and write the PNGs, ``summary.json`` and ``report.html`` into ``out_dir``.

    The side view is left out when the flight has no positions with heights or no pole.
    ``recording`` (a :class:`~companiond.tools.review.recording.RecordingView`) adds the panel of
    the detector re-run on the flight's depth recording."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    out_dir.mkdir(parents=True, exist_ok=True)
    r_z = summary["protection_radius_m"]
    pole = summary["pole"]
    r_v = summary["vehicle_radius_m"]
    contact = None
    if pole is not None and pole.get("radius_m") is not None and r_v is not None:
        contact = pole["radius_m"] + r_v
    figs = {
        "state": plots.plot_state(flight, r_z),
        "control": plots.plot_control(flight),
        "path": plots.plot_path(flight, r_z, pole, r_v),
        "range": plots.plot_range(flight, r_z, contact),
    }
    side = plots.plot_side(flight, r_z, pole, contact)
    if side is not None:
        figs["side"] = side
    if recording is not None:
        from companiond.tools.review.recording import plot_recording

        figs["recording"] = plot_recording(recording, flight)
    pngs: dict[str, Path] = {}
    for name, fig in figs.items():
        p = out_dir / f"{name}.png"
        plots.save_png(fig, p)
        pngs[name] = p
    sj = out_dir / "summary.json"
    sj.write_text(json.dumps(rounded(summary), indent=1) + "\n")
    page = out_dir / "report.html"
    page.write_text(render_html(summary, pngs), encoding="utf-8")
    return ReviewFiles(out_dir, page, sj, pngs)


def _esc(x: Any) -> str:
    return html.escape(str(x))


def _fmt(x: Any, unit: str = "", digits: int = 2) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float):
        return f"{x:.{digits}f}{unit}"
    return f"{x}{unit}"


def _rows(s: dict[str, Any]) -> list[tuple[str, str]]:
    rng, b, det, fs = s["range"], s["breaches"], s["detection"], s["failsafes"]
    rows = [
        ("Duration", _fmt(s["duration_s"], " s", 1) + f" ({s['ticks']} ticks)"),
        ("Clean shutdown", "yes" if s["clean_shutdown"] else "NO (no run_end)"),
        ("Law", _fmt(s["law"])),
        ("Protection radius r_z", _fmt(s["protection_radius_m"], " m")),
    ]
    rows += [(f"Time in {k}", _fmt(v, " s", 1)) for k, v in s["time_in_state_s"].items()]
    rows += [
        (f"Minimum range ({rng['source']})", _fmt(rng["min_range_m"], " m", 3)),
        ("Minimum clearance", _fmt(rng["min_clearance_m"], " m", 3)),
    ]
    if b is None:
        rows.append(("Breaches", "n/a (protection radius unknown)"))
    else:
        rows += [
            ("Breaches", str(b["count"])),
            ("Deepest breach", _fmt(b["deepest_m"], " m", 3)),
            ("Longest breach", _fmt(b["longest_s"], " s")),
        ]
    if rng["source"] != "log":
        pb = s["perceived"]["breaches"]
        rows.append(
            (
                "As the law saw it",
                f"min range {_fmt(s['perceived']['min_range_m'], ' m')}, "
                f"{'n/a' if pb is None else pb['count']} breach(es)",
            )
        )
    c = s["contacts"]
    rows.append(("Contacts (SITL)", "n/a" if c is None else str(c["count"])))
    rows += [
        ("Detection rate", "n/a" if det["rate"] is None else f"{100 * det['rate']:.1f} %"),
        ("Longest missed-detection gap", _fmt(det["longest_gap_s"], " s")),
    ]
    sim_rate = (s.get("sim_summary") or {}).get("detection_rate")
    if isinstance(sim_rate, float):
        rows.append(("Detection rate (SITL: pole within camera range)", f"{100 * sim_rate:.1f} %"))
    u = s.get("usability")
    if u is not None:
        rows += [
            (
                "Intent delivered (States 1-3)",
                "n/a" if u["intent_delivered"] is None else f"{100 * u['intent_delivered']:.1f} %",
            ),
            (
                "Stalled (stick deflected > 30 %)",
                f"{u['stalled_s']:.2f} s of {u['deflected_s']:.1f} s",
            ),
        ]
    rows += [
        ("Failsafe activations (in Inspect)", f"{fs['activations']} ({fs['in_inspect']})"),
        ("Contained errors", str(s["errors"])),
    ]
    for name, key in (
        ("Control loop", "control_loop"),
        ("Perception", "perception"),
        ("Frame to setpoint", "frame_to_setpoint"),
    ):
        pc = s["latency_ms"][key]
        rows.append(
            (
                f"{name} latency p50 / p90 / p99 / max",
                "n/a"
                if pc is None
                else " / ".join(f"{pc[k]:.2f}" for k in ("p50", "p90", "p99", "max")) + " ms",
            )
        )
    return rows


def render_html(s: dict[str, Any], pngs: dict[str, Path]) -> str:
    """The self-contained report page."""
    parts = [
        "<!doctype html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>companiond review: {_esc(s['log'])}</title>",
        "<style>body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1250px;"
        "color:#222}h1{font-size:1.4em}h2{font-size:1.1em;margin-top:1.6em}"
        "table{border-collapse:collapse;font-size:0.92em}td,th{padding:3px 10px;"
        "border-bottom:1px solid #ddd;text-align:left}td.n{text-align:right;"
        "font-variant-numeric:tabular-nums}.warn{background:#fff4e5;border-left:4px solid "
        "#f58518;padding:0.6em 1em}.grid{display:flex;gap:2em;align-items:flex-start;"
        "flex-wrap:wrap}img{max-width:100%;border:1px solid #eee}pre{background:#f6f6f6;"
        "padding:0.8em;overflow-x:auto;font-size:0.85em}</style></head><body>",
        f"<h1>companiond review: {_esc(s['log'])}</h1>",
        f"<p>{_esc(s['kind'])} run"
        + (f", scenario <b>{_esc(s['scenario'])}</b>" if s.get("scenario") else "")
        + (f", companiond {_esc(s['version'])}" if s.get("version") else "")
        + "</p>",
    ]
    if s["warnings"]:
        parts.append("<div class='warn'><b>Read with warnings</b><ul>")
        parts += [f"<li>{_esc(w)}</li>" for w in s["warnings"]]
        parts.append("</ul></div>")
    parts.append("<div class='grid'><div><h2>Summary</h2><table>")
    parts += [f"<tr><th>{_esc(k)}</th><td class='n'>{_esc(v)}</td></tr>" for k, v in _rows(s)]
    parts.append("</table></div><div>")
    b = s["breaches"]
    if b and b["intervals"]:
        shown = b["intervals"]
        note = ""
        if len(shown) > MAX_TABLE_ROWS:  # chattering at the boundary: keep the deepest
            deepest = sorted(shown, key=lambda i: -i["depth_m"])[:MAX_TABLE_ROWS]
            shown = sorted(deepest, key=lambda i: i["start_s"])
            note = (
                f"<p>The {MAX_TABLE_ROWS} deepest of {len(b['intervals'])} breaches; all are "
                "in summary.json.</p>"
            )
        parts.append(
            "<h2>Breaches</h2><table><tr><th>start [s]</th><th>end [s]</th>"
            "<th>duration [s]</th><th>depth [m]</th></tr>"
        )
        parts += [
            f"<tr><td class='n'>{i['start_s']:.2f}</td><td class='n'>{i['end_s']:.2f}</td>"
            f"<td class='n'>{i['end_s'] - i['start_s']:.2f}</td>"
            f"<td class='n'>{i['depth_m']:.3f}</td></tr>"
            for i in shown
        ]
        parts.append("</table>" + note)
    events = s["failsafes"]["events"]
    note = ""
    if len(events) > MAX_TABLE_ROWS:
        note = f"<p>The first {MAX_TABLE_ROWS} of {len(events)} failsafe events.</p>"
        events = events[:MAX_TABLE_ROWS]
    if events:
        parts.append(
            "<h2>Failsafe events</h2><table><tr><th>t [s]</th><th>kind</th>"
            "<th>state</th><th>detail</th></tr>"
        )
        parts += [
            f"<tr><td class='n'>{e['t_s']:.2f}</td><td>{_esc(e['kind'])}</td>"
            f"<td>{'active' if e['active'] else 'cleared'}</td>"
            f"<td>{_esc(e['detail'] or '')}</td></tr>"
            for e in events
        ]
        parts.append("</table>" + note)
    c = s["contacts"]
    if c and c["count"]:
        parts.append(
            f"<h2>Contacts</h2><p>{c['count']} contact(s), deepest "
            f"{_fmt(c['deepest_m'], ' m', 3)}, by object: {_esc(c['by_object'])}</p>"
        )
    parts.append("</div></div>")
    for name, title in PANELS:
        if name in pngs:
            data = base64.b64encode(pngs[name].read_bytes()).decode("ascii")
            parts.append(
                f"<h2>{_esc(title)}</h2><img alt='{_esc(title)}' "
                f"src='data:image/png;base64,{data}'>"
            )
    parts.append("<h2>Text summary</h2><pre>" + _esc(format_summary(s)) + "</pre>")
    parts.append("</body></html>\n")
    return "\n".join(parts)
