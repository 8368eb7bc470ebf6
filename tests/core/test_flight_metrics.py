"""The shared flight-figure definitions (companiond.core.flight_metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companiond.core import flight_metrics as fm


def test_breach_is_a_contiguous_interval_below_r_z() -> None:
    """Two separate dips below r_z are two breaches with their own depth and duration."""
    t = np.arange(10.0)
    r = np.array([3.0, 2.5, 1.8, 1.5, 2.2, 3.0, 1.9, 1.9, 2.0, 3.0])
    found = fm.breaches(t, r, 2.0)
    assert [(b.start_s, b.end_s) for b in found] == [(2.0, 4.0), (6.0, 8.0)]
    assert found[0].depth_m == pytest.approx(0.5, abs=1e-12)
    assert found[1].depth_m == pytest.approx(0.1, abs=1e-12)
    st = fm.breach_stats(found)
    assert (st.count, st.longest_s, st.total_s) == (2, 2.0, 4.0)
    assert st.deepest_m == pytest.approx(0.5, abs=1e-12)


def test_range_equal_to_r_z_is_not_a_breach() -> None:
    """Touching the protection radius exactly is not inside it (strict range < r_z)."""
    assert fm.breaches([0.0, 1.0, 2.0], [2.5, 2.0, 2.5], 2.0) == []


def test_breach_open_at_the_end_ends_at_the_last_sample() -> None:
    """A series that ends inside the zone closes the breach at its last sample."""
    (b,) = fm.breaches([0.0, 1.0, 2.0, 3.0], [3.0, 1.0, 1.2, 1.1], 2.0)
    assert (b.start_s, b.end_s) == (1.0, 3.0)
    assert b.depth_m == pytest.approx(1.0, abs=1e-12)


def test_nan_ranges_are_skipped_not_ending_a_breach() -> None:
    """A missing range inside a breach neither ends it nor starts a second one."""
    found = fm.breaches([0.0, 1.0, 2.0, 3.0, 4.0], [3.0, 1.5, math.nan, 1.6, 3.0], 2.0)
    assert len(found) == 1
    assert (found[0].start_s, found[0].end_s) == (1.0, 4.0)


def test_breach_degenerate_inputs() -> None:
    """Empty series: no breach; mismatched, 2-D or backwards series and r_z <= 0 raise."""
    assert fm.breaches([], [], 2.0) == []
    assert fm.breach_stats([]) == fm.BreachStats(0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        fm.breaches([0.0, 1.0], [1.0], 2.0)
    with pytest.raises(ValueError):
        fm.breaches([1.0, 0.0], [1.0, 1.0], 2.0)
    with pytest.raises(ValueError):
        fm.breaches([0.0], [1.0], 0.0)


def test_clearance_subtracts_both_radii_or_is_unknown() -> None:
    """clearance = range - pole radius - vehicle radius; None if either radius is unknown."""
    c = fm.clearance_m([2.0, 0.5], 0.2, 0.5)
    assert c is not None
    np.testing.assert_allclose(c, [1.3, -0.2], atol=1e-12)
    assert fm.clearance_m([2.0], None, 0.5) is None
    assert fm.clearance_m([2.0], 0.2, None) is None


def test_time_in_states_sums_to_the_span_plus_one_period() -> None:
    """Each sample holds until the next; the last for the median period."""
    t = [0.0, 1.0, 2.0, 4.0]
    got = fm.time_in_states_s(t, [1, 1, 3, 1])
    assert got == {1: 2.0 + 1.0, 3: 2.0}
    assert fm.time_in_states_s([], []) == {}


def test_a_gap_in_the_samples_is_not_time_in_a_state() -> None:
    """A 60 s hole between 0.02 s samples (clock jump, logging stopped) counts 10 periods only."""
    t = np.concatenate([np.arange(5) * 0.02, 60.0 + np.arange(5) * 0.02])
    got = fm.time_in_states_s(t, [0] * 5 + [2] * 5)
    assert got[0] == pytest.approx(4 * 0.02 + 10 * 0.02, abs=1e-9)
    assert got[2] == pytest.approx(5 * 0.02, abs=1e-9)
    with pytest.raises(ValueError):
        fm.time_in_states_s([0.0, 1.0], [1])


def test_missed_detection_gaps_only_between_detections() -> None:
    """Misses before the first and after the last detection are not gaps."""
    t = np.arange(9.0) * 0.1
    hit = [False, True, False, False, True, True, False, True, False]
    gaps = fm.missed_detection_gaps(t, hit)
    assert [(g.missed, round(g.start_s, 9), round(g.end_s, 9)) for g in gaps] == [
        (2, 0.2, 0.4),
        (1, 0.6, 0.7),
    ]
    assert fm.missed_detection_gaps(t, [False] * 9) == []
    window = fm.detection_window(hit)
    assert window == slice(1, 8)
    assert fm.detection_rate(np.asarray(hit)[window]) == pytest.approx(4 / 7, abs=1e-12)
    assert fm.detection_rate(hit) == pytest.approx(4 / 9, abs=1e-12)
    assert fm.detection_window([False, False]) is None
    assert fm.detection_rate([]) is None


def test_percentiles_ignore_nan_and_are_none_when_empty() -> None:
    """Latency percentiles skip missing values."""
    p = fm.percentiles([1.0, math.nan, 3.0, 2.0])
    assert p == {"p50": 2.0, "p90": pytest.approx(2.8), "p99": pytest.approx(2.98), "max": 3.0}
    assert fm.percentiles([math.nan]) is None
    assert fm.nanmin_or_none([math.nan, 4.0, 3.0]) == 3.0
    assert fm.nanmin_or_none([]) is None
