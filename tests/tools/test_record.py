"""companiond record: rendered and RealSense recordings, replayed through the detector."""

from __future__ import annotations

import math
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companiond.adapters.recording import iter_recording, read_recording_info
from companiond.adapters.rs_software import DepthStreamSpec
from companiond.config import config_from_dict, load_config
from companiond.sim.scene import Scene
from companiond.testing.realsense import SoftwareCamera, SoftwareCameraRig
from companiond.tools.record import (
    inspection_pass,
    pole_truth,
    record_realsense,
    record_rendered,
    verify_digests,
)
from companiond.tools.review.recording import redetect, summarize_view

ROOT = Path(__file__).resolve().parents[2]
FIXTURE_CONFIG = ROOT / "sitl_fixtures" / "recordings" / "fixtures.yaml"


def test_scene_recording_detects_the_pole_in_its_own_poses(tmp_path: Path) -> None:
    """A scene recording replayed through the detector sees the pole in >= 95 % of pairs, within
    the accuracy the small frames allow, and its frames are bit-exact."""
    cfg = load_config(FIXTURE_CONFIG)
    out = tmp_path / "pass.db3"
    res = record_rendered(cfg, out, 1.0, "scene", realtime=False)
    assert res.pairs == 15 and res.frames == 30
    ok, total = verify_digests(out, list(iter_recording(out)))
    assert ok == total == 30
    view = redetect(out, cfg.perception)
    s = summarize_view(view)
    assert s["frame_pairs"] == 15 and s["levelled_pairs"] == 15
    assert s["detection_rate"] >= 0.95
    assert s["vs_truth"]["range_err_m"]["p95"] <= 0.1
    assert s["vs_truth"]["bearing_err_deg"]["p95"] <= 1.0


def test_inspection_pass_faces_the_pole_within_range() -> None:
    """The scripted pass closes from 3.6 to 2.4 m and keeps the pole near the nose."""
    poses = inspection_pass(2.0, 10.0, Scene())
    truths = [pole_truth(Scene(), p) for p in poses]
    assert all(t is not None for t in truths)
    ranges = [t[0] for t in truths if t is not None]
    bearings = [abs(t[1]) for t in truths if t is not None]
    assert ranges[0] == pytest.approx(3.6) and ranges[-1] == pytest.approx(2.4)
    assert max(bearings) <= math.radians(7.0)
    assert pole_truth(Scene(pole=None), poses[0]) is None


def test_realsense_recording_from_software_cameras(tmp_path: Path) -> None:
    """record --source realsense through the RealSense source: both cameras' frames, serials."""
    spec = DepthStreamSpec("Stereo Module", 64, 48, 30, 50.0, 50.0, 31.5, 23.5)
    rig = SoftwareCameraRig()
    up = rig.add(SoftwareCamera("111", spec))
    down = rig.add(SoftwareCamera("222", spec))
    cam: dict[str, Any] = dict(width=64, height=48, fx=50.0, fy=50.0, cx=31.5, cy=23.5)
    cfg = config_from_dict(
        {
            "control": {"protection_radius_m": 2.0},
            "mavlink": {"connection": "udpin:127.0.0.1:14550"},
            "perception": {
                "cameras": [
                    {"name": "up", "serial": "111", **cam},
                    {"name": "down", "serial": "222", **cam},
                ]
            },
            "service": {"camera_source": {"kind": "realsense"}},
        }
    )
    stop = threading.Event()

    def pusher() -> None:
        import time

        k = 0
        while not stop.is_set():
            d = np.full((48, 64), 1000 + k % 100, np.uint16)
            now = time.time() * 1000.0
            up.push(d, now)
            down.push(d, now)
            k += 1
            stop.wait(1 / 30)

    th = threading.Thread(target=pusher, daemon=True)
    th.start()
    lines: list[str] = []
    out = tmp_path / "rs.db3"
    try:
        res = record_realsense(cfg, out, 0.5, lines.append, provider=rig)
    finally:
        stop.set()
        th.join(5)
    assert res.frames > 0
    info = read_recording_info(out)
    assert [c.serial for c in info.cameras] == ["111", "222"]
    assert info.cameras[0].model.startswith("Intel RealSense D435")
    got = list(iter_recording(out))
    assert {f.camera for f in got} == {0, 1} and len(got) == res.frames
    assert any("streaming" in line for line in lines)
