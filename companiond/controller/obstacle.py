"""The OBSTACLE_DISTANCE payload the controller sends for the autopilot's own avoidance.

ArduPilot's proximity library (PRX1_TYPE 2 MAVLink) reads 72 body-frame bins of 5 degrees,
clockwise from the nose, in centimetres, and forgets them 0.5 s after the last message; a bin of
``max_distance + 1`` means nothing there and UINT16_MAX means not measured. The pole's bins (the
angle it subtends, about +-asin(r/d), plus half a bin) carry its surface range.
"""

from __future__ import annotations

import math

from companiond.config.perception import PerceptionConfig
from companiond.controller.outputs import UNKNOWN_CM, ObstacleDistance
from companiond.core.tracker import PoleEstimate

OBSTACLE_BINS = 72
OBSTACLE_INCREMENT_DEG = 5.0


def obstacle_distance(
    perception: PerceptionConfig, sensing: bool, pole: PoleEstimate | None
) -> ObstacleDistance:
    """72 bins: the pole's at its surface range, the rest "nothing there" (or unknown when blind).

    ``sensing`` is False when no camera delivers frames: with no pole known either, every bin is
    unknown, never "clear".
    """
    cams = perception.cameras
    min_cm = max(1, round(min(c.min_range_m for c in cams) * 100.0))
    max_cm = round(max(c.max_range_m for c in cams) * 100.0)
    if not sensing and pole is None:
        return ObstacleDistance(
            (UNKNOWN_CM,) * OBSTACLE_BINS, min_cm, max_cm, OBSTACLE_INCREMENT_DEG
        )
    bins = [max_cm + 1] * OBSTACLE_BINS
    if pole is not None and math.isfinite(pole.range_m) and math.isfinite(pole.bearing_rad):
        r_pole = perception.detector.pole_radius_m
        surface_cm_f = (pole.range_m - r_pole) * 100.0  # float first: a huge range is clear
        if surface_cm_f <= max_cm:
            surface_cm = max(min_cm, round(surface_cm_f))
            if pole.range_m > r_pole:
                half_deg = math.degrees(math.asin(min(1.0, r_pole / pole.range_m)))
            else:
                half_deg = 90.0
            centre_deg = math.degrees(pole.bearing_rad)
            half_bin = OBSTACLE_INCREMENT_DEG / 2.0
            for i in range(OBSTACLE_BINS):
                diff = (i * OBSTACLE_INCREMENT_DEG - centre_deg + 180.0) % 360.0 - 180.0
                if abs(diff) <= half_deg + half_bin:
                    bins[i] = surface_cm
    return ObstacleDistance(tuple(bins), min_cm, max_cm, OBSTACLE_INCREMENT_DEG)
