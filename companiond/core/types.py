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


@dataclass(frozen=True, slots=True)
class PoleObservation:
    """What the detector saw in one frame pair (or that it saw no credible pole).

    ``range_m`` is the horizontal distance from the vehicle centre to the pole centreline and
    ``bearing_rad`` the angle from heading-frame x to the pole centre (positive to the right).
    ``top_above_vehicle_m`` is the pole top's height above the vehicle (positive up) when seen.
    ``time_s`` is the capture time of the newer frame of the pair.
    """

    time_s: float
    detected: bool
    range_m: float = math.nan
    bearing_rad: float = math.nan
    top_above_vehicle_m: float | None = None
    n_points: int = 0
    confidence: float = 0.0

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
