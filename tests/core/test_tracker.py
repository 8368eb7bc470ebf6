"""Pole tracker: fresh detections, holds after misses, propagation with vehicle motion."""

from __future__ import annotations

import math

import pytest

from companiond.config.control import ControlConfig
from companiond.core.tracker import initial_tracker_state, update_tracker
from companiond.core.types import ColumnObservation, PoleObservation, VehicleState

# confirm_detections=1: these tests are about tracking and holding; confirmation is tested below
C = ControlConfig(
    protection_radius_m=2.0, detection_hold_s=1.0, detection_hold_range_m=6.0, confirm_detections=1
)


def veh(n: float = 0.0, e: float = 0.0, yaw: float = 0.0) -> VehicleState:
    return VehicleState(0.0, n, e, -5.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw)


def seen(t: float, r: float, b: float = 0.0) -> PoleObservation:
    return PoleObservation(time_s=t, detected=True, range_m=r, bearing_rad=b)


def test_fresh_detection_passes_through() -> None:
    """A fresh detection becomes the estimate, not held."""
    _st, est = update_tracker(C, initial_tracker_state(), 1.0, seen(1.0, 4.0, 0.3), veh())
    assert est is not None and not est.held
    assert (est.range_m, est.bearing_rad, est.last_seen_s) == pytest.approx(
        (4.0, 0.3, 1.0), abs=1e-12
    )


def test_close_pole_held_within_hold_time_then_dropped() -> None:
    """A miss holds a pole last seen closer than the hold range for detection_hold_s only."""
    st, _ = update_tracker(C, initial_tracker_state(), 1.0, seen(1.0, 4.0), veh())
    st, est = update_tracker(C, st, 1.5, PoleObservation.none(1.5), veh())
    assert est is not None and est.held and est.last_seen_s == 1.0
    st, est = update_tracker(C, st, 1.99, None, veh())
    assert est is not None and est.held
    st, est = update_tracker(C, st, 2.01, PoleObservation.none(2.01), veh())
    assert est is None


def test_held_expires_without_results() -> None:
    """A held pole with no further detector results still expires after detection_hold_s."""
    st, _ = update_tracker(C, initial_tracker_state(), 1.0, seen(1.0, 4.0), veh())
    st, _ = update_tracker(C, st, 1.1, PoleObservation.none(1.1), veh())
    st, est = update_tracker(C, st, 2.05, None, veh())
    assert est is None


def test_far_pole_dropped_at_first_miss() -> None:
    """A pole last seen at or beyond detection_hold_range_m is not held."""
    st, _ = update_tracker(C, initial_tracker_state(), 1.0, seen(1.0, 6.0), veh())
    st, est = update_tracker(C, st, 1.05, PoleObservation.none(1.05), veh())
    assert est is None


def test_hold_disabled() -> None:
    """detection_hold_s = 0 drops the pole at the first miss."""
    c = C.model_copy(update={"detection_hold_s": 0.0})
    st, _ = update_tracker(c, initial_tracker_state(), 1.0, seen(1.0, 3.0), veh())
    st, est = update_tracker(c, st, 1.02, None, veh())
    assert est is not None  # between detector results the estimate stays
    st, est = update_tracker(c, st, 1.03, PoleObservation.none(1.03), veh())
    assert est is None


def test_held_estimate_follows_vehicle_motion() -> None:
    """While held, range and bearing follow the vehicle's NED displacement and yaw change."""
    st, _ = update_tracker(C, initial_tracker_state(), 1.0, seen(1.0, 4.0, 0.0), veh())
    # move 1 m north (toward the pole) and 1 m east, yaw 10 deg right
    st, est = update_tracker(
        C, st, 1.5, PoleObservation.none(1.5), veh(1.0, 1.0, math.radians(10.0))
    )
    assert est is not None and est.held
    assert est.range_m == pytest.approx(math.hypot(3.0, 1.0), abs=1e-9)
    assert est.bearing_rad == pytest.approx(math.atan2(-1.0, 3.0) - math.radians(10.0), abs=1e-9)


def test_nonfinite_observation_is_a_miss() -> None:
    """NaN range or bearing counts as a miss, never as a pole at NaN."""
    st, est = update_tracker(C, initial_tracker_state(), 1.0, seen(1.0, math.nan), veh())
    assert est is None
    st, _ = update_tracker(C, st, 1.0, seen(1.0, 3.0), veh())
    st, est = update_tracker(C, st, 1.1, seen(1.1, 3.0, math.inf), veh())
    assert est is not None and est.held and est.range_m == pytest.approx(3.0)


def test_negative_range_is_no_detection() -> None:
    """A negative range (the paper's 'no detection' marker) is not a pole."""
    _, est = update_tracker(C, initial_tracker_state(), 1.0, seen(1.0, -1.0), veh())
    assert est is None


def test_no_vehicle_keeps_last_values() -> None:
    """Without a (finite) pose a held estimate keeps its last range and bearing."""
    st, _ = update_tracker(C, initial_tracker_state(), 1.0, seen(1.0, 3.0, 0.2), None)
    bad = veh(math.nan)
    st, est = update_tracker(C, st, 1.2, PoleObservation.none(1.2), bad)
    assert est is not None
    assert (est.range_m, est.bearing_rad) == pytest.approx((3.0, 0.2), abs=1e-12)


def test_clock_backwards_is_bounded() -> None:
    """A clock jump backwards re-dates the sighting: the hold still ends after hold_s."""
    st, _ = update_tracker(C, initial_tracker_state(), 100.0, seen(100.0, 3.0), veh())
    st, est = update_tracker(C, st, 10.0, PoleObservation.none(10.0), veh())
    assert est is not None and est.last_seen_s == 10.0
    st, est = update_tracker(C, st, 11.5, PoleObservation.none(11.5), veh())
    assert est is None


def test_held_pole_dropped_once_flown_beyond_hold_range() -> None:
    """A held pole is dropped as soon as its propagated range reaches detection_hold_range_m."""
    st, _ = update_tracker(C, initial_tracker_state(), 1.0, seen(1.0, 4.0), veh())
    st, est = update_tracker(C, st, 1.1, PoleObservation.none(1.1), veh(n=-1.5))
    assert est is not None and est.held and est.range_m == pytest.approx(5.5, abs=1e-9)
    st, est = update_tracker(C, st, 1.2, PoleObservation.none(1.2), veh(n=-2.0))
    assert est is None


def _sight(t: float, r: float, b: float = 0.0) -> PoleObservation:
    return PoleObservation(time_s=t, detected=True, range_m=r, bearing_rad=b)


def test_new_pole_needs_confirming_sightings() -> None:
    """With confirm_detections 3 a new pole is accepted on the third sighting agreeing within
    0.5 m inside confirm_window_s; two alone give no pole."""
    cfg = C.model_copy(update={"confirm_detections": 3, "confirm_window_s": 0.5})
    st = initial_tracker_state()
    v = VehicleState(0.0, 0.0, 0.0, -5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    outs = []
    for i, t in enumerate((0.0, 0.033, 0.066)):
        st, est = update_tracker(cfg, st, t, _sight(t, 3.0 + 0.01 * i), v)
        outs.append(est)
    assert outs[0] is None and outs[1] is None
    assert outs[2] is not None and outs[2].range_m == pytest.approx(3.02, abs=1e-12)


def test_scattered_sightings_do_not_confirm() -> None:
    """Sightings too far apart in position (> 0.5 m) or in time (> window) never make a pole;
    misses in between do not either."""
    cfg = C.model_copy(update={"confirm_detections": 3, "confirm_window_s": 0.5})
    v = VehicleState(0.0, 0.0, 0.0, -5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    st = initial_tracker_state()
    for t, r in ((0.0, 3.0), (0.03, 4.0), (0.06, 3.0), (0.1, 5.0)):  # position jumps
        st, est = update_tracker(cfg, st, t, _sight(t, r), v)
        assert est is None
    st = initial_tracker_state()
    for t in (0.0, 0.4, 0.8, 1.2, 1.6):  # agreeing but sparse: at most 2 within 0.5 s
        st, est = update_tracker(cfg, st, t, _sight(t, 3.0), v)
        assert est is None
        st, est = update_tracker(cfg, st, t + 0.1, PoleObservation.none(t + 0.1), v)
        assert est is None


# --- the remembered pole (barrier, pole_memory, while Inspect is enabled) -------------------------

M = C.model_copy(update={"law": "barrier"})  # C with the default pole_memory (on)


def test_remembered_pole_kept_for_the_inspect_session_with_growing_uncertainty() -> None:
    """In Inspect a confirmed pole outlives detection_hold_s and the hold range: it follows the
    vehicle's motion, held, its uncertainty drift * time unseen."""
    st, _ = update_tracker(M, initial_tracker_state(), 1.0, seen(1.0, 4.0), veh(), True)
    for t in (2.0, 10.0, 30.0):
        st, est = update_tracker(M, st, t, PoleObservation.none(t), veh(n=-5.0), True)
        assert est is not None and est.held
        assert est.range_m == pytest.approx(9.0, abs=1e-9)  # beyond detection_hold_range_m
        assert est.uncertainty_m == pytest.approx(M.pole_memory.drift_m_s * (t - 1.0))
    st, est = update_tracker(M, st, 30.5, seen(30.5, 9.0), veh(n=-5.0), True)
    assert est is not None and not est.held and est.uncertainty_m == 0.0


def test_remembered_pole_forgotten_beyond_the_uncertainty_bound() -> None:
    """Once drift * time unseen exceeds max_uncertainty_m the pole is forgotten."""
    c = M.model_copy(update={"pole_memory": M.pole_memory.model_copy(update={"drift_m_s": 0.1})})
    st, _ = update_tracker(c, initial_tracker_state(), 0.0, seen(0.0, 3.0), veh(), True)
    st, est = update_tracker(c, st, 9.9, None, veh(), True)
    assert est is not None and est.uncertainty_m == pytest.approx(0.99)
    st, est = update_tracker(c, st, 10.1, None, veh(), True)
    assert est is None


@pytest.mark.parametrize("columns", [False, True])
def test_a_short_pose_gap_keeps_the_remembered_pole_and_a_long_one_ends_the_memory(
    columns: bool,
) -> None:
    """A pose gap (vehicle None) of up to POSE_GAP_S keeps a pole unseen for 3 s at its last
    range and bearing; a longer gap falls back to the hold rules (unseen > detection_hold_s:
    dropped). The same with the detector's columns."""
    from companiond.core.tracker import POSE_GAP_S

    def obs(t: float, hit: bool) -> PoleObservation:
        if not columns:
            return seen(t, 3.0) if hit else PoleObservation.none(t)
        col = ColumnObservation(3.0, 0.0, 0.2, 3.0, 1.0)
        return _columns(t, col) if hit else PoleObservation(t, False)

    st, _ = update_tracker(M, initial_tracker_state(), 0.0, obs(0.0, True), veh(), True)
    st, est = update_tracker(M, st, 3.0, obs(3.0, False), veh(n=0.5), True)
    assert est is not None and est.range_m == pytest.approx(2.5, abs=1e-9)
    gap_st, est = update_tracker(M, st, 3.0 + 0.1, obs(3.1, False), None, True)
    assert est is not None and est.range_m == pytest.approx(2.5, abs=1e-9)
    _, est = update_tracker(M, gap_st, 3.0 + 0.9 * POSE_GAP_S, obs(3.5, False), None, True)
    assert est is not None
    _, est = update_tracker(M, gap_st, 3.0 + 1.1 * POSE_GAP_S, obs(4.2, False), None, True)
    assert est is None


def test_remembered_pole_forgotten_on_leaving_inspect() -> None:
    """Leaving Inspect ends the memory: the ordinary hold rules apply at once (a pole unseen
    longer than detection_hold_s is dropped)."""
    st, _ = update_tracker(M, initial_tracker_state(), 0.0, seen(0.0, 3.0), veh(), True)
    st, est = update_tracker(M, st, 3.0, PoleObservation.none(3.0), veh(), True)
    assert est is not None
    st, est = update_tracker(M, st, 3.02, PoleObservation.none(3.02), veh(), False)
    assert est is None


def test_detection_elsewhere_replaces_the_remembered_pole_only_once_confirmed() -> None:
    """A detection 2 m from the remembered pole is not a sighting of it: the remembered pole
    stays (held, aging) until confirm_detections agreeing sightings make the new pole."""
    c = M.model_copy(update={"confirm_detections": 3})
    st = initial_tracker_state()
    for t in (0.0, 0.03, 0.06):
        st, est = update_tracker(c, st, t, seen(t, 3.0), veh(), True)
    assert est is not None and est.range_m == pytest.approx(3.0)
    outs = []
    for t in (1.0, 1.03, 1.06):
        st, est = update_tracker(c, st, t, seen(t, 3.0, math.radians(40.0)), veh(), True)
        outs.append(est)
    assert outs[0] is not None and outs[0].held and outs[0].bearing_rad == pytest.approx(0.0)
    assert outs[1] is not None and outs[1].held
    assert outs[2] is not None and not outs[2].held
    assert outs[2].bearing_rad == pytest.approx(math.radians(40.0))
    # a detection within ASSOCIATE_RADIUS_M of the pole updates it at once
    st, est = update_tracker(c, st, 1.1, seen(1.1, 3.3, math.radians(40.0)), veh(), True)
    assert est is not None and est.range_m == pytest.approx(3.3)


def test_no_memory_under_paper_or_when_disabled() -> None:
    """The paper law, or pole_memory.enabled false: the detection_hold_s rules alone, no
    uncertainty."""
    off = M.model_copy(update={"pole_memory": M.pole_memory.model_copy(update={"enabled": False})})
    for c in (C.model_copy(update={"law": "paper"}), off):
        st, _ = update_tracker(c, initial_tracker_state(), 1.0, seen(1.0, 4.0), veh(), True)
        st, est = update_tracker(c, st, 1.5, PoleObservation.none(1.5), veh(), True)
        assert est is not None and est.uncertainty_m == 0.0
        st, est = update_tracker(c, st, 2.01, PoleObservation.none(2.01), veh(), True)
        assert est is None


# --- columns: which one is the pole ---------------------------------------------------------------


def _columns(t: float, *cols: ColumnObservation) -> PoleObservation:
    """A detection of several columns (the first as the detector's pole)."""
    return PoleObservation(
        time_s=t, detected=True, range_m=cols[0].range_m, bearing_rad=cols[0].bearing_rad,
        columns=cols,
    )  # fmt: skip


def test_a_crowned_trunk_seen_first_never_takes_the_pole_from_a_bare_column() -> None:
    """A trunk under a crown confirmed before the pole comes into view stays a column once a
    column without a crown (the pole, same radius) is confirmed; alone it is still tracked as
    the pole (protected by r_z rather than by nothing)."""
    trunk = ColumnObservation(3.0, 0.3, 0.12, 2.0, 0.9, crowned=True)
    pole = ColumnObservation(4.0, -0.2, 0.12, 2.0, 0.9)
    st = initial_tracker_state()
    v = veh()
    for k in range(3):
        st, est = update_tracker(C, st, 0.03 * k, _columns(0.03 * k, trunk), v)
    assert est is not None and est.range_m == pytest.approx(3.0, abs=1e-9)  # alone: the pole
    for k in range(3, 8):
        st, est = update_tracker(C, st, 0.03 * k, _columns(0.03 * k, trunk, pole), v)
    assert est is not None and est.range_m == pytest.approx(4.0, abs=1e-9)
    roles = {round(c.range_m, 3): c.id == st.pole_id for c in st.columns}
    assert roles == {3.0: False, 4.0: True}
