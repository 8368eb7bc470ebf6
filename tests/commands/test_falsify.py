"""``companiond falsify``: a tiny search writes worst flights that replay exactly, in-process and
with ``companiond sitl --lockstep``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companiond.cli import main as cli_main


@pytest.mark.slow
def test_falsify_writes_worst_flights_that_replay_exactly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """6 searched + 6 random 3 s flights under barrier: the report compares both, the worst
    flight's file replays to the identical clearance here and in ``sitl --lockstep``."""
    out = tmp_path / "f"
    argv = ["falsify", "--law", "barrier", "--budget", "6", "--duration", "3", "--popsize", "2"]
    code = cli_main([*argv, "--workers", "1", "--keep", "2", "--out", str(out), "--json"])
    assert code == 0
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    r = rep["laws"]["barrier"]
    worst = r["worst"]
    assert len(worst) == 2 and worst[0]["min_clearance_m"] <= worst[1]["min_clearance_m"]
    assert all(w["replay_exact"] for w in worst)
    assert r["search_min_clearance_m"] == worst[0]["min_clearance_m"]
    assert isinstance(r["random_min_clearance_m"], float)
    assert (out / "search-barrier.parquet").exists() and (out / "random-barrier.csv").exists()
    logs = str(tmp_path / "l")
    code = cli_main(
        ["sitl", "--scenario", worst[0]["file"], "--lockstep", "--log-dir", logs, "--json"]
    )
    assert code == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert s["law"] == "barrier"  # the law it was found under, from the file
    assert s["min_clearance_m"] == worst[0]["min_clearance_m"]
    assert Path(s["daemon_log"]).exists()


def test_falsify_rejects_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    """--budget 0 and --keep 0 are usage errors."""
    assert cli_main(["falsify", "--budget", "0"]) == 2
    assert "--budget" in capsys.readouterr().err
    assert cli_main(["falsify", "--keep", "0"]) == 2
