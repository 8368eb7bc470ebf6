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


# --- usability ------------------------------------------------------------------------------------

CFG = fm.default_control_config(2.0)


def test_deliverable_request_removes_only_the_excess_approach() -> None:
    """Pole known: the approach above the bound is removed, tangential and outward kept; no pole:
    the speed is limited to the bound; a NaN request is zero."""
    req = np.array([[2.0, 1.0], [-1.0, 0.5], [2.0, 0.0], [np.nan, 0.0]])
    pdir = np.array([[1.0, 0.0], [1.0, 0.0], [np.nan, np.nan], [1.0, 0.0]])
    bound = np.array([0.5, 0.0, 0.4, 0.1])
    got = fm.deliverable_request(req, pdir, bound)
    np.testing.assert_allclose(got, [[0.5, 1.0], [-1.0, 0.5], [0.4, 0.0], [0.0, 0.0]], atol=1e-12)


def test_intent_counts_states_1_to_3_and_caps_over_delivery() -> None:
    """Delivered over deliverable in States 1-3 only; flying faster than asked counts as asked;
    Manual and State 4 samples are left out."""
    t = np.arange(6.0)
    state = [0, 2, 2, 2, 4, 2]
    req = np.tile([1.0, 0.0], (6, 1))
    vel = np.array([[5.0, 0.0], [1.0, 0.0], [3.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.5, 0.0]])
    none = np.full((6, 2), np.nan)
    it = fm.intent(t, state, req, vel, none, np.full(6, np.inf), 2.0)
    assert it.asked_m == pytest.approx(4.0)
    assert it.delivered_m == pytest.approx(1.0 + 1.0 + 0.0 + 0.5)
    assert it.intent_delivered == pytest.approx(2.5 / 4.0)


def test_stall_needs_deflection_a_deliverable_request_and_no_motion() -> None:
    """Stalled: stick > 30 % of full, deliverable >= 0.1 m/s, vehicle < 0.1 m/s; pushing at the
    pole where the bound is 0 is not a stall (nothing deliverable)."""
    t = np.arange(4.0)
    req = np.array([[1.0, 0.0], [1.0, 0.0], [0.4, 0.0], [1.0, 0.0]])
    vel = np.zeros((4, 2))
    pdir = np.array([[np.nan, np.nan], [1.0, 0.0], [np.nan, np.nan], [np.nan, np.nan]])
    bound = np.array([np.inf, 0.0, np.inf, np.inf])
    it = fm.intent(t, [1, 3, 2, 4], req, vel, pdir, bound, 2.0)
    assert it.stalled_s == pytest.approx(1.0)  # sample 0 only (1: bound 0, 2: 20 %, 3: S4)
    assert it.deflected_s == pytest.approx(2.0)  # samples 0 and 1


def test_stalls_are_split_by_what_held_the_vehicle() -> None:
    """stalled_by_s gives each stalled sample's cause and sums to stalled_s; no causes: None."""
    t = np.arange(5.0)
    req = np.tile([1.0, 0.0], (5, 1))
    vel = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
    pdir = np.full((5, 2), np.nan)
    bound = np.full(5, np.inf)
    causes = ["unseen_space", "pole", "unseen_space", "pole", "none"]
    it = fm.intent(t, [2, 2, 3, 2, 1], req, vel, pdir, bound, 2.0, causes)
    assert it.stalled_by_s is not None
    # sample 3 moves (no stall), so its cause counts nothing
    assert it.stalled_by_s["unseen_space"] == pytest.approx(2.0, abs=1e-12)
    assert it.stalled_by_s["pole"] == pytest.approx(1.0, abs=1e-12)
    assert it.stalled_by_s["none"] == pytest.approx(1.0, abs=1e-12)
    assert sum(it.stalled_by_s.values()) == pytest.approx(it.stalled_s, abs=1e-12)
    # what was not delivered, by the same causes, adds up to asked - delivered
    assert it.lost_by_m is not None
    assert sum(it.lost_by_m.values()) == pytest.approx(it.asked_m - it.delivered_m, abs=1e-12)
    assert it.lost_by_m["pole"] == pytest.approx(1.0, abs=1e-12)  # sample 3 was delivered
    assert fm.intent(t, [2] * 5, req, vel, pdir, bound, 2.0).stalled_by_s is None


def test_stall_cause_order_and_degenerate_input() -> None:
    """The first matching cause wins (unseen space, T-zone, column, pole, State 1, none); a NaN
    scale is no evidence; unknown or mismatched causes are rejected."""
    assert fm.stall_cause(2, ["column 3", "unseen space"], True, 0.1) == "unseen_space"
    assert fm.stall_cause(3, ["column 3", "wire box exit"], True, 0.1) == "tzone"
    assert fm.stall_cause(1, ["crossarm disc"], False, 1.0) == "tzone"
    assert fm.stall_cause(2, ["column 1"], False, 1.0) == "column"
    assert fm.stall_cause(3, [], False, 0.5) == "pole"
    assert fm.stall_cause(2, [], True, 1.0) == "pole"
    assert fm.stall_cause(2, [], False, math.nan) == "none"
    assert fm.stall_cause(1, [], False, 0.2) == "state1"
    assert fm.stall_cause(0, [], False, 1.0) == "none"
    t, req, vel = np.arange(2.0), np.ones((2, 2)), np.zeros((2, 2))
    pdir, bound = np.full((2, 2), np.nan), np.full(2, np.inf)
    with pytest.raises(ValueError, match="unknown stall causes"):
        fm.intent(t, [2, 2], req, vel, pdir, bound, 2.0, ["pole", "gremlins"])
    with pytest.raises(ValueError, match="differ in length"):
        fm.intent(t, [2, 2], req, vel, pdir, bound, 2.0, ["pole"])


def test_approach_bounds_follow_the_barrier_and_the_state_1_guard() -> None:
    """Pole known: v_max(d) with the measured approach; State 1 without a pole: the State-1
    speed; Manual without a pole: no bound."""
    from companiond.core.control.laws import (
        barrier_distance_m,
        no_detection_speed_m_s,
        v_max_m_s,
    )

    got = fm.approach_bounds_m_s(CFG, [2, 1, 0], [3.0, np.nan, np.nan], [0.5, 0.0, 0.0])
    assert got[0] == pytest.approx(v_max_m_s(CFG, barrier_distance_m(CFG, 3.0, 0.5)))
    assert got[1] == pytest.approx(no_detection_speed_m_s(CFG))
    assert got[2] == math.inf


def test_stick_segments_path_and_arc_of_an_orbit() -> None:
    """A constant lateral stick flown as a quarter circle of radius 2 m: one segment, path and
    along-request ~pi m, arc -90 deg (counter-clockwise seen from above), range 2 m."""
    n = 101
    t = np.linspace(0.0, 2.0, n)
    ang = np.linspace(math.pi, math.pi / 2, n)  # from west of the pole to north of it
    pos = np.stack([2.0 * np.cos(ang), 2.0 * np.sin(ang)], axis=1) * [1.0, -1.0]
    vel = np.gradient(pos, t, axis=0)
    yaw = np.arctan2(-pos[:, 1], -pos[:, 0])  # nose on the pole
    speed = float(np.median(np.hypot(vel[:, 0], vel[:, 1])))
    side = float(np.sign(np.median(-np.sin(yaw) * vel[:, 0] + np.cos(yaw) * vel[:, 1])))
    stick = np.tile([0.0, side * speed], (n, 1))
    (seg,) = fm.stick_segments(t, stick, yaw, pos, vel, np.full(n, 2.0), (0.0, 0.0), 1.0)
    assert seg.flown_m == pytest.approx(math.pi, rel=0.03)
    assert seg.along_m == pytest.approx(math.pi, rel=0.03)
    assert abs(seg.arc_deg) == pytest.approx(90.0, rel=0.03)
    assert (seg.range_min_m, seg.range_max_m) == (2.0, 2.0)
    assert fm.stick_segments(t, np.zeros((n, 2)), yaw, pos, vel, np.full(n, 2.0), None) == []


def test_intent_rejects_bad_series() -> None:
    """Mismatched lengths, time going backwards or a non-positive full stick raise."""
    with pytest.raises(ValueError):
        fm.intent([0.0, 1.0], [2], np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)), [1, 1], 2)
    with pytest.raises(ValueError):
        z = np.zeros((2, 2))
        fm.intent([1.0, 0.0], [2, 2], z, z, z, [1.0, 1.0], 2.0)
    with pytest.raises(ValueError):
        z = np.zeros((2, 2))
        fm.intent([0.0, 1.0], [2, 2], z, z, z, [1.0, 1.0], 0.0)


def test_inside_runs_finds_every_run_and_handles_the_edges() -> None:
    """Runs of True as (first, last) indices: none, one at each end, all, and an empty series."""
    from companiond.core.flight_metrics import inside_runs

    assert inside_runs([True, False, True, True, False, True]) == [(0, 0), (2, 3), (5, 5)]
    assert inside_runs([False, False]) == []
    assert inside_runs([True, True, True]) == [(0, 2)]
    assert inside_runs([]) == []


def test_blind_nothing_is_deliverable_even_with_a_pole_known() -> None:
    """No camera delivering frames: the bound is 0 on the whole request in any state, so a
    lateral request beside a known pole is not deliverable (and not a stall)."""
    n = 4
    it, _ = fm.usability(
        CFG,
        np.arange(float(n)),
        [2] * n,
        np.tile([0.0, 1.0], (n, 1)),
        np.zeros(n),
        np.full(n, 3.0),
        np.zeros(n),
        np.zeros((n, 2)),
        np.zeros((n, 2)),
        blind=[True, True, False, False],
    )
    assert it.asked_m == pytest.approx(2.0, abs=1e-12)  # the two seeing samples only
    assert it.stalled_s == pytest.approx(2.0, abs=1e-12)
    bound = fm.approach_bounds_m_s(CFG, [2, 1, 0], [3.0, np.nan, np.nan], [0.0] * 3, [True] * 3)
    assert list(bound) == [0.0, 0.0, 0.0]


def test_cause_lines_name_only_the_causes_that_held_and_none_without_a_split() -> None:
    """The shared "held by" / "not delivered" formatters: zero causes are left out, shares are of
    the deliverable path, and no line at all without a split or a deliverable request."""
    assert (
        fm.format_held_by({"tzone": 1.5, "pole": 0.0, "none": 0.25}) == "tzone 1.50 s, none 0.25 s"
    )
    assert fm.format_held_by({"pole": 0.0}) is None and fm.format_held_by(None) is None
    lost = {"unseen_space": 2.0, "tzone": 0.001, "none": 0.5}
    assert fm.format_not_delivered(lost, 10.0) == "unseen_space 20.0 %, none 5.0 %"
    assert fm.format_not_delivered({"tzone": 0.0}, 10.0) == "none"
    assert fm.format_not_delivered(lost, 0.0) is None and fm.format_not_delivered(None, 5.0) is None
    assert set(fm.CAUSE_LABELS) == set(fm.STALL_CAUSES)
