"""``companiond review LOG [--out DIR] [--json]``: post-flight review of a companiond log."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from companiond.adapters import console
from companiond.errors import CompaniondError, UsageError

HELP = "review a flight log: the paper's panels and a side view (PNG, one HTML page), a summary"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of review."""
    p.add_argument(
        "log",
        nargs="?",
        help="the daemon's .jsonl log (or its .tlog / .sim.jsonl, or a directory: its newest log), "
        "or a shipped sample's name (sample-breach, sample-truncated, sample-unknown); may be left "
        "out with --recording",
    )
    p.add_argument(
        "--out", type=Path, default=None, help="output directory (default: <log stem>.review/)"
    )
    p.add_argument(
        "--json", action="store_true", help="print the summary as one JSON object, not a table"
    )
    p.add_argument("--no-plots", action="store_true", help="summary only: no PNGs or HTML")
    p.add_argument(
        "--protection-radius-m",
        type=float,
        default=None,
        help="r_z when the log does not say (or to override it)",
    )
    p.add_argument(
        "--pole-radius-m",
        type=float,
        default=None,
        help="pole radius for the clearance of a real flight",
    )
    p.add_argument(
        "--recording",
        type=Path,
        default=None,
        help="a .db3 depth recording of the flight: re-run the detector on it and report its "
        "range/bearing beside the flight's own",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="with --recording: the YAML whose detector settings to use (default: built-in)",
    )
    p.add_argument(
        "--vehicle-radius-m",
        type=float,
        default=None,
        help="vehicle radius for the clearance of a real flight",
    )


def main(args: argparse.Namespace) -> int:
    """Read, summarise, draw; 2 when the input cannot be reviewed; never a traceback."""
    from companiond import resources
    from companiond.tools.review.reader import ReviewError, read_flight, stem_of
    from companiond.tools.review.summary import format_summary, rounded, summarize

    for name in ("protection_radius_m", "pole_radius_m", "vehicle_radius_m"):
        v = getattr(args, name)
        if v is not None and not (v > 0.0 and v < 1e3):
            raise UsageError(f"--{name.replace('_', '-')} must be in (0, 1000)")
    if args.log is None:
        if args.recording is None:
            raise UsageError("give a LOG, a --recording, or both")
        return _recording_only(args)
    log = resources.resolve(args.log, resources.logs_dir(), ".jsonl")  # a sample by its name
    if not log.exists():
        log = Path(args.log)
    if not args.no_plots and log.exists():
        # a missing log is reported as such (by read_flight) before a missing extra
        resources.require_extra("tools", "plotting (or pass --no-plots)", ("matplotlib",))
    try:
        flight = read_flight(log)
        for w in flight.warnings:
            console.warn("review", f"warning: {w}")
        summary = summarize(
            flight,
            protection_radius_override_m=args.protection_radius_m,
            vehicle_radius_override_m=args.vehicle_radius_m,
            pole_radius_override_m=args.pole_radius_m,
        )
        view = None
        if args.recording is not None:
            from companiond.tools.review import recording as rec

            view = rec.redetect(args.recording, _perception(args))
            summary["recording"] = rec.summarize_view(view, flight)
        files = None
        if not args.no_plots:
            from companiond.tools.review.report import write_review

            out = args.out or flight.path.with_name(stem_of(flight.path) + ".review")
            if args.out is None and resources.is_shipped(flight.path):
                out = Path(out.name)  # a shipped sample: into the current folder, not the package
            files = write_review(flight, summary, out, recording=view)
    except ReviewError:
        raise  # reported by cli.main (exit 2)
    except OSError as exc:
        raise UsageError(f"error: {exc}") from None
    except Exception as exc:  # a bug, not bad input: still one line, never a traceback
        raise CompaniondError(f"internal error ({type(exc).__name__}): {exc}") from None
    if args.json:
        console.out(json.dumps(rounded(summary), indent=1))
    else:
        console.out(format_summary(summary))
        if "recording" in summary:
            from companiond.tools.review.recording import format_view

            console.out("\n".join(format_view(summary["recording"])))
        if files is not None:
            console.out(f"  report: {files.html}")
    return 0


def _perception(args: argparse.Namespace) -> Any:
    if args.config is None:
        return None
    from companiond.config import load_config

    return load_config(args.config).perception


def _recording_only(args: argparse.Namespace) -> int:
    """``review --recording FILE`` without a log: the detector's view of the recording alone."""
    from companiond.tools.review import recording as rec
    from companiond.tools.review.reader import ReviewError
    from companiond.tools.review.summary import rounded

    try:
        view = rec.redetect(args.recording, _perception(args))
        summary = rec.summarize_view(view)
        if not args.no_plots:
            from companiond.tools.review.plots import save_png

            out = args.out or args.recording.with_name(args.recording.name + ".review")
            out.mkdir(parents=True, exist_ok=True)
            save_png(rec.plot_recording(view), out / "recording.png")
            (out / "summary.json").write_text(json.dumps(rounded(summary), indent=1) + "\n")
            summary["report"] = str(out / "recording.png")
    except ReviewError:
        raise
    except OSError as exc:
        raise UsageError(f"error: {exc}") from None
    if args.json:
        console.out(json.dumps(rounded(summary), indent=1))
    else:
        console.out("\n".join(rec.format_view(summary)))
        if "report" in summary:
            console.out(f"  plot: {summary['report']}")
    return 0
