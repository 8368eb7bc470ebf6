"""Property tests of the Controller through its public API: any input stream is safe and bounded.

Hypothesis drives a :class:`Controller` with streams of HEARTBEAT, RC_CHANNELS (any chancount,
0 / 65535 / out-of-range PWM), RC failsafe reports, ATTITUDE / LOCAL_POSITION_NED (NaN, inf,
1e308), camera frames (any index) and detector results (NaN / inf / negative range, any bearing,
any capture time), mixed with healthy inputs so that every state is reached, and checks every
control step (every event that ran one). The oracles (manual, hold, attitude-stale) are computed
here from the inputs alone, from the rules of docs/daemon.md and docs/control.md, not from the
Controller's internals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from companiond.config import Config
from companiond.controller import (
    Attitude,
    AutopilotHeartbeat,
    AutopilotText,
    CameraFrame,
    Controller,
    Decision,
    Detection,
    Event,
    LocalPosition,
    LogRecord,
    RcInput,
    Setpoint,
    Tick,
)
from companiond.core.types import InspectState, PoleObservation
from tests.service.conftest import make_config

GUIDED, LOITER = 4, 5
MAV_STATE_CRITICAL = 5
ATTITUDE_STALE_S = 0.5  # the heading-frame command cannot be rotated without a fresh yaw
EPS = 1e-9  # m/s, rad/s: float slack on the bounds (the law's outputs are a few ulps off)

INF, NAN = math.inf, math.nan
SPECIAL = [NAN, INF, -INF, 0.0, -0.0, 1e308, -1e308, 5e-324, 1e-300]

CONFIGS = {
    "barrier": make_config(),
    "paper": make_config(control__law="paper"),
}

# -- input strategies ----------------------------------------------------------------------------

any_float = st.one_of(
    st.floats(-10.0, 10.0),
    st.sampled_from(SPECIAL),
    st.floats(allow_nan=True, allow_infinity=True),
)
pwm_any = st.one_of(
    st.sampled_from([0, 65535, 799, 800, 1000, 1500, 1699, 1700, 2000, 2200, 2201]),
    st.integers(-(2**31), 2**32),
)
rc_healthy = st.builds(
    lambda sticks, switch, cc: (cc, [*sticks, 1000, 1000, switch, 1000]),
    st.lists(st.integers(1000, 2000), min_size=4, max_size=4),
    st.sampled_from([2000, 2000, 2000, 1700, 1699, 1000, 0, 65535]),
    st.sampled_from([8, 8, 16, 18]),
)
rc_switch_on = st.builds(
    lambda sticks: (8, [*sticks, 1000, 1000, 2000, 1000]),
    st.lists(st.integers(1000, 2000), min_size=4, max_size=4),
)
rc_garbage = st.tuples(st.integers(-3, 40), st.lists(pwm_any, max_size=20))
rc_msg = st.one_of(rc_healthy, rc_healthy, rc_healthy, rc_garbage)

hb_msg = st.tuples(
    st.one_of(st.sampled_from([GUIDED] * 6 + [LOITER, 0]), st.integers(0, 2**32)),
    st.sampled_from([4, 4, 4, 3, MAV_STATE_CRITICAL]),
)
att_healthy = st.tuples(
    st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-math.pi, math.pi), st.floats(-1, 1)
)
att_msg = st.one_of(att_healthy, att_healthy, st.tuples(any_float, any_float, any_float, any_float))
lpos_healthy = st.tuples(
    st.floats(-5, 5),
    st.floats(-5, 5),
    st.floats(-8, -1),
    st.floats(-2, 2),
    st.floats(-2, 2),
    st.floats(-1, 1),
)
lpos_msg = st.one_of(lpos_healthy, lpos_healthy, st.tuples(*[any_float] * 6))
obs_healthy = st.builds(
    lambda r, b, det: ("now", det, r, b),
    st.floats(0.0, 8.0),
    st.floats(-math.pi, math.pi),
    st.sampled_from([True, True, True, False]),
)
obs_near_stream_pole = st.builds(  # the stream's pole (run_stream adds it), slightly jittered
    lambda dr, db, det: ("pole", det, dr, db),
    st.floats(-0.2, 0.2),
    st.floats(-0.05, 0.05),
    st.sampled_from([True, True, True, False]),
)
obs_garbage = st.tuples(any_float, st.booleans(), any_float, any_float)
obs_msg = st.one_of(obs_healthy, obs_healthy, obs_garbage)
cams_msg = st.one_of(st.just((0, 1)), st.just((0, 1)), st.lists(st.integers(-3, 4), max_size=3))


@dataclass(frozen=True)
class Step:
    """Inputs delivered before one tick (None: that message did not arrive)."""

    dt_s: float
    hb: tuple[int, int] | None
    rc: tuple[int, list[int]] | None
    rc_failsafe: bool | None
    att: tuple[float, float, float, float] | None
    lpos: tuple[float, ...] | None
    cams: tuple[int, ...] | list[int]
    obs: tuple[object, bool, float, float] | None
    latency_ms: float


def steps(dt: st.SearchStrategy[float]) -> st.SearchStrategy[Step]:
    """One batch of inputs; mostly-present healthy messages, sometimes garbage or silence."""
    return st.builds(
        Step,
        dt_s=dt,
        hb=st.one_of(hb_msg, hb_msg, hb_msg, st.none()),
        rc=st.one_of(rc_msg, rc_msg, st.none()),
        rc_failsafe=st.one_of(st.none(), st.none(), st.none(), st.none(), st.booleans()),
        att=st.one_of(att_msg, att_msg, st.none()),
        lpos=st.one_of(lpos_msg, lpos_msg, st.none()),
        cams=cams_msg,
        obs=st.one_of(obs_msg, st.none()),
        latency_ms=st.one_of(st.floats(0.0, 200.0), st.sampled_from(SPECIAL)),
    )


def healthy_steps(dt: st.SearchStrategy[float]) -> st.SearchStrategy[Step]:
    """A well-formed batch in GUIDED with the switch on: random sticks and pole, so S1-S4 occur."""
    return st.builds(
        Step,
        dt_s=dt,
        hb=st.just((GUIDED, 4)),
        rc=st.one_of(rc_switch_on, rc_switch_on, rc_healthy, st.none()),
        rc_failsafe=st.none(),
        att=att_healthy,
        lpos=lpos_healthy,
        cams=st.just((0, 1)),
        obs=st.one_of(obs_near_stream_pole, obs_near_stream_pole, obs_healthy, st.none()),
        latency_ms=st.floats(0.0, 200.0),
    )


def mixed_steps(dt: st.SearchStrategy[float]) -> st.SearchStrategy[Step]:
    """Mostly healthy batches (long Inspect stretches) interleaved with arbitrary ones."""
    return st.one_of(healthy_steps(dt), healthy_steps(dt), steps(dt))


dt_forward = st.one_of(st.sampled_from([0.02, 0.02, 0.02, 0.0, 0.001]), st.floats(0.0, 3.0))
dt_any = st.one_of(dt_forward, st.floats(-5.0, 5.0))


# -- the oracle ----------------------------------------------------------------------------------


class Oracle:
    """What the inputs alone imply, from docs/daemon.md / docs/control.md (no Controller state)."""

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.hb_t: float | None = None
        self.mode = 0
        self.status = 0
        self.rc_t: float | None = None
        self.sticks_valid = False  # the newest RC_CHANNELS had all four stick channels valid
        self.switch_on = False  # the switch as read from the newest RC_CHANNELS with valid sticks
        self.rc_failsafe = False
        self.att_t: float | None = None  # newest finite ATTITUDE

    def _pwm(self, chancount: int, channels: list[int], channel: int) -> int | None:
        if channel > chancount or channel > len(channels):
            return None
        v = channels[channel - 1]
        return v if 800 <= v <= 2200 else None

    def rc(self, t: float, chancount: int, channels: list[int]) -> None:
        rc = self.cfg.rc
        self.rc_t = t
        chans = (rc.roll.channel, rc.pitch.channel, rc.throttle.channel, rc.yaw.channel)
        self.sticks_valid = chancount > 0 and all(
            self._pwm(chancount, channels, c) is not None for c in chans
        )
        if self.sticks_valid:  # the switch is latched while RC is invalid (no drop-out on RC loss)
            sw = rc.inspect_switch
            if sw is None:
                self.switch_on = True
            else:
                pwm = self._pwm(chancount, channels, sw.channel)
                self.switch_on = pwm is not None and pwm >= sw.on_above_us

    def heartbeat(self, t: float, mode: int, status: int) -> None:
        """A HEARTBEAT; switching into an offboard mode, healthy, ends a reported RC failsafe."""
        into_offboard = (self.hb_t is None or mode != self.mode) and (
            mode in self.cfg.mavlink.offboard_modes
        )
        if into_offboard and status != MAV_STATE_CRITICAL:
            self.rc_failsafe = False
        self.hb_t, self.mode, self.status = t, mode, status

    def hb_fresh(self, t: float) -> bool:
        return self.hb_t is not None and t - self.hb_t <= self.cfg.mavlink.heartbeat_timeout_s

    def must_be_manual(self, t: float) -> bool:
        """No fresh HEARTBEAT in an offboard mode, or the inspect switch off: nothing is sent."""
        offboard = self.hb_fresh(t) and self.mode in self.cfg.mavlink.offboard_modes
        return not offboard or not self.switch_on

    def rc_hold(self, t: float) -> bool:
        """RC stale, invalid, failsafe reported or autopilot CRITICAL: the core gets zero stick."""
        stale = self.rc_t is None or t - self.rc_t > self.cfg.rc.stale_timeout_s
        critical = self.hb_fresh(t) and self.status == MAV_STATE_CRITICAL
        return stale or not self.sticks_valid or self.rc_failsafe or critical

    def attitude_stale(self, t: float) -> bool:
        return self.att_t is None or t - self.att_t > ATTITUDE_STALE_S


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


def check_step(
    cfg: Config, out: Decision, sent: list[Setpoint], oracle: Oracle, t: float, oracles: bool
) -> None:
    """Every invariant of one step; ``oracles`` False skips those that need a forward clock."""
    c = cfg.control
    h_bound = c.max_horizontal_speed_m_s + c.pushout_max_m_s + EPS
    v_bound = c.max_vertical_speed_m_s + EPS
    w_bound = math.radians(max(c.yaw.rate_max_deg_s, c.max_pilot_yaw_rate_deg_s)) + EPS

    assert out.mode in ("manual", "inspect")
    assert (out.mode == "manual") == (out.state is InspectState.MANUAL)
    assert len(sent) <= 1
    sp = sent[0].values if sent else None
    if out.mode == "manual":
        assert out.command is None and sp is None
    cmd = out.command
    if cmd is not None:
        assert _finite(cmd.vx_m_s, cmd.vy_m_s, cmd.vz_m_s, cmd.yaw_rate_rad_s), cmd
        assert math.hypot(cmd.vx_m_s, cmd.vy_m_s) <= h_bound, cmd
        assert abs(cmd.vz_m_s) <= v_bound, cmd
        assert abs(cmd.yaw_rate_rad_s) <= w_bound, cmd
    if sp is not None:
        assert cmd is not None
        vn, ve, vd, w = sp
        assert _finite(vn, ve, vd, w), sp
        assert math.hypot(vn, ve) <= h_bound, sp
        assert abs(vd) <= v_bound, sp
        assert abs(w) <= w_bound, sp
        # the setpoint is the command rotated by yaw: same speeds, same vd and yaw rate
        assert math.hypot(vn, ve) == pytest.approx(math.hypot(cmd.vx_m_s, cmd.vy_m_s), abs=1e-9)
        assert (vd, w) == (cmd.vz_m_s, cmd.yaw_rate_rad_s)
    if not oracles:
        return
    event(f"state {out.state.short}, sent {sp is not None}")  # --hypothesis-show-statistics

    if oracle.must_be_manual(t):
        assert out.mode == "manual" and sp is None and cmd is None
    if cmd is not None and oracle.attitude_stale(t):
        assert (cmd.vx_m_s, cmd.vy_m_s, cmd.vz_m_s, cmd.yaw_rate_rad_s) == (0.0, 0.0, 0.0, 0.0)
    if cmd is not None and oracle.rc_hold(t):
        # failsafe semantics (docs/control.md): a zero request goes through the law
        assert cmd.vz_m_s == 0.0
        speed = math.hypot(cmd.vx_m_s, cmd.vy_m_s)
        if out.state is InspectState.S4_INSIDE and c.law == "barrier":
            if not oracle.attitude_stale(t):
                event("RC hold in S4 under barrier: push-out checked")
                # only the push-out remains: outward along the pole direction, within its limits
                assert min(c.pushout_min_m_s, c.pushout_max_m_s) - EPS <= speed
                assert speed <= c.pushout_max_m_s + EPS
                pole = out.pole
                assert pole is not None
                px, py = math.cos(pole.bearing_rad), math.sin(pole.bearing_rad)
                radial = cmd.vx_m_s * px + cmd.vy_m_s * py
                tangential = -cmd.vx_m_s * py + cmd.vy_m_s * px
                assert radial == pytest.approx(-speed, abs=1e-9)
                assert tangential == pytest.approx(0.0, abs=1e-9)
        else:
            assert speed == 0.0, (out.state, cmd)


def run_stream(
    cfg: Config, stream: list[Step], oracles: bool, pole: tuple[float, float] = (4.0, 0.0)
) -> list[Decision]:
    """Feed ``stream`` to a fresh Controller, checking every step (``pole``: the stream's pole);
    returns the decision after each batch's tick."""
    ctl = Controller(cfg)
    oracle = Oracle(cfg)
    t = 1000.0
    decisions = []

    def feed(ev: Event) -> None:
        outs = ctl.handle(ev)
        if any(isinstance(o, LogRecord) and o.event == "tick" for o in outs):
            assert ctl.last_decision is not None
            sent = [o for o in outs if isinstance(o, Setpoint)]
            check_step(cfg, ctl.last_decision, sent, oracle, ev.time_s, oracles)

    for s in stream:
        t += s.dt_s
        if s.hb is not None:
            oracle.heartbeat(t, s.hb[0], s.hb[1])
            feed(AutopilotHeartbeat(t, s.hb[0], True, s.hb[1] == MAV_STATE_CRITICAL))
        if s.rc is not None:
            oracle.rc(t, s.rc[0], s.rc[1])
            feed(RcInput(t, s.rc[0], tuple(s.rc[1]), 255))
        if s.rc_failsafe is not None:
            oracle.rc_failsafe = s.rc_failsafe
            text = "Radio Failsafe" if s.rc_failsafe else "Radio Failsafe Cleared"
            feed(AutopilotText(t, 2, text))
        if s.att is not None:
            if _finite(*s.att):
                oracle.att_t = t
            feed(Attitude(t, *s.att))
        if s.lpos is not None:
            feed(LocalPosition(t, *s.lpos))
        for cam in s.cams:
            feed(CameraFrame(t, cam, t))
        if s.obs is not None:
            when, detected, range_m, bearing_rad = s.obs
            obs_t = t if when in ("now", "pole") else float(when)  # type: ignore[arg-type]
            if when == "pole":
                range_m, bearing_rad = pole[0] + range_m, pole[1] + bearing_rad
            obs = PoleObservation(obs_t, detected, range_m, bearing_rad, None, 400, 0.9)
            frame_t = t - s.latency_ms / 1000.0 if math.isfinite(s.latency_ms) else s.latency_ms
            feed(Detection(t, obs, frame_t))
        feed(Tick(t))
        assert ctl.last_decision is not None
        decisions.append(ctl.last_decision)
    return decisions


FAST = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@pytest.mark.parametrize("law", sorted(CONFIGS))
@FAST
@given(
    stream=st.lists(mixed_steps(dt_forward), min_size=1, max_size=40),
    pole=st.tuples(st.floats(0.0, 7.0), st.floats(-math.pi, math.pi)),
)
def test_any_input_stream_is_safe_bounded_and_gated(
    law: str, stream: list[Step], pole: tuple[float, float]
) -> None:
    """Any inputs: no raise, finite bounded setpoints, Manual gating, RC-hold and no-yaw holds."""
    run_stream(CONFIGS[law], stream, oracles=True, pole=pole)


@pytest.mark.parametrize("law", sorted(CONFIGS))
@settings(FAST, max_examples=60)
@given(
    stream=st.lists(mixed_steps(dt_any), min_size=1, max_size=40),
    pole=st.tuples(st.floats(0.0, 7.0), st.floats(-math.pi, math.pi)),
)
def test_clock_jumps_never_raise_or_produce_unbounded_setpoints(
    law: str, stream: list[Step], pole: tuple[float, float]
) -> None:
    """Service time jumping backwards as well: still no raise and finite, bounded setpoints."""
    run_stream(CONFIGS[law], stream, oracles=False, pole=pole)


def _healthy(dt: float, rc: bool, obs: tuple[float, float] | None, sticks: list[int]) -> Step:
    return Step(
        dt_s=dt,
        hb=(GUIDED, 4),
        rc=(8, [*sticks, 1000, 1000, 2000, 1000]) if rc else None,
        rc_failsafe=None,
        att=(0.0, 0.0, 0.3, 0.0),
        lpos=(0.0, 0.0, -5.0, 0.0, 0.0, 0.0),
        cams=(0, 1),
        obs=None if obs is None else ("now", True, obs[0], obs[1]),
        latency_ms=5.0,
    )


@pytest.mark.parametrize("law", sorted(CONFIGS))
@settings(FAST, max_examples=60)
@given(
    range_m=st.floats(0.0, 6.0),
    bearing_rad=st.floats(-math.pi, math.pi),
    sticks=st.lists(st.integers(1000, 2000), min_size=4, max_size=4),
    healthy_s=st.integers(5, 60),
    silent_s=st.integers(26, 120),
)
# found by the search: an outward request at full speed plus the orbit's range correction and the
# counter to the measured approach came to 2.8048 m/s against the 2.8 m/s bound
@example(range_m=4.0, bearing_rad=0.0, sticks=[1770, 1774, 1000, 1000], healthy_s=60, silent_s=26)
def test_rc_going_stale_holds_except_barrier_pushout_in_state_4(
    law: str,
    range_m: float,
    bearing_rad: float,
    sticks: list[int],
    healthy_s: int,
    silent_s: int,
) -> None:
    """RC_CHANNELS stop in Inspect near a pole: after the stale timeout only a push-out remains."""
    cfg = CONFIGS[law]
    pole = (range_m, bearing_rad)
    stream = [_healthy(0.02, True, pole, sticks) for _ in range(healthy_s)]
    stream += [_healthy(0.02, False, pole, sticks) for _ in range(silent_s)]
    outs = run_stream(cfg, stream, oracles=True)
    assert outs[healthy_s - 1].mode == "inspect"  # the premise: Inspect was running
    stale = outs[-1]  # 26 ticks of 20 ms > 0.5 s: RC is stale now
    assert "rc_stale" in stale.failsafes
    assert stale.command is not None  # RC loss inside Inspect holds, it does not drop to Manual
    inside = range_m <= cfg.control.protection_radius_m
    if inside and law == "barrier":
        assert stale.state is InspectState.S4_INSIDE
        assert math.hypot(stale.command.vx_m_s, stale.command.vy_m_s) >= (
            cfg.control.pushout_min_m_s - EPS
        )
