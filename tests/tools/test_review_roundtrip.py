"""Round trip: a SITL flight's logs, reviewed, give the figures of the flight's own summary."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from companiond.cli import main
from companiond.config import load_config
from companiond.sim.lockstep import fly
from companiond.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("law", ["paper", "barrier"])
def test_reviewed_sitl_log_matches_the_run_summary(
    law: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Minimum range, clearance, breach count and depth, contacts and time in state agree."""
    # the first 25 s of paper-sim: approach, press into the zone, descend: the paper law
    # breaches r_z slightly here, so the count compared is not just 0 == 0 for both laws
    scn = dataclasses.replace(load_scenario("paper-sim"), duration_s=25.0)
    cfg = scn.config(load_config(ROOT / "config" / "sitl.yaml"), law=law)
    summary, log = fly(scn, cfg, seed=3)
    daemon_log, _ = log.write(tmp_path / "run")

    rc = main(["review", str(daemon_log), "--no-plots", "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    got = json.loads(out)

    assert got["range"]["source"] == "sim truth"
    assert got["range"]["min_range_m"] == pytest.approx(summary["min_range_m"], abs=1e-3)
    assert got["range"]["min_clearance_m"] == pytest.approx(summary["min_clearance_m"], abs=1e-3)
    assert got["breaches"]["count"] == summary["breaches"]["count"]
    assert got["breaches"]["deepest_m"] == pytest.approx(summary["breaches"]["deepest_m"], abs=1e-3)
    assert got["contacts"]["count"] == summary["contacts"]
    for state, secs in summary["time_in_state_s"].items():
        assert got["time_in_state_s"][state] == pytest.approx(secs, abs=1e-3), state
    assert got["scenario"] == "paper-sim" and got["law"] == law
    if law == "paper":
        assert summary["breaches"]["count"] > 0  # the case is not vacuous
