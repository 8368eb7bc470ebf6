"""``companiond campaign``: Monte Carlo safety campaign in lockstep SITL, across all cores."""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from typing import Any

HELP = "Monte Carlo safety campaign: random scenes, pilots, wind, latency, dropouts (lockstep SITL)"

TABLE_ROWS = (
    ("flights", "flights", "{}"),
    ("breach_rate", "breach rate", "{:.1%}"),
    ("breaches_over_0.1m", "breaches deeper than 0.1 m", "{}"),
    ("deepest_breach_m", "deepest breach (m)", "{:.3f}"),
    ("deepest_breach_pole_known_m", "  with the pole known (m)", "{:.3f}"),
    ("breaches_over_0.1m_pole_known", "  > 0.1 m, pole known", "{}"),
    ("deepest_breach_after_loss_m", "  after a loss (S1) (m)", "{:.3f}"),
    ("breaches_over_0.1m_after_loss", "  > 0.1 m, after a loss", "{}"),
    ("breach_depth_p95_m", "breach depth p95 (m)", "{:.3f}"),
    ("min_clearance_m", "min clearance, worst (m)", "{:.3f}"),
    ("min_clearance_p1_m", "min clearance p1 (m)", "{:.3f}"),
    ("min_clearance_p5_m", "min clearance p5 (m)", "{:.3f}"),
    ("min_clearance_p50_m", "min clearance p50 (m)", "{:.3f}"),
    ("contacts", "contacts", "{}"),
    ("flights_with_contact", "flights with a contact", "{}"),
    ("detection_rate_mean", "detection rate (mean)", "{:.1%}"),
    ("intent_delivered", "intent delivered", "{:.1%}"),
    ("intent_delivered_p10", "  p10 over flights", "{:.1%}"),
    ("intent_delivered_min", "  worst flight", "{:.1%}"),
    ("stalled_share", "stalled / stick deflected", "{:.2%}"),
    ("stalled_s_max", "  longest stall in a flight (s)", "{:.2f}"),
)


def _pct(x: float | None, digits: int) -> str:
    return "-" if x is None else f"{100.0 * x:.{digits}f}%"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of campaign."""
    p.add_argument("--runs", type=int, default=200, help="random flights (each flown per law)")
    p.add_argument("--seed", type=int, default=1, help="campaign seed (same seed = same flights)")
    p.add_argument("--law", choices=("paper", "barrier", "both"), default="both")
    p.add_argument("--duration", type=float, default=60.0, help="seconds per flight")
    p.add_argument("--out", default="campaign.csv", help="CSV file, one row per flight")
    p.add_argument("--logs", default=None, help="also write every flight's logs into DIR")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--config", default=None, help="base daemon config (default config/sitl.yaml)")


def format_table(per_law: dict[str, dict[str, Any]]) -> str:
    """The side-by-side summary table."""
    laws = list(per_law)
    width = 28
    lines = [f"{'':{width}}" + "".join(f"{law:>12}" for law in laws)]
    for key, label, fmt in TABLE_ROWS:
        cells = []
        for law in laws:
            v = per_law[law].get(key)
            cells.append(f"{'-' if v is None else fmt.format(v):>12}")
        lines.append(f"{label:{width}}" + "".join(cells))
    return "\n".join(lines)


def main(args: argparse.Namespace) -> int:
    """Fly the campaign, write the CSV, print the table."""
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from tqdm import tqdm

    from companiond.config import load_config
    from companiond.sim.metrics import aggregate, aggregate_intent
    from companiond.sim.montecarlo import BASE_CONFIG, Job, default_workers, fly_job, laws_of

    if args.runs < 1:
        print("campaign: --runs must be >= 1", file=sys.stderr)
        return 2
    if not 1.0 <= args.duration <= 3600.0:
        print("campaign: --duration must be in [1, 3600] s", file=sys.stderr)
        return 2
    base = args.config or str(BASE_CONFIG)
    load_config(base)  # a broken base config: cli.main reports it (exit 2) before any flight
    laws = laws_of(args.law)
    jobs = [
        Job(args.seed, run, law, args.duration, base, args.logs)
        for run in range(args.runs)
        for law in laws
    ]
    workers = args.workers or default_workers()
    t0 = time.monotonic()
    rows: list[dict[str, Any]] = []
    errors = 0
    bar = tqdm(total=len(jobs), desc="campaign", unit="flight", file=sys.stderr)
    if workers <= 1:
        for job in jobs:
            rows.append(fly_job(job))
            bar.update(1)
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futs = {pool.submit(fly_job, j): j for j in jobs}
            for fut in as_completed(futs):
                try:
                    rows.append(fut.result())
                except Exception as exc:  # a crashed flight is reported, never silently dropped
                    errors += 1
                    j = futs[fut]
                    print(f"campaign: run {j.run} law {j.law} failed: {exc!r}", file=sys.stderr)
                bar.update(1)
    bar.close()
    wall = time.monotonic() - t0
    rows.sort(key=lambda r: (r["run"], r["law"]))
    if rows:
        keys: list[str] = []
        for r in rows:
            for k in r:
                if k not in keys:
                    keys.append(k)
        with open(args.out, "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=keys)
            w.writeheader()
            for r in rows:
                w.writerow(r)
    per_law = {law: aggregate(r for r in rows if r["law"] == law) for law in laws}
    by_pilot = {
        law: {
            p: {
                "flights": sum(1 for r in rows if r["law"] == law and r["pilot"] == p),
                "breaches_over_0.1m": sum(
                    1
                    for r in rows
                    if r["law"] == law and r["pilot"] == p and float(r["breaches_deepest_m"]) > 0.1
                ),
                "contacts": sum(
                    int(r["contacts"]) for r in rows if r["law"] == law and r["pilot"] == p
                ),
                **aggregate_intent(r for r in rows if r["law"] == law and r["pilot"] == p),
            }
            for p in sorted({str(r["pilot"]) for r in rows})
        }
        for law in laws
    }
    result = {
        "runs": args.runs,
        "seed": args.seed,
        "duration_s": args.duration,
        "workers": workers,
        "wall_s": round(wall, 1),
        "failed_flights": errors,
        "csv": args.out,
        "laws": per_law,
        "by_pilot": by_pilot,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"campaign: {args.runs} random flights x {len(laws)} law(s), {args.duration:g} s each, "
            f"seed {args.seed}, {workers} workers, {wall:.0f} s wall -> {args.out}"
        )
        print(format_table(per_law))
        print(
            "per pilot: flights / breaches deeper than 0.1 m / contacts / intent delivered / "
            "stalled share"
        )
        for p in sorted({str(r["pilot"]) for r in rows}):
            cells = "".join(
                f"{by_pilot[law][p]['flights']:>5} /{by_pilot[law][p]['breaches_over_0.1m']:>3} /"
                f"{by_pilot[law][p]['contacts']:>3} /"
                f"{_pct(by_pilot[law][p].get('intent_delivered'), 1):>7} /"
                f"{_pct(by_pilot[law][p].get('stalled_share'), 2):>7}  "
                for law in laws
            )
            print(f"  {p:<26}{cells}")
        if errors:
            print(f"{errors} flight(s) failed (see above)")
    return 1 if errors else 0
