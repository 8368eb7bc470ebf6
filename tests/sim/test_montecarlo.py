"""The campaign's random flights: reproducible, and distractors never across the approach."""

from __future__ import annotations

import math

from companiond.sim import montecarlo as mc


def test_random_scenario_is_reproducible() -> None:
    """The same (seed, run) gives the same flight parameters."""
    assert mc.random_scenario(3, 7)[1] == mc.random_scenario(3, 7)[1]


def test_distractors_stay_off_the_straight_approach() -> None:
    """Over 150 flights every wall, blob and extra pole is at least DISTRACTOR_CLEARANCE_M from
    the start -> pole segment (the law protects the pole, not what stands in the way)."""
    seen = 0
    for run in range(150):
        scn, _ = mc.random_scenario(5, run)
        sc = scn.scene
        objs = [("wall", w.centre_ned_m) for w in sc.walls]
        objs += [("blob", b.centre_ned_m) for b in sc.blobs]
        objs += [("pole", p.base_ned_m) for p in sc.extra_poles]
        for kind, c in objs:
            seen += 1
            a, d = math.atan2(c[1], c[0]), math.hypot(c[0], c[1])
            gap = mc._footprint_gap_m(kind, a, d, scn.start_ned_m)
            assert gap >= mc.DISTRACTOR_CLEARANCE_M - 1e-9, (run, kind, gap)
    assert seen > 50  # about 60 % of flights have a distractor
