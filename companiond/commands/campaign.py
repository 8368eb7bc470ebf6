"""``companiond campaign``: Monte Carlo safety campaign in lockstep SITL, on this machine or on Ray.

Flights go to an engine (:mod:`companiond.sim.engines`: ``local`` process pool, or ``ray``), each
row streams to the CSV journal as its flight completes (:mod:`companiond.sim.results`; the sorted
CSV and the Parquet file are written when the run ends), and the summary (the table and the bounds
of :mod:`companiond.sim.stats`) is a function of the rows alone, so ``--summarise FILE`` recomputes
it and ``--resume FILE`` continues a stopped campaign to the same result.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from companiond import resources
from companiond.adapters import console
from companiond.core.flight_metrics import CAUSE_LABELS
from companiond.errors import CompaniondError, UsageError

HELP = "Monte Carlo safety campaign: random scenes, pilots, wind, latency, dropouts (lockstep SITL)"

DEFAULT_SEED = 1
DEFAULT_DURATION_S = 60.0
DEFAULT_OUT = "campaign.csv"


def _pct(v: float) -> str:
    return f"{100 * v:.3g}%"


def _interval(v: Sequence[float]) -> str:
    return f"{v[0]:.3f}..{v[1]:.3f}"


# The summary table, one line per entry: (key in the per-law summary, label, format string or
# callable). A key missing from a law's summary prints "-"; adding a figure is adding a line here.
TABLE_ROWS: tuple[tuple[str, str, str | Callable[[Any], str]], ...] = (
    ("flights", "flights", "{}"),
    ("breach_rate", "breach rate", "{:.1%}"),
    ("breaches_over_0.1m", "breaches deeper than 0.1 m", "{}"),
    ("breach_rate_upper_95", "  rate, 95 % upper bound", _pct),
    ("flights_needed_breach", "  flights more for target", "{:,}"),
    ("deepest_breach_m", "deepest breach (m)", "{:.3f}"),
    ("deepest_breach_pole_known_m", "  with the pole known (m)", "{:.3f}"),
    ("breaches_over_0.1m_pole_known", "  > 0.1 m, pole known", "{}"),
    ("deepest_breach_after_loss_m", "  after a loss (S1) (m)", "{:.3f}"),
    ("breaches_over_0.1m_after_loss", "  > 0.1 m, after a loss", "{}"),
    ("breach_depth_p95_m", "breach depth p95 (m)", "{:.3f}"),
    ("min_clearance_m", "min clearance, worst (m)", "{:.3f}"),
    ("min_clearance_p1_m", "min clearance p1 (m)", "{:.3f}"),
    ("min_clearance_p1_ci95_m", "  95 % interval (m)", _interval),
    ("min_clearance_p5_m", "min clearance p5 (m)", "{:.3f}"),
    ("min_clearance_p5_ci95_m", "  95 % interval (m)", _interval),
    ("min_clearance_p50_m", "min clearance p50 (m)", "{:.3f}"),
    ("min_clearance_p50_ci95_m", "  95 % interval (m)", _interval),
    ("contacts", "contacts", "{}"),
    ("flights_with_contact", "flights with a contact", "{}"),
    ("contact_rate_upper_95", "  rate, 95 % upper bound", _pct),
    ("flights_needed_contact", "  flights more for target", "{:,}"),
    ("contacts_by_object", "  pole / crossarm / wire", "{}"),
    ("tzone_breaches_over_0.1m", "T-zone breaches > 0.1 m", "{}"),
    ("tzone_deepest_m", "  deepest (m)", "{:.3f}"),
    ("tzone_flights_crossarm", "T placed: crossarm (flights)", "{}"),
    ("tzone_flights_other", "  operator / swept / never", "{}"),
    ("tzone_flights_wires", "  wires, no pole (flights)", "{}"),
    ("detection_rate_mean", "detection rate (mean)", "{:.1%}"),
    ("intent_delivered", "intent delivered", "{:.1%}"),
    ("intent_delivered_p10", "  p10 over flights", "{:.1%}"),
    ("intent_delivered_min", "  worst flight", "{:.1%}"),
    *((f"intent_lost_{k}", f"  lost to {v}", "{:.1%}") for k, v in CAUSE_LABELS.items()),
    ("stalled_share", "stalled / stick deflected", "{:.2%}"),
    ("stalled_s_max", "  longest stall in a flight (s)", "{:.2f}"),
    *((f"stalled_share_{k}", f"  held by {v}", "{:.2%}") for k, v in CAUSE_LABELS.items()),
)

# The per-pilot lines: (key in the per-pilot summary, format string or callable), per law.
PILOT_COLUMNS: tuple[tuple[str, str | Callable[[Any], str]], ...] = (
    ("flights", "{:>5}"),
    ("breaches_over_0.1m", "{:>3}"),
    ("contacts", "{:>3}"),
    ("breach_rate_upper_95", lambda v: f"{_pct(v):>7}"),
    ("contact_rate_upper_95", lambda v: f"{_pct(v):>7}"),
    ("intent_delivered", lambda v: f"{100 * v:>6.1f}%"),
    ("stalled_share", lambda v: f"{100 * v:>6.2f}%"),
)
PILOT_HEADER = (
    "flights / breaches > 0.1 m / contacts / breach, contact rate 95 % upper bounds / "
    "intent delivered / stalled share"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of campaign."""
    p.add_argument("--runs", type=int, default=200, help="random flights (each flown per law)")
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help=f"campaign seed (same seed = same flights; default {DEFAULT_SEED}, or the resumed "
        "file's)",
    )
    p.add_argument("--law", choices=("paper", "barrier", "both"), default="both")
    p.add_argument(
        "--ideal",
        action="store_true",
        help="also fly every flight with the ideal guard (the usability score's yardstick: a "
        "perfect detector, the score's deliverable request commanded, no cameras; not safe, "
        "never the daemon's), the table's column 'ideal'",
    )
    p.add_argument(
        "--pilots",
        default=None,
        help="pilot kinds drawn: default (the six of docs/sitl.md), tzone (wire_seeker, "
        "arm_seeker: at the wires and up into the crossarm), all, or kinds joined by ',' "
        "(default: default, or the resumed file's)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        help=f"seconds per flight (default {DEFAULT_DURATION_S:g}, or the resumed file's)",
    )
    p.add_argument(
        "--out",
        default=None,
        help=f"CSV journal, one row per flight; the Parquet file goes beside it (default "
        f"{DEFAULT_OUT}, or the resumed file's)",
    )
    p.add_argument("--logs", default=None, help="also write every flight's logs into DIR")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument(
        "--engine",
        choices=("local", "ray"),
        default="local",
        help="local: a process pool on this machine; ray: a Ray cluster (the ray extra)",
    )
    p.add_argument(
        "--address",
        default=None,
        help="with --engine ray: the cluster to join (HOST:PORT of 'ray start --head', or "
        "ray://HOST:10001); default: start a local one",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="processes (local: default all cores) or Ray actors (default the cluster's CPUs)",
    )
    p.add_argument("--config", default=None, help="base daemon config (default: shipped sitl.yaml)")
    p.add_argument(
        "--resume",
        default=None,
        metavar="FILE",
        help="continue the campaign in FILE (its CSV or Parquet): its flights are not flown again",
    )
    p.add_argument(
        "--summarise",
        default=None,
        metavar="FILE",
        help="print the summary of the campaign in FILE (CSV or Parquet) and fly nothing",
    )
    p.add_argument(
        "--plot",
        default=None,
        metavar="FILE",
        help="also draw the per-pilot intent delivered and stalled share, a bar per law, into "
        "FILE (.png, .svg or .pdf; the tools extra)",
    )
    p.add_argument(
        "--target-rate",
        type=float,
        default=None,
        metavar="RATE",
        help="also print how many more flights (none breaching) bound the rates below RATE, "
        "e.g. 1e-4",
    )
    p.add_argument(
        "--autopilot",
        choices=("ardupilot",),
        default=None,
        help="fly every flight with the real daemon against ArduPilot's SITL (one per worker, "
        "docs/sitl.md) instead of in lockstep",
    )
    p.add_argument(
        "--speedup", type=float, default=4.0, help="with --autopilot: simulated s per wall s"
    )
    p.add_argument(
        "--ardupilot-bin", default=None, metavar="PATH", help="with --autopilot: the SITL binary"
    )


def _cell(fmt: str | Callable[[Any], str], v: Any) -> str:
    if v is None:
        return "-"
    return fmt(v) if callable(fmt) else fmt.format(v)


def format_table(per_law: Mapping[str, Mapping[str, Any]]) -> str:
    """The side-by-side summary table (rows without a value in any law are left out)."""
    laws = list(per_law)
    width, col = 28, 14
    lines = [f"{'':{width}}" + "".join(f"{law:>{col}}" for law in laws)]
    for key, label, fmt in TABLE_ROWS:
        if key.startswith("flights_needed") and all(key not in per_law[law] for law in laws):
            continue
        cells = [f"{_cell(fmt, per_law[law].get(key)):>{col}}" for law in laws]
        lines.append(f"{label:{width}}" + "".join(cells))
    return "\n".join(lines)


def format_by_pilot(by_pilot: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> str:
    """The per-pilot lines: one per pilot kind, the laws side by side."""
    laws = list(by_pilot)
    pilots = sorted({p for law in laws for p in by_pilot[law]})
    lines = [f"per pilot: {PILOT_HEADER}" + (f" ({', '.join(laws)})" if len(laws) > 1 else "")]
    for p in pilots:
        cells = []
        for law in laws:
            d = by_pilot[law].get(p, {})
            cells.append(" /".join(_cell(fmt, d.get(k)) for k, fmt in PILOT_COLUMNS) + "  ")
        lines.append(f"  {p:<16}" + "".join(cells))
    return "\n".join(lines)


def _laws_in(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    present = {str(r["law"]) for r in rows}
    return [law for law in ("barrier", "paper") if law in present] + sorted(
        present - {"barrier", "paper"}
    )


def _one_value(rows: Sequence[Mapping[str, Any]], key: str, where: str) -> Any:
    vals = {r.get(key) for r in rows if r.get(key) not in (None, "")}
    if len(vals) > 1:
        found = sorted(map(str, vals))
        raise UsageError(f"{where}: rows of more than one campaign ({key} {found})")
    return next(iter(vals), None)


def _print_summary(
    result: Mapping[str, Any], header: str, as_json: bool, plot: str | None = None
) -> None:
    """The summary (table or JSON), then the chart if asked for: a chart that cannot be written
    never costs the table of a campaign already flown."""
    if as_json:
        console.out(json.dumps(result))
    else:
        console.out(header)
        console.out(format_table(result["laws"]))
        console.out(format_by_pilot(result["by_pilot"]))
    if plot is None:
        return
    from companiond.tools.campaign_plot import plot_by_pilot

    try:
        drawn = plot_by_pilot(result["by_pilot"], header, Path(plot))
    except (OSError, ValueError) as exc:
        raise CompaniondError(f"--plot {plot}: the chart was not written: {exc}") from None
    if not as_json:
        console.out(f"chart: {drawn}")


PLOT_SUFFIXES = (".png", ".svg", ".pdf")


def _check_plot(plot: str | None) -> None:
    """A chart asked for needs matplotlib and a format it writes: said before any flight."""
    if plot is None:
        return
    resources.require_extra("tools", "the campaign's chart (or leave out --plot)", ("matplotlib",))
    if Path(plot).suffix.lower() not in PLOT_SUFFIXES:
        raise UsageError(
            f"--plot {plot}: the file's suffix picks the format, one of {', '.join(PLOT_SUFFIXES)}"
        )


def _check_rate(rate: float | None) -> None:
    if rate is not None and not (math.isfinite(rate) and 0.0 < rate < 1.0):
        raise UsageError(f"--target-rate must be in (0, 1), got {rate}")


def summarise_file(args: argparse.Namespace) -> int:
    """``--summarise FILE``: the summary from the file alone."""
    from companiond.sim.results import read_results, typed_rows
    from companiond.sim.stats import summarise

    columns, rows = read_results(args.summarise)
    if not rows:
        raise UsageError(f"{args.summarise}: no flights in it")
    rows = typed_rows(rows, columns)
    laws = _laws_in(rows)
    per_law, by_pilot = summarise(rows, laws, target_rate=args.target_rate)
    seed = _one_value(rows, "campaign_seed", args.summarise)
    duration = _one_value(rows, "campaign_duration_s", args.summarise)
    pilots = _one_value(rows, "campaign_pilots", args.summarise) or "default"
    runs = len({int(r["run"]) for r in rows})
    result = {
        "runs": runs,
        "seed": seed,
        "duration_s": duration,
        "pilots": pilots,
        "source": str(args.summarise),
        "target_rate": args.target_rate,
        "laws": per_law,
        "by_pilot": by_pilot,
    }
    dur = "-" if duration is None else f"{float(duration):g}"
    _print_summary(
        result,
        f"campaign {args.summarise}: {runs} flights x {len(laws)} law(s), {dur} s each, "
        f"seed {seed}" + ("" if pilots == "default" else f", pilots {pilots}"),
        args.json,
        args.plot,
    )
    return 0


def main(args: argparse.Namespace) -> int:
    """Fly the campaign (or what is left of it), write the CSV and Parquet, print the summary."""
    _check_rate(args.target_rate)
    _check_plot(args.plot)
    if args.summarise is not None:
        if args.resume is not None:
            raise UsageError("--summarise and --resume do not go together")
        if args.ideal:
            raise UsageError("--ideal flies flights and --summarise flies none: drop one")
        return summarise_file(args)

    from tqdm import tqdm

    from companiond.config import load_config
    from companiond.sim.engines import make_engine
    from companiond.sim.montecarlo import (
        BASE_CONFIG,
        PILOT_KINDS,
        Job,
        fly_job,
        laws_of,
        pilot_kinds,
        pilots_label,
    )
    from companiond.sim.reference import IDEAL
    from companiond.sim.results import (
        ResultsJournal,
        csv_path_of,
        read_results,
        row_key,
        typed_rows,
    )
    from companiond.sim.stats import summarise

    if args.runs < 1:
        raise UsageError("--runs must be >= 1")
    prior_cols: list[str] = []
    prior: list[dict[str, Any]] = []
    seed, duration = args.seed, args.duration
    try:
        pilots = None if args.pilots is None else pilot_kinds(args.pilots)
    except ValueError as exc:
        raise UsageError(f"--pilots: {exc}") from None
    if args.resume is not None:
        prior_cols, prior = read_results(args.resume)
        file_seed = _one_value(prior, "campaign_seed", args.resume)
        file_dur = _one_value(prior, "campaign_duration_s", args.resume)
        # files from before --pilots have no column: the default set
        file_pilots = pilot_kinds(
            str(_one_value(prior, "campaign_pilots", args.resume) or "default")
        )
        if pilots is not None and pilots != file_pilots:
            raise UsageError(
                f"--pilots {pilots_label(pilots)}, but {args.resume} drew its pilots from "
                f"{pilots_label(file_pilots)}"
            )
        pilots = file_pilots
        if file_seed is not None:
            if seed is not None and int(seed) != int(file_seed):
                raise UsageError(f"--seed {seed}, but {args.resume} is campaign seed {file_seed}")
            seed = int(file_seed)
        if file_dur is not None:
            if duration is not None and float(duration) != float(file_dur):
                raise UsageError(
                    f"--duration {duration:g}, but {args.resume} has {float(file_dur):g} s flights"
                )
            duration = float(file_dur)
    seed = DEFAULT_SEED if seed is None else seed
    duration = DEFAULT_DURATION_S if duration is None else duration
    pilots = PILOT_KINDS if pilots is None else pilots
    if not 1.0 <= duration <= 3600.0:
        raise UsageError("--duration must be in [1, 3600] s")
    if args.workers is not None and args.workers < 1:
        raise UsageError("--workers must be >= 1")
    out = Path(args.out or (csv_path_of(args.resume) if args.resume is not None else DEFAULT_OUT))
    base = args.config or str(BASE_CONFIG)
    load_config(base)  # a broken base config: cli.main reports it (exit 2) before any flight
    laws = (*laws_of(args.law), IDEAL) if args.ideal else laws_of(args.law)
    if args.ideal and args.autopilot is not None:
        raise UsageError(
            "--ideal flies the simulated vehicle, not the autopilot's: fly it without --autopilot"
        )
    done = {row_key(r) for r in prior}
    jobs = [
        Job(seed, run, law, duration, base, args.logs, pilots=pilots)
        for run in range(args.runs)
        for law in laws
        if (run, law) not in done
    ]
    total = args.runs * len(laws)
    journal = ResultsJournal(out, prior_cols, prior)
    engine = make_engine(args.engine, args.workers, args.address)
    flight: Any = fly_job
    setup: Any = None
    if args.autopilot == "ardupilot":
        # every worker owns one ArduPilot SITL (its instance probed free) for all its flights
        from companiond.sim.ardupilot_flight import ardupilot_worker_setup, fly_campaign_job

        flight = fly_campaign_job
        setup = ardupilot_worker_setup(args.speedup, args.ardupilot_bin)
    t0 = time.monotonic()
    errors = 0
    flown = 0
    bar = tqdm(
        total=total,
        initial=total - len(jobs),
        desc="campaign",
        unit="flight",
        file=sys.stderr,
    )
    try:
        for job, row in engine.run(flight, jobs, setup=setup):
            if isinstance(row, BaseException):  # a crashed flight is reported, never dropped
                errors += 1
                console.warn("campaign", f"run {job.run} law {job.law} failed: {row!r}")
            else:
                journal.add(row)
                flown += 1
            bar.update(1)
    except KeyboardInterrupt:
        bar.close()
        journal.close()
        console.warn(
            "campaign",
            f"interrupted: {len(journal.rows)} flight(s) in {out}; continue with --resume {out}",
        )
        raise
    finally:
        bar.close()
        engine.close()
    journal.close()
    wall = time.monotonic() - t0
    rows = typed_rows(journal.sorted_rows(), journal.columns)
    per_law, by_pilot = summarise(rows, laws, target_rate=args.target_rate)
    result = {
        "runs": args.runs,
        "seed": seed,
        "duration_s": duration,
        "pilots": pilots_label(pilots),
        "engine": args.engine,
        "workers": engine.workers,
        "wall_s": round(wall, 1),
        "flown": flown,
        "resumed": len(prior),
        "autopilot": args.autopilot or "lockstep",
        "failed_flights": errors,
        "csv": str(out),
        "parquet": str(journal.parquet_path),
        "target_rate": args.target_rate,
        "laws": per_law,
        "by_pilot": by_pilot,
    }
    resumed = f", {len(done)} resumed from {args.resume}" if args.resume is not None else ""
    _print_summary(
        result,
        f"campaign: {args.runs} random flights x {len(laws)} law(s), {duration:g} s each, "
        f"seed {seed}{'' if pilots == PILOT_KINDS else ', pilots ' + pilots_label(pilots)}, "
        f"{engine.describe()}, {wall:.0f} s wall{resumed} -> {out}, "
        f"{journal.parquet_path}"
        + (f" (ArduPilot SITL at {args.speedup:g}x)" if args.autopilot else ""),
        args.json,
        args.plot,
    )
    if errors and not args.json:
        console.out(f"{errors} flight(s) failed (see above)")
    return 1 if errors else 0
