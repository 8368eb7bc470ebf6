"""``service:`` section: rates, camera sources and logs of the daemon."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from companiond.config.base import Section


class SpatialFilterConfig(Section):
    """librealsense's edge-preserving spatial filter (``rs.spatial_filter``)."""

    enabled: bool = False
    magnitude: int = Field(2, ge=1, le=5, description="filter iterations")
    smooth_alpha: float = Field(0.5, ge=0.25, le=1.0, description="1 = no filtering")
    smooth_delta: int = Field(20, ge=1, le=50, description="edge threshold, disparity steps")
    holes_fill: int = Field(0, ge=0, le=5, description="0 off, 1-4: 2/4/8/16 px, 5 unlimited")


class TemporalFilterConfig(Section):
    """librealsense's temporal filter (``rs.temporal_filter``): smooths with past frames."""

    enabled: bool = False
    smooth_alpha: float = Field(0.4, ge=0.0, le=1.0, description="weight of the newest frame")
    smooth_delta: int = Field(20, ge=1, le=100, description="edge threshold, disparity steps")
    persistence: int = Field(
        3, ge=0, le=8, description="hole persistence mode (0 off ... 8 indefinitely)"
    )


class RealSenseFilterConfig(Section):
    """Which librealsense post-processing filters run, in Intel's recommended order.

    decimation -> (depth to disparity) -> spatial -> temporal -> (disparity to depth) -> hole
    filling. Every filter is off by default: the detector is tuned on unfiltered frames.
    """

    decimation: int = Field(1, ge=1, le=8, description="decimation magnitude; 1 = off")
    disparity_domain: bool = Field(
        True, description="run spatial/temporal on disparity (Intel's recommendation)"
    )
    spatial: SpatialFilterConfig = SpatialFilterConfig()
    temporal: TemporalFilterConfig = TemporalFilterConfig()
    hole_filling: Literal["off", "fill_from_left", "farest_from_around", "nearest_from_around"] = (
        "off"
    )

    @property
    def any_enabled(self) -> bool:
        """True when at least one filter runs."""
        return (
            self.decimation > 1
            or self.spatial.enabled
            or self.temporal.enabled
            or self.hole_filling != "off"
        )


class RealSenseConfig(Section):
    """The RealSense source (``kind: realsense``): device settings shared by every camera.

    The depth resolution is each camera's ``width`` x ``height`` (times the decimation magnitude
    when decimation is on) and the rate ``camera_source.rate_hz``.
    """

    visual_preset: Literal[
        "default", "high_accuracy", "high_density", "medium_density", "hand", "custom"
    ] = "default"
    emitter_enabled: bool = True
    global_time: bool = Field(
        True, description="device timestamps in the host's time domain (librealsense global time)"
    )
    intrinsics_tolerance_px: float = Field(
        0.5, gt=0.0, le=50.0, description="largest |config - device| of fx, fy, cx, cy, px"
    )
    stall_timeout_s: float = Field(
        1.0, gt=0.0, le=30.0, description="no frame for this long: the camera is reopened"
    )
    retry_interval_s: float = Field(
        2.0, gt=0.0, le=60.0, description="between attempts to find or open a missing camera"
    )
    filters: RealSenseFilterConfig = RealSenseFilterConfig()


class RecordingConfig(Section):
    """Recording the depth streams during ``companiond run`` (librealsense's ``.db3`` format)."""

    enabled: bool = False
    directory: Path | None = Field(None, strict=False, description="null: the log directory")
    disk_budget_mib: float = Field(
        2048.0, gt=0.0, le=1_000_000.0, description="recording stops before it exceeds this"
    )
    frame_divisor: int = Field(3, ge=1, le=1000, description="record every n-th frame per camera")


class CameraSourceConfig(Section):
    """Where depth frames come from.

    ``synthetic``: a rendered static scene at a fixed pose (bench, tests). ``replay``: frames from a
    recording (``path``). ``scene``: rendered from the pose the autopilot reports, against the scene
    file ``path`` (SITL against any autopilot). ``realsense``: the flight cameras (settings in
    ``realsense``). ``rate_hz`` is the depth rate of every kind (a RealSense camera offers 6, 15,
    30, 60 or 90 Hz, depending on the resolution).
    """

    kind: Literal["synthetic", "replay", "scene", "realsense"] = "realsense"
    path: Path | None = Field(None, strict=False)
    rate_hz: float = Field(30.0, gt=0.0, le=120.0)
    latency_s: float = Field(0.03, ge=0.0, le=1.0)
    seed: int = 0
    truth_detector: bool = Field(
        False,
        description="scene only: perceive with the simulator's ideal detector (the scene's "
        "geometry at the pose each frame was rendered from) instead of the flight detector",
    )
    realsense: RealSenseConfig = RealSenseConfig()

    @model_validator(mode="after")
    def _truth_needs_scene(self) -> CameraSourceConfig:
        if self.truth_detector and self.kind != "scene":
            raise ValueError(
                f"truth_detector: true needs kind: scene (the scene's geometry), got {self.kind}"
            )
        return self


class LogConfig(Section):
    """structlog JSON-lines flight logs and the MAVLink .tlog (docs/log-format.md)."""

    directory: Path = Field(Path("/var/log/companiond"), strict=False)
    tlog: bool = True
    level: Literal["debug", "info", "warning", "error"] = "info"
    max_total_mb: int | None = Field(
        4096,
        ge=1,
        le=10_000_000,
        description="disk budget of the folder's run logs; oldest runs removed first; null = none",
    )


class ServiceConfig(Section):
    """The asyncio service."""

    control_rate_hz: float = Field(50.0, ge=5.0, le=400.0)
    camera_source: CameraSourceConfig = CameraSourceConfig()
    recording: RecordingConfig = RecordingConfig()
    log: LogConfig = LogConfig()
    systemd_notify: bool = True
