"""``companiond bench perception|loop|soak|warmup``: perception latency/accuracy, daemon loop
timing, resource growth over hours of simulated flight, the first detection of a new process."""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
from typing import Any

from companiond.adapters import console
from companiond.errors import UsageError

HELP = (
    "benchmarks: 'perception' (detector vs the Open3D reference), 'loop' (daemon timing), "
    "'soak' (hours of simulated flight: resource growth) and 'warmup' (a new process's first "
    "detection, cold and warmed)"
)

# The perception targets, checked and printed by `bench perception`.
TARGETS = {
    "A_median_ms": 2.0,
    "B_median_ms": 5.0,
    "A_speedup": 5.0,
    "B_speedup": 10.0,
    "detection_rate": 0.99,
    "range_err_p95_m": 0.03,
    "bearing_err_p95_deg": 0.5,
    "false_detection_rate": 0.005,
}
# The rows of --accuracy beside the default suite: the same targets on the wall and tilted
# rows; the crossarm's (docs/perception.md "Crossarm").
ROW_TARGETS = {
    "wall.detection_rate": 0.99,
    "wall.range_err_p95_m": 0.03,
    "wall.bearing_err_p95_deg": 0.5,
    "wall.false_detection_rate": 0.005,
    "tilted.detection_rate": 0.99,
    "tilted.range_err_p95_m": 0.03,
    "tilted.bearing_err_p95_deg": 0.5,
    "tilted.false_detection_rate": 0.005,
    "crossarm.detection_rate": 0.95,
    "crossarm.height_err_p95_m": 0.05,
    "crossarm.azimuth_err_p95_deg": 3.0,
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of bench: one sub-command per benchmark."""
    sub = p.add_subparsers(dest="bench", metavar="BENCH")
    sub.required = True
    pp = sub.add_parser(
        "perception",
        help="latency of our detector and the Open3D reference on identical frames; accuracy",
        description="Median/p99 latency per two-frame pair for the flight detector and the "
        "Open3D reference pipeline in scenarios A (pole at 2 m, ground out of range) and B "
        "(ground 2 m below, 1%% speckle), their ratio and accuracy; --accuracy adds the seeded "
        "accuracy suite (docs/perception.md).",
    )
    pp.add_argument("--accuracy", action="store_true", help="also run the full accuracy suite")
    pp.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    pp.add_argument(
        "--scenes", type=int, default=500, metavar="N", help="suite scenes with a pole (500)"
    )
    pp.add_argument(
        "--empty", type=int, default=100, metavar="N", help="suite scenes without a pole (100)"
    )
    pp.add_argument("--seed", type=int, default=3, help="suite and frame seed (3)")
    pp.add_argument(
        "--rows",
        default="wall,tilted,trees,crossarm",
        metavar="LIST",
        help="with --accuracy: the rows beside the default suite, comma-separated, from "
        "wall (pole beside a wall or fence), tilted (rolled/pitched 5-15 deg), trees, crossarm; "
        "'none' for none (default: all)",
    )
    pp.add_argument(
        "--repeats", type=int, default=300, metavar="N", help="timed calls per pipeline (300)"
    )
    pp.add_argument("--pairs", type=int, default=20, metavar="N", help="distinct frame pairs (20)")
    pp.add_argument(
        "--config", metavar="FILE", help="companiond YAML whose perception section to use"
    )
    pp.add_argument(
        "--reference-threads",
        type=int,
        metavar="N",
        help="limit Open3D (OpenMP) to N threads; default: Open3D's own choice (all cores); "
        "our detector is single-threaded",
    )
    pp.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    pp.add_argument(
        "--filters",
        action="store_true",
        help="instead: time librealsense's filters (decimation, spatial, temporal, hole "
        "filling, the configured chain) and their effect on detection (--pairs frame pairs)",
    )
    pp.add_argument(
        "--recording", metavar="FILE", help="with --filters: the frames of this .db3 recording"
    )
    pp.set_defaults(_bench=_perception)
    # bench_loop is imported only when run; its own parser reads everything after "loop" (no
    # option is this parser's own: prefix "+" so that "--json" or "--help" pass through).
    pl = sub.add_parser(
        "loop",
        help="daemon end-to-end timing over loopback (companiond.tools.bench_loop)",
        add_help=False,
        prefix_chars="+",
    )
    pl.add_argument("loop_args", nargs="*", help="arguments of bench loop (see bench loop --help)")
    pl.set_defaults(_bench=_loop)
    from companiond.tools import soak

    ps = sub.add_parser(
        "soak",
        help="fly the real daemon for hours of simulated time; memory, files, threads, log size",
        description="The real daemon (signing on, logs and .tlog written) against the fake "
        "autopilot on a sped-up clock, a scripted pilot, cheap synthetic cameras; samples the "
        "process's resident memory, open file descriptors, threads, asyncio tasks and the log "
        "folder's size, prints start/middle/end and the growth per simulated hour "
        "(companiond.tools.soak explains each figure). Exit 1 when a growth exceeds its bound.",
    )
    soak.add_arguments(ps)
    ps.set_defaults(_bench=soak.main)
    from companiond.tools import bench_warmup

    pw = sub.add_parser(
        "warmup",
        help="a new process's first detection: no warm-up, on empty frames, on a rendered pole",
        description="Each trial a new process: render a pole 2.5 m ahead, warm (none, on "
        "empty frames, on the rendered pole companiond run warms on), time a new detector's "
        "first and second detection. Prints the medians and first/second per mode.",
    )
    bench_warmup.add_arguments(pw)
    pw.set_defaults(_bench=bench_warmup.main)


def main(args: argparse.Namespace) -> int:
    """Run the selected benchmark."""
    return int(args._bench(args))


def _loop(args: argparse.Namespace) -> int:
    try:
        mod = importlib.import_module("companiond.tools.bench_loop")
    except ModuleNotFoundError as exc:
        if exc.name != "companiond.tools.bench_loop":
            raise
        raise UsageError(
            "loop: companiond.tools.bench_loop is not available in this build"
        ) from exc
    parser = argparse.ArgumentParser(prog="companiond bench loop", description=mod.__doc__)
    mod.add_arguments(parser)
    return int(mod.main(parser.parse_args(args.loop_args)))


def _filters(args: argparse.Namespace, cfg: Any) -> int:
    from pathlib import Path

    from companiond.config import load_config
    from companiond.tools import bench_filters as bf

    configured = (
        load_config(args.config).service.camera_source.realsense.filters if args.config else None
    )
    rec = Path(args.recording) if args.recording else None
    say = None if args.no_progress else (lambda name: console.warn_bare(f"  {name} ..."))
    result = bf.filter_benchmark(
        cfg, configured=configured, recording=rec, n_pairs=args.pairs, seed=args.seed, progress=say
    )
    if args.json:
        console.out(json.dumps(_no_nan(result), indent=2, allow_nan=False))
    else:
        console.out(bf.format_filters(result))
    return 0


def _no_nan(v: Any) -> Any:
    """JSON-safe copy: NaN / inf (a figure with no samples) become null."""
    if isinstance(v, dict):
        return {k: _no_nan(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_no_nan(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _check(
    latency: dict[str, Any],
    accuracy: dict[str, Any] | None,
    rows: dict[str, dict[str, Any]] | None = None,
) -> dict[str, Any]:
    got: dict[str, float] = {
        "A_median_ms": latency["A"]["ours_median_ms"],
        "B_median_ms": latency["B"]["ours_median_ms"],
        "A_speedup": latency["A"]["speedup"],
        "B_speedup": latency["B"]["speedup"],
    }
    if accuracy is not None:
        ours = accuracy["ours"]
        for key in ("detection_rate", "range_err_p95_m", "bearing_err_p95_deg"):
            got[key] = ours[key]
        got["false_detection_rate"] = ours["false_detection_rate"]
    targets = dict(TARGETS)
    for key, target in ROW_TARGETS.items():
        row, what = key.split(".", 1)
        if rows is None or row not in rows:
            continue
        figures = rows[row]["crossarm"] if row == "crossarm" else rows[row]["summary"]
        got[key] = figures[what]
        targets[key] = target
    out = {}
    for key, value in got.items():
        target = targets[key]
        what = key.rsplit(".", 1)[-1]  # a row's key: "wall.detection_rate"
        higher_is_better = what.endswith("speedup") or what == "detection_rate"
        ok = (value >= target) if higher_is_better else (value <= target)
        out[key] = {
            "measured": value,
            "target": target,
            "met": bool(ok and not math.isnan(value)),
        }
    return out


def _perception(args: argparse.Namespace) -> int:
    if args.reference_threads is not None:
        if args.reference_threads < 1:
            raise UsageError("perception: --reference-threads must be >= 1")
        if "open3d" in sys.modules:
            raise UsageError("perception: open3d already imported, cannot limit threads")
        # OpenMP reads this when Open3D loads.
        os.environ["OMP_NUM_THREADS"] = str(args.reference_threads)
    from companiond.config import load_config
    from companiond.config.perception import PerceptionConfig
    from companiond.tools import bench_perception as bp

    if args.scenes < 0 or args.empty < 0 or args.repeats < 1 or args.pairs < 1:
        raise UsageError("perception: --scenes/--empty >= 0, --repeats/--pairs >= 1")
    row_names = [r for r in args.rows.split(",") if r and r != "none"]
    unknown = [r for r in row_names if r not in bp.ROWS]
    if unknown:
        raise UsageError(
            f"perception: --rows: unknown {', '.join(unknown)}; known: {', '.join(bp.ROWS)}"
        )
    cfg = PerceptionConfig()
    if args.config:
        cfg = load_config(args.config).perception
    progress = not args.no_progress
    if args.filters:
        return _filters(args, cfg)
    latency = bp.latency_benchmark(
        cfg, repeats=args.repeats, n_pairs=args.pairs, seed=args.seed, progress=progress
    )
    accuracy = above = rows = None
    if args.accuracy:
        from companiond.sim.scenegen import ABOVE_TOP

        _, accuracy = bp.accuracy_suite(
            cfg, args.seed, args.scenes, args.empty, with_reference=True, progress=progress
        )
        # Outside the envelope, informational: views from above the pole top.
        _, above = bp.accuracy_suite(
            cfg, args.seed + 1000, max(1, args.scenes // 5), 0, progress=progress, env=ABOVE_TOP
        )
        rows = bp.accuracy_rows(
            cfg, args.seed, args.scenes, args.empty, row_names, progress=progress
        )
    targets = _check(latency, accuracy, rows)
    threads = os.environ.get("OMP_NUM_THREADS", "Open3D default")
    if args.json:
        out: dict[str, Any] = {
            "latency": latency,
            "targets": targets,
            "reference_threads": threads,
            "cpu_count": os.cpu_count(),
        }
        if accuracy is not None:
            out["accuracy"] = {
                "seed": args.seed,
                "min_pole_pixels": bp.MIN_POLE_PIXELS,
                "pipelines": accuracy,
                "above_top_informational": above,
                "rows": rows,
            }
        console.out(json.dumps(_no_nan(out), indent=2, allow_nan=False))
        return 0
    console.out(
        f"Open3D threads: {threads} (machine: {os.cpu_count()} cores); our detector: 1 thread"
    )
    console.out(bp.format_latency(latency))
    if accuracy is not None:
        console.out()
        console.out(
            f"Accuracy suite (seed {args.seed}, {args.scenes} scenes with a pole, {args.empty} "
            "without; ours = flight detector, paper = its raw 25 cm peak bin, reference = Open3D):"
        )
        console.out(bp.format_accuracy(accuracy))
        if above is not None:
            console.out()
            console.out(
                f"Outside the envelope, informational: {max(1, args.scenes // 5)} views from up to "
                "1.5 m above the pole top (seed + 1000):"
            )
            console.out(bp.format_accuracy(above))
        if rows:
            console.out()
            console.out(
                "The suite's rows (each its own seed; wall: pole 0.1-0.8 m from a wall or fence; "
                "tilted: rolled and pitched 5-15 deg; trees; crossarm):"
            )
            console.out(bp.format_rows(accuracy["ours"], rows))
    console.out()
    console.out("Targets:")
    for key, t in targets.items():
        mark = "met" if t["met"] else "NOT MET"
        console.out(
            f"  {key:30} measured {t['measured']:10.4g}   target {t['target']:8.4g}   {mark}"
        )
    return 0
