"""companiond review --recording: the detector's view of a recording beside the flight's own."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from companiond.adapters.recording import read_recording_info
from companiond.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "sitl_fixtures" / "recordings" / "scene-pass-160x120.db3"
CONFIG = ROOT / "sitl_fixtures" / "recordings" / "fixtures.yaml"


def flight_log(path: Path, offset_m: float) -> None:
    """A minimal daemon log whose detections are the fixture's truth + ``offset_m``."""
    info = read_recording_info(FIXTURE)
    lines = [
        {
            "event": "run_start",
            "t": 0.0,
            "wall": "2026-01-01T12:00:00.000Z",
            "level": "info",
            "schema": 1,
            "protection_radius_m": 2.0,
            "cameras": 2,
        }
    ]
    for p in info.poses:
        st = p.state
        lines.append(
            {
                "event": "detection",
                "t": st.time_s + 0.02,
                "level": "info",
                "frame_t": st.time_s,
                "detected": True,
                "range_m": (p.truth_range_m or math.nan) + offset_m,
                "bearing_rad": p.truth_bearing_rad,
                "n_points": 100,
                "confidence": 1.0,
                "latency_ms": 20.0,
                "cameras_ok": 2,
            }
        )
        lines.append(
            {
                "event": "tick",
                "t": st.time_s + 0.02,
                "level": "info",
                "mode": "manual",
                "state": 0,
                "range_m": None,
                "bearing_rad": None,
                "pos_ned": [st.north_m, st.east_m, st.down_m],
                "yaw_rad": st.yaw_rad,
            }
        )
    path.write_text("\n".join(json.dumps(x) for x in lines) + "\n")


def test_review_log_with_recording_compares_ranges(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """With LOG and --recording, the summary matches every pair to the flight's detection."""
    log = tmp_path / "run.jsonl"
    flight_log(log, 0.5)
    out = tmp_path / "rev"
    rc = cli_main(
        [
            "review",
            str(log),
            "--recording",
            str(FIXTURE),
            "--config",
            str(CONFIG),
            "--out",
            str(out),
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "30/30 frame pairs detected" in text
    s = json.loads((out / "summary.json").read_text())["recording"]
    vf = s["vs_flight"]
    assert vf["matched_pairs"] == 30 and vf["both_detected"] == 30
    # the re-run sees the truth; the fake flight was 0.5 m long
    assert vf["range_diff_m"]["median"] == pytest.approx(0.5, abs=0.05)
    assert (out / "recording.png").stat().st_size > 1000
    assert "Detector re-run on the depth recording" in (out / "report.html").read_text()


def test_review_recording_alone_and_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--recording without a log reviews the recording; no input at all, or a bad file, exit 2."""
    rc = cli_main(
        [
            "review",
            "--recording",
            str(FIXTURE),
            "--config",
            str(CONFIG),
            "--json",
            "--out",
            str(tmp_path / "r"),
        ]
    )
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["frame_pairs"] == 30 and s["detection_rate"] == 1.0
    assert cli_main(["review"]) == 2
    bad = tmp_path / "bad.db3"
    bad.write_bytes(b"x" * 100)
    assert cli_main(["review", "--recording", str(bad), "--no-plots"]) == 2
    assert "bad.db3" in capsys.readouterr().err
