"""``companiond run`` as a process: sd_notify, setpoints to a peer, clean SIGTERM, bad config."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import sys
from pathlib import Path

import yaml

from companiond.testing import FakeAutopilot

REPO = Path(__file__).resolve().parents[2]


def write_config(tmp_path: Path, connection: str) -> Path:
    """The flight config with a loopback link, synthetic cameras and logs under tmp_path."""
    data = yaml.safe_load((REPO / "config" / "companiond.yaml").read_text())
    data["mavlink"]["connection"] = connection
    data["mavlink"]["clock"] = "wall"
    data["service"]["camera_source"]["kind"] = "synthetic"
    data["service"]["log"]["directory"] = str(tmp_path / "logs")
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_run_notifies_streams_and_stops_cleanly_on_sigterm(tmp_path: Path) -> None:
    """READY=1 and WATCHDOG=1 reach NOTIFY_SOCKET, setpoints reach the peer, SIGTERM exits 0;
    the detector was warmed before ``ready``."""
    notify_path = tmp_path / "notify"
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    srv.bind(str(notify_path))
    srv.setblocking(False)

    async def body() -> tuple[int, list[str]]:
        peer = FakeAutopilot(heartbeat_hz=5.0)
        peer.state.custom_mode = 4
        peer.state.set_channel(7, 2000)
        await peer.start()
        cfg = write_config(tmp_path, peer.connection_for_daemon)
        env = dict(os.environ, NOTIFY_SOCKET=str(notify_path), WATCHDOG_USEC="1000000")
        env["WATCHDOG_PID"] = ""
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "companiond", "run", "--config", str(cfg), env=env, cwd=REPO
        )
        loop = asyncio.get_running_loop()
        notes: list[str] = []
        try:
            await peer.wait_for("SET_POSITION_TARGET_LOCAL_NED", timeout=60.0)
            while not ("READY=1" in "".join(notes) and "WATCHDOG=1" in notes):
                data = await asyncio.wait_for(loop.sock_recv(srv, 4096), 30.0)
                notes.append(data.decode())
            proc.send_signal(signal.SIGTERM)
            code = await asyncio.wait_for(proc.wait(), 30.0)
            while True:
                try:
                    notes.append(srv.recv(4096).decode())
                except BlockingIOError:
                    break
        finally:
            if proc.returncode is None:
                proc.kill()
                await proc.wait()
            await peer.close()
        return code, notes

    try:
        code, notes = asyncio.run(asyncio.wait_for(body(), 120.0))
    finally:
        srv.close()
    assert code == 0
    assert any(n.startswith("READY=1") for n in notes) and "STOPPING=1" in notes
    logs = list((tmp_path / "logs").glob("companiond-*.jsonl"))
    assert len(logs) == 1
    lines = [json.loads(x) for x in logs[0].read_text().splitlines()]
    assert lines[0]["event"] == "run_start" and lines[-1]["event"] == "run_end"
    assert lines[-1]["reason"] == "SIGTERM"
    (ready,) = [r for r in lines if r["event"] == "ready"]
    assert isinstance(ready["perception_warm_ms"], float)  # warmed (on sim.render.warm_frames)
    assert logs[0].with_suffix(".tlog").stat().st_size > 0


def test_run_bad_config_exits_2(tmp_path: Path) -> None:
    """An invalid config is reported with its key and exit code 2, before anything starts."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("control: {protection_radius_m: -1}\nmavlink: {connection: 'udpin:x'}\n")
    from companiond.cli import main

    assert main(["run", "--config", str(bad)]) == 2


def test_run_bad_connection_exits_2(tmp_path: Path) -> None:
    """A connection string that does not parse is a config error (exit 2)."""
    cfg = write_config(tmp_path, "bogus:1:2")
    from companiond.cli import main

    assert main(["run", "--config", str(cfg)]) == 2
