"""Columns beside the pole as protected volumes: one :class:`Constraint` per other column.

Barrier only, beyond the paper (``control.obstacles``). Every confirmed column that is not the
pole (a trunk, a mast, a second pole) is a vertical cylinder of radius ``column_radius_m`` plus
its fitted radius plus its position uncertainty about its axis; the command's speed toward it
is bounded by the pole's own stopping bound ``v_max(d)``, with ``d`` measured as the pole's:
range less that radius, less ``standoff_margin_m``, less what the vehicle's measured approach
toward the column covers over ``delay_s`` (:func:`column_constraints`). Inside, the command
moves out at the push-out speed (:func:`companiond.core.control.constraints.bound_m_s`).

The pole's own law runs first and is not a constraint; :func:`pole_guard` keeps the column
bounds from buying their way out through the pole: it forbids the projection to approach the
pole faster than the pole's law already allows (so a column beside the pole can slow, stop or
deflect the command, never push it into the pole's cylinder).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from companiond.config.control import ControlConfig
from companiond.core.control.constraints import Constraint
from companiond.core.tracker import ColumnEstimate

# A distance this small stands for "bound 0" (a distance of exactly 0 is "inside": push-out).
TINY_DISTANCE_M = 1e-9


def obstacles_enabled(cfg: ControlConfig) -> bool:
    """Whether columns other than the pole are protected (barrier and ``obstacles.enabled``)."""
    return cfg.law == "barrier" and cfg.obstacles.enabled


def column_constraints(
    cfg: ControlConfig,
    columns: Sequence[ColumnEstimate],
    velocity_heading_m_s: tuple[float, float] = (0.0, 0.0),
) -> list[Constraint]:
    """One constraint per confirmed column that is not the pole (none under ``paper`` or with
    ``obstacles.enabled`` false).

    ``velocity_heading_m_s`` is the vehicle's measured horizontal velocity in the heading frame
    (LOCAL_POSITION_NED rotated by yaw; (0, 0) when unknown): its component toward a column is
    carried over ``delay_s`` whatever is commanded, as for the pole. A column with a non-finite
    range or bearing is skipped (it has no direction); a non-finite radius or uncertainty
    counts as 0 on top of ``column_radius_m``.
    """
    if not obstacles_enabled(cfg):
        return []
    vx, vy = velocity_heading_m_s
    if not (math.isfinite(vx) and math.isfinite(vy)):
        vx, vy = 0.0, 0.0
    out = []
    for c in columns:
        if c.is_pole or not (math.isfinite(c.range_m) and math.isfinite(c.bearing_rad)):
            continue
        nx, ny = math.cos(c.bearing_rad), math.sin(c.bearing_rad)
        approach = max(0.0, vx * nx + vy * ny)
        radius = cfg.obstacles.column_radius_m
        radius += max(0.0, c.radius_m) if math.isfinite(c.radius_m) else 0.0
        radius += max(0.0, c.uncertainty_m) if math.isfinite(c.uncertainty_m) else 0.0
        d = c.range_m - radius - cfg.standoff_margin_m - approach * cfg.delay_s
        out.append(Constraint(f"column {c.id}", (nx, ny, 0.0), d))
    return out


def stopping_distance_m(cfg: ControlConfig, speed_m_s: float) -> float:
    """s(v) = v T + max(v^2 / (2 a), v / g): the inverse of ``v_max`` (``v_max(s(v)) = v``)."""
    v = max(0.0, speed_m_s)
    a, g, t = cfg.brake_decel_m_s2, cfg.approach_gain_1_s, cfg.delay_s
    return v * t + max(v * v / (2.0 * a), v / g)


def pole_guard(cfg: ControlConfig, vx_m_s: float, vy_m_s: float, bearing_rad: float) -> Constraint:
    """The pole as a constraint whose bound is the pole law's own output (see the module
    docstring): its speed toward the pole ``u`` may not grow.

    ``u >= 0``: the distance whose ``v_max`` is ``u``. ``u < 0`` (moving away, the push-out):
    the push-out distance whose speed is ``-u`` when the push-out parameters can express it,
    else the nearest bound above ``u`` (at most a stop: never toward the pole).
    """
    nx, ny = math.cos(bearing_rad), math.sin(bearing_rad)
    u = vx_m_s * nx + vy_m_s * ny
    if not math.isfinite(u):
        u = 0.0
    if u >= 0.0:
        d = max(TINY_DISTANCE_M, stopping_distance_m(cfg, u))
    else:
        p_min = min(cfg.pushout_min_m_s, cfg.pushout_max_m_s)
        if cfg.pushout_gain_1_s > 0.0 and -u >= p_min and cfg.pushout_max_m_s > 0.0:
            # bound_m_s inside is -min(max, max(min, gain * depth)) with depth = -d
            d = max(u, -cfg.pushout_max_m_s) / cfg.pushout_gain_1_s
            if d == 0.0:
                d = TINY_DISTANCE_M
        elif -u >= p_min and p_min > 0.0:
            d = -1.0  # the constant push-out (gain 0): -p_min, which is >= u
        else:
            d = TINY_DISTANCE_M  # a slow retreat: at most a stop
    return Constraint("pole", (nx, ny, 0.0), d)
