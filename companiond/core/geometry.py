"""Small frame helpers shared by perception, control and the simulator."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle into (-pi, pi]."""
    a = math.fmod(angle_rad + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def rot_x(a: float) -> NDArray[np.float64]:
    """Rotation matrix about x (roll), active, right-handed."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> NDArray[np.float64]:
    """Rotation matrix about y (pitch), active, right-handed."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> NDArray[np.float64]:
    """Rotation matrix about z (yaw), active, right-handed."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def body_to_ned(roll_rad: float, pitch_rad: float, yaw_rad: float) -> NDArray[np.float64]:
    """Rotation body (FRD) -> NED for aerospace ZYX Euler angles (as MAVLink ATTITUDE)."""
    return rot_z(yaw_rad) @ rot_y(pitch_rad) @ rot_x(roll_rad)


def heading_to_ned_xy(vx: float, vy: float, yaw_rad: float) -> tuple[float, float]:
    """Rotate a horizontal heading-frame vector into north/east by the vehicle's yaw."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return c * vx - s * vy, s * vx + c * vy


def ned_to_heading_xy(vn: float, ve: float, yaw_rad: float) -> tuple[float, float]:
    """Rotate a north/east vector into the heading frame (inverse of heading_to_ned_xy)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return c * vn + s * ve, -s * vn + c * ve
