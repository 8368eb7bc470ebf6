"""``perception:`` section: the camera rig and the pole detector's parameters."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, model_validator

from companiond.config.base import Section

_FX_PAPER = 320.0 / math.tan(math.radians(30.0))  # +-30 deg H at 640 px
_FY_PAPER = 240.0 / math.tan(math.radians(23.0))  # +-23 deg V at 480 px


class CameraConfig(Section):
    """One depth camera: pinhole intrinsics and the static mount camera -> body (FRD).

    ``width``/``height``/``fx``/``fy``/``cx``/``cy``/``depth_scale_m`` describe the frames the
    detector gets. For the RealSense source they are only checked against what the camera
    reports (after decimation, when configured). The optical frame is x right, y down, z
    forward. ``mount_pitch_deg`` > 0 tilts the optical axis up (nose-up rotation about body y),
    as the paper's +30 deg camera.
    """

    name: str = Field(min_length=1, max_length=32)
    serial: str | None = Field(
        None,
        pattern=r"^[A-Za-z0-9_-]{1,32}$",
        description="the RealSense camera's serial number (companiond devices lists them); "
        "null: the only camera found (a one-camera rig only)",
    )
    width: int = Field(640, ge=16, le=4096)
    height: int = Field(480, ge=16, le=4096)
    fx: float = Field(_FX_PAPER, gt=0.0)
    fy: float = Field(_FY_PAPER, gt=0.0)
    cx: float = Field(319.5, ge=0.0)
    cy: float = Field(239.5, ge=0.0)
    depth_scale_m: float = Field(0.001, gt=0.0, le=1.0, description="metres per depth unit")
    min_range_m: float = Field(0.2, ge=0.0, le=10.0)
    max_range_m: float = Field(4.0, gt=0.0, le=20.0)
    mount_roll_deg: float = Field(0.0, ge=-180.0, le=180.0)
    mount_pitch_deg: float = Field(0.0, ge=-90.0, le=90.0)
    mount_yaw_deg: float = Field(0.0, ge=-180.0, le=180.0)
    position_body_m: tuple[float, float, float] = Field((0.0, 0.0, 0.0), strict=False)

    @model_validator(mode="after")
    def _consistent(self) -> CameraConfig:
        if not self.min_range_m < self.max_range_m:
            raise ValueError(
                f"min_range_m: {self.min_range_m} is not below max_range_m {self.max_range_m}"
            )
        if not self.cx < self.width:
            raise ValueError(f"cx: {self.cx} is outside the image (width {self.width} px)")
        if not self.cy < self.height:
            raise ValueError(f"cy: {self.cy} is outside the image (height {self.height} px)")
        return self


def _paper_rig() -> tuple[CameraConfig, ...]:
    return (
        CameraConfig(name="up", mount_pitch_deg=30.0, position_body_m=(0.1, 0.0, -0.05)),
        CameraConfig(name="down", mount_pitch_deg=-30.0, position_body_m=(0.1, 0.0, 0.05)),
    )


class DetectorConfig(Section):
    """Pole detector parameters (paper Section IV.B, then our refinements; docs/perception.md)."""

    pixel_stride: int = Field(2, ge=1, le=16, description="deproject every n-th pixel")
    voxel_m: float = Field(0.05, gt=0.0, le=1.0)
    outlier_radius_m: float = Field(0.15, gt=0.0, le=2.0)
    outlier_min_neighbours: int = Field(4, ge=0, le=100)
    bin_m: float = Field(0.25, gt=0.01, le=2.0, description="x-y histogram bin")
    min_points: int = Field(30, ge=1, le=100000, description="fewer supporting points = no pole")
    min_confidence: float = Field(0.5, ge=0.0, le=1.0)
    pole_radius_m: float = Field(0.3, gt=0.0, le=2.0, description="prior for the visible-half push")
    ground_clearance_m: float = Field(0.3, ge=0.0, le=5.0)
    # Beyond the paper (docs/perception.md): vertical-structure scoring and centreline refinement.
    refine: Literal["cylinder", "centroid", "none"] = Field(
        "cylinder",
        description="cylinder: tilted-cylinder fit; centroid: 3x3-bin centroid + (2/pi) r push; "
        "none: the paper's raw peak bin",
    )
    slice_m: float = Field(0.1, gt=0.01, le=1.0, description="height slice for vertical scoring")
    min_extent_m: float = Field(0.5, gt=0.0, le=10.0, description="min vertical extent of a pole")
    column_cell_m: float = Field(0.05, gt=0.005, le=0.5, description="x-y cell of the column test")
    column_min_height_m: float = Field(
        0.4, gt=0.0, le=5.0, description="a cell with less vertical presence is not pole surface"
    )
    gather_radius_m: float = Field(0.75, gt=0.1, le=3.0, description="candidate neighbourhood")
    min_radius_m: float = Field(0.08, gt=0.0, le=2.0, description="smallest credible pole radius")
    max_radius_m: float = Field(0.5, gt=0.0, le=3.0, description="largest credible pole radius")
    max_curvature: float = Field(
        0.1, ge=0.0, le=10.0, description="max |d2 radius / d height2| (1/m): spheres fail"
    )
    max_rms_m: float = Field(0.02, gt=0.0, le=0.5, description="max RMS of the cylinder fit, near")
    rms_per_m2: float = Field(
        0.003,
        ge=0.0,
        le=0.1,
        description="added to max_rms_m per m^2 of range (stereo noise ~ z^2 / fx), at fx = 554 px",
    )
    trim_m: float = Field(
        0.03, gt=0.0, le=0.5, description="fit residual beyond which a point is out"
    )
    max_tilt_deg: float = Field(10.0, ge=0.0, le=45.0, description="max credible pole lean")
    max_candidates: int = Field(4, ge=1, le=32, description="columns examined per frame pair")

    @model_validator(mode="after")
    def _radii_ordered(self) -> DetectorConfig:
        if not self.min_radius_m < self.max_radius_m:
            raise ValueError(
                f"min_radius_m: {self.min_radius_m} is not below max_radius_m {self.max_radius_m}"
            )
        return self


class PerceptionConfig(Section):
    """The camera rig and detector."""

    cameras: tuple[CameraConfig, ...] = Field(
        default_factory=_paper_rig, min_length=1, max_length=4, strict=False
    )
    detector: DetectorConfig = DetectorConfig()
    camera_stale_timeout_s: float = Field(0.3, gt=0.0, le=5.0)
    level_with_attitude: bool = Field(
        True, description="level the cloud with ATTITUDE roll/pitch before the x-y histogram"
    )
