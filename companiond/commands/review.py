"""``companiond review LOG [--out DIR] [--json]``: post-flight review of a companiond log."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HELP = "review a flight log: the paper's four panels as PNG + one HTML page, and a summary"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of review."""
    p.add_argument(
        "log",
        help="the daemon's .jsonl log (or its .tlog / .sim.jsonl, or a directory: its newest log), "
        "or a shipped sample's name (sample-breach, sample-truncated, sample-unknown)",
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
            print(
                f"companiond review: --{name.replace('_', '-')} must be in (0, 1000)",
                file=sys.stderr,
            )
            return 2
    if not args.no_plots:
        resources.require_extra("tools", "plotting (or pass --no-plots)", ("matplotlib",))
    log = resources.resolve(args.log, resources.logs_dir(), ".jsonl")  # a sample by its name
    try:
        flight = read_flight(log if log.exists() else args.log)
        for w in flight.warnings:
            print(f"companiond review: warning: {w}", file=sys.stderr)
        summary = summarize(
            flight,
            protection_radius_override_m=args.protection_radius_m,
            vehicle_radius_override_m=args.vehicle_radius_m,
            pole_radius_override_m=args.pole_radius_m,
        )
        files = None
        if not args.no_plots:
            from companiond.tools.review.report import write_review

            out = args.out or flight.path.with_name(stem_of(flight.path) + ".review")
            if args.out is None and resources.is_shipped(flight.path):
                out = Path(out.name)  # a shipped sample: into the current folder, not the package
            files = write_review(flight, summary, out)
    except ReviewError as exc:
        print(f"companiond review: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"companiond review: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug, not bad input: still one line, never a traceback
        print(f"companiond review: internal error ({type(exc).__name__}): {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(rounded(summary), indent=1))
    else:
        print(format_summary(summary))
        if files is not None:
            print(f"  report: {files.html}")
    return 0
