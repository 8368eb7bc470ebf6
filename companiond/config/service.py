"""``service:`` section: rates, camera sources and logs of the daemon."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field

from companiond.config.base import Section


class CameraSourceConfig(Section):
    """Where depth frames come from.

    ``synthetic``: a rendered static scene at a fixed pose (bench, tests). ``replay``: frames from a
    recording (``path``). ``scene``: rendered from the pose the autopilot reports, against the scene
    file ``path`` (SITL against any autopilot). ``realsense``: the flight cameras.
    """

    kind: Literal["synthetic", "replay", "scene", "realsense"] = "realsense"
    path: Path | None = Field(None, strict=False)
    rate_hz: float = Field(30.0, gt=0.0, le=120.0)
    latency_s: float = Field(0.03, ge=0.0, le=1.0)
    seed: int = 0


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
    log: LogConfig = LogConfig()
    systemd_notify: bool = True
