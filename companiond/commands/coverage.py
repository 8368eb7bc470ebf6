"""``companiond coverage``: the paper's sensor-coverage analysis (Section IV.A) for a camera rig."""

from __future__ import annotations

import argparse
import json

from companiond.adapters import console
from companiond.errors import CompaniondError, UsageError

HELP = "sensor-coverage heat maps and recommended protection-zone bounds for camera rigs"

_PAPER_RIGS = ("paper-single", "paper-dual", "paper-realsense")


def _floats(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"not a comma-separated list of numbers: {text!r}"
        ) from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of coverage."""
    p.add_argument(
        "--rig",
        action="append",
        metavar="FILE",
        help="a companiond config YAML whose perception.cameras to analyse, or one of "
        f"{', '.join(_PAPER_RIGS)}; repeatable. Default: paper-single, paper-dual and "
        "the shipped config/companiond.yaml",
    )
    p.add_argument("--out", default="coverage-out", metavar="DIR", help="output directory")
    p.add_argument("--json", action="store_true", help="print the bounds as JSON on stdout")
    p.add_argument(
        "--pitch", type=_floats, default=[0.0, 20.0, -20.0], metavar="DEG,..",
        help="vehicle pitch attitudes, deg, nose up > 0 (default 0,20,-20; write --pitch=-20 for a "
        "lone negative value)",
    )  # fmt: skip
    p.add_argument("--step-rq", type=float, default=0.25, metavar="M", help="r_q grid step")
    p.add_argument("--step-dh", type=float, default=0.25, metavar="M", help="dh grid step")
    p.add_argument(
        "--threshold", type=float, default=0.9,
        help="A_s/A_p a cell needs at every pitch to count as likely detection (default 0.9)",
    )  # fmt: skip
    p.add_argument(
        "--range-model", choices=("sphere", "depth"), default="sphere",
        help="sphere: Euclidean range as the paper; depth: the RealSense cut on z (default sphere)",
    )  # fmt: skip
    p.add_argument("--crossarm-radius", type=float, default=1.5, metavar="M", help="r_c")
    p.add_argument("--detection-radius", type=float, default=0.5, metavar="M", help="r_d")
    p.add_argument("--pole-radius", type=float, default=0.2, metavar="M", help="r_p")
    g = p.add_argument_group("empirical (rendered scenes through the flight detector)")
    g.add_argument("--empirical", action="store_true", help="also measure detection probability")
    g.add_argument("--samples", type=int, default=8, help="samples per cell (default 8)")
    g.add_argument("--emp-step-rq", type=float, default=0.5, metavar="M", help="r_q step (0.5)")
    g.add_argument("--emp-step-dh", type=float, default=0.5, metavar="M", help="dh step (0.5)")
    g.add_argument(
        "--emp-scale", type=int, default=1, metavar="N",
        help="bin each camera N x N for speed, same field of view (default 1: full resolution)",
    )  # fmt: skip
    g.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    g.add_argument("--seed", type=int, default=0, help="random seed")
    g.add_argument("--no-noise", action="store_true", help="render exact depth")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    """Compute, draw, write, print."""
    from pathlib import Path

    from companiond.resources import require_extra

    require_extra("tools", "the coverage analysis", ("shapely", "matplotlib"))

    from companiond.tools.coverage import report
    from companiond.tools.coverage.analysis import (
        Grid,
        Scenario,
        compute_maps,
        format_recommendation,
        recommend,
        rule_text,
    )
    from companiond.tools.coverage.rigs import (
        Rig,
        config_rig,
        default_config_path,
        paper_dual_rig,
        paper_realsense_rig,
        paper_single_rig,
    )

    named = {
        "paper-single": paper_single_rig,
        "paper-dual": paper_dual_rig,
        "paper-realsense": paper_realsense_rig,
    }
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create {out}: {exc}") from None
    rigs: list[Rig] = []
    try:
        specs = args.rig
        if not specs:
            specs = ["paper-single", "paper-dual", str(default_config_path())]
        for spec in specs:
            if spec in named:
                rigs.append(named[spec]())
            else:
                rigs.append(config_rig(spec))
        scenario = Scenario(
            crossarm_radius_m=args.crossarm_radius,
            detection_radius_m=args.detection_radius,
            pole_radius_m=args.pole_radius,
        )
        if not (scenario.crossarm_radius_m > 0 and scenario.detection_radius_m > 0):
            raise ValueError("radii must be > 0")
        if not scenario.pole_radius_m >= 0:
            raise ValueError("pole radius must be >= 0")
        grid = Grid(r_step_m=args.step_rq, dh_step_m=args.step_dh)
        maps = [compute_maps(rig, scenario, grid, args.pitch, args.range_model) for rig in rigs]
        recs = [recommend(m, args.threshold) for m in maps]
    except ValueError as exc:
        raise UsageError(str(exc)) from None

    empirical: list[report.EmpiricalMaps] = []
    if args.empirical:
        from companiond.tools.coverage.empirical import EmpiricalError, run_empirical

        try:
            empirical = run_empirical(
                rigs,
                scenario,
                Grid(r_step_m=args.emp_step_rq, dh_step_m=args.emp_step_dh),
                args.pitch,
                samples=args.samples,
                scale=args.emp_scale,
                jobs=args.jobs,
                seed=args.seed,
                noise=not args.no_noise,
                progress=not args.no_progress,
            )
        except ValueError as exc:
            raise UsageError(f"--empirical: {exc}") from None
        except EmpiricalError as exc:
            raise CompaniondError(f"--empirical: renderer/detector failed: {exc}") from None

    sections = []
    emp_by_rig: list[report.EmpiricalMaps | None] = list(empirical) or [None] * len(maps)
    for rig_maps, rec, emp in zip(maps, recs, emp_by_rig, strict=True):
        rig = rig_maps.rig
        images = [report.summary_png(rig_maps, rec, out / f"{rig.key}_summary.png")]
        for k, pitch in enumerate(rig_maps.pitches_deg):
            images.append(
                report.heatmap_png(rig_maps, k, out / f"{rig.key}_pitch{pitch:+g}.png", rec, emp)
            )
        images.append(
            report.footprint_png(
                rig, 2.0, -2.0, 0.0, scenario.crossarm_radius_m, scenario.detection_radius_m,
                out / f"{rig.key}_footprint.png",
            )
        )  # fmt: skip
        sections.append((rig, rec, images))
    rule = rule_text(args.threshold, args.pitch) + f"; range model: {args.range_model}"
    lines = [format_recommendation(m.rig, r) for m, r in zip(maps, recs, strict=True)]
    for i, emp in enumerate(empirical):
        lines[i] += "\n" + report.format_empirical(emp, args.threshold)
    summary = "\n".join([*lines, rule])
    tables = report.tables_text(maps, recs, empirical)
    (out / "coverage.txt").write_text(summary + "\n\n" + tables + "\n", encoding="utf-8")
    report.write_html(out / "coverage.html", sections, summary, tables, args.threshold, args.pitch)
    doc = {
        "rule": rule,
        "range_model": args.range_model,
        "scenario": {
            "crossarm_radius_m": scenario.crossarm_radius_m,
            "detection_radius_m": scenario.detection_radius_m,
            "pole_radius_m": scenario.pole_radius_m,
        },
        "rigs": [r.as_dict() for r in recs],
        "empirical": [report.empirical_summary(e, args.threshold) for e in empirical],
        "out": str(out),
    }
    (out / "coverage.json").write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    if args.json:
        console.out(json.dumps(doc, indent=2))
    else:
        console.out(summary)
        console.out(
            f"wrote {out / 'coverage.html'}, {out / 'coverage.txt'} and {len(sections)} rigs' PNGs"
        )
    return 0
