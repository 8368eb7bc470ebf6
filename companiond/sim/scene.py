"""The inspection scene: pole, crossarm, wires, ground and distractors, in the NED earth frame.

The pole's base sits on the ground at ``base_ned_m`` (down = 0 is ground level); its top is
``height_m`` above the base. Heights are positive up, positions NED (down negative above ground).
Shared by the depth renderer, the vehicle's collision check, the campaign and the coverage tool.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from companiond.core.types import VehicleState


@dataclass(frozen=True, slots=True)
class Pole:
    """A wooden pole: a cylinder, possibly tilted ``tilt_deg`` toward ``tilt_azimuth_deg``."""

    base_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius_m: float = 0.2
    height_m: float = 6.0
    tilt_deg: float = 0.0
    tilt_azimuth_deg: float = 0.0

    def axis_ned(self) -> tuple[float, float, float]:
        """Unit vector from base to top (NED, so its down component is negative)."""
        t, a = math.radians(self.tilt_deg), math.radians(self.tilt_azimuth_deg)
        return (math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), -math.cos(t))

    def top_ned_m(self) -> tuple[float, float, float]:
        """The top of the centreline."""
        ax = self.axis_ned()
        return tuple(b + self.height_m * u for b, u in zip(self.base_ned_m, ax, strict=True))  # type: ignore[return-value]


@dataclass(frozen=True, slots=True)
class Crossarm:
    """A box centred on the pole top, ``half_length_m`` (the paper's r_c) each side, along
    ``yaw_deg`` (psi_c, from north toward east)."""

    half_length_m: float = 1.5
    yaw_deg: float = 0.0
    width_m: float = 0.1
    thickness_m: float = 0.1
    below_top_m: float = 0.15


@dataclass(frozen=True, slots=True)
class Wires:
    """Up to four parallel wires perpendicular to the crossarm, resting on it."""

    count: int = 2
    radius_m: float = 0.012
    length_m: float = 40.0


@dataclass(frozen=True, slots=True)
class Wall:
    """A vertical rectangle: centre (NED, down at its mid-height), facing ``yaw_deg``."""

    centre_ned_m: tuple[float, float, float]
    yaw_deg: float
    width_m: float
    height_m: float


@dataclass(frozen=True, slots=True)
class Blob:
    """A sphere standing in for a tree or bush."""

    centre_ned_m: tuple[float, float, float]
    radius_m: float


@dataclass(frozen=True, slots=True)
class Scene:
    """Everything the cameras can see and the vehicle can hit. ``ground`` False: no ground plane."""

    pole: Pole | None = Pole()
    crossarm: Crossarm | None = Crossarm()
    wires: Wires | None = Wires()
    ground: bool = True
    walls: tuple[Wall, ...] = field(default_factory=tuple)
    extra_poles: tuple[Pole, ...] = field(default_factory=tuple)
    blobs: tuple[Blob, ...] = field(default_factory=tuple)


# the synthetic camera source's fixed pose: 3 m south of the default scene's pole, facing it
# (yaw 0 = north), 3 m up
SYNTHETIC_POSE = VehicleState(0.0, -3.0, 0.0, -3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
