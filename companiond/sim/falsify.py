"""The search for the worst flight: CMA-ES over the campaign's scenario space, on an engine.

The space is the unit cube of :data:`companiond.sim.montecarlo.SPACE` (one coordinate per draw of a
campaign flight: scene, distractor, vehicle, r_z, pilot kind and its stick fractions and timing,
start pose, wind and gusts, latency, holes, dropout bursts, link delay; a categorical draw is an
equal slice of [0, 1)), so a uniform point *is* a campaign flight and the search moves through
exactly the flights the campaign could draw. The objective is the flight's minimum clearance
(lower is worse). The noise seed (render noise, turbulence and gust times, dropout burst times) is
fixed for the whole search, drawn from the search seed: the objective is then a deterministic
function of the point, which CMA-ES needs, and the flight found replays exactly from its
scenario file.

CMA-ES (``cma``, by the method's author): derivative-free, invariant to monotone transforms of the
objective (only the ranking of clearances matters), with box bounds built in, and an ask/tell
loop whose whole population is one batch for the engine (each generation flies in parallel).
The first :data:`WARMUP_FRACTION` of the budget are uniform points (campaign flights with the
search's noise seed) and CMA-ES starts from the worst of them with a step of :data:`SIGMA0`;
when a run converges it restarts with a doubled population (IPOP), alternately from the worst
flight so far (refine it) and from the next of the warm-up's :data:`STARTS` worst (another basin:
a step that crosses a categorical draw's slice, such as the pilot kind, lands in another kind of
flight, so one basin's refinement alone can stall on a shallow plateau), until the budget is
spent.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from companiond.sim.engines import Engine
from companiond.sim.montecarlo import (
    NOISE_SEED_MAX,
    SPACE,
    Job,
    ScenarioParams,
    fly_job,
    params_from_unit,
)

SIGMA0 = 0.1  # initial step size, in units of the cube's side
STARTS = 4  # restarts alternate with fresh starts from the warm-up's this many worst flights
WARMUP_FRACTION = 0.25
WORST_OBJECTIVE = 1e3  # a flight with no clearance figure (no pole) ranks last


@dataclass(frozen=True)
class Evaluation:
    """One flown candidate: its point, parameters and row."""

    index: int
    x: tuple[float, ...]
    params: ScenarioParams
    row: dict[str, Any]

    @property
    def clearance_m(self) -> float:
        """The objective: the flight's minimum clearance (m)."""
        return objective(self.row)


def objective(row: dict[str, Any]) -> float:
    """Minimum clearance of a row (``WORST_OBJECTIVE`` when there is none)."""
    v = row.get("min_clearance_m")
    if v is None or v == "" or not math.isfinite(float(v)):
        return WORST_OBJECTIVE
    return float(v)


def default_popsize(dims: int = len(SPACE)) -> int:
    """CMA-ES's default population, 4 + floor(3 ln n)."""
    return 4 + int(3 * math.log(dims))


def search_noise_seed(seed: int) -> int:
    """The noise seed every candidate of search ``seed`` flies with."""
    return int(np.random.default_rng([seed, 0xFA151F7]).integers(0, NOISE_SEED_MAX))


def fly_batch(
    engine: Engine, jobs: list[Job], on_row: Callable[[Job, dict[str, Any]], None] | None = None
) -> dict[int, dict[str, Any]]:
    """Fly ``jobs`` on the engine; rows by run index (a failed flight raises: a search cannot rank
    a candidate it has no figure for)."""
    out: dict[int, dict[str, Any]] = {}
    for job, row in engine.run(fly_job, jobs):
        if isinstance(row, BaseException):
            raise RuntimeError(f"candidate {job.run} ({job.law}) failed: {row!r}") from row
        out[job.run] = row
        if on_row is not None:
            on_row(job, row)
    return out


def search(
    engine: Engine,
    law: str,
    budget: int,
    base_config: str,
    duration_s: float,
    seed: int = 1,
    popsize: int | None = None,
    sigma0: float = SIGMA0,
    on_row: Callable[[Job, dict[str, Any]], None] | None = None,
) -> list[Evaluation]:
    """Spend ``budget`` flights under ``law`` looking for the lowest clearance; every evaluation,
    in the order flown (deterministic for a seed, whatever the engine)."""
    import cma

    if budget < 1:
        raise ValueError(f"budget must be >= 1, got {budget}")
    dims = len(SPACE)
    rng = np.random.default_rng([seed, 0xC3A])
    noise_seed = search_noise_seed(seed)
    pop = popsize or default_popsize(dims)
    evals: list[Evaluation] = []

    def fly(points: list[np.ndarray]) -> list[float]:
        cands = [(len(evals) + i, np.clip(x, 0.0, 1.0)) for i, x in enumerate(points)]
        jobs = [
            Job(seed, k, law, duration_s, base_config, None, params_from_unit(x, noise_seed))
            for k, x in cands
        ]
        rows = fly_batch(engine, jobs, on_row)
        for (k, x), job in zip(cands, jobs, strict=True):
            assert job.params is not None
            evals.append(Evaluation(k, tuple(float(v) for v in x), job.params, rows[k]))
        return [objective(rows[k]) for k, _ in cands]

    warmup = min(budget, max(1, int(WARMUP_FRACTION * budget)))
    fly([rng.uniform(0.0, 1.0, dims) for _ in range(warmup)])
    starts = sorted(evals, key=lambda e: e.clearance_m)[:STARTS]
    restart = 0
    while len(evals) < budget:
        if restart % 2 == 0 or len(starts) < 2:
            x0 = np.asarray(min(evals, key=lambda e: e.clearance_m).x)
        else:
            x0 = np.asarray(starts[(restart // 2) % (len(starts) - 1) + 1].x)
        restart += 1
        es = cma.CMAEvolutionStrategy(
            x0,
            sigma0,
            {
                "bounds": [0.0, 1.0],
                "popsize": pop,
                "seed": int(rng.integers(1, 2**31 - 1)),
                "verbose": -9,
                "tolfun": 1e-4,  # 0.1 mm of clearance: converged
            },
        )
        while not es.stop() and len(evals) < budget:
            xs = es.ask()
            n = min(len(xs), budget - len(evals))
            f = fly(list(xs[:n]))
            if n == len(xs):
                es.tell(xs, f)
        pop *= 2  # IPOP restart
    return evals


def random_flights(
    engine: Engine,
    law: str,
    budget: int,
    base_config: str,
    duration_s: float,
    seed: int = 1,
    on_row: Callable[[Job, dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """The baseline: the campaign's first ``budget`` flights of ``seed`` under ``law`` (the rows
    ``companiond campaign --seed S --runs N --law L`` flies)."""
    jobs = [Job(seed, run, law, duration_s, base_config, None) for run in range(budget)]
    rows = fly_batch(engine, jobs, on_row)
    return [rows[k] for k in sorted(rows)]


def worst(evals: Iterable[Evaluation], keep: int) -> list[Evaluation]:
    """The ``keep`` lowest-clearance evaluations (distinct points), lowest first."""
    out: list[Evaluation] = []
    seen: set[tuple[float, ...]] = set()
    for e in sorted(evals, key=lambda e: (e.clearance_m, e.index)):
        if e.x in seen:
            continue
        seen.add(e.x)
        out.append(e)
        if len(out) >= keep:
            break
    return out
