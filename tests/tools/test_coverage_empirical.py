"""Tests of the empirical coverage run: rendered scenes through the real detector."""

from __future__ import annotations

import numpy as np
import pytest

from companiond.tools.coverage.analysis import Grid, Scenario
from companiond.tools.coverage.empirical import run_empirical
from companiond.tools.coverage.report import EmpiricalMaps
from companiond.tools.coverage.rigs import paper_dual_rig

# Two cells: beside the pole below the crossarm (the shaft in view), and far beyond the 4 m range.
GRID = Grid(r_min_m=2.0, r_max_m=6.0, r_step_m=4.0, dh_min_m=-1.0, dh_max_m=-1.0, dh_step_m=1.0)


def test_probabilities_are_fractions_and_seeded() -> None:
    """Measured probabilities lie in [0, 1], correct <= detected, nothing is seen beyond range, and
    the same seed gives the same maps in one process and in two worker processes."""

    def run(jobs: int) -> EmpiricalMaps:
        (maps,) = run_empirical(
            [paper_dual_rig()], grid=GRID, pitches_deg=(0.0,), samples=2, scale=2, jobs=jobs,
            seed=3, progress=False,
        )  # fmt: skip
        return maps

    one = run(1)
    assert one.p_correct.shape == (1, 1, 2)
    assert np.all((one.p_correct >= 0.0) & (one.p_correct <= 1.0))
    assert np.all(one.p_correct <= one.p_detected)
    assert one.p_detected[0, 0, 1] == 0.0  # r_q = 6 m: the pole is beyond the 4 m range
    two = run(2)
    assert np.array_equal(one.p_correct, two.p_correct)
    assert np.array_equal(one.p_detected, two.p_detected)


def test_bad_empirical_arguments_raise() -> None:
    """Zero samples, a non-positive range tolerance or a grid under the ground are errors."""
    rigs = [paper_dual_rig()]
    with pytest.raises(ValueError):
        run_empirical(rigs, grid=GRID, samples=0, progress=False)
    with pytest.raises(ValueError):
        run_empirical(rigs, grid=GRID, range_tol_m=0.0, progress=False)
    with pytest.raises(ValueError):
        run_empirical(rigs, Scenario(pole_height_m=3.0), grid=Grid(dh_min_m=-4.0), progress=False)
