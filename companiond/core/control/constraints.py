"""Protected volumes beyond the pole's cylinder: one half-space bound per volume, enforced together.

The barrier law keeps the vehicle out of the pole's cylinder (:func:`barrier_law`). Everything
else it protects (another column, the wire box and the crossarm of the T-zone) is a
:class:`Constraint`: the unit vector from the vehicle toward the volume's nearest point, in the
heading frame (x forward, y right, z down), and the distance to the volume's surface (the
standoff margin already subtracted; <= 0 inside). The command's speed along that vector may not
exceed what can still stop before the volume, ``v_max(d)`` (:func:`v_max_m_s`, the pole's bound),
and inside the volume it must move out at least at the push-out speed.

:func:`enforce` changes the command as little as it can to meet every bound at once: cyclic
projection onto the half-spaces ``v . n <= bound``, which converges because they all contain a
common point (any bound >= 0 admits v = 0; push-outs of volumes one is inside at once point
apart only in degenerate geometry). "As little" is measured with horizontal change weighted
:data:`HORIZONTAL_WEIGHT` times a vertical one: a bound along a horizontal or a vertical
direction is met along it as before, but a slanted one (the vehicle beside an edge of the wire
box, just over or under it) is met mostly by moving away vertically, so an orbit or a pass along
the box's face keeps its horizontal path instead of being pushed outward (every bound is met
exactly either way; only which command meeting it is chosen changes). Motion that is not toward
a volume (along the wires, away from the box, round a column) passes unchanged. If the
projections have not converged after :data:`MAX_ITERATIONS`, the command is the hold (zero
velocity), which meets every bound >= 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companiond.config.control import ControlConfig
from companiond.core.control.laws import pushout_speed_m_s, v_max_m_s

MAX_ITERATIONS = 50
TOLERANCE_M_S = 1e-9
# A change of the horizontal command costs this many times a vertical one of the same size
# (squared speeds): where a bound can be met by moving away vertically (a slanted bound at an
# edge of the wire box) the pilot's horizontal request is kept and the vertical gives way.
HORIZONTAL_WEIGHT = 9.0

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Constraint:
    """Stay out of one protected volume (see the module docstring).

    ``direction`` is a unit vector (heading frame) from the vehicle toward the volume;
    ``distance_m`` the distance to its surface less the standoff margin (<= 0: inside or within
    the margin); ``name`` says which volume, for logs. ``counter_m_s`` (>= 0) is commanded away
    from the volume on top of the bound: the barrier's counter to a measured approach the
    vehicle can no longer stop from (``approach_feedback_gain``); like the pole's, everything
    the bound adds outward is capped at ``pushout_max_m_s``.
    """

    name: str
    direction: Vec3
    distance_m: float
    counter_m_s: float = 0.0


# A push whose direction is at least this horizontal (|n_xy|) is a horizontal way out.
HORIZONTAL_PUSH_FRACTION = 0.5


def pushes_out_horizontally(constraints: Sequence[Constraint]) -> bool:
    """Whether one of ``constraints`` commands a horizontal way out: inside its volume (or within
    the margin), or countering an approach it can no longer stop from, along a direction at
    least :data:`HORIZONTAL_PUSH_FRACTION` horizontal (a column's). The T-zone's way out is
    vertical, so its push leaves the horizontal command to the other bounds (the unseen-space
    bound among them: a swept disc pushing the vehicle up once let a blind retreat into a
    pole the cameras never saw)."""
    return any(
        (c.distance_m <= 0.0 or c.counter_m_s > 0.0)
        and math.hypot(c.direction[0], c.direction[1]) >= HORIZONTAL_PUSH_FRACTION
        for c in constraints
    )


def bound_m_s(cfg: ControlConfig, c: Constraint) -> float:
    """The largest allowed speed toward the volume: v_max(d) outside, minus the push-out inside.

    Inside (d <= 0) the push-out grows with the depth as the pole's does (``pushout_*``). A
    ``counter_m_s`` lowers the bound by that much (capped with the push-out at
    ``pushout_max_m_s``).
    """
    counter = c.counter_m_s if math.isfinite(c.counter_m_s) and c.counter_m_s > 0.0 else 0.0
    if c.distance_m > 0.0:
        return v_max_m_s(cfg, c.distance_m) - min(cfg.pushout_max_m_s, counter)
    # pushout_speed_m_s takes a range and r_z: express the depth against r_z
    out = pushout_speed_m_s(cfg, cfg.protection_radius_m + c.distance_m) + counter
    return -min(cfg.pushout_max_m_s, out)


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _usable(c: Constraint) -> bool:
    n = c.direction
    norm = math.sqrt(_dot(n, n))
    return math.isfinite(c.distance_m) and math.isfinite(norm) and abs(norm - 1.0) < 1e-6


def enforce(
    cfg: ControlConfig, velocity: Vec3, constraints: Sequence[Constraint]
) -> tuple[Vec3, tuple[str, ...]]:
    """The command meeting every bound, changed as little as cyclic projection finds, and the
    names of the constraints that changed it (empty: the command passed unchanged).

    A constraint with a non-finite distance or a direction that is not a unit vector is ignored
    (it cannot be enforced; the caller logs what it built). A non-finite command is the hold.
    """
    if not all(math.isfinite(v) for v in velocity):
        return (0.0, 0.0, 0.0), ("invalid command",)
    usable = []
    for c in constraints:
        if _usable(c):
            n = c.direction
            # the projection's step in the metric that weights horizontal change (module
            # docstring): W^-1 n / (n . W^-1 n), so the excess along n is removed exactly
            mx, my, mz = n[0] / HORIZONTAL_WEIGHT, n[1] / HORIZONTAL_WEIGHT, n[2]
            k = _dot(n, (mx, my, mz))
            usable.append((c, bound_m_s(cfg, c), (mx / k, my / k, mz / k)))
    vx, vy, vz = velocity
    active: list[str] = []
    for _ in range(MAX_ITERATIONS):
        changed = False
        for c, bound, step in usable:
            n = c.direction
            excess = vx * n[0] + vy * n[1] + vz * n[2] - bound
            if excess > TOLERANCE_M_S:
                vx, vy, vz = vx - excess * step[0], vy - excess * step[1], vz - excess * step[2]
                changed = True
                if c.name not in active:
                    active.append(c.name)
        if not changed:
            return (vx, vy, vz), tuple(active)
    return (0.0, 0.0, 0.0), (*active, "hold: bounds not met together")
