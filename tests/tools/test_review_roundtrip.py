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
    # the lockstep truth log holds every truth sample (100 Hz) but rounds the range to 0.1 mm: a
    # sample within 0.05 mm of r_z can land on the other side, moving an end by a sample or two
    assert got["breaches"]["longest_s"] == pytest.approx(
        summary["breaches"]["longest_s"], abs=0.025
    )
    assert got["contacts"]["count"] == summary["contacts"]
    for state, secs in summary["time_in_state_s"].items():
        assert got["time_in_state_s"][state] == pytest.approx(secs, abs=1e-3), state
    assert got["scenario"] == "paper-sim" and got["law"] == law
    if law == "paper":
        assert summary["breaches"]["count"] > 0  # the case is not vacuous


SHORT_SCENARIO = """\
name: review-roundtrip
description: "20 s of paper-sim: approach, press into the zone, back off"
duration_s: 20
scene: {scene}
vehicle: {{preset: paper_sim}}
start: {{range_m: 6.0, azimuth_deg: -90.0, altitude_m: 6.0}}
control: {{protection_radius_m: 2.0}}
wind: {{}}
sensor: {{noise: false, latency_s: 0.03}}
pilot:
  kind: script
  segments:
    - {{duration_s: 2, inspect: false}}
    - {{duration_s: 1, inspect: true}}
    - {{duration_s: 12, forward: 1.0}}
    - {{duration_s: 5, forward: -1.0}}
"""


def test_companiond_sitl_logs_review_to_its_printed_summary(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`companiond sitl` (the real daemon over loopback) and `companiond review` of its logs
    agree on minimum range, clearance and breaches; the tlog is read without damage."""
    scn = tmp_path / "short.yaml"
    scn.write_text(
        SHORT_SCENARIO.format(scene=ROOT / "sitl_fixtures" / "scenes" / "paper-sim.yaml")
    )
    logs = tmp_path / "logs"
    rc = main(["sitl", "--scenario", str(scn), "--law", "paper", "--log-dir", str(logs), "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    summary = json.loads(out.strip().splitlines()[-1])

    rc = main(["review", summary["daemon_log"], "--no-plots", "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    got = json.loads(out)
    assert got["warnings"] == []
    assert got["range"]["min_range_m"] == pytest.approx(summary["min_range_m"], abs=1e-3)
    assert got["range"]["min_clearance_m"] == pytest.approx(summary["min_clearance_m"], abs=1e-3)
    assert got["breaches"]["count"] == summary["breaches"]["count"]
    assert got["breaches"]["deepest_m"] == pytest.approx(summary["breaches"]["deepest_m"], abs=1e-3)
    assert got["contacts"]["count"] == summary["contacts"]
    assert got["tlog"] is not None and got["tlog"]["bad_packets"] == 0
    assert got["tlog"]["setpoints"] > 0
