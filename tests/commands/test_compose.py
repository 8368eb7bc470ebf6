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
