"""``companiond sitl``: the real daemon flown over UDP loopback, and the external-autopilot path."""

from __future__ import annotations

import asyncio
import json
import time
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


def test_default_daemon_connection() -> None:
    """tcp:HOST:5760 -> tcp:HOST:5762; anything else needs --daemon-connection."""
    from companiond.sim.external import default_daemon_connection

    assert default_daemon_connection("tcp:127.0.0.1:5760") == "tcp:127.0.0.1:5762"
    with pytest.raises(ValueError, match="daemon-connection"):
        default_daemon_connection("udpin:0.0.0.0:14550")


def test_external_pilot_overrides_rc_on_the_autopilot_clock() -> None:
    """Against the fake autopilot (10x sped-up clock): the pilot's sticks go out as
    RC_CHANNELS_OVERRIDE from sysid 255 after LOCAL_POSITION_NED, timed by time_boot_ms."""
    from companiond import resources
    from companiond.config import load_config
    from companiond.sim.autopilot import AutopilotParams
    from companiond.sim.external import GcsLink, play_pilot
    from companiond.sim.pilots import RcEncoder, ScriptedPilot, parse_segments
    from companiond.testing.fake_autopilot import FakeAutopilot

    cfg = load_config(resources.config_path("sitl.yaml"))
    t0 = time.monotonic()

    async def run() -> tuple[float, list[object], int]:
        fake = FakeAutopilot(
            time_boot_s=lambda: 10.0 * (time.monotonic() - t0),
            default_rates_hz={"ATTITUDE": 20.0, "LOCAL_POSITION_NED": 20.0},
        )
        async with fake:
            gcs = GcsLink(fake.connection_for_daemon)
            await gcs.endpoint.start()
            gcs.endpoint.mav.heartbeat_send(6, 8, 0, 0, 4)  # udpin learns our address
            pilot = ScriptedPilot(
                parse_segments(
                    [{"duration_s": 1.0, "inspect": True}, {"duration_s": 3.0, "forward": 1.0}],
                    "p",
                )
            )
            reached = await play_pilot(gcs, pilot, RcEncoder(cfg.rc, AutopilotParams()), 3.0)
            await gcs.endpoint.close()
            ov = fake.messages("RC_CHANNELS_OVERRIDE")
            return reached, [r.msg for r in ov], len(fake.messages("HEARTBEAT"))

    reached, overrides, _ = asyncio.run(run())
    assert reached >= 3.0
    assert len(overrides) >= 3
    assert all(m.get_srcSystem() == 255 for m in overrides)  # type: ignore[attr-defined]
    last = overrides[-1]
    assert last.chan2_raw == 1000  # type: ignore[attr-defined]  # full forward on pitch
    assert last.chan5_raw == 1900 and last.chan7_raw == 2000  # type: ignore[attr-defined]
