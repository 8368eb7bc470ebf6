"""Run logs: JSON lines, one file per run, never overwritten, NaN-safe, level filter."""

from __future__ import annotations

import json
import math
from pathlib import Path

from companiond.adapters.logs import RunLog


def test_lines_have_common_keys(tmp_path: Path) -> None:
    """Every line is a JSON object with event, t, wall (ISO UTC) and level."""
    log = RunLog(tmp_path)
    log.write("run_start", 0.0, schema=1)
    log.record({"event": "tick", "t": 0.02, "mode": "manual", "cmd": None})
    log.write("failsafe", 0.04, "warning", kind="rc_stale", active=True)
    log.close()
    lines = [json.loads(x) for x in log.path.read_text().splitlines()]
    assert [r["event"] for r in lines] == ["run_start", "tick", "failsafe"]
    for r in lines:
        assert {"event", "t", "wall", "level"} <= set(r)
        assert r["wall"].endswith("Z")
    assert lines[2]["level"] == "warning" and lines[1]["t"] == 0.02


def test_nan_becomes_null(tmp_path: Path) -> None:
    """Non-finite floats are written as null, so every line stays valid JSON."""
    log = RunLog(tmp_path)
    log.write("detection", 1.0, range_m=math.nan, v=[1.0, math.inf])
    log.close()
    r = json.loads(log.path.read_text())
    assert r["range_m"] is None and r["v"] == [1.0, None]


def test_one_file_per_run_never_overwritten(tmp_path: Path) -> None:
    """Two runs in the same second get two files; the first is untouched."""
    a = RunLog(tmp_path)
    a.write("run_start", 0.0)
    a.close()
    before = a.path.read_text()
    b = RunLog(tmp_path)
    b.write("run_start", 0.0)
    b.close()
    assert a.path != b.path and a.path.read_text() == before
    assert b.tlog_path.suffix == ".tlog" and b.tlog_path.stem == b.path.stem


def test_level_filter(tmp_path: Path) -> None:
    """Lines below the configured level are dropped."""
    log = RunLog(tmp_path, level="warning")
    log.write("tick", 0.0)
    log.write("failsafe", 0.0, "warning")
    log.close()
    assert [json.loads(x)["event"] for x in log.path.read_text().splitlines()] == ["failsafe"]


def test_write_after_close_is_noop(tmp_path: Path) -> None:
    """Writing after close neither raises nor writes."""
    log = RunLog(tmp_path)
    log.close()
    log.write("tick", 0.0)
    assert log.path.read_text() == ""
