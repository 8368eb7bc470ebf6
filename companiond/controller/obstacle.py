"""The OBSTACLE_DISTANCE payload the controller sends for the autopilot's own avoidance.

ArduPilot's proximity library (PRX1_TYPE 2 MAVLink) reads 72 bins of 5 degrees, clockwise from
the nose, in centimetres, as horizontal distances at yaw angles relative to the vehicle's heading
(bin j at ``j * increment + angle_offset`` degrees), and forgets them 0.5 s after the last
message; a bin of ``max_distance + 1`` means nothing there and UINT16_MAX means not measured
(ArduPilot skips both, and every bin outside ``[min_distance, max_distance]``).

Without obstacle sectors (a detector that does not measure them) the pole's bins (the angle it
subtends, about +-asin(r/d), plus half a bin) carry its surface range, and so do the other
tracked columns' bins; the rest is "nothing there". With sectors (``PoleObservation.sectors_m``:
the nearest horizontal distance to anything above the ground per 5 degree sector of the heading
frame, sector i covering [5 i, 5 i + 5) degrees) each bin is its sector's value (nan -> unknown,
inf or beyond the cameras' range -> nothing there), ``angle_offset`` 2.5 degrees puts bin i at
its sector's centre, and the pole's and the columns' bins are laid over them (the smaller
distance wins). The sectors are levelled (heading frame), which is what ArduPilot's simple
avoidance expects: it rotates the velocity into the body frame by yaw only, so roll and pitch
need no correction here (docs/autopilots.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from companiond.config.perception import PerceptionConfig
from companiond.controller.outputs import UNKNOWN_CM, ObstacleDistance
from companiond.core.tracker import ColumnEstimate, PoleEstimate

OBSTACLE_BINS = 72
OBSTACLE_INCREMENT_DEG = 5.0
SECTOR_OFFSET_DEG = OBSTACLE_INCREMENT_DEG / 2.0  # bin i at the centre of sector i


def _lay_column(
    bins: list[int],
    range_m: float,
    bearing_rad: float,
    radius_m: float,
    min_cm: int,
    max_cm: int,
    offset_deg: float,
) -> None:
    """Put a vertical cylinder's surface range into the bins it subtends (smaller value wins)."""
    if not (math.isfinite(range_m) and math.isfinite(bearing_rad) and math.isfinite(radius_m)):
        return
    surface_cm_f = (range_m - radius_m) * 100.0  # float first: a huge range is clear
    if surface_cm_f > max_cm:
        return
    surface_cm = max(min_cm, round(surface_cm_f))
    inside = not range_m > radius_m
    half_deg = 90.0 if inside else math.degrees(math.asin(min(1.0, radius_m / range_m)))
    centre_deg = math.degrees(bearing_rad)
    half_bin = OBSTACLE_INCREMENT_DEG / 2.0
    for i in range(OBSTACLE_BINS):
        diff = (i * OBSTACLE_INCREMENT_DEG + offset_deg - centre_deg + 180.0) % 360.0 - 180.0
        if abs(diff) <= half_deg + half_bin:
            bins[i] = min(bins[i], surface_cm)


def _sector_cm(value_m: float, min_cm: int, max_cm: int) -> int:
    """One sector's value as a bin: nan unknown, inf or beyond range clear, else clamped up to
    ``min_cm`` (an obstacle closer than the minimum is still reported, at the minimum)."""
    if math.isnan(value_m):
        return UNKNOWN_CM
    cm = value_m * 100.0
    if not cm <= max_cm:
        return max_cm + 1
    return max(min_cm, round(cm))


def obstacle_distance(
    perception: PerceptionConfig,
    sensing: bool,
    pole: PoleEstimate | None,
    columns: Sequence[ColumnEstimate] = (),
    sectors_m: Sequence[float] | None = None,
) -> ObstacleDistance:
    """72 bins from the sectors (when given) with the pole and the other ``columns`` laid over
    them; without sectors the pole's and the columns' bins, the rest "nothing there".

    ``sensing`` is False when no camera delivers frames: with no pole known either, every bin is
    unknown, never "clear" (the caller passes no sectors then). ``sectors_m`` of another length
    than 72 is ignored. The pole is laid with the detector's radius prior
    (``detector.pole_radius_m``), the other columns with their fitted radius.
    """
    cams = perception.cameras
    min_cm = max(1, round(min(c.min_range_m for c in cams) * 100.0))
    max_cm = round(max(c.max_range_m for c in cams) * 100.0)
    sectors = sectors_m if sectors_m is not None and len(sectors_m) == OBSTACLE_BINS else None
    if not sensing and pole is None and not columns and sectors is None:
        return ObstacleDistance(
            (UNKNOWN_CM,) * OBSTACLE_BINS, min_cm, max_cm, OBSTACLE_INCREMENT_DEG
        )
    if sectors is not None:
        bins = [_sector_cm(float(v), min_cm, max_cm) for v in sectors]
        offset = SECTOR_OFFSET_DEG
    else:
        bins = [max_cm + 1] * OBSTACLE_BINS
        offset = 0.0
    if pole is not None:
        r_pole = perception.detector.pole_radius_m
        _lay_column(bins, pole.range_m, pole.bearing_rad, r_pole, min_cm, max_cm, offset)
    for c in columns:
        _lay_column(bins, c.range_m, c.bearing_rad, c.radius_m, min_cm, max_cm, offset)
    return ObstacleDistance(tuple(bins), min_cm, max_cm, OBSTACLE_INCREMENT_DEG, offset)
