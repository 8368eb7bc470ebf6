"""Plain values that flow between the layers (see docs/architecture.md).

Frames (see docs/frames.md):
- NED: earth frame, x north, y east, z down, metres; the autopilot's LOCAL_POSITION_NED frame.
- body: FRD, x forward, y right, z down, attached to the airframe.
- heading: FRD rotated by yaw only (the body frame levelled). Stick requests, pole range/bearing and
  commands live here: it is what ArduPilot calls BODY_NED and what the companion rotates by yaw into
  LOCAL_NED before sending SET_POSITION_TARGET_LOCAL_NED.
Angles in radians, yaw positive clockwise seen from above, bearings in (-pi, pi].
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


class InspectState(enum.IntEnum):
    """The paper's modes and states (Section V): Manual, then States 1-4 of Inspect mode."""

    MANUAL = 0
    S1_NO_DETECTION = 1
    S2_DETECTED = 2
    S3_THREAT = 3
    S4_INSIDE = 4

    @property
    def short(self) -> str:
        """Short label for STATUSTEXT and logs: MAN, S1 .. S4."""
        return "MAN" if self is InspectState.MANUAL else f"S{int(self)}"


@dataclass(frozen=True, slots=True)
class StickRequest:
    """The pilot's request u~ from the secondary transmitter, in the heading frame.

    ``vz_m_s`` is positive down (NED). ``inspect_switch`` is None when no switch is mapped.
    """

    vx_m_s: float
    vy_m_s: float
    vz_m_s: float
    yaw_rate_rad_s: float
    inspect_switch: bool | None = None

    @staticmethod
    def zero() -> StickRequest:
        """Sticks centred."""
        return StickRequest(0.0, 0.0, 0.0, 0.0, None)


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Vehicle pose and velocity as the autopilot reports them (ATTITUDE, LOCAL_POSITION_NED)."""

    time_s: float
    north_m: float
    east_m: float
    down_m: float
    vn_m_s: float
    ve_m_s: float
    vd_m_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    yaw_rate_rad_s: float = 0.0


OBSTACLE_SECTORS = 72  # 5 degree sectors, clockwise from the heading-frame x axis
OBSTACLE_SECTOR_DEG = 360.0 / OBSTACLE_SECTORS


@dataclass(frozen=True, slots=True)
class ColumnObservation:
    """A vertical column the detector found (a pole, a trunk, a mast), heading frame.

    ``range_m``/``bearing_rad`` as :class:`PoleObservation`'s (horizontal, to the column's axis);
    ``radius_m`` its fitted radius; ``top_above_vehicle_m`` its highest point seen above the
    vehicle (positive up) when its top is in view, else None; ``seen_above_vehicle_m`` its
    highest point seen above the vehicle, top in view or not (None: not measured); ``extent_m``
    the vertical length seen; ``confidence`` in [0, 1] (of the fit).

    ``pole_likeness`` in [0, 1]: how well it fits a pole (a crossarm at its top, its top out of
    view, a bare top, a crown above it; radius against the pole prior; height seen), the
    detector's pole being the most pole-like (nearest among near-equals); ``crowned``: a tree's
    crown seen above its top (a trunk, an obstacle, not the pole).
    """

    range_m: float
    bearing_rad: float
    radius_m: float
    extent_m: float
    confidence: float
    top_above_vehicle_m: float | None = None
    pole_likeness: float = 1.0
    crowned: bool = False
    seen_above_vehicle_m: float | None = None


@dataclass(frozen=True, slots=True)
class CrossarmObservation:
    """A horizontal bar across the top of the pole (the crossarm), heading frame.

    ``height_above_vehicle_m`` is the bar's axis height above the vehicle (positive up);
    ``azimuth_rad`` the direction of the bar's axis (the wires run along it), in [0, pi);
    ``half_length_m`` half the length seen either side of the pole; ``wires_seen`` whether
    wire returns along the axis confirm it; ``confidence`` in [0, 1].
    """

    height_above_vehicle_m: float
    azimuth_rad: float
    half_length_m: float
    confidence: float
    wires_seen: bool = False


@dataclass(frozen=True, slots=True)
class WireObservation:
    """A thin, nearly horizontal straight line in the cloud (a wire), seen with or without a
    pole, heading frame.

    ``x_m``/``y_m`` the middle of the run seen (forward, right); ``above_vehicle_m`` its height
    there above the vehicle (positive up); ``azimuth_rad`` the direction it runs, in [0, pi)
    from the nose toward the right; ``half_length_m`` half the length seen.
    """

    x_m: float
    y_m: float
    above_vehicle_m: float
    azimuth_rad: float
    half_length_m: float
    n_points: int = 0


@dataclass(frozen=True, slots=True)
class PoleObservation:
    """What the detector saw in one frame pair (or that it saw no credible pole).

    ``range_m`` is the horizontal distance from the vehicle centre to the pole centreline and
    ``bearing_rad`` the angle from heading-frame x to the pole centre (positive to the right).
    ``top_above_vehicle_m`` is the pole top's height above the vehicle (positive up) when seen;
    ``seen_above_vehicle_m`` the highest point of the pole seen above the vehicle, its top in
    view or not (a top out of view is above it; None: not measured).
    ``time_s`` is the capture time of the newer frame of the pair.

    Beyond the pole: ``columns`` every vertical column confirmed in this frame pair (the pole
    among them when detected; the tracker decides which is the pole over time); ``crossarm`` the
    bar at the pole's top when seen; ``sectors_m`` the nearest horizontal distance to anything
    above the ground per :data:`OBSTACLE_SECTORS` sector of the heading frame (sector i covers
    bearings [i, i + 1) x 5 deg clockwise from the nose; inf = nothing within range, nan = not
    seen by any camera), or None when the detector does not measure it; ``wires`` the overhead
    lines seen in this frame pair, pole or no pole (what places the T-zone's wire box before
    any pole is known).
    """

    time_s: float
    detected: bool
    range_m: float = math.nan
    bearing_rad: float = math.nan
    top_above_vehicle_m: float | None = None
    n_points: int = 0
    confidence: float = 0.0
    columns: tuple[ColumnObservation, ...] = ()
    crossarm: CrossarmObservation | None = None
    sectors_m: tuple[float, ...] | None = None
    seen_above_vehicle_m: float | None = None
    wires: tuple[WireObservation, ...] = ()

    @staticmethod
    def none(time_s: float, n_points: int = 0) -> PoleObservation:
        """No credible pole in this frame pair."""
        return PoleObservation(time_s=time_s, detected=False, n_points=n_points)


@dataclass(frozen=True, slots=True)
class Command:
    """The assisted command u sent to the autopilot, in the heading frame (vz positive down)."""

    vx_m_s: float
    vy_m_s: float
    vz_m_s: float
    yaw_rate_rad_s: float

    @staticmethod
    def hold() -> Command:
        """Zero velocity, zero yaw rate."""
        return Command(0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True, eq=False)
class DepthFrame:
    """One depth image from camera ``camera`` (index into ``perception.cameras``).

    ``depth`` is a (height, width) uint16 array in the camera's depth units (0 = invalid);
    ``time_s`` the capture time on the service clock; ``frame_number`` as the camera counts.
    """

    camera: int
    time_s: float
    depth: npt.NDArray[np.uint16]
    frame_number: int = 0
