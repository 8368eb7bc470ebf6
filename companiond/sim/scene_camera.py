"""The ``scene`` camera source: both cameras rendered from the pose the autopilot reports.

Selected in ``companiond run``'s config with ``service.camera_source.kind: scene`` and ``path`` =
a scene file (``sitl_fixtures/scenes/*.yaml``) or a scenario file (then its ``sensor`` section
sets the noise, the resolution factor for the noise and the dropout bursts). Frames are paced on
the SERVICE clock (the autopilot's time_boot_ms with ``mavlink.clock: autopilot``), so a sped-up
SITL autopilot gets frames at ``rate_hz`` of simulated time, not of wall time:

- a capture is due every ``1 / rate_hz`` service seconds; the pose is the newest the pose provider
  returns (LOCAL_POSITION_NED + ATTITUDE, as the daemon received them); no pose -> no frame;
- the frame pair is rendered with :func:`companiond.sim.render.render_rig` (RealSense-like noise
  from a seeded generator) in an executor thread and delivered ``latency_s`` service seconds after
  its capture, stamped with the capture time;
- dropout bursts (scripted in the scenario, timed from the first pose the source sees, which
  against ``companiond sitl``'s autopilot is the scenario start, plus random ones) either blank the
  frames (``blank``: a healthy camera that sees nothing, i.e. a missed detection) or withhold them
  (``drop``: the cameras go stale).

The wall-clock pacing polls the service clock every ``poll_s`` (1 ms by default).
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import AsyncIterator, Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from companiond.adapters.waits import wait_event
from companiond.core.types import DepthFrame, PoleObservation, VehicleState
from companiond.errors import UsageError

if TYPE_CHECKING:
    from companiond.config import Config
    from companiond.sim.scenario import Dropout
    from companiond.sim.scene import Scene

Clock = Callable[[], float]
PoseProvider = Callable[[], VehicleState | None]
POSES_KEPT = 256  # frame pairs whose capture pose is remembered (about 8 s at 30 Hz)


class SceneCameraSource:
    """Frames of every rig camera rendered from the reported pose (see the module docstring)."""

    def __init__(
        self,
        cfg: Config,
        scene: Scene,
        clock: Clock,
        pose_provider: PoseProvider,
        noise: Any,
        rate_hz: float = 30.0,
        latency_s: float = 0.03,
        seed: int = 0,
        dropouts: tuple[Dropout, ...] = (),
        dropout_mode: str = "blank",
        poll_s: float = 0.001,
        render: bool = True,
    ) -> None:
        from companiond.sim.render import DepthRenderer

        if not rate_hz > 0:
            raise ValueError(f"scene camera rate must be > 0 Hz, got {rate_hz}")
        self.cfg = cfg
        self.scene = scene
        self.clock = clock
        self.pose_provider = pose_provider
        self.noise = noise
        self.period_s = 1.0 / rate_hz
        self.latency_s = latency_s
        self.rng = np.random.default_rng(seed)
        self.dropouts = dropouts
        self.dropout_mode = dropout_mode
        self.poll_s = poll_s
        # render False (the ideal detector perceives): 1x1 blank frames, no rendering cost
        self.render = render
        self.renderers = [DepthRenderer(c) for c in cfg.perception.cameras] if render else []
        self.frame_number = 0
        self.errors = 0
        self.dropped = 0
        # the pose each recent frame pair was rendered from (None: blanked by a dropout), for
        # the ideal detector (SceneTruthDetector)
        self._poses: dict[int, VehicleState | None] = {}
        self._t0: float | None = None  # service time of the first pose
        self._closed = asyncio.Event()

    async def start(self) -> None:
        """Load the renderer's and the detector's compiled kernels now (numba's cache, ~1 s),
        so the first simulated seconds are not flown blind. The daemon awaits this before it
        talks to the autopilot."""
        self._closed.clear()
        await asyncio.get_running_loop().run_in_executor(None, self._warm)

    def _warm(self) -> None:
        from companiond.core.perception.detector import Detector

        if not self.render:
            return
        pose = VehicleState(0.0, -3.0, 0.0, -3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        frames = self._render(pose, 0.0, -1)
        # numba dispatchers are per process: one detection compiles/loads them for the daemon's
        Detector(self.cfg.perception).detect(frames, 0.0, 0.0, time_s=0.0)

    async def close(self) -> None:
        """Stop delivering."""
        self._closed.set()

    def _remember_pose(self, frame_number: int, pose: VehicleState | None) -> None:
        self._poses[frame_number] = pose
        while len(self._poses) > POSES_KEPT:
            del self._poses[next(iter(self._poses))]  # oldest first (insertion order)

    def pose_of(self, frame_number: int) -> VehicleState | None:
        """The pose frame pair ``frame_number`` was rendered from (None: unknown, or blanked)."""
        return self._poses.get(frame_number)

    def _in_dropout(self, t: float) -> bool:
        if self._t0 is None:
            return False
        rel = t - self._t0
        return any(b.start_s <= rel < b.start_s + b.duration_s for b in self.dropouts)

    def _render(self, pose: VehicleState, t_cap: float, n: int) -> list[DepthFrame]:
        from companiond.sim.render import render_rig

        return render_rig(
            self.scene,
            self.cfg.perception,
            pose.north_m,
            pose.east_m,
            pose.down_m,
            pose.roll_rad,
            pose.pitch_rad,
            pose.yaw_rad,
            t_cap,
            self.rng,
            self.noise,
            self.renderers,
            n,
        )

    async def _wait_until(self, t_service: float) -> bool:
        """Sleep (polling the service clock) until it reaches ``t_service``; False if closed."""
        while self.clock() < t_service:
            if self._closed.is_set():
                return False
            await wait_event(self._closed, self.poll_s)
        return not self._closed.is_set()

    async def frames(self) -> AsyncIterator[DepthFrame]:
        """Frame pairs at ``rate_hz`` of service time, each delivered ``latency_s`` after its
        capture (a pipeline: captures keep their schedule while earlier ones are in flight)."""
        loop = asyncio.get_running_loop()
        next_cap: float | None = None
        pending: deque[tuple[float, list[DepthFrame]]] = deque()
        while not self._closed.is_set():
            now = self.clock()
            while pending and pending[0][0] <= now:
                for f in pending.popleft()[1]:
                    yield f
            pose = self.pose_provider()
            if pose is not None and self._t0 is None:
                self._t0 = now
            if pose is not None and (next_cap is None or now >= next_cap):
                t_cap = now
                next_cap = (now if next_cap is None else next_cap) + self.period_s
                if next_cap < now:
                    next_cap = now + self.period_s  # fell behind: skip captures, never burst
                n = self.frame_number
                self.frame_number += 1
                self._remember_pose(n, None if self._in_dropout(t_cap) else pose)
                if self._in_dropout(t_cap):
                    if self.dropout_mode == "drop":
                        self.dropped += 1
                        continue
                    frames = [
                        DepthFrame(i, t_cap, np.zeros((c.height, c.width), np.uint16), n)
                        for i, c in enumerate(self.cfg.perception.cameras)
                    ]
                elif not self.render:
                    frames = [
                        DepthFrame(i, t_cap, np.zeros((1, 1), np.uint16), n)
                        for i in range(len(self.cfg.perception.cameras))
                    ]
                else:
                    try:
                        frames = await loop.run_in_executor(None, self._render, pose, t_cap, n)
                    except Exception:
                        self.errors += 1
                        continue
                pending.append((t_cap + self.latency_s, frames))
                continue
            wake = now + self.period_s if next_cap is None or pose is None else next_cap
            if pending:
                wake = min(wake, pending[0][0])
            if not await self._wait_until(wake):
                return


def make_scene_source(cfg: Config, clock: Clock, pose_provider: PoseProvider) -> SceneCameraSource:
    """The scene source for ``cfg.service.camera_source`` (kind ``scene``)."""
    from companiond.sim.lockstep import sensor_noise
    from companiond.sim.render import DepthNoise
    from companiond.sim.scenario import (
        _read_yaml,
        dropout_schedule,
        load_scenario,
        load_scene,
        resolve_scene,
    )

    src = cfg.service.camera_source
    if src.path is None:
        raise UsageError("service.camera_source.path: the scene source needs a scene file")
    path = resolve_scene(src.path)  # a shipped scene's name, or a scene or scenario file
    data = _read_yaml(path)
    dropouts: tuple[Dropout, ...] = ()
    mode = "blank"
    if "pilot" in data or "duration_s" in data:
        scn = load_scenario(path)
        scene = scn.scene
        noise = sensor_noise(scn)  # the resolution is already in cfg (Scenario.config)
        dropouts = dropout_schedule(scn.sensor, scn.duration_s, src.seed + 2)
        mode = scn.sensor.dropout_mode
    else:
        scene = load_scene(path)
        noise = DepthNoise()
    return SceneCameraSource(
        cfg,
        scene,
        clock,
        pose_provider,
        noise,
        rate_hz=src.rate_hz,
        latency_s=src.latency_s,
        seed=src.seed,
        dropouts=dropouts,
        dropout_mode=mode,
        render=not src.truth_detector,
    )


class SceneTruthDetector:
    """The ideal detector for the daemon (``service.camera_source.truth_detector``): what
    :class:`~companiond.sim.truth_detector.TruthDetector` reports from the scene's geometry at
    the pose the frames were captured at (the pose the autopilot reported at the capture).

    :meth:`attach` it to the :class:`SceneCameraSource` that delivers the frames (its scene is
    the one perceived); before that, for frames that source did not capture, and for frames
    blanked by a dropout burst, it sees nothing.
    """

    def __init__(self, cfg: Config) -> None:
        self.perception = cfg.perception
        self.source: SceneCameraSource | None = None
        self.truth: Any = None

    def attach(self, source: SceneCameraSource) -> None:
        """Perceive ``source``'s scene at its capture poses."""
        from companiond.sim.truth_detector import TruthDetector

        self.source = source
        self.truth = TruthDetector(source.scene, self.perception)

    def detect(
        self,
        frames: Sequence[DepthFrame | None],
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        time_s: float | None = None,
    ) -> PoleObservation:
        """The detector's shape: the ideal observation for the frames' capture pose."""
        present = [f for f in frames if f is not None]
        pose = None
        if self.source is not None and present:
            pose = self.source.pose_of(present[0].frame_number)
        if self.truth is None:
            return PoleObservation(0.0 if time_s is None else time_s, False)
        if pose is None:
            return self.truth.detect([None] * len(frames), roll_rad, pitch_rad, time_s)
        return self.truth.at(pose).detect(frames, roll_rad, pitch_rad, time_s)
