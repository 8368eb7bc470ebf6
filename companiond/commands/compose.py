"""Where the program is composed: the configured camera source (and what it needs) is built here.

``service.camera_source.kind`` picks the source:

- ``realsense``: the flight cameras (:mod:`companiond.adapters.realsense`, the optional
  ``companiond[realsense]`` extra);
- ``replay``: a recording, at its recorded pacing;
- ``scene``: the simulator renders every frame from the pose the autopilot reports (SITL against
  any autopilot, simulated or ArduPilot's);
- ``synthetic``: a few pre-rendered noisy frame sets of a static scene at a fixed pose (bench,
  tests).

The flight path loads the simulator only for the two kinds that render.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from companiond.adapters.cameras import (
    CameraSource,
    Clock,
    PoseProvider,
    SyntheticCameraSource,
)
from companiond.config import Config
from companiond.errors import UsageError

SYNTHETIC_VARIANTS = 6  # pre-rendered noisy frame sets the synthetic source cycles through
KEY = "service.camera_source"


def _no_notice(event: str, severity: str, text: str = "", **fields: Any) -> None:
    pass


def camera_source(
    cfg: Config,
    clock: Clock,
    pose_provider: PoseProvider,
    notice: Callable[..., None] = _no_notice,
) -> CameraSource:
    """The camera source the config names; a :class:`UsageError` names the key when it cannot.

    ``notice(event, severity, text, **fields)`` hears what the source reports (a RealSense camera
    missing, unplugged, back, or disagreeing with the config): the daemon logs it and tells the
    GCS.
    """
    src = cfg.service.camera_source
    if src.kind == "replay":
        if src.path is None:
            raise UsageError(f"{KEY}.path: a replay source needs a recording (a .db3)")
        from companiond.adapters.recording import RecordingCameraSource

        return RecordingCameraSource(src.path, clock, cfg.perception.cameras)
    if src.kind == "realsense":
        try:
            mod = importlib.import_module("companiond.adapters.realsense")
        except ImportError as exc:
            raise UsageError(
                f"{KEY}.kind: realsense is not available here ({exc}); install "
                "companiond[realsense], or use synthetic, replay or scene"
            ) from None

        def on_event(ev: Any) -> None:
            text = ev.statustext if ev.severity != "debug" else ""
            notice(
                ev.event, ev.severity, text, camera=ev.camera, name=ev.name, serial=ev.serial,
                message=ev.message, wanted=list(ev.wanted), found=list(ev.found),
            )  # fmt: skip

        source: CameraSource = mod.make_source(cfg, clock, on_event=on_event)
        return source
    if src.kind == "scene":
        from companiond.sim.scene_camera import make_scene_source

        scene_source: CameraSource = make_scene_source(cfg, clock, pose_provider)
        return scene_source
    return synthetic_source(cfg, clock)


def camera_source_and_detector(cfg: Config) -> tuple[Callable[..., CameraSource], Any | None]:
    """The camera source factory for the daemon and the detector to give it (None: the daemon
    builds the flight detector itself).

    With ``service.camera_source.truth_detector`` (kind ``scene``) the detector is the
    simulator's ideal one (:class:`companiond.sim.scene_camera.SceneTruthDetector`), fed the
    scene and the pose of each capture by the source the factory builds (which then renders
    nothing).
    """
    src = cfg.service.camera_source
    if not (src.kind == "scene" and src.truth_detector):
        return camera_source, None
    from companiond.sim.scene_camera import SceneCameraSource, SceneTruthDetector

    truth = SceneTruthDetector(cfg)

    def factory(
        cfg: Config,
        clock: Clock,
        pose_provider: PoseProvider,
        notice: Callable[..., None] = _no_notice,
    ) -> CameraSource:
        source = camera_source(cfg, clock, pose_provider, notice)
        if isinstance(source, SceneCameraSource):
            truth.attach(source)
        return source

    return factory, truth


def synthetic_source(cfg: Config, clock: Clock) -> SyntheticCameraSource:
    """Noisy renders of the configured scene (or the default one) at :data:`SYNTHETIC_POSE`."""
    from companiond.sim import render as simrender
    from companiond.sim.scenario import load_scene
    from companiond.sim.scene import SYNTHETIC_POSE, Scene

    src = cfg.service.camera_source
    scene = Scene() if src.path is None else load_scene(Path(src.path))
    renderers = [simrender.DepthRenderer(c) for c in cfg.perception.cameras]
    noise = simrender.DepthNoise()
    rng = np.random.default_rng(src.seed)
    v = SYNTHETIC_POSE

    def render_variant(k: int) -> list[npt.NDArray[np.uint16]]:
        frames = simrender.render_rig(
            scene, cfg.perception, v.north_m, v.east_m, v.down_m, v.roll_rad, v.pitch_rad,
            v.yaw_rad, 0.0, rng, noise, renderers, k,
        )  # fmt: skip
        return [f.depth for f in frames]

    variants = [render_variant(k) for k in range(SYNTHETIC_VARIANTS)]
    n = len(cfg.perception.cameras)
    return SyntheticCameraSource(
        n, lambda k: variants[k % len(variants)], clock, src.rate_hz, src.latency_s
    )
