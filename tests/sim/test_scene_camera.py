"""The ``scene`` camera source: paced on the service clock, latency, dropouts, no pose."""

from __future__ import annotations

import asyncio
import dataclasses
import math

import numpy as np
import pytest

from companiond import resources
from companiond.commands.compose import camera_source
from companiond.config import load_config, with_overrides
from companiond.core.types import DepthFrame, VehicleState
from companiond.sim.render import DepthNoise
from companiond.sim.scenario import Dropout, load_scenario
from companiond.sim.scene_camera import SceneCameraSource

BASE = load_config(resources.config_path("sitl.yaml"))


def _pose(t: float) -> VehicleState:
    return VehicleState(t, 0.0, -3.0, -3.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.pi / 2)


class StepClock:
    """A service clock that advances 1 ms each time it is read: the source makes progress only
    by polling it, so the test is deterministic and needs no sleeps."""

    def __init__(self) -> None:
        self.t = -0.001

    def __call__(self) -> float:
        self.t += 0.001
        return self.t


def _collect(src: SceneCameraSource, clock: StepClock, until: float) -> list[DepthFrame]:
    """Frames until the clock passes ``until``."""

    async def run() -> list[DepthFrame]:
        await src.start()
        out: list[DepthFrame] = []
        clock.t = -0.001

        async def watch() -> None:
            while clock.t < until:
                await asyncio.sleep(0)
            await src.close()

        watcher = asyncio.create_task(watch())
        async for f in src.frames():
            out.append(f)
        await watcher
        return out

    return asyncio.run(run())


def test_frames_are_paced_on_the_service_clock_with_latency() -> None:
    """30 Hz of service time (not wall time), both cameras, stamped with the capture time."""
    scn = load_scenario("orbit")
    cfg = scn.config(BASE, "barrier")
    clock = StepClock()
    src = SceneCameraSource(
        cfg,
        scn.scene,
        clock,
        lambda: _pose(clock.t),
        DepthNoise.off(),
        30.0,
        0.05,
        poll_s=0.0,
    )
    frames = _collect(src, clock, 2.0)
    pairs = len(frames) / 2
    assert 50 <= pairs <= 61
    assert {f.camera for f in frames} == {0, 1}
    assert all(f.depth.shape == (120, 160) for f in frames)
    assert frames[0].time_s == 0.0 and frames[0].depth.any()


def test_dropout_bursts_blank_or_drop_frames() -> None:
    """A scripted burst blanks the frames (all depth invalid) or withholds them (drop)."""
    scn = load_scenario("orbit")
    cfg = scn.config(BASE, "barrier")
    for mode in ("blank", "drop"):
        clock = StepClock()
        src = SceneCameraSource(
            cfg,
            scn.scene,
            clock,
            lambda c=clock: _pose(c.t),
            DepthNoise.off(),
            30.0,
            0.0,
            dropouts=(Dropout(0.5, 0.5),),
            dropout_mode=mode,
            poll_s=0.0,
        )
        frames = _collect(src, clock, 1.5)
        inside = [f for f in frames if 0.5 <= f.time_s < 1.0]
        outside = [f for f in frames if not 0.5 <= f.time_s < 1.0]
        assert outside and all(f.depth.any() for f in outside)
        if mode == "blank":
            assert inside and not any(f.depth.any() for f in inside)
        else:
            assert inside == []


def test_no_pose_no_frames_and_the_factory_hook() -> None:
    """Without a pose nothing is rendered (the cameras go stale); kind scene builds this source,
    from a scenario file (its noise and dropouts) as well as from a scene file."""
    scn = load_scenario("dropout-near-pole")
    cfg = scn.config(BASE, "barrier")
    clock = StepClock()
    src = SceneCameraSource(cfg, scn.scene, clock, lambda: None, DepthNoise.off(), poll_s=0.0)
    assert _collect(src, clock, 0.5) == []
    for path in (
        str(resources.scenarios_dir() / "dropout-near-pole.yaml"),
        str(resources.scenes_dir() / "paper-sim.yaml"),
        "paper-sim",  # a shipped scene's name
    ):
        c2 = with_overrides(cfg, {"service.camera_source.path": path})
        made = camera_source(c2, lambda: 0.0, lambda: _pose(0.0))
        assert isinstance(made, SceneCameraSource)
    assert isinstance(made, SceneCameraSource) and made.dropouts == ()
    assert dataclasses.is_dataclass(scn)


def test_truth_detector_sees_the_scene_at_each_capture_pose() -> None:
    """truth_detector: the factory's source renders nothing (1x1 blank frames) and the ideal
    detector reports the pole at the pose each frame was captured at (3 m, dead ahead, within
    1 cm and 0.01 rad); frames it has no pose for, or before it is attached, see nothing."""
    from companiond.commands.compose import camera_source_and_detector
    from companiond.sim.scene_camera import SceneTruthDetector

    scn = load_scenario("orbit")
    cfg = with_overrides(
        scn.config(BASE, "barrier"),
        {
            "service.camera_source.kind": "scene",
            "service.camera_source.path": str(resources.scenarios_dir() / "orbit.yaml"),
            "service.camera_source.truth_detector": True,
        },
    )
    assert (
        camera_source_and_detector(
            with_overrides(cfg, {"service.camera_source.truth_detector": False})
        )[1]
        is None
    )
    factory, det = camera_source_and_detector(cfg)
    assert isinstance(det, SceneTruthDetector)
    unattached = det.detect([DepthFrame(0, 0.0, np.zeros((1, 1), np.uint16), 0)], time_s=0.0)
    assert not unattached.detected
    clock = StepClock()
    pole_n, pole_e = scn.pole_ne_m()
    pose = VehicleState(0.0, pole_n - 3.0, pole_e, -3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    src = factory(cfg, clock, lambda: pose)
    assert isinstance(src, SceneCameraSource) and not src.render
    src.poll_s = 0.0
    frames = _collect(src, clock, 0.3)
    assert frames and all(f.depth.shape == (1, 1) for f in frames)
    pair = [f for f in frames if f.frame_number == frames[0].frame_number]
    obs = det.detect(pair, time_s=pair[0].time_s)
    assert obs.detected
    assert obs.range_m == pytest.approx(3.0, abs=0.01)
    assert obs.bearing_rad == pytest.approx(0.0, abs=0.01)
    unknown = [DepthFrame(0, 0.0, np.zeros((1, 1), np.uint16), 10_000)]
    assert not det.detect(unknown, time_s=0.0).detected
