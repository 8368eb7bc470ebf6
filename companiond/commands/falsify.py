"""``companiond falsify``: search the campaign's scenario space for the lowest-clearance flight.

CMA-ES (:mod:`companiond.sim.falsify`) spends ``--budget`` flights per law on the engine; the same
number of the campaign's random flights (or ``--baseline FILE``, a campaign results file) is the
yardstick. The worst flights are written as scenario files that ``companiond sitl --scenario FILE
--lockstep`` replays to the same clearance, and each is replayed here once to prove it.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from companiond.adapters import console
from companiond.errors import CompaniondError, UsageError

HELP = "search the campaign's scenario space for the worst flight (CMA-ES), vs random flights"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of falsify."""
    p.add_argument("--law", choices=("paper", "barrier", "both"), default="both")
    p.add_argument("--budget", type=int, default=400, help="flights the search may fly, per law")
    p.add_argument("--seed", type=int, default=1, help="search seed (and the baseline's campaign)")
    p.add_argument("--duration", type=float, default=60.0, help="seconds per flight")
    p.add_argument("--engine", choices=("local", "ray"), default="local")
    p.add_argument("--address", default=None, help="with --engine ray: the cluster to join")
    p.add_argument("--workers", type=int, default=None, help="processes or Ray actors")
    p.add_argument("--popsize", type=int, default=None, help="CMA-ES population (default 4+3 ln n)")
    p.add_argument("--keep", type=int, default=3, help="worst flights written per law")
    p.add_argument("--out", default="falsify-out", help="directory for the scenario files and rows")
    p.add_argument(
        "--baseline",
        default=None,
        metavar="FILE",
        help="take the random flights from this campaign results file (same seed and duration) "
        "instead of flying them",
    )
    p.add_argument("--config", default=None, help="base daemon config (default config/sitl.yaml)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")


def _baseline_from(path: str, law: str, budget: int, seed: int, duration: float) -> list[Any]:
    from companiond.sim.results import read_results

    _, rows = read_results(path)
    mine = sorted(
        (r for r in rows if r["law"] == law and int(r["run"]) < budget), key=lambda r: r["run"]
    )
    if len(mine) < budget:
        raise UsageError(
            f"{path}: {len(mine)} {law} flights in runs 0..{budget - 1}, {budget} needed"
        )
    for r in mine:
        if int(r["campaign_seed"]) != seed or float(r["campaign_duration_s"]) != duration:
            raise UsageError(f"{path}: not campaign seed {seed} with {duration:g} s flights")
    return mine


def _recorder(journal: Any, bar: Any) -> Callable[[Any, dict[str, Any]], None]:
    def on_row(_job: Any, row: dict[str, Any]) -> None:
        journal.add(row)
        bar.update(1)

    return on_row


def main(args: argparse.Namespace) -> int:
    """Search each law, write the worst flights, replay them, report against random flights."""
    import yaml
    from tqdm import tqdm

    from companiond.config import load_config
    from companiond.sim import falsify, lockstep
    from companiond.sim.engines import make_engine
    from companiond.sim.montecarlo import (
        BASE_CONFIG,
        build_scenario,
        laws_of,
        same_flight,
        scenario_document,
        yaw_off_deg_of,
    )
    from companiond.sim.results import ResultsJournal
    from companiond.sim.scenario import load_scenario

    if args.budget < 1:
        raise UsageError("--budget must be >= 1")
    if not 1.0 <= args.duration <= 3600.0:
        raise UsageError("--duration must be in [1, 3600] s")
    if args.keep < 1:
        raise UsageError("--keep must be >= 1")
    if args.popsize is not None and args.popsize < 2:
        raise UsageError("--popsize must be >= 2")
    base_path = args.config or str(BASE_CONFIG)
    base = load_config(base_path)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    laws = laws_of(args.law)
    per_flight = 1 if args.baseline else 2
    bar = tqdm(
        total=args.budget * len(laws) * per_flight, desc="falsify", unit="flight", file=sys.stderr
    )
    report: dict[str, Any] = {
        "budget": args.budget,
        "seed": args.seed,
        "duration_s": args.duration,
        "engine": args.engine,
        "noise_seed": falsify.search_noise_seed(args.seed),
        "laws": {},
    }
    engine = make_engine(args.engine, args.workers, args.address)
    try:
        for law in laws:
            journal = ResultsJournal(out / f"search-{law}.csv")
            evals = falsify.search(
                engine,
                law,
                args.budget,
                base_path,
                args.duration,
                seed=args.seed,
                popsize=args.popsize,
                on_row=_recorder(journal, bar),
            )
            journal.close()
            if args.baseline:
                rand = _baseline_from(args.baseline, law, args.budget, args.seed, args.duration)
            else:
                rj = ResultsJournal(out / f"random-{law}.csv")
                rand = falsify.random_flights(
                    engine,
                    law,
                    args.budget,
                    base_path,
                    args.duration,
                    seed=args.seed,
                    on_row=_recorder(rj, bar),
                )
                rj.close()
            rand_best = min(rand, key=falsify.objective)
            found = []
            for i, ev in enumerate(falsify.worst(evals, args.keep), start=1):
                name = f"falsify-{law}-s{args.seed}-{i}"
                scn, _ = build_scenario(ev.params, args.duration, name=name)
                doc = scenario_document(
                    scn,
                    yaw_off_deg_of(ev.params),
                    law=law,
                    description=(
                        f"found by companiond falsify (seed {args.seed}, candidate {ev.index} of "
                        f"{args.budget}): min clearance {ev.clearance_m:.4f} m under {law}"
                    ),
                )
                path = out / f"worst-{law}-{i}.yaml"
                path.write_text(
                    f"# {doc['description']}\n" + yaml.safe_dump(doc, sort_keys=False),
                    encoding="utf-8",
                )
                back = load_scenario(path)
                if not same_flight(back, scn):
                    raise CompaniondError(f"{path}: does not load back to the flight found")
                cfg = back.config(base, law)
                summary, _ = lockstep.fly(back, cfg, seed=back.seed, record=False)
                replay = summary["min_clearance_m"]
                found.append(
                    {
                        "file": str(path),
                        "candidate": ev.index,
                        "min_clearance_m": ev.row["min_clearance_m"],
                        "replayed_min_clearance_m": replay,
                        "replay_exact": replay == ev.row["min_clearance_m"],
                        "breach_deepest_m": ev.row["breaches_deepest_m"],
                        "contacts": ev.row["contacts"],
                        "pilot": ev.row["pilot"],
                        "vehicle": ev.row["vehicle"],
                    }
                )
            best = found[0]
            report["laws"][law] = {
                "search_min_clearance_m": best["min_clearance_m"],
                "random_min_clearance_m": rand_best["min_clearance_m"],
                "random_worst_run": int(rand_best["run"]),
                "search_lower": falsify.objective(best) < falsify.objective(rand_best),
                "search_breaches_over_0.1m": sum(
                    1 for e in evals if float(e.row["breaches_deepest_m"]) > 0.1
                ),
                "random_breaches_over_0.1m": sum(
                    1 for r in rand if float(r["breaches_deepest_m"]) > 0.1
                ),
                "search_contacts": sum(1 for e in evals if int(e.row["contacts"]) > 0),
                "random_contacts": sum(1 for r in rand if int(r["contacts"]) > 0),
                "worst": found,
            }
    finally:
        bar.close()
        engine.close()
    if args.json:
        console.out(json.dumps(report))
    else:
        console.out(
            f"falsify: {args.budget} searched + {args.budget} random flights per law, "
            f"{args.duration:g} s each, seed {args.seed} (noise seed {report['noise_seed']}), "
            f"{engine.describe()} -> {out}"
        )
        for law, r in report["laws"].items():
            console.out(
                f"  {law:<8} lowest clearance: search {r['search_min_clearance_m']:.3f} m, "
                f"random {r['random_min_clearance_m']:.3f} m (run {r['random_worst_run']}); "
                f"breaches > 0.1 m: search {r['search_breaches_over_0.1m']}, random "
                f"{r['random_breaches_over_0.1m']}; flights with contact: search "
                f"{r['search_contacts']}, random {r['random_contacts']}"
            )
            for w in r["worst"]:
                same = "exact" if w["replay_exact"] else "DIFFERENT"
                console.out(
                    f"    {w['file']}: {w['min_clearance_m']:.4f} m ({w['pilot']}, "
                    f"{w['vehicle']}, breach {w['breach_deepest_m']:.3f} m, contacts "
                    f"{w['contacts']}); lockstep replay {w['replayed_min_clearance_m']:.4f} m "
                    f"({same})"
                )
    bad = [w for r in report["laws"].values() for w in r["worst"] if not w["replay_exact"]]
    if bad:
        raise CompaniondError(f"{len(bad)} worst flight(s) did not replay exactly: see above")
    breached = report["laws"].get("barrier", {}).get("worst", [])
    if breached and float(breached[0]["breach_deepest_m"]) > 0.1:
        console.warn(
            "falsify",
            f"barrier breached r_z by {float(breached[0]['breach_deepest_m']):.3f} m in "
            f"{breached[0]['file']}",
        )
    return 0
