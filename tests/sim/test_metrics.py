"""The flight summary and the campaign aggregate."""

from __future__ import annotations

import pytest

from companiond.sim.metrics import aggregate, flatten, format_summary, summarize


def _summary(rmin: float = 1.8, contacts: int = 0) -> dict[str, object]:
    t = [i * 0.1 for i in range(101)]
    r = [3.0 - 0.05 * i if i < 20 else rmin for i in range(101)]
    return summarize(
        scenario="x",
        law="barrier",
        protection_radius_m=2.0,
        pole_radius_m=0.2,
        vehicle_radius_m=0.5,
        sim_t=t,
        range_true_m=r,
        contacts=[{"object": "pole", "depth_m": 0.1}] * contacts,
        tick_t=[0.0, 5.0, 9.0],
        tick_state=[1, 3, 4],
        det_t=[0.0, 1.0, 2.0, 3.0],
        det_detected=[True, False, True, True],
        det_in_range=[True, True, True, False],
    )


def test_summary_fields() -> None:
    """Breach depth, clearance, time in state and the in-range detection rate."""
    s = _summary()
    assert s["breaches"]["count"] == 1  # type: ignore[index]
    assert s["breaches"]["deepest_m"] == pytest.approx(0.2)  # type: ignore[index]
    assert s["min_clearance_m"] == pytest.approx(1.8 - 0.7)
    assert s["time_in_state_s"] == {"S1": 5.0, "S3": 4.0, "S4": 4.5}  # last: median period
    assert s["detection_rate"] == pytest.approx(2 / 3, abs=1e-4)  # rounded to 4 places
    assert "breaches of r_z   1" in format_summary(s)


def test_aggregate_per_law() -> None:
    """Breach rate, deepest breach and contacts over rows."""
    rows = [flatten(_summary()), flatten(_summary(rmin=2.5, contacts=2))]
    a = aggregate(rows)
    assert a["flights"] == 2 and a["breach_rate"] == 0.5
    assert a["deepest_breach_m"] == pytest.approx(0.2)
    assert a["contacts"] == 2 and a["flights_with_contact"] == 1
    assert aggregate([]) == {"flights": 0}
