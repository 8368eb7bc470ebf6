"""``companiond review`` on the logs the real daemon writes (JSON lines and .tlog)."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest

from companiond.adapters.clock import ServiceClock
from companiond.cli import main
from companiond.config import config_from_dict
from companiond.service.daemon import Daemon
from companiond.testing import FakeAutopilot
from companiond.testing.detectors import FixedDetector, blank_source

GUIDED = 4


async def _fly(tmp_path: Path, setpoints: int) -> None:
    """The daemon against the fake autopilot (GUIDED, switch on) until it streamed setpoints."""
    peer = FakeAutopilot(heartbeat_hz=10.0)
    peer.state.custom_mode = GUIDED
    peer.state.set_channel(7, 2000)
    await peer.start()
    cfg = config_from_dict(
        {
            "control": {"protection_radius_m": 3.0},
            "mavlink": {"connection": peer.connection_for_daemon, "clock": "wall"},
            "service": {
                "camera_source": {"kind": "synthetic"},
                "log": {"directory": str(tmp_path), "tlog": True},
                "systemd_notify": False,
            },
        }
    )
    clock = ServiceClock(cfg.mavlink.clock)
    daemon = Daemon(
        cfg,
        detector=FixedDetector(),
        camera_source=blank_source(len(cfg.perception.cameras), clock),
        clock=clock,
    )
    task = asyncio.create_task(daemon.run())
    try:
        await asyncio.wait_for(daemon.ready.wait(), 10.0)
        for _ in range(setpoints):
            await peer.wait_for("SET_POSITION_TARGET_LOCAL_NED", timeout=10.0)
    finally:
        daemon.request_stop("test end")
        assert await asyncio.wait_for(task, 10.0) == 0
        await peer.close()


def test_review_reads_a_real_daemon_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The daemon's own log and tlog review cleanly: every setpoint the log says it sent is in
    the tlog, on the log's clock."""
    asyncio.run(asyncio.wait_for(_fly(tmp_path, setpoints=10), 60.0))
    (log,) = tmp_path.glob("companiond-*.jsonl")
    rc = main(["review", str(log), "--json", "--out", str(tmp_path / "rev")])
    out, err = capsys.readouterr()
    assert rc == 0, err
    s = json.loads(out)
    assert s["warnings"] == [], s["warnings"]
    assert s["clean_shutdown"] is True
    assert s["ticks"] > 0 and s["time_in_inspect_s"] > 0.0
    assert s["protection_radius_m"] == 3.0
    assert s["latency_ms"]["control_loop"] is not None
    tl = s["tlog"]
    assert tl is not None and tl["bad_packets"] == 0
    ticks = [json.loads(x) for x in log.read_text().splitlines()]
    sent = sum(1 for r in ticks if r["event"] == "tick" and r.get("sent"))
    assert tl["setpoints"] == sent
    assert (tmp_path / "rev" / "report.html").exists()
