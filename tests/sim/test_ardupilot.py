"""The daemon flown against the real ArduPilot SITL (its own controllers, EKF and physics).

Skipped, saying where the binary was looked for, when ArduPilot's SITL build is absent; on the CI
machine it sits at ``../shared/ardupilot-sitl/arducopter`` and these run in the default suite.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companiond import resources
from companiond.cli import main as cli_main
from companiond.config import load_config
from companiond.sim.ardupilot import (
    DEFAULT_BINARY,
    ENV_BINARY,
    binary_available,
    find_free_instance,
)
from companiond.sim.external import orbit_figures
from companiond.sim.scenario import load_scenario

# simulated seconds per wall second: the daemon keeps up (about 20 detections a second on a
# loaded 2-core machine; at 4x it fell to 3-10 and its perception lagged); both flights together
# take about 80 s of wall time
SPEEDUP = 2.5
ORBIT_FROM_S, ORBIT_TO_S = 27.0, 47.0  # paper-sim's orbit segment (lateral stick only)
# the current barrier law does not hold an orbit at the standoff: on ArduPilot the vehicle either
# stays at the standoff (S3) or slides round the pole drifting outward (measured: 150-245 deg
# swept, 7.5-16 m flown, out to 3.8-4.8 m); what is asserted is that the orbit segment never
# enters r_z and never leaves the tracker's hold range (control.detection_hold_range_m)
ORBIT_MAX_RANGE_M = 6.0


@pytest.fixture(scope="module")
def binary() -> Path:
    """The SITL binary, or a skip that says where it was looked for."""
    b = binary_available()
    if b is None:
        pytest.skip(
            f"ArduPilot SITL binary not found at ${ENV_BINARY} or {DEFAULT_BINARY.resolve()}"
        )
    return b


def test_paper_sim_flies_on_ardupilot_from_a_cold_start(
    binary: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``companiond sitl --autopilot ardupilot``: boot, EKF, arm (not forced), takeoff, the whole
    paper-sim scenario under barrier, land: no contact, no breach deeper than 0.1 m, truth from
    SIM_STATE, the daemon's clean end; during the orbit segment the vehicle moves round the pole
    outside r_z and within the tracker's hold range (what the current law achieves there, above)."""
    code = cli_main(
        [
            "sitl", "--autopilot", "ardupilot", "--ardupilot-bin", str(binary),
            "--scenario", "paper-sim", "--law", "barrier", "--speedup", str(SPEEDUP),
            "--json", "--log-dir", str(tmp_path),
        ]
    )  # fmt: skip
    assert code == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["contacts"] == 0
    assert s["breaches"]["deepest_m"] <= 0.1
    assert s["truth"] == "SIM_STATE"
    assert s["daemon_clean_end"] is True
    assert s["duration_s"] >= 71.0
    assert s["detections_in_range"] > 0
    orbit = orbit_figures(Path(s["sim_log"]), ORBIT_FROM_S, ORBIT_TO_S)
    assert orbit["range_min_m"] >= s["protection_radius_m"] - 0.1
    assert orbit["range_max_m"] <= ORBIT_MAX_RANGE_M, orbit


def test_full_stick_on_ardupilot_keeps_the_barrier(binary: Path, tmp_path: Path) -> None:
    """The adversarial full-stick flight (S800 scenario, 100 ms latency, 20 % dropouts, 1.5 m/s
    wind with 5 m/s gusts played into SIM_WIND_*) on a campaign worker's ArduPilot: no contact,
    no breach deeper than 0.1 m, and the row has the lockstep campaign's keys."""
    from companiond.sim.ardupilot_flight import _WORKERS, fly_ardupilot

    scn = load_scenario("full-stick")
    cfg = scn.config(load_config(resources.config_path("sitl.yaml")), "barrier")
    k = find_free_instance(5)
    try:
        row = fly_ardupilot(scn, cfg, k, SPEEDUP, tmp_path, binary)
    finally:
        w = _WORKERS.pop(k, None)
        if w is not None:
            w.close()
    assert row["contacts"] == 0
    assert row["breaches_deepest_m"] <= 0.1
    for key in ("breach_deepest_pole_known_m", "breach_deepest_after_loss_m", "setpoints"):
        assert key in row
    assert row["setpoints"] > 100


def test_the_simulated_vehicle_lags_a_velocity_step_as_ardupilot_does(binary: Path) -> None:
    """ArduPilot's own 2 m/s GUIDED velocity step (SIM_STATE truth) beside the simulated 1 kg
    quad's: 50 % and 95 % of the step within 0.1 s, the peak within 0.05 m/s and the distance
    flown after the stop within 0.1 m (the velocity-shaping lag the barrier has to allow for)."""
    from companiond.sim.ardupilot_flight import ardupilot_velocity_step, simulated_velocity_step
    from companiond.sim.vehicle import VehicleParams

    ap = ardupilot_velocity_step(binary)
    sim = simulated_velocity_step(VehicleParams.paper_sim())
    for key, tol in (("t50_s", 0.1), ("t95_s", 0.1), ("peak_m_s", 0.05), ("stop_m", 0.1)):
        assert sim[key] == pytest.approx(ap[key], abs=tol), (key, ap, sim)


def test_campaign_on_ardupilot_writes_the_lockstep_rows(
    binary: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``companiond campaign --autopilot ardupilot`` (one short flight, one worker): exit 0, no
    failed flight, a CSV row with the lockstep campaign's columns and the flight's parameters."""
    import csv

    out = tmp_path / "ap.csv"
    code = cli_main(
        [
            "campaign", "--autopilot", "ardupilot", "--ardupilot-bin", str(binary),
            "--runs", "1", "--law", "barrier", "--duration", "8", "--workers", "1",
            "--speedup", str(SPEEDUP), "--out", str(out), "--json",
        ]
    )  # fmt: skip
    assert code == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["failed_flights"] == 0 and res["autopilot"] == "ardupilot"
    with out.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1
    for key in (
        "run",
        "law",
        "breaches_deepest_m",
        "breach_deepest_pole_known_m",
        "contacts",
        "min_clearance_m",
        "detection_rate",
        "setpoints",
        "dropout_bursts",
        "pilot",
        "r_z_m",
    ):
        assert key in rows[0], key


# the ideal detector renders nothing, so the daemon keeps up at a higher speedup
PROXIMITY_SPEEDUP = 4.0
WALL_SHORT_M = 0.2  # measured 0.50-0.64 m surface to surface (docs/sitl.md)


def test_arducopter_proximity_avoidance_stops_short_of_the_wall(
    binary: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """wall-beside-pole with its proximity-avoidance parameters and the ideal detector: ArduPilot
    reports the daemon's OBSTACLE_DISTANCE back as proximity faces (DISTANCE_SENSOR), its AC_Avoid
    stops full right stick at least WALL_SHORT_M short of the wall (no contact), and the pole's
    zone still holds."""
    code = cli_main(
        [
            "sitl", "--autopilot", "ardupilot", "--ardupilot-bin", str(binary),
            "--scenario", "wall-beside-pole", "--truth-detector",
            "--speedup", str(PROXIMITY_SPEEDUP), "--json", "--log-dir", str(tmp_path),
        ]
    )  # fmt: skip
    assert code == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["autopilot_proximity_reports"] > 10
    assert s["autopilot_proximity_min_m"] < 4.0
    assert s["contacts"] == 0
    assert s["closest_m"]["wall"] >= WALL_SHORT_M, s["closest_m"]
    assert s["breaches"]["deepest_m"] <= 0.1
    assert s["daemon_clean_end"] is True
