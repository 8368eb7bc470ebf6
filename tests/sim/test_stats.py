"""Campaign bounds: Clopper-Pearson upper bounds, flights still needed, bootstrap intervals."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from companiond.sim import stats


def test_upper_bound_with_no_event_is_the_closed_form() -> None:
    """k = 0: the bound is 1 - 0.05^(1/n) (0.746 % for 400 flights, the rule of three's 3/n)."""
    for n in (1, 10, 400, 30_000):
        assert stats.rate_upper_bound(0, n) == pytest.approx(1 - 0.05 ** (1 / n), rel=1e-9)
    assert stats.rate_upper_bound(0, 400) == pytest.approx(0.007461, abs=1e-6)


def _binom_cdf(k: int, n: int, p: float) -> float:
    return sum(math.comb(n, i) * p**i * (1 - p) ** (n - i) for i in range(k + 1))


def test_upper_bound_with_events_is_where_k_or_fewer_become_5_percent_likely() -> None:
    """The bound U solves P(X <= k | n, U) = 0.05 (its definition, checked with the binomial sum
    itself); all events: 1; no flights: None; bad input raises."""
    for k, n in ((1, 100), (5, 50), (3, 1000)):
        u = stats.rate_upper_bound(k, n)
        assert u is not None
        assert _binom_cdf(k, n, u) == pytest.approx(0.05, abs=1e-9)
    assert stats.rate_upper_bound(3, 3) == 1.0
    assert stats.rate_upper_bound(0, 0) is None
    with pytest.raises(ValueError):
        stats.rate_upper_bound(5, 4)
    with pytest.raises(ValueError):
        stats.rate_upper_bound(0, 4, confidence=1.0)


def test_flights_needed_is_the_smallest_total_that_reaches_the_target() -> None:
    """0 breaches in 400: 29,556 more flights bound the rate at 1e-4 (29,956 in all), one fewer
    does not; with events the same holds; a target already met needs 0."""
    need = stats.flights_needed(0, 400, 1e-4)
    assert need == 29_556
    for k, n, target in ((0, 400, 1e-4), (2, 1000, 1e-3), (1, 10, 0.05)):
        need = stats.flights_needed(k, n, target)
        assert need is not None
        assert stats.rate_upper_bound(k, n + need) <= target  # type: ignore[operator]
        assert stats.rate_upper_bound(k, n + need - 1) > target  # type: ignore[operator]
    assert stats.flights_needed(0, 100_000, 1e-4) == 0
    with pytest.raises(ValueError):
        stats.flights_needed(0, 10, 0.0)


def test_bootstrap_interval_is_reproducible_and_brackets_the_percentile() -> None:
    """The same values give the same interval; it contains the sample percentile; fewer than two
    finite values give None."""
    v = np.random.default_rng(3).normal(1.0, 0.3, 300)
    a = stats.percentile_interval(v, 5.0)
    assert a == stats.percentile_interval(v.copy(), 5.0)
    assert a is not None and a[0] <= np.percentile(v, 5.0) <= a[1]
    assert stats.percentile_interval([1.0, math.nan], 50.0) is None
    same = stats.percentile_interval([0.7] * 20, 50.0)
    assert same == (0.7, 0.7)


def _rows(n: int) -> list[dict[str, object]]:
    rng = np.random.default_rng(1)
    return [
        {
            "run": i,
            "law": law,
            "pilot": ("full_stick", "diagonal")[i % 2],
            "breaches_deepest_m": float(rng.uniform(0.0, 0.15)),
            "breaches_count": 1,
            "min_clearance_m": float(rng.uniform(0.2, 2.0)),
            "contacts": int(i % 17 == 0),
            "detection_rate": 0.9,
        }
        for i in range(n)
        for law in ("barrier", "paper")
    ]


def test_summary_is_a_function_of_the_rows_not_their_order() -> None:
    """Shuffled rows give the identical summary; per-pilot bounds come with counts."""
    rows = _rows(60)
    shuffled = rows[:]
    random.Random(4).shuffle(shuffled)
    a = stats.summarise(rows, ("barrier", "paper"), target_rate=1e-3)
    b = stats.summarise(shuffled, ("barrier", "paper"), target_rate=1e-3)
    assert a == b
    per_law, by_pilot = a
    k = per_law["barrier"]["breaches_over_0.1m"]
    assert per_law["barrier"]["breach_rate_upper_95"] == pytest.approx(
        stats.rate_upper_bound(k, 60), rel=1e-5
    )
    assert per_law["barrier"]["flights_needed_breach"] == stats.flights_needed(k, 60, 1e-3)
    lo, hi = per_law["barrier"]["min_clearance_p5_ci95_m"]
    assert lo <= per_law["barrier"]["min_clearance_p5_m"] <= hi
    assert by_pilot["paper"]["diagonal"]["flights"] == 30
    assert "contact_rate_upper_95" in by_pilot["paper"]["diagonal"]
