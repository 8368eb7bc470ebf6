"""Accuracy suite subset (seeded, generated scenes): the detection targets hold.

The full suite (500 + 100 scenes) runs as ``companiond bench perception --accuracy``; this subset
asserts the same targets on 80 scenes with a pole and 30 without.
"""

from __future__ import annotations

import pytest

from companiond.config.perception import PerceptionConfig
from companiond.tools.bench_perception import accuracy_suite

SEED = 11  # not the benchmark's default seed (3): the subset is an independent sample


@pytest.fixture(scope="module")
def summary() -> dict:  # type: ignore[type-arg]
    _, s = accuracy_suite(PerceptionConfig(), SEED, n_pole=80, n_empty=30)
    return s


def test_detection_rate(summary) -> None:  # type: ignore[no-untyped-def]
    """At least 99% of the scenes with >= 200 valid pole pixels are detected."""
    ours = summary["ours"]
    assert ours["eligible"] >= 70
    assert ours["detection_rate"] >= 0.99


def test_range_error_p95(summary) -> None:  # type: ignore[no-untyped-def]
    """Range to the centreline: 95th percentile error <= 3 cm."""
    assert summary["ours"]["range_err_p95_m"] <= 0.03


def test_bearing_error_p95(summary) -> None:  # type: ignore[no-untyped-def]
    """Bearing to the centreline: 95th percentile error <= 0.5 deg."""
    assert summary["ours"]["bearing_err_p95_deg"] <= 0.5


def test_false_detections(summary) -> None:  # type: ignore[no-untyped-def]
    """At most 0.5% of the scenes without a pole report one (none of 30 here)."""
    assert summary["ours"]["false_detection_rate"] <= 0.005


def test_paper_peak_bin_is_worse(summary) -> None:  # type: ignore[no-untyped-def]
    """The paper's raw peak bin on the same clouds misses the range target (the baseline)."""
    assert summary["paper"]["range_err_p95_m"] > 0.05
