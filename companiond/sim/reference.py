"""The usability score's yardstick: an ideal guard flown on the campaign's own flights (sim only).

``intent_delivered`` scores a flight against the *deliverable request* (the pilot's request less
the approach the protection zone's bound refuses, :mod:`companiond.core.flight_metrics`). What is
left of that score when nothing but the vehicle limits it? The *ideal guard* answers that on the
same flight (scene, vehicle, wind, pilot) as the daemon flies it:

- it has a perfect detector: the pole is found the first time it is within the cameras' range
  and State 1's sector of the nose (``no_detection.sector_half_angle_deg``, the premise State 1
  rests on), and from then on its true centreline at the vehicle's height is known every step,
  to the end of the flight (State 2). Before that it is in State 1, as the daemon would be, and
  the score's deliverable request is the request capped at State 1's bound;
- every control step it commands exactly the score's deliverable request
  (:func:`~companiond.core.flight_metrics.deliverable_request` with the bound
  :func:`~companiond.core.flight_metrics.approach_bounds_m_s` of the true range and the measured
  approach, or State 1's), the pilot's vertical request, and, with the pole known, the yaw that
  keeps the nose on it (the yaw assist's gain and limit, plus the orbit's own turn rate); the
  pilot's yaw stick wins;
- inside ``r_z`` it is in State 4 (not scored, as the daemon's) and pushes out at the law's
  push-out speed, keeping the request's tangential part;
- no cameras, no link delay, no T-zone, columns or unseen space.

So its figures are what the vehicle's own response (acceleration, jerk, velocity loop, the wind)
leaves of the score. They are a yardstick, not an upper bound: a guard that anticipated the
stick (slowing before a reversal it expects) could score more. And the ideal guard is not safe:
it protects the pole's cylinder only, so its contacts with the crossarm and the wires are
reported as they happen. The daemon never flies it; ``companiond campaign --ideal`` does, beside
the laws, and the campaign table shows it as the column ``ideal``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from companiond.config import Config
from companiond.config.control import ControlConfig
from companiond.core import flight_metrics as fm
from companiond.core.control.laws import pushout_speed_m_s
from companiond.core.geometry import heading_to_ned_xy, ned_to_heading_xy, wrap_pi
from companiond.core.rc import map_rc
from companiond.core.types import InspectState, StickRequest
from companiond.sim.autopilot import AutopilotParams
from companiond.sim.lockstep import STEP_S, TRUTH_RATE_HZ, breach_causes, scenario_vehicle
from companiond.sim.metrics import IntentSeries, summarize
from companiond.sim.pilots import RcEncoder
from companiond.sim.scenario import Scenario
from companiond.sim.vehicle import (
    ContactMonitor,
    Vehicle,
    horizontal_range_m,
    pole_centre_ne_m,
)

IDEAL = "ideal"
"""The ideal guard's name in the campaign's ``law`` column and table."""

RC_CHANNELS = 18  # the receiver frame RcEncoder builds (RC_CHANNELS carries 18)


def _seen(cfg: Config, range_m: float, bearing_rad: float) -> bool:
    """Whether a perfect detector finds the pole now: within the cameras' range and State 1's
    sector of the nose (``no_detection.sector_half_angle_deg``), the premise State 1 rests on."""
    reach = max(cam.max_range_m for cam in cfg.perception.cameras)
    half = math.radians(cfg.control.no_detection.sector_half_angle_deg)
    return range_m <= reach and abs(bearing_rad) <= half


def _tick(
    cfg: Config, scn: Scenario, vehicle: Vehicle, stick: StickRequest, known: bool
) -> tuple[tuple[float, float, float, float], dict[str, Any], bool]:
    """One control step of the ideal guard in Inspect: the NED velocity and yaw rate it asks the
    vehicle for, the step's tick record (the daemon's field names, read by
    :class:`~companiond.sim.metrics.IntentSeries`), and whether the pole is known after it
    (``known``: found at an earlier step; a found pole is known for the rest of the flight)."""
    c = cfg.control
    s = vehicle.state()
    vx, vy = stick.vx_m_s, stick.vy_m_s
    centre = pole_centre_ne_m(scn.scene, (s.north_m, s.east_m, s.down_m))
    state = InspectState.S1_NO_DETECTION
    range_m: float | None = None
    bearing: float | None = None
    yaw_rate = 0.0
    if centre is not None:
        dn, de = centre[0] - s.north_m, centre[1] - s.east_m
        rng = math.hypot(dn, de)
        brg = wrap_pi(math.atan2(de, dn) - s.yaw_rad)
        known = known or _seen(cfg, rng, brg)
        if known:
            range_m, bearing, state = rng, brg, InspectState.S2_DETECTED
    if range_m is not None and bearing is not None:
        cx, cy = math.cos(bearing), math.sin(bearing)  # toward the pole, heading frame
        if range_m < c.protection_radius_m:
            state = InspectState.S4_INSIDE  # not scored; out at the push-out speed
            out = pushout_speed_m_s(c, range_m)
            tang = -vx * cy + vy * cx
            vx, vy = -out * cx - tang * cy, -out * cy + tang * cx
        else:
            hx, hy = ned_to_heading_xy(s.vn_m_s, s.ve_m_s, s.yaw_rad)
            vx, vy = _deliverable(c, state, vx, vy, s.yaw_rad, range_m, (cx, cy), hx * cx + hy * cy)
        # the nose on the pole: the assist's gain on the bearing plus the orbit's turn rate
        tang = -vx * cy + vy * cx
        yaw_rate = c.yaw.kp * bearing + tang / max(range_m, 0.5)
    else:
        # no pole known (none found yet, or none in the scene): State 1's bound on the whole
        # request, as the score's
        vx, vy = _deliverable(c, state, vx, vy, s.yaw_rad, math.nan, None, 0.0)
    if abs(stick.yaw_rate_rad_s) > 0.0:
        yaw_rate = stick.yaw_rate_rad_s  # the pilot's own yaw stick wins
    limit = math.radians(c.yaw.rate_max_deg_s)
    yaw_rate = max(-limit, min(limit, yaw_rate))
    vn, ve = heading_to_ned_xy(vx, vy, s.yaw_rad)
    tick = {
        "state": int(state),
        "stick": [stick.vx_m_s, stick.vy_m_s],
        "yaw_rad": s.yaw_rad,
        "range_m": range_m,
        "bearing_rad": bearing,
        "constraints": [],
        "threat": False,
        "scale": 1.0,
        "failsafes": [],
    }
    return (vn, ve, stick.vz_m_s, yaw_rate), tick, known


def _deliverable(
    c: ControlConfig,
    state: InspectState,
    vx_m_s: float,
    vy_m_s: float,
    yaw_rad: float,
    range_m: float,
    toward: tuple[float, float] | None,
    approach_m_s: float,
) -> tuple[float, float]:
    """The score's deliverable request (heading frame) for this step: ``toward`` the unit
    heading-frame direction to the pole (None: no pole known), ``approach_m_s`` the measured
    speed toward it."""
    bound = fm.approach_bounds_m_s(c, [int(state)], [range_m], [approach_m_s])
    u_ne = np.array([heading_to_ned_xy(vx_m_s, vy_m_s, yaw_rad)])
    p_ne = np.full((1, 2), math.nan)
    if toward is not None:
        p_ne[0] = heading_to_ned_xy(toward[0], toward[1], yaw_rad)
    ud = fm.deliverable_request(u_ne, p_ne, bound)[0]
    return ned_to_heading_xy(float(ud[0]), float(ud[1]), yaw_rad)


def fly_ideal(scn: Scenario, cfg: Config) -> dict[str, Any]:
    """Fly ``scn`` with the ideal guard (module docstring) and return its summary, the keys of
    :func:`~companiond.sim.metrics.summarize` with ``law`` ``ideal`` (no detections: it has no
    cameras). ``cfg`` is the scenario's daemon config (:meth:`Scenario.config`): its control
    section gives r_z, the bound and the yaw assist's gain and limit, its RC section the stick
    mapping, its service section the control rate."""
    c = cfg.control
    r_z = c.protection_radius_m
    vehicle = scenario_vehicle(scn, scn.seed)  # as the lockstep flight's (campaign: scn.seed)
    enc = RcEncoder(cfg.rc, AutopilotParams())
    pilot = scn.make_pilot(r_z)
    contacts = ContactMonitor(scn.scene, scn.vehicle.radius_m)
    intent = IntentSeries(n_cameras=0)
    ctl_period = 1.0 / cfg.service.control_rate_hz
    truth_period = 1.0 / TRUTH_RATE_HZ
    next_tick = next_truth = 0.0
    tick: dict[str, Any] | None = None
    known = False  # the pole found (a perfect detector, State 1's premise)
    tick_t: list[float] = []
    tick_s: list[int] = []
    sim_t: list[float] = []
    sim_r: list[float] = []
    sim_state: list[int] = []
    sim_pos: list[tuple[float, float, float]] = []
    t, end = 0.0, scn.duration_s
    while t < end - 1e-9:
        if t + 1e-9 >= next_tick:
            next_tick += ctl_period
            inp = pilot(t, vehicle.state())
            channels = enc.channels(inp)
            stick = None if channels is None else map_rc(cfg.rc, c, RC_CHANNELS, channels).stick
            if not inp.inspect or stick is None:
                # Manual (LOITER at centred sticks, as the pilots fly it) or the radio lost
                command = (0.0, 0.0, 0.0, 0.0)
                tick = {"state": int(InspectState.MANUAL), "stick": None}
            else:
                command, tick, known = _tick(cfg, scn, vehicle, stick, known)
            vehicle.set_velocity_request(*command)
            tick_t.append(t)
            tick_s.append(int(tick["state"]))
        t = min(end, t + STEP_S)
        vehicle.advance(t)
        if t + 1e-9 >= next_truth:
            next_truth += truth_period
            pos = tuple(vehicle.truth.pos)
            sim_t.append(t)
            sim_r.append(horizontal_range_m(scn.scene, pos))  # type: ignore[arg-type]
            sim_state.append(tick_s[-1] if tick_s else int(InspectState.MANUAL))
            sim_pos.append(pos)  # type: ignore[arg-type]
            intent.add(t, tick, vehicle.truth.pos, vehicle.truth.vel)
            contacts.check(t, pos)  # type: ignore[arg-type]
    return summarize(
        scenario=scn.name,
        law=IDEAL,
        protection_radius_m=r_z,
        pole_radius_m=scn.scene.pole.radius_m if scn.scene.pole is not None else None,
        vehicle_radius_m=scn.vehicle.radius_m,
        sim_t=sim_t,
        range_true_m=sim_r,
        contacts=contacts.records(),
        tick_t=tick_t,
        tick_state=tick_s,
        det_t=[],
        det_detected=[],
        det_in_range=[],
        intent=intent,
        control=c,
        pole_ne_m=scn.pole_ne_m() if scn.scene.pole is not None else None,
        pos_ned=sim_pos,
        scene=scn.scene,
        extra={
            "seed": scn.seed,
            "setpoints": len(tick_t),
            **breach_causes(sim_t, sim_r, sim_state, r_z),
        },
    )
