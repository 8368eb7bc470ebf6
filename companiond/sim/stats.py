"""What a campaign's rows bound: upper confidence bounds on rates, and intervals on percentiles.

- **Rate bounds** (Clopper-Pearson, one-sided): with ``k`` flights of ``n`` showing an event (a
  breach deeper than :data:`BREACH_DEPTH_M`, or a contact), the rate per flight is below
  ``beta.ppf(c, k + 1, n - k)`` with confidence ``c`` (exact for a binomial count; ``k = 0``
  gives ``1 - (1 - c)^(1/n)``, about ``3/n`` at 95 %: the rule of three). Flights are independent
  draws of the campaign's distribution, so the bound is on *that* distribution's rate: a claim
  about the field holds only as far as the campaign's scenarios cover it.
- **Flights needed** for a target rate: the smallest total ``n'`` whose bound, with no further
  event, is at or below the target; what is still to fly is ``n' - n``.
- **Percentile intervals**: the percentile bootstrap (``scipy.stats.bootstrap``) of the clearance
  percentiles, with a fixed generator seed and the rows in (run, law) order, so the same rows
  always give the same interval (a resumed campaign the same as an uninterrupted one).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from companiond.sim.metrics import aggregate, aggregate_intent

CONFIDENCE = 0.95
BREACH_DEPTH_M = 0.1  # a breach deeper than this counts against the bound
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 16  # fixed: the intervals are a function of the rows alone
CLEARANCE_PERCENTILES = (1.0, 5.0, 50.0)


def rate_upper_bound(k: int, n: int, confidence: float = CONFIDENCE) -> float | None:
    """One-sided Clopper-Pearson upper bound on a rate with ``k`` events in ``n`` trials (None for
    no trials)."""
    from scipy.stats import beta

    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if n < 0 or not 0 <= k <= max(n, 0):
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return None
    if k == n:
        return 1.0
    return float(beta.ppf(confidence, k + 1, n - k))


def flights_needed(
    k: int, n: int, target_rate: float, confidence: float = CONFIDENCE
) -> int | None:
    """How many more flights, none with an event, bring the bound at or below ``target_rate``
    (0 when it already is; None when no number can, i.e. never for ``target_rate`` in (0, 1))."""
    if not 0.0 < target_rate < 1.0:
        raise ValueError(f"target rate must be in (0, 1), got {target_rate}")

    def ok(total: int) -> bool:
        u = rate_upper_bound(k, total, confidence)
        return u is not None and u <= target_rate

    if ok(n):
        return 0
    lo, hi = max(n, k), max(2 * n, k + 1, 16)
    while not ok(hi):
        lo, hi = hi, 2 * hi
        if hi > 10**15:
            return None
    while hi - lo > 1:  # lo fails, hi passes
        mid = (lo + hi) // 2
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi - n


def percentile_interval(
    values: Sequence[float] | np.ndarray,
    q: float,
    confidence: float = CONFIDENCE,
    n_resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float] | None:
    """Two-sided percentile-bootstrap interval of the ``q``-th percentile of the finite values
    (None with fewer than 2)."""
    from scipy.stats import DegenerateDataWarning, bootstrap

    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size < 2:
        return None

    def stat(x: np.ndarray, axis: int) -> np.ndarray:
        return np.percentile(x, q, axis=axis)

    with warnings.catch_warnings():
        # every resample equal (e.g. a handful of identical flights): the interval is that value
        warnings.simplefilter("ignore", DegenerateDataWarning)
        res = bootstrap(
            (v,),
            stat,
            n_resamples=n_resamples,
            batch=max(1, 5_000_000 // v.size),
            vectorized=True,
            confidence_level=confidence,
            method="percentile",
            rng=np.random.default_rng(seed),
        )
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return None
    return (round(lo, 4), round(hi, 4))


def _num(v: Any) -> float:
    return math.nan if v in (None, "") else float(v)


def bounds(
    rows: Sequence[Mapping[str, Any]],
    confidence: float = CONFIDENCE,
    target_rate: float | None = None,
    with_intervals: bool = True,
) -> dict[str, Any]:
    """The bounds of one group of flights (a law, or a law and a pilot kind)."""
    n = len(rows)
    k_breach = sum(1 for r in rows if _num(r["breaches_deepest_m"]) > BREACH_DEPTH_M)
    k_contact = sum(1 for r in rows if int(r["contacts"]) > 0)
    pct = round(100 * confidence)
    out: dict[str, Any] = {
        f"breach_rate_upper_{pct}": _round(rate_upper_bound(k_breach, n, confidence)),
        f"contact_rate_upper_{pct}": _round(rate_upper_bound(k_contact, n, confidence)),
    }
    if target_rate is not None:
        out["target_rate"] = target_rate
        out["flights_needed_breach"] = flights_needed(k_breach, n, target_rate, confidence)
        out["flights_needed_contact"] = flights_needed(k_contact, n, target_rate, confidence)
    if with_intervals:
        clr = [_num(r["min_clearance_m"]) for r in rows]
        for q in CLEARANCE_PERCENTILES:
            ci = percentile_interval(clr, q, confidence)
            out[f"min_clearance_p{q:g}_ci{pct}_m"] = None if ci is None else list(ci)
    return out


def _round(x: float | None, nd: int = 6) -> float | None:
    return None if x is None else float(f"{x:.{nd}g}")


def summarise(
    rows: Iterable[Mapping[str, Any]],
    laws: Sequence[str],
    confidence: float = CONFIDENCE,
    target_rate: float | None = None,
) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, dict[str, Any]]]]:
    """(per law, per law and pilot kind) of a campaign's rows: the table's figures
    (:func:`companiond.sim.metrics.aggregate`) and the bounds. A function of the rows alone
    (their order does not matter: they are sorted by (run, law) first)."""
    ordered = sorted(rows, key=lambda r: (int(r["run"]), str(r["law"])))
    per_law: dict[str, dict[str, Any]] = {}
    by_pilot: dict[str, dict[str, dict[str, Any]]] = {}
    pilots = sorted({str(r["pilot"]) for r in ordered})
    for law in laws:
        lr = [r for r in ordered if r["law"] == law]
        per_law[law] = aggregate(lr)
        if lr:
            per_law[law].update(bounds(lr, confidence, target_rate))
        by_pilot[law] = {}
        for p in pilots:
            pr = [r for r in lr if str(r["pilot"]) == p]
            by_pilot[law][p] = {
                "flights": len(pr),
                "breaches_over_0.1m": sum(
                    1 for r in pr if _num(r["breaches_deepest_m"]) > BREACH_DEPTH_M
                ),
                "contacts": sum(int(r["contacts"]) for r in pr),
                "flights_with_contact": sum(1 for r in pr if int(r["contacts"]) > 0),
                **(bounds(pr, confidence, None, with_intervals=False) if pr else {}),
                **aggregate_intent(pr),
            }
    return per_law, by_pilot
