"""The inspection scene: pole, crossarm, wires, ground and clutter, in the NED earth frame.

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
class Tree:
    """A tree: a vertical trunk (a cylinder from the ground) under a spherical crown.

    ``base_ned_m`` is the trunk's foot on the ground; the crown's centre sits
    ``crown_radius_m * crown_overlap`` above the trunk's top, so the trunk's top is inside the
    crown (``crown_radius_m`` 0: a bare trunk, a stump or a mast).
    """

    base_ned_m: tuple[float, float, float]
    trunk_radius_m: float = 0.12
    trunk_height_m: float = 2.5
    crown_radius_m: float = 1.5
    crown_overlap: float = 0.6

    def __post_init__(self) -> None:
        if not (self.trunk_radius_m > 0.0 and self.trunk_height_m > 0.0):
            raise ValueError("trunk_radius_m and trunk_height_m must be > 0")
        if not (self.crown_radius_m >= 0.0 and 0.0 <= self.crown_overlap < 1.0):
            raise ValueError("crown_radius_m must be >= 0 and crown_overlap in [0, 1)")

    def crown_centre_ned_m(self) -> tuple[float, float, float]:
        """Centre of the crown (NED)."""
        b = self.base_ned_m
        return (b[0], b[1], b[2] - self.trunk_height_m - self.crown_overlap * self.crown_radius_m)


@dataclass(frozen=True, slots=True)
class Fence:
    """A straight fence on the ground from ``start_ne_m`` to ``end_ne_m`` (north, east).

    Square posts of ``post_width_m`` every ``post_spacing_m`` (and at both ends), ``rails``
    horizontal rails (``rail_height_m`` tall, ``thickness_m`` deep) between the ground and the top,
    and, when ``board_width_m`` > 0, vertical boards of that width with ``board_gap_m`` between
    them over the whole length (a board fence: a plane with gaps).
    """

    start_ne_m: tuple[float, float]
    end_ne_m: tuple[float, float]
    height_m: float = 1.5
    post_spacing_m: float = 2.0
    post_width_m: float = 0.1
    rails: int = 2
    rail_height_m: float = 0.1
    thickness_m: float = 0.03
    board_width_m: float = 0.1
    board_gap_m: float = 0.05

    def __post_init__(self) -> None:
        if not (self.height_m > 0.0 and self.post_spacing_m > 0.0 and self.post_width_m > 0.0):
            raise ValueError("height_m, post_spacing_m and post_width_m must be > 0")
        if not (0 <= self.rails <= 8 and self.board_width_m >= 0.0 and self.board_gap_m >= 0.0):
            raise ValueError("rails in [0, 8], board_width_m and board_gap_m >= 0")
        if math.dist(self.start_ne_m, self.end_ne_m) > 200.0:
            raise ValueError("a fence is at most 200 m long")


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
    # Out of the repr, as the campaign hashes the repr of its seeded scenes (which have neither).
    trees: tuple[Tree, ...] = field(default_factory=tuple, repr=False)
    fences: tuple[Fence, ...] = field(default_factory=tuple, repr=False)


# the synthetic camera source's fixed pose: 3 m south of the default scene's pole, facing it
# (yaw 0 = north), 3 m up
SYNTHETIC_POSE = VehicleState(0.0, -3.0, 0.0, -3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
