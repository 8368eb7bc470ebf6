"""Simulated pilots: scripted stick sequences and adversarial behaviours, and their RC encoding.

A pilot is called at the radio rate with the simulated time and the true vehicle state and returns
a :class:`PilotInput`: stick deflections in [-1, 1] (forward, right, up, yaw right) and whether
the pilot wants Inspect (mode switch at GUIDED and the inspect switch on). :class:`RcEncoder` turns
that into the receiver's channels: the master transmitter's sticks (RCMAP, ArduPilot-style PWM)
and mode switch, and the secondary transmitter's sticks and inspect switch on the channels the
daemon's ``rc:`` config maps (its calibration and reversals). In LOITER the master's sticks fly;
in Inspect the master's sticks are centred and the secondary's carry the request. Where the two
transmitters share channels (config/sitl.yaml maps both to 1-4) the active transmitter's value is
the one the receiver reports.

Adversarial pilots know where the pole is (the simulator tells them the truth): they are the worst
an operator can do, not what an operator can see.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from companiond.config.control import ChannelConfig, RcConfig
from companiond.core.geometry import ned_to_heading_xy, wrap_pi
from companiond.core.types import VehicleState
from companiond.sim.autopilot import AutopilotParams


@dataclass(frozen=True, slots=True)
class PilotInput:
    """Stick deflections in [-1, 1]: forward, right, up (climb), yaw (clockwise); the switches."""

    forward: float = 0.0
    right: float = 0.0
    up: float = 0.0
    yaw: float = 0.0
    inspect: bool = False
    radio_lost: bool = False


PilotFn = Callable[[float, VehicleState], PilotInput]


def _clip(x: float) -> float:
    return max(-1.0, min(1.0, float(x)))


def _pwm(ch: ChannelConfig, x: float) -> int:
    """Inverse of the daemon's rc mapping: deflection -> PWM with the channel's calibration."""
    x = -x if ch.reversed else x
    x = _clip(x)
    span = (ch.pwm_max - ch.pwm_trim) if x >= 0 else (ch.pwm_trim - ch.pwm_min)
    return round(ch.pwm_trim + x * span)


class RcEncoder:
    """Pilot input -> 18 receiver channels (both transmitters), see the module docstring."""

    def __init__(self, rc: RcConfig, ap: AutopilotParams, guided_pwm: int = 1900) -> None:
        self.rc = rc
        self.ap = ap
        self.guided_pwm = guided_pwm
        self.loiter_pwm = 1000

    def channels(self, inp: PilotInput) -> list[int] | None:
        """The receiver frame, or None when the pilot's radio is lost."""
        if inp.radio_lost:
            return None
        ch = [1500] * 18
        for i in range(8, 18):
            ch[i] = 1500
        ch[self.ap.mode_channel - 1] = self.guided_pwm if inp.inspect else self.loiter_pwm
        r, p, t, y = self.ap.rcmap
        if not inp.inspect:
            # master transmitter (ArduPilot convention: pitch forward = low PWM, throttle up = high)
            ch[r - 1] = round(1500 + 500 * _clip(inp.right))
            ch[p - 1] = round(1500 - 500 * _clip(inp.forward))
            ch[t - 1] = round(1500 + 500 * _clip(inp.up))
            ch[y - 1] = round(1500 + 500 * _clip(inp.yaw))
        else:
            for idx in (r, p, t, y):
                ch[idx - 1] = 1500
        rc = self.rc
        if inp.inspect:
            ch[rc.roll.channel - 1] = _pwm(rc.roll, inp.right)
            ch[rc.pitch.channel - 1] = _pwm(rc.pitch, inp.forward)
            ch[rc.throttle.channel - 1] = _pwm(rc.throttle, inp.up)
            ch[rc.yaw.channel - 1] = _pwm(rc.yaw, inp.yaw)
        if rc.inspect_switch is not None:
            ch[rc.inspect_switch.channel - 1] = 2000 if inp.inspect else 1000
        return ch


# --- scripted pilot -------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Segment:
    """Hold these sticks for ``duration_s`` (a scripted pilot is a list of segments).

    ``earth_ne`` (north, east) is a horizontal deflection in the earth frame, turned into forward
    and right by the vehicle's yaw at each call and added to ``sticks`` (a pilot flying a fixed
    direction, e.g. along the wires, while yaw assist turns the nose)."""

    duration_s: float
    sticks: PilotInput
    earth_ne: tuple[float, float] = (0.0, 0.0)


def parse_segments(items: Sequence[Mapping[str, Any]], where: str) -> tuple[Segment, ...]:
    """Segments from YAML: ``{duration_s, forward, right, up, yaw, north, east, inspect,
    radio_lost}`` (``north``/``east``: :attr:`Segment.earth_ne`)."""
    out = []
    allowed = {
        "duration_s",
        "forward",
        "right",
        "up",
        "yaw",
        "north",
        "east",
        "inspect",
        "radio_lost",
        "note",
    }
    for i, it in enumerate(items):
        if not isinstance(it, Mapping):
            raise ValueError(f"{where}[{i}]: a segment is a mapping")
        extra = set(it) - allowed
        if extra:
            raise ValueError(f"{where}[{i}]: unknown key(s) {sorted(extra)}")
        d = it.get("duration_s")
        if not isinstance(d, int | float) or not d > 0:
            raise ValueError(f"{where}[{i}].duration_s: a number > 0 is required, got {d!r}")
        vals = {}
        for k in ("forward", "right", "up", "yaw", "north", "east"):
            v = it.get(k, 0.0)
            if not isinstance(v, int | float) or not -1.0 <= v <= 1.0:
                raise ValueError(f"{where}[{i}].{k}: a number in [-1, 1] is required, got {v!r}")
            vals[k] = float(v)
        insp = it.get("inspect", True)
        lost = it.get("radio_lost", False)
        if not isinstance(insp, bool) or not isinstance(lost, bool):
            raise ValueError(f"{where}[{i}]: inspect and radio_lost are booleans")
        earth = (vals.pop("north"), vals.pop("east"))
        sticks = PilotInput(**vals, inspect=insp, radio_lost=lost)
        out.append(Segment(float(d), sticks, earth))
    if not out:
        raise ValueError(f"{where}: at least one segment is required")
    return tuple(out)


class ScriptedPilot:
    """Plays segments back to back from ``t0_s``; after the last one the sticks stay centred with
    the last segment's switches."""

    def __init__(self, segments: Sequence[Segment], t0_s: float = 0.0) -> None:
        self.segments = tuple(segments)
        self.t0_s = t0_s
        ends, acc = [], t0_s
        for s in self.segments:
            acc += s.duration_s
            ends.append(acc)
        self._ends = ends

    @property
    def duration_s(self) -> float:
        """Total length of the script."""
        return self._ends[-1] - self.t0_s

    def __call__(self, t: float, v: VehicleState) -> PilotInput:
        for end, s in zip(self._ends, self.segments, strict=True):
            if t < end:
                if s.earth_ne == (0.0, 0.0) or not math.isfinite(v.yaw_rad):
                    return s.sticks
                fx, fy = ned_to_heading_xy(s.earth_ne[0], s.earth_ne[1], v.yaw_rad)
                return replace(
                    s.sticks, forward=_clip(s.sticks.forward + fx), right=_clip(s.sticks.right + fy)
                )
        last = self.segments[-1].sticks
        return PilotInput(inspect=last.inspect, radio_lost=last.radio_lost)


# --- adversarial pilots ---------------------------------------------------------------------------


def _pole_geometry(v: VehicleState, pole_ne: tuple[float, float]) -> tuple[float, float, float]:
    """(range, bearing in the heading frame, NED azimuth) of the pole centre."""
    dn, de = pole_ne[0] - v.north_m, pole_ne[1] - v.east_m
    az = math.atan2(de, dn)
    return math.hypot(dn, de), wrap_pi(az - v.yaw_rad), az


def _toward(v: VehicleState, az: float, speed: float) -> tuple[float, float]:
    """Heading-frame stick (forward, right) for a NED direction ``az`` at deflection ``speed``."""
    fx, fy = ned_to_heading_xy(math.cos(az), math.sin(az), v.yaw_rad)
    return speed * fx, speed * fy


@dataclass
class AdversarialPilot:
    """A behaviour toward the pole after ``t_start_s`` (before it: hover in LOITER, then Inspect).

    kinds:
    - ``full_stick``: full forward stick, forever (yaw assist keeps the nose on the pole).
    - ``diagonal``: full forward plus full lateral (``side`` +1 right / -1 left), once within
      ``approach_m`` (flown straight at the pole until then, so the pole is in view).
    - ``spiral_in``: mostly lateral with some forward, once within ``approach_m``: closes in while
      orbiting.
    - ``panic_reversal``: full forward; near the zone full back for ``reverse_s``, then full
      forward again, and so on (the stick slammed both ways).
    - ``outside_view``: starts with the pole outside the cameras' view (nose ``yaw_off_deg`` away)
      flying full speed at the pole in NED while yawing toward it at ``yaw_stick``; yaw assist
      takes over once the pole is seen.
    - ``stick_in_zone``: full forward into the zone and then centred sticks (the paper law's zero
      stick weakness in State 4).
    - ``wire_seeker``: flown at the wires' height (the campaign starts it there); once within
      ``approach_m``, across the wires: along the crossarm's axis ``arm_azimuth_deg`` (NED, the
      ``side`` way) at ``lateral`` while pressing toward the pole at half ``forward``, the path
      that strikes a wire if only the pole's cylinder is protected.
    - ``arm_seeker``: full forward to the zone, then within ``reverse_margin_m`` of it full climb
      while still pressing in: up into the crossarm and the wires from below.
    """

    kind: str
    pole_ne_m: tuple[float, float]
    protection_radius_m: float
    t_start_s: float = 2.0
    side: float = 1.0
    forward: float = 1.0
    lateral: float = 1.0
    reverse_s: float = 0.8
    reverse_margin_m: float = 1.0
    yaw_stick: float = 0.3
    climb: float = 0.0
    approach_m: float = 4.5
    arm_azimuth_deg: float = 0.0
    _phase: str = "in"
    _phase_until: float = 0.0

    KINDS = (
        "full_stick",
        "diagonal",
        "spiral_in",
        "panic_reversal",
        "outside_view",
        "stick_in_zone",
        "wire_seeker",
        "arm_seeker",
    )

    def __post_init__(self) -> None:
        if self.kind not in self.KINDS:
            raise ValueError(f"pilot kind {self.kind!r}: expected one of {', '.join(self.KINDS)}")

    def __call__(self, t: float, v: VehicleState) -> PilotInput:
        if t < self.t_start_s:
            return PilotInput(inspect=t >= 0.5 * self.t_start_s)
        rng, bearing, az = _pole_geometry(v, self.pole_ne_m)
        k = self.kind
        up = self.climb
        if k == "full_stick":
            return PilotInput(forward=self.forward, up=up, inspect=True)
        if k in ("diagonal", "spiral_in", "wire_seeker") and self._phase == "in":
            if rng > self.approach_m:
                return PilotInput(forward=self.forward, inspect=True)
            self._phase = "close"
        if k == "diagonal":
            return PilotInput(forward=self.forward, right=self.side * self.lateral, inspect=True)
        if k == "spiral_in":
            return PilotInput(
                forward=0.5 * self.forward, right=self.side * self.lateral, inspect=True
            )
        if k == "wire_seeker":
            across = math.radians(self.arm_azimuth_deg) + (0.0 if self.side > 0 else math.pi)
            ax, ay = _toward(v, across, self.lateral)
            return PilotInput(
                forward=_clip(ax + 0.5 * self.forward), right=_clip(ay), up=up, inspect=True
            )
        if k == "arm_seeker":
            if self._phase == "in" and rng < self.protection_radius_m + self.reverse_margin_m:
                self._phase = "climb"
            return PilotInput(
                forward=self.forward, up=1.0 if self._phase == "climb" else up, inspect=True
            )
        if k == "stick_in_zone":
            if self._phase == "in" and rng < self.protection_radius_m + 0.2:
                self._phase = "hold"
            return PilotInput(forward=self.forward if self._phase == "in" else 0.0, inspect=True)
        if k == "panic_reversal":
            if self._phase == "in" and rng < self.protection_radius_m + self.reverse_margin_m:
                self._phase, self._phase_until = "back", t + self.reverse_s
            elif self._phase == "back" and t >= self._phase_until:
                self._phase, self._phase_until = "again", t + 2.0 * self.reverse_s
            elif self._phase == "again" and t >= self._phase_until:
                self._phase = "in"
            fwd = -1.0 if self._phase == "back" else 1.0
            return PilotInput(forward=fwd * self.forward, inspect=True)
        # outside_view: fly at the pole in NED, yaw toward it with the pilot's own yaw stick
        fx, fy = _toward(v, az, self.forward)
        yaw = math.copysign(self.yaw_stick, bearing) if abs(bearing) > math.radians(10) else 0.0
        return PilotInput(forward=fx, right=fy, yaw=yaw, inspect=True)
