"""A kinematic multirotor and ideal pole perception, for closed-loop tests and ``demo``.

The vehicle follows velocity and yaw-rate setpoints through a pure delay (``delay_s``, the
end-to-end sensor-to-motion latency) and a first-order lag (``tau_s`` for velocity,
``yaw_tau_s`` for yaw rate): velocity by the exact first-order step response, position and yaw
by the trapezoid rule over substeps. Commands arrive in the heading frame and are rotated into
NED by the yaw at the time they are issued, as the daemon does before sending
SET_POSITION_TARGET_LOCAL_NED. No command (Manual) = hold (zero setpoint).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from companiond.config.control import ControlConfig
from companiond.core.flight import CoreInputs, CoreOutput, initial_core_state, step
from companiond.core.geometry import heading_to_ned_xy, wrap_pi
from companiond.core.types import Command, InspectState, PoleObservation, StickRequest, VehicleState


@dataclass
class KinematicVehicle:
    """Point-mass vehicle with delayed, first-order-lagged velocity and yaw-rate tracking."""

    north_m: float = 0.0
    east_m: float = 0.0
    down_m: float = -5.0
    yaw_rad: float = 0.0
    tau_s: float = 0.3
    yaw_tau_s: float = 0.3
    delay_s: float = 0.2
    time_s: float = 0.0
    vn_m_s: float = 0.0
    ve_m_s: float = 0.0
    vd_m_s: float = 0.0
    yaw_rate_rad_s: float = 0.0
    _queue: deque[tuple[float, tuple[float, float, float, float]]] = field(
        default_factory=deque, repr=False
    )
    _active: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def command(self, cmd: Command | None) -> None:
        """Issue a heading-frame setpoint now; it takes effect ``delay_s`` later."""
        if cmd is None:
            sp = (0.0, 0.0, 0.0, 0.0)
        else:
            vn, ve = heading_to_ned_xy(cmd.vx_m_s, cmd.vy_m_s, self.yaw_rad)
            sp = (vn, ve, cmd.vz_m_s, cmd.yaw_rate_rad_s)
        self._queue.append((self.time_s + self.delay_s, sp))

    def advance(self, dt_s: float, substeps: int = 4) -> None:
        """Integrate ``dt_s`` seconds in ``substeps`` steps (setpoints switch at substep edges)."""
        h = dt_s / substeps
        a_v = 1.0 - math.exp(-h / self.tau_s) if self.tau_s > 0 else 1.0
        a_w = 1.0 - math.exp(-h / self.yaw_tau_s) if self.yaw_tau_s > 0 else 1.0
        for _ in range(substeps):
            while self._queue and self._queue[0][0] <= self.time_s + 1e-9:
                self._active = self._queue.popleft()[1]
            vn, ve, vd, w = self._active
            # Trapezoid of the velocity at both ends of the substep.
            self.north_m += h * 0.5 * (self.vn_m_s + (self.vn_m_s + a_v * (vn - self.vn_m_s)))
            self.east_m += h * 0.5 * (self.ve_m_s + (self.ve_m_s + a_v * (ve - self.ve_m_s)))
            self.down_m += h * 0.5 * (self.vd_m_s + (self.vd_m_s + a_v * (vd - self.vd_m_s)))
            w_next = self.yaw_rate_rad_s + a_w * (w - self.yaw_rate_rad_s)
            self.yaw_rad = wrap_pi(self.yaw_rad + h * 0.5 * (self.yaw_rate_rad_s + w_next))
            self.vn_m_s += a_v * (vn - self.vn_m_s)
            self.ve_m_s += a_v * (ve - self.ve_m_s)
            self.vd_m_s += a_v * (vd - self.vd_m_s)
            self.yaw_rate_rad_s = w_next
            self.time_s += h

    def state(self) -> VehicleState:
        """What the autopilot would report (ATTITUDE + LOCAL_POSITION_NED), level attitude."""
        return VehicleState(
            time_s=self.time_s,
            north_m=self.north_m,
            east_m=self.east_m,
            down_m=self.down_m,
            vn_m_s=self.vn_m_s,
            ve_m_s=self.ve_m_s,
            vd_m_s=self.vd_m_s,
            roll_rad=0.0,
            pitch_rad=0.0,
            yaw_rad=self.yaw_rad,
            yaw_rate_rad_s=self.yaw_rate_rad_s,
        )


def range_to(v: VehicleState, pole_ne_m: tuple[float, float]) -> float:
    """True horizontal distance from the vehicle to the pole centreline."""
    return math.hypot(pole_ne_m[0] - v.north_m, pole_ne_m[1] - v.east_m)


def bearing_to(v: VehicleState, pole_ne_m: tuple[float, float]) -> float:
    """True heading-frame bearing of the pole centreline."""
    return wrap_pi(math.atan2(pole_ne_m[1] - v.east_m, pole_ne_m[0] - v.north_m) - v.yaw_rad)


def perfect_observation(
    v: VehicleState,
    pole_ne_m: tuple[float, float],
    time_s: float,
    max_range_m: float = math.inf,
    half_fov_rad: float = math.pi,
) -> PoleObservation:
    """Ideal perception: exact range and heading-frame bearing, within range and field of view."""
    dn, de = pole_ne_m[0] - v.north_m, pole_ne_m[1] - v.east_m
    rng = math.hypot(dn, de)
    bearing = wrap_pi(math.atan2(de, dn) - v.yaw_rad)
    if rng > max_range_m or abs(bearing) > half_fov_rad:
        return PoleObservation.none(time_s)
    return PoleObservation(time_s=time_s, detected=True, range_m=rng, bearing_rad=bearing)


Pilot = Callable[[float, VehicleState], StickRequest | None]


@dataclass(frozen=True, slots=True)
class TraceRow:
    """One control step of a closed-loop run."""

    time_s: float
    state: InspectState
    range_m: float  # true range
    bearing_rad: float  # true bearing of the pole, heading frame
    north_m: float
    east_m: float
    yaw_rad: float
    command: Command | None
    out: CoreOutput


def run_closed_loop(
    cfg: ControlConfig,
    vehicle: KinematicVehicle,
    pilot: Pilot,
    duration_s: float,
    pole_ne_m: tuple[float, float] = (0.0, 0.0),
    rate_hz: float = 50.0,
    inspect_enabled: Callable[[float], bool] = lambda t: True,
    observe: Callable[[VehicleState, float], PoleObservation | None] | None = None,
) -> list[TraceRow]:
    """Fly the control core on ``vehicle`` for ``duration_s`` at ``rate_hz``.

    Each step: read the vehicle, observe the pole (default: perfect perception every step),
    ask the pilot, ``step`` the core, issue the command, advance the vehicle one period.
    """
    st = initial_core_state()
    rows: list[TraceRow] = []
    dt = 1.0 / rate_hz
    n = round(duration_s * rate_hz)
    t0 = vehicle.time_s
    for i in range(n):
        t = t0 + i * dt
        vs = vehicle.state()
        obs = perfect_observation(vs, pole_ne_m, t) if observe is None else observe(vs, t)
        stick = pilot(t, vs)
        st, out = step(cfg, st, CoreInputs(t, inspect_enabled(t), stick, vs, obs))
        rows.append(
            TraceRow(
                t,
                out.state,
                range_to(vs, pole_ne_m),
                wrap_pi(
                    math.atan2(pole_ne_m[1] - vs.east_m, pole_ne_m[0] - vs.north_m) - vs.yaw_rad
                ),
                vs.north_m,
                vs.east_m,
                vs.yaw_rad,
                out.command,
                out,
            )
        )
        vehicle.command(out.command)
        vehicle.advance(dt)
    return rows


def swept_arc_rad(rows: list[TraceRow], pole_ne_m: tuple[float, float] = (0.0, 0.0)) -> float:
    """Total unwrapped angle the vehicle swept around the pole over ``rows``."""
    total = 0.0
    prev = None
    for r in rows:
        ang = math.atan2(r.east_m - pole_ne_m[1], r.north_m - pole_ne_m[0])
        if prev is not None:
            total += wrap_pi(ang - prev)
        prev = ang
    return total
