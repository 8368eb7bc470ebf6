"""``companiond sitl``: the real daemon flown over UDP loopback, and the external-autopilot path."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from companiond.cli import main as cli_main
from companiond.sim.metrics import read_jsonl


def test_sitl_end_to_end_over_loopback(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The short approach at 2x (margin for a busy machine): the daemon's log shows State
    1 -> 2 -> 3 in order, no contact, no breach deeper than 0.1 m under barrier; the truth log
    sits beside the daemon log."""
    code = cli_main(
        [
            "sitl",
            "--scenario",
            "approach-short",
            "--law",
            "barrier",
            "--speedup",
            "2",
            "--json",
            "--log-dir",
            str(tmp_path),
        ]
    )
    out = capsys.readouterr().out.strip().splitlines()
    assert code == 0
    summary = json.loads(out[-1])
    assert summary["contacts"] == 0
    assert summary["breaches"]["deepest_m"] <= 0.1
    assert summary["daemon_clean_end"] is True
    assert summary["setpoints_received"] > 100
    dae = read_jsonl(summary["daemon_log"])
    sim = read_jsonl(summary["sim_log"])
    assert Path(summary["sim_log"]).name == Path(summary["daemon_log"]).stem + ".sim.jsonl"
    t0 = sim[0]["t"]
    seq = [r["state"] for r in dae if r.get("event") == "tick" and r["t"] >= t0]
    firsts = [seq.index(s) for s in (1, 2, 3)]
    assert firsts == sorted(firsts)
    kinds = {r["event"] for r in sim}
    assert {"sim_start", "sim_state", "sim_end"} <= kinds
    assert sim[-1]["event"] == "sim_end"
    assert dae[0]["event"] == "run_start" and dae[-1]["event"] == "run_end"


def test_sitl_rejects_a_bad_scenario(capsys: pytest.CaptureFixture[str]) -> None:
    """An unknown scenario is exit code 2 with the available names."""
    assert cli_main(["sitl", "--scenario", "no-such-scenario"]) == 2
    assert "paper-sim" in capsys.readouterr().err


def test_autopilot_ardupilot_without_the_binary_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--autopilot ardupilot with a missing binary: exit 2, the message names --ardupilot-bin."""
    code = cli_main(
        [
            "sitl",
            "--autopilot",
            "ardupilot",
            "--ardupilot-bin",
            str(tmp_path / "no-arducopter"),
            "--log-dir",
            str(tmp_path),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "--ardupilot-bin" in err and "not found" in err
