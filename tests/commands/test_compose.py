"""Composing the program: the configured camera source."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from companiond import resources
from companiond.adapters.cameras import SyntheticCameraSource
from companiond.adapters.recording import RecordingCameraSource
from companiond.commands.compose import camera_source
from companiond.errors import UsageError
from companiond.sim.scene_camera import SceneCameraSource
from companiond.testing import FakeClock
from tests.service.conftest import make_config


def test_camera_source_kinds(tmp_path: Path) -> None:
    """Synthetic, replay and scene sources are built from config; a replay without a recording is
    refused with the key named."""
    clock = FakeClock()
    syn = camera_source(make_config(tmp_path), clock, lambda: None)
    assert isinstance(syn, SyntheticCameraSource)
    imgs = syn.render(0)
    assert len(imgs) == 2 and imgs[0].dtype == np.uint16 and imgs[0].shape == (480, 640)
    with pytest.raises(UsageError, match=r"service\.camera_source\.path: .*needs a recording"):
        camera_source(
            make_config(tmp_path, service__camera_source={"kind": "replay"}), clock, lambda: None
        )
    rec = tmp_path / "x.db3"
    replay_cfg = make_config(tmp_path, service__camera_source={"kind": "replay", "path": str(rec)})
    assert isinstance(camera_source(replay_cfg, clock, lambda: None), RecordingCameraSource)
    with pytest.raises(UsageError, match="needs a scene file"):
        camera_source(
            make_config(tmp_path, service__camera_source={"kind": "scene"}), clock, lambda: None
        )
    scene = resources.scenes_dir() / "paper-sim.yaml"
    scene_cfg = make_config(tmp_path, service__camera_source={"kind": "scene", "path": str(scene)})
    assert isinstance(camera_source(scene_cfg, clock, lambda: None), SceneCameraSource)


def test_the_warm_up_frames_show_a_pole_the_flight_detector_finds(tmp_path: Path) -> None:
    """compose.warm_frames renders one frame per configured camera in which the flight
    detector finds the pole (so the warm-up runs the pole fit's kernels, not only the first
    stages); the range is the synthetic pose's, within 0.3 m."""
    from companiond.commands.compose import warm_frames
    from companiond.core.perception.detector import Detector
    from companiond.sim.scene import SYNTHETIC_POSE, Scene

    cfg = make_config(tmp_path)
    frames = warm_frames(cfg)
    assert [f.camera for f in frames] == list(range(len(cfg.perception.cameras)))
    obs = Detector(cfg.perception).detect(frames, 0.0, 0.0, 0.0)
    pole_n, pole_e = Scene().pole.base_ned_m[:2]
    expected_m = float(np.hypot(pole_n - SYNTHETIC_POSE.north_m, pole_e - SYNTHETIC_POSE.east_m))
    assert obs.detected and abs(obs.range_m - expected_m) <= 0.3
