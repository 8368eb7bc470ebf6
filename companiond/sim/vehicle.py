"""Multirotor translational dynamics at 400 Hz, wind with gusts, and contact with the scene.

The model is what the autopilot's low-level loops make of a velocity request (paper Section VI:
high level at f_H, low level at f_L = 400 Hz):

1. *Velocity shaping* (ArduPilot's ``input_vel_accel`` / PSC kinematic shaping): the velocity target
   moves toward the request with an acceleration limit and a jerk limit, so a stop takes the
   braking distance of a jerk-limited ramp, not zero.
2. *Velocity PI controller* (PSC_VELXY_P/I) plus the shaped acceleration as feed-forward gives an
   acceleration command; its horizontal part is capped by the tilt limit (g tan(angle_max)).
3. *Attitude lag*: the thrust's horizontal acceleration follows the command through a first-order
   lag (the attitude loop), also jerk limited. Roll and pitch are the tilt that produces it.
4. *Drag* against the air: quadratic plus linear (rotor) drag on the velocity relative to the wind,
   divided by the mass, so a heavier vehicle is pushed less by the same gust but brakes no harder.
5. *Yaw*: the yaw rate follows its request through a first-order lag, capped in rate.

Positions and velocities are NED, metres and m/s; yaw is positive clockwise seen from above.
Pure: no clock reads, no I/O; the caller advances time with :meth:`Vehicle.advance`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numba
import numpy as np

from companiond.core.geometry import wrap_pi
from companiond.core.types import VehicleState
from companiond.sim.scene import Scene

GRAVITY_M_S2 = 9.80665
PHYSICS_RATE_HZ = 400.0


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Physical and low-level-controller parameters of the simulated multirotor."""

    mass_kg: float = 1.0
    radius_m: float = 0.5  # bounding sphere for contacts (an S800 is ~0.5 m from hub to prop tip)
    tilt_max_deg: float = 30.0  # ANGLE_MAX
    accel_max_m_s2: float = 2.5  # horizontal shaping acceleration (WPNAV_ACCEL / PSC_ACC_XY)
    jerk_max_m_s3: float = 5.0  # shaping and attitude jerk limit (PSC_JERK_XY)
    accel_z_max_m_s2: float = 2.5  # vertical shaping acceleration (PILOT_ACCEL_Z)
    vel_p_1_s: float = 2.0  # PSC_VELXY_P
    vel_i_1_s2: float = 1.0  # PSC_VELXY_I
    vel_i_max_m_s2: float = 3.0  # integrator clamp (PSC_VELXY_IMAX)
    pos_p_1_s: float = 1.0  # PSC_POSXY_P: position target integrated from the velocity target
    pos_leash_m: float = 1.0  # position error the position loop may use (ArduPilot's leash)
    attitude_tau_s: float = 0.12  # first-order lag of the tilt (attitude loop + motors)
    drag_quadratic_kg_m: float = 0.03  # 0.5 rho Cd A
    drag_linear_kg_s: float = 0.1  # rotor drag
    yaw_rate_max_deg_s: float = 90.0
    yaw_tau_s: float = 0.15

    def __post_init__(self) -> None:
        for name in (
            "mass_kg",
            "radius_m",
            "tilt_max_deg",
            "accel_max_m_s2",
            "jerk_max_m_s3",
            "accel_z_max_m_s2",
            "attitude_tau_s",
            "yaw_rate_max_deg_s",
            "yaw_tau_s",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"vehicle.{name} must be a finite number > 0, got {v!r}")
        if self.tilt_max_deg >= 80.0:
            raise ValueError(f"vehicle.tilt_max_deg must be < 80, got {self.tilt_max_deg}")

    @staticmethod
    def paper_sim() -> VehicleParams:
        """The paper's simulated quadrotor: 1 kg, quick."""
        return VehicleParams()

    @staticmethod
    def s800() -> VehicleParams:
        """The paper's flight vehicle (DJI S800, 4.62 kg): bigger, draggier, slower attitude."""
        return VehicleParams(
            mass_kg=4.62,
            radius_m=0.5,
            attitude_tau_s=0.2,
            drag_quadratic_kg_m=0.12,
            drag_linear_kg_s=0.3,
            yaw_rate_max_deg_s=60.0,
            yaw_tau_s=0.25,
        )


@dataclass(frozen=True, slots=True)
class WindParams:
    """Mean wind, turbulence (Gauss-Markov, per axis) and discrete 1-cosine gusts."""

    mean_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    turbulence_sigma_m_s: float = 0.0
    turbulence_tau_s: float = 2.0
    gust_max_m_s: float = 0.0  # amplitude of the strongest discrete gust
    gust_rate_per_min: float = 0.0  # mean number of gusts per minute (Poisson)
    gust_duration_s: float = 2.0

    def __post_init__(self) -> None:
        if self.turbulence_sigma_m_s < 0 or self.gust_max_m_s < 0 or self.gust_rate_per_min < 0:
            raise ValueError("wind: sigma, gust amplitude and rate must be >= 0")
        if not (self.turbulence_tau_s > 0 and self.gust_duration_s > 0):
            raise ValueError("wind: turbulence_tau_s and gust_duration_s must be > 0")


@dataclass
class _Gust:
    start_s: float
    duration_s: float
    vec: tuple[float, float, float]


class Wind:
    """Wind velocity (NED, m/s) as a function of simulated time; deterministic for a seed."""

    def __init__(self, params: WindParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng
        self._turb = [0.0, 0.0, 0.0]
        self._gusts: list[_Gust] = []
        self._next_gust_s = self._draw_next(0.0)

    def _draw_next(self, t: float) -> float:
        rate = self.params.gust_rate_per_min / 60.0
        if rate <= 0.0 or self.params.gust_max_m_s <= 0.0:
            return math.inf
        return t + float(self._rng.exponential(1.0 / rate))

    def step(self, t: float, dt: float) -> tuple[float, float, float]:
        """Advance the turbulence by ``dt`` and return the wind at time ``t``."""
        p = self.params
        if p.turbulence_sigma_m_s > 0.0:
            a = math.exp(-dt / p.turbulence_tau_s)
            b = p.turbulence_sigma_m_s * math.sqrt(1.0 - a * a)
            n = self._rng.standard_normal(3)
            self._turb = [a * self._turb[i] + b * float(n[i]) for i in range(3)]
        while t >= self._next_gust_s:
            amp = float(self._rng.uniform(0.5, 1.0)) * p.gust_max_m_s
            az = float(self._rng.uniform(-math.pi, math.pi))
            vec = (amp * math.cos(az), amp * math.sin(az), 0.0)
            self._gusts.append(_Gust(self._next_gust_s, p.gust_duration_s, vec))
            # gusts do not overlap: "up to gust_max" holds for the discrete gusts' sum
            self._next_gust_s = self._draw_next(self._next_gust_s + p.gust_duration_s)
        w = [p.mean_ned_m_s[i] + self._turb[i] for i in range(3)]
        alive = []
        for g in self._gusts:
            x = (t - g.start_s) / g.duration_s
            if x >= 1.0:
                continue
            alive.append(g)
            f = 0.5 * (1.0 - math.cos(2.0 * math.pi * x))  # 1-cosine gust shape
            for i in range(3):
                w[i] += f * g.vec[i]
        self._gusts = alive
        return (w[0], w[1], w[2])

    def add_gust(self, start_s: float, vec_ned_m_s: tuple[float, float, float], dur: float) -> None:
        """Schedule a scripted gust (scenarios use it for a gust toward the pole)."""
        self._gusts.append(_Gust(start_s, dur, vec_ned_m_s))


# --- the 400 Hz integration (numba: 24 000 substeps per simulated minute) -------------------------
# State vector layout (_integrate): pos 0:3, vel 3:6, thrust acceleration 6:9, yaw 9, yaw rate 10,
# roll 11, pitch 12, shaped velocity target 13:16 and its acceleration 16:19, position target
# 19:22, velocity integrator 22:24, request 24:27, yaw-rate request 27, wind 28:31.
_NSTATE = 31


def _param_vector(p: VehicleParams) -> np.ndarray:
    return np.array(
        [
            p.accel_max_m_s2,
            p.jerk_max_m_s3,
            p.accel_z_max_m_s2,
            p.pos_leash_m,
            GRAVITY_M_S2 * math.tan(math.radians(p.tilt_max_deg)),
            p.pos_p_1_s,
            p.vel_p_1_s,
            p.vel_i_1_s2,
            p.vel_i_max_m_s2,
            p.attitude_tau_s,
            p.drag_quadratic_kg_m,
            p.drag_linear_kg_s,
            p.mass_kg,
            math.radians(p.yaw_rate_max_deg_s),
            p.yaw_tau_s,
        ],
        dtype=np.float64,
    )


@numba.njit(cache=True, inline="always")
def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@numba.njit(cache=True, inline="always")
def _sqrt_controller(err: float, p: float, second_ord_lim: float, dt: float) -> float:
    """ArduPilot's square-root controller (AP_Math control.cpp ``sqrt_controller``): linear with
    gain ``p`` for errors below ``second_ord_lim / p^2``, a square root beyond, never correcting
    more than the error in one step."""
    linear = second_ord_lim / (p * p)
    if err > linear:
        out = math.sqrt(2.0 * second_ord_lim * (err - 0.5 * linear))
    elif err < -linear:
        out = -math.sqrt(2.0 * second_ord_lim * (-err - 0.5 * linear))
    else:
        out = p * err
    lim = abs(err) / dt
    return _clip(out, -lim, lim)


@numba.njit(cache=True, inline="always")
def _shape(x: np.ndarray, i: int, target: float, a_max: float, j_max: float, dt: float) -> None:
    """Jerk- and acceleration-limited tracking of a velocity target, as ArduPilot's
    ``shape_vel_accel`` (AC_PosControl's kinematic input shaping): the acceleration toward the
    target comes from the square-root controller with gain ``j_max / a_max`` (so the last
    ``j_max / p^2`` m/s of a step close exponentially, time constant ``a_max / j_max``), capped at
    ``a_max`` and changed by at most ``j_max`` per second."""
    err = target - x[13 + i]
    a_des = _clip(_sqrt_controller(err, j_max / a_max, j_max, dt), -a_max, a_max)
    x[16 + i] += _clip(a_des - x[16 + i], -j_max * dt, j_max * dt)
    x[13 + i] += x[16 + i] * dt


@numba.njit(cache=True)
def _integrate(x: np.ndarray, prm: np.ndarray, n: int, dt: float) -> None:
    """``n`` substeps of the model in the module docstring, in place on the state vector."""
    a_max, j_max, a_z_max, leash, a_h_max = prm[0], prm[1], prm[2], prm[3], prm[4]
    pos_p, vel_p, vel_i, vel_i_max, att_tau = prm[5], prm[6], prm[7], prm[8], prm[9]
    drag_q, drag_l, mass, r_max, yaw_tau = prm[10], prm[11], prm[12], prm[13], prm[14]
    g = GRAVITY_M_S2
    a_cmd = np.empty(3)
    for _ in range(n):
        _shape(x, 0, x[24], a_max, j_max, dt)
        _shape(x, 1, x[25], a_max, j_max, dt)
        _shape(x, 2, x[26], a_z_max, j_max * 2.0, dt)
        # position target follows the shaped velocity; the leash keeps the catch-up bounded
        for i in range(3):
            x[19 + i] += x[13 + i] * dt
            e = x[19 + i] - x[i]
            if abs(e) > leash:
                x[19 + i] = x[i] + math.copysign(leash, e)
        for i in range(2):
            v_ref = x[13 + i] + pos_p * (x[19 + i] - x[i])
            ev = v_ref - x[3 + i]
            x[22 + i] = _clip(x[22 + i] + vel_i * ev * dt, -vel_i_max, vel_i_max)
            a_cmd[i] = x[16 + i] + vel_p * ev + x[22 + i]
        ah = math.hypot(a_cmd[0], a_cmd[1])
        if ah > a_h_max:
            a_cmd[0] *= a_h_max / ah
            a_cmd[1] *= a_h_max / ah
        v_ref_z = x[15] + pos_p * (x[21] - x[2])
        a_cmd[2] = _clip(x[18] + 4.0 * (v_ref_z - x[5]), -0.8 * g, 0.8 * g)
        # attitude (thrust direction) lag, jerk limited
        k = dt / att_tau
        jm = j_max * 4.0 * dt  # attitude jerk: the motors are faster than the shaper
        for i in range(3):
            x[6 + i] += _clip(k * (a_cmd[i] - x[6 + i]), -jm, jm)
        # drag on the air-relative velocity
        r0, r1, r2 = x[3] - x[28], x[4] - x[29], x[5] - x[30]
        speed = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        drag = (drag_q * speed + drag_l) / mass
        x[3] += (x[6] - drag * r0) * dt
        x[4] += (x[7] - drag * r1) * dt
        x[5] += (x[8] - drag * r2) * dt
        for i in range(3):
            x[i] += x[3 + i] * dt
        # tilt that produces the thrust's horizontal acceleration (heading frame)
        c, sn = math.cos(x[9]), math.sin(x[9])
        ax = c * x[6] + sn * x[7]
        ay = -sn * x[6] + c * x[7]
        x[12] = -math.atan2(ax, g)
        x[11] = math.atan2(ay * math.cos(x[12]), g)
        # yaw
        r_req = _clip(x[27], -r_max, r_max)
        x[10] += (r_req - x[10]) * (dt / yaw_tau)
        a = np.fmod(x[9] + x[10] * dt + math.pi, 2.0 * math.pi)  # wrap into (-pi, pi]
        if a <= 0.0:
            a += 2.0 * math.pi
        x[9] = a - math.pi


@dataclass(frozen=True, slots=True)
class Contact:
    """The vehicle's sphere touching a scene object: ``depth_m`` how far it overlaps."""

    time_s: float
    object: str
    depth_m: float


@dataclass
class VehicleTruth:
    """The simulator's true state (mutable, owned by :class:`Vehicle`)."""

    pos: list[float] = field(default_factory=lambda: [0.0, 0.0, -5.0])
    vel: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    acc_thrust: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class Vehicle:
    """The simulated multirotor. Call :meth:`set_velocity_request` then :meth:`advance`.

    ``hold_position`` requests (zero velocity with a position hold, as LOITER at centred sticks)
    use the position target the velocity integration leaves behind, so the vehicle neither drifts
    in wind nor snaps back to an old point.
    """

    def __init__(
        self,
        params: VehicleParams,
        start_ned_m: tuple[float, float, float],
        start_yaw_rad: float,
        wind: Wind | None = None,
        time_s: float = 0.0,
    ) -> None:
        self.p = params
        self.truth = VehicleTruth(pos=list(start_ned_m), yaw_rad=wrap_pi(start_yaw_rad))
        self.wind = wind
        self.time_s = time_s
        self._dt = 1.0 / PHYSICS_RATE_HZ
        self.wind_ned = (0.0, 0.0, 0.0)
        # The truth is copied in and out around each integration (callers read and replace
        # it); the shaper, position target, integrator and request live only here.
        self._x = np.zeros(_NSTATE)
        self._x[19:22] = start_ned_m  # position target integrated from the velocity target
        self._prm = _param_vector(params)

    def set_velocity_request(
        self, vn_m_s: float, ve_m_s: float, vd_m_s: float, yaw_rate_rad_s: float
    ) -> None:
        """The velocity (NED) and yaw rate the autopilot's mode asks for; non-finite -> zero."""
        vals = (vn_m_s, ve_m_s, vd_m_s, yaw_rate_rad_s)
        if not all(math.isfinite(v) for v in vals):
            vals = (0.0, 0.0, 0.0, 0.0)
        self._x[24:28] = vals

    def advance(self, until_s: float) -> None:
        """Integrate at 400 Hz up to ``until_s`` (whole substeps; the remainder carries over).

        The wind is sampled once per call (the callers advance in steps of 10 ms or less; gusts
        last seconds and the turbulence's correlation time is seconds) and held meanwhile."""
        if self.time_s + 0.5 * self._dt > until_s:
            return
        if self.wind is not None:
            self.wind_ned = self.wind.step(self.time_s, until_s - self.time_s)
        n = 0
        t = self.time_s
        while t + 0.5 * self._dt <= until_s:
            t += self._dt
            n += 1
        st, x = self.truth, self._x
        x[0:3] = st.pos
        x[3:6] = st.vel
        x[6:9] = st.acc_thrust
        x[9], x[10], x[11], x[12] = st.yaw_rad, st.yaw_rate_rad_s, st.roll_rad, st.pitch_rad
        x[28:31] = self.wind_ned
        _integrate(x, self._prm, n, self._dt)
        st.pos = x[0:3].tolist()
        st.vel = x[3:6].tolist()
        st.acc_thrust = x[6:9].tolist()
        st.yaw_rad, st.yaw_rate_rad_s, st.roll_rad, st.pitch_rad = (
            float(x[9]),
            float(x[10]),
            float(x[11]),
            float(x[12]),
        )
        self.time_s = t

    def state(self) -> VehicleState:
        """The true state as a :class:`VehicleState` (what a perfect autopilot would report)."""
        s = self.truth
        return VehicleState(
            time_s=self.time_s,
            north_m=s.pos[0],
            east_m=s.pos[1],
            down_m=s.pos[2],
            vn_m_s=s.vel[0],
            ve_m_s=s.vel[1],
            vd_m_s=s.vel[2],
            roll_rad=s.roll_rad,
            pitch_rad=s.pitch_rad,
            yaw_rad=s.yaw_rad,
            yaw_rate_rad_s=s.yaw_rate_rad_s,
        )

    def teleport(self, pos_ned_m: tuple[float, float, float], yaw_rad: float) -> None:
        """Place the vehicle at rest (scenario start)."""
        self.truth = replace(self.truth, pos=list(pos_ned_m), vel=[0.0, 0.0, 0.0])
        self.truth.yaw_rad = wrap_pi(yaw_rad)
        self._x[13:24] = 0.0  # shaped velocity, its acceleration, integrator: at rest
        self._x[19:22] = pos_ned_m


# --- scene geometry: distances from a point to the objects the vehicle can hit --------------------
# The solids come from the renderer's scene expansion so what the cameras see is what the vehicle
# hits (companiond.sim.render.scene_solids).


Vec = tuple[float, float, float]


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def segment_distance_m(p: Vec, a: Vec, axis: Vec, length: float) -> float:
    """Distance from p to the segment a + s axis, s in [0, length] (axis a unit vector)."""
    w = (p[0] - a[0], p[1] - a[1], p[2] - a[2])
    u = _clamp(_dot(w, axis), 0.0, length)
    return math.sqrt(
        (w[0] - u * axis[0]) ** 2 + (w[1] - u * axis[1]) ** 2 + (w[2] - u * axis[2]) ** 2
    )


def _box_dist(p: Vec, centre: Vec, axes: tuple[Vec, ...], half: tuple[float, ...]) -> float:
    d = (p[0] - centre[0], p[1] - centre[1], p[2] - centre[2])
    q = [abs(_dot(d, ax)) - h for ax, h in zip(axes, half, strict=True)]
    outside = math.sqrt(sum(max(x, 0.0) ** 2 for x in q))
    inside = min(max(q), 0.0)
    return outside + inside


class SceneGeometry:
    """Point-to-surface distances for every solid of a scene (precomputed once per scene)."""

    def __init__(self, scene: Scene) -> None:
        from companiond.sim import render

        self.scene = scene
        self._items: list[tuple[str, int, tuple[float, ...]]] = []
        counts: dict[str, int] = {}
        for s in render.scene_solids(scene):
            n = counts.get(s.label, 0)
            counts[s.label] = n + 1
            name = s.label if n == 0 else f"{s.label}{n}"
            self._items.append((name, s.kind, tuple(float(x) for x in s.params)))
        self._kinds = render

    def distances(self, pos_ned_m: tuple[float, float, float]) -> dict[str, float]:
        """Distance (m) from a point to each solid's surface (negative inside), keyed by name."""
        r = self._kinds
        p = (float(pos_ned_m[0]), float(pos_ned_m[1]), float(pos_ned_m[2]))
        out: dict[str, float] = {}
        for name, kind, q in self._items:
            if kind == r.PLANE:
                out[name] = q[3] - _dot((q[0], q[1], q[2]), p)  # ground: n . p = c, n down
            elif kind == r.CYLINDER:
                out[name] = (
                    segment_distance_m(p, (q[0], q[1], q[2]), (q[3], q[4], q[5]), q[7]) - q[6]
                )
            elif kind == r.BOX:
                axes = ((q[3], q[4], q[5]), (q[6], q[7], q[8]), (q[9], q[10], q[11]))
                out[name] = _box_dist(p, (q[0], q[1], q[2]), axes, (q[12], q[13], q[14]))
            elif kind == r.SPHERE:
                out[name] = math.dist(p, (q[0], q[1], q[2])) - q[3]
            elif kind == r.RECT:
                axes = ((q[3], q[4], q[5]), (q[6], q[7], q[8]), (q[11], q[12], q[13]))
                out[name] = _box_dist(p, (q[0], q[1], q[2]), axes, (q[9], q[10], 0.0))
        return out


def object_distances(scene: Scene, pos_ned_m: tuple[float, float, float]) -> dict[str, float]:
    """Distance (m) from a point to each object's surface (negative inside), keyed by name."""
    return SceneGeometry(scene).distances(pos_ned_m)


def horizontal_range_m(scene: Scene, pos_ned_m: tuple[float, float, float]) -> float:
    """True horizontal distance from the vehicle to the main pole's centreline at its height.

    The centreline ends at the pole's top (and its base): above the top the distance is to the
    top's point, as it is to a vertical pole's axis. Extrapolated, a pole tilted 3 deg "moved"
    2 m under a vehicle that had climbed 37 m over its top, and the campaign counted a 0.84 m
    breach of a pole that was not there (seed 1 run 54 of ``--pilots tzone``).
    """
    centre = pole_centre_ne_m(scene, pos_ned_m)
    if centre is None:
        return math.nan
    return math.hypot(pos_ned_m[0] - centre[0], pos_ned_m[1] - centre[1])


def pole_centre_ne_m(
    scene: Scene, pos_ned_m: tuple[float, float, float]
) -> tuple[float, float] | None:
    """North/east of the main pole's centreline point at the vehicle's height, clamped to the
    pole (its top above it, its base below); None without a pole."""
    if scene.pole is None:
        return None
    pole = scene.pole
    ax = pole.axis_ned()
    base = pole.base_ned_m
    # the centreline point at the vehicle's height (down coordinate), on the pole
    u = 0.0 if abs(ax[2]) < 1e-9 else (pos_ned_m[2] - base[2]) / ax[2]
    u = min(max(u, 0.0), pole.height_m)
    return base[0] + u * ax[0], base[1] + u * ax[1]


class ContactMonitor:
    """Turns distances into contact events: one event when a contact with an object starts, and
    the deepest overlap per contact kept up to date. Ground contact is ignored (takeoff/landing)."""

    def __init__(self, scene: Scene, radius_m: float) -> None:
        self.scene = scene
        self.geometry = SceneGeometry(scene)
        self.radius_m = radius_m
        self._touching: dict[str, Contact] = {}
        self.contacts: list[Contact] = []

    def records(self) -> list[dict[str, Any]]:
        """Every contact so far as a summary record (``t``, ``object``, its deepest
        ``depth_m``): a contact's depth is known only once it has ended."""
        return [
            {"t": c.time_s, "object": c.object, "depth_m": round(c.depth_m, 4)}
            for c in self.contacts
        ]

    def check(self, t: float, pos_ned_m: tuple[float, float, float]) -> list[Contact]:
        """New contacts started at this sample."""
        new: list[Contact] = []
        for name, d in self.geometry.distances(pos_ned_m).items():
            if name == "ground":
                continue
            depth = self.radius_m - d
            if depth > 0.0:
                cur = self._touching.get(name)
                if cur is None:
                    c = Contact(t, name, depth)
                    self._touching[name] = c
                    self.contacts.append(c)
                    new.append(c)
                elif depth > cur.depth_m:
                    upd = Contact(cur.time_s, name, depth)
                    self._touching[name] = upd
                    self.contacts[self.contacts.index(cur)] = upd
            else:
                self._touching.pop(name, None)
        return new
