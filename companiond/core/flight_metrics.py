"""Safety and perception figures of one flight, from plain time series (pure, no I/O).

The one place where "breach", "clearance", "time in state" and "missed-detection gap" are defined,
so that ``companiond review`` (reading logs) and the SITL/campaign summaries (reading the simulator)
give the same numbers for the same flight.

Definitions (docs/review.md repeats them for users):

- A *breach* of the protection radius ``r_z`` is a maximal contiguous run of samples with
  ``range < r_z``. Samples without a range (NaN: no pole) are skipped, so a breach continues across
  them. It starts at the first sample inside and ends at the first sample back at or beyond ``r_z``
  (the last sample when the series ends inside); its *depth* is ``r_z - min range`` within it.
- *Clearance* is ``range - pole radius - vehicle radius`` (the gap between the vehicle's bounding
  circle and the pole surface); negative means contact.
- *Time in state*: each sample holds its value until the next sample, but for at most
  :data:`MAX_HOLD_PERIODS` median sample periods (a longer gap is missing data, e.g. a clock jump
  or logging stopped, not time spent in that state); the last sample holds for the median period.
- A *missed-detection gap* starts at the first detector result that did not see the pole and ends at
  the next result that did. Only gaps between two detections count: before the first detection and
  after the last one the pole is usually just out of range or out of view.
- The *detection rate* is the fraction of the given detector results that saw the pole. Which
  results count is the caller's choice: the SITL summary passes those captured with the pole
  within camera range (it knows the truth); the review of a real flight passes the
  :func:`detection_window` (first to last detection), for the same reason as the gaps.

The usability figures (beside the safety figures above; docs/sitl.md repeats them):

- The *request* is the pilot's horizontal stick request (the daemon's ``tick.stick``, heading
  frame) rotated into north/east by the vehicle's yaw at that instant; the *motion* is the
  vehicle's measured horizontal velocity (the simulator's truth, or LOCAL_POSITION_NED).
- The *deliverable request* ``u_d`` is the request less what the protection zone's bound refuses
  (:func:`deliverable_request`): with a pole known, the request's component toward the pole
  estimate above the stopping bound ``v_max(d)`` (``d`` = range - r_z - standoff margin, less what
  the measured approach covers in the delay; :func:`approach_bounds_m_s`); with no pole known
  (State 1), the part of the request's speed above the State-1 bound (a pole may appear at the
  sensor horizon); all of it while no camera delivers frames, pole known or not (blind:
  nothing is seen, so no motion is known to be safe). Otherwise the tangential and outward parts
  are deliverable with a pole known.
- *intent_delivered* = the integral of ``min(v . u_d / |u_d|, |u_d|)`` (the measured velocity
  along the deliverable request, capped at its speed so that flying faster somewhere does not
  make up for a stall elsewhere; negative when the vehicle moves against it) over the integral of
  ``|u_d|``; both only over samples in States 1-3 (not Manual, not State 4). 1.0 = the pilot got
  what was asked wherever it was safe; None when nothing deliverable was asked.
- *stalled_s* = time in States 1-3 with the stick deflected more than
  :data:`STICK_DEFLECTED_FRACTION` of full stick, a deliverable request of at least
  :data:`STALL_SPEED_M_S` and the vehicle slower than :data:`STALL_SPEED_M_S` (horizontal);
  *deflected_s* the time in States 1-3 with the stick deflected that much (the denominator of the
  "2 % of the time the stick is deflected" figure).
- *stalled_by_s* splits ``stalled_s`` by what held the vehicle at each stalled sample
  (:func:`stall_cause`, one of :data:`STALL_CAUSES`), so a stall can be traced to the bound that
  caused it, or to none (the vehicle's own response: lag, wind); *lost_by_m* splits the intent
  not delivered (``asked_m - delivered_m``) the same way, sample by sample.
- Each sample weighs :func:`sample_durations_s`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companiond.config.control import ControlConfig
from companiond.core.control.laws import barrier_distance_m, no_detection_speed_m_s, v_max_m_s


@dataclass(frozen=True, slots=True)
class Breach:
    """One contiguous interval inside the protection radius."""

    start_s: float
    end_s: float
    min_range_m: float
    depth_m: float

    @property
    def duration_s(self) -> float:
        """Time from the first sample inside to the first sample back outside."""
        return self.end_s - self.start_s


@dataclass(frozen=True, slots=True)
class BreachStats:
    """Count, deepest and longest of a flight's breaches (zeros when there is none)."""

    count: int
    deepest_m: float
    longest_s: float
    total_s: float


@dataclass(frozen=True, slots=True)
class Gap:
    """One run of detector results that did not see the pole."""

    start_s: float
    end_s: float
    missed: int

    @property
    def duration_s(self) -> float:
        """Time from the first miss to the next detection."""
        return self.end_s - self.start_s


def _as_series(
    t_s: ArrayLike, values: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    if t.shape != v.shape or t.ndim != 1:
        raise ValueError(f"time and value series must be 1-D of equal length: {t.shape} {v.shape}")
    if t.size > 1 and bool(np.any(np.diff(t) < 0.0)):
        raise ValueError("time series must be non-decreasing")
    return t, v


def breaches(t_s: ArrayLike, range_m: ArrayLike, protection_radius_m: float) -> list[Breach]:
    """Every breach of ``protection_radius_m`` in a range series (NaN samples skipped)."""
    if not protection_radius_m > 0.0:
        raise ValueError(f"protection radius must be > 0, got {protection_radius_m}")
    t, r = _as_series(t_s, range_m)
    ok = np.isfinite(r)
    t, r = t[ok], r[ok]
    out: list[Breach] = []
    for i, j in inside_runs(r < protection_radius_m):
        end = t[j + 1] if j + 1 < r.size else t[j]
        rmin = float(np.min(r[i : j + 1]))
        out.append(Breach(float(t[i]), float(end), rmin, protection_radius_m - rmin))
    return out


def inside_runs(inside: ArrayLike) -> list[tuple[int, int]]:
    """The (first, last) sample indices of every run of True in a boolean series."""
    flags = np.asarray(inside, dtype=bool)
    edges = np.diff(np.concatenate(([False], flags, [False])).astype(np.int8))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]


def breach_stats(found: Sequence[Breach]) -> BreachStats:
    """Count, deepest, longest and total time of a list of breaches."""
    if not found:
        return BreachStats(0, 0.0, 0.0, 0.0)
    return BreachStats(
        count=len(found),
        deepest_m=max(b.depth_m for b in found),
        longest_s=max(b.duration_s for b in found),
        total_s=sum(b.duration_s for b in found),
    )


def clearance_m(
    range_m: ArrayLike, pole_radius_m: float | None, vehicle_radius_m: float | None
) -> NDArray[np.float64] | None:
    """Gap between the vehicle's circle and the pole surface; None when a radius is unknown."""
    if pole_radius_m is None or vehicle_radius_m is None:
        return None
    return np.asarray(range_m, dtype=np.float64) - float(pole_radius_m) - float(vehicle_radius_m)


def nanmin_or_none(values: ArrayLike) -> float | None:
    """The smallest finite value, or None when there is none."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    return float(np.min(v)) if v.size else None


MAX_HOLD_PERIODS = 10.0


def sample_durations_s(t_s: ArrayLike) -> NDArray[np.float64]:
    """How long each sample holds: until the next one, capped at :data:`MAX_HOLD_PERIODS` median
    periods; the last for the median period."""
    t = np.asarray(t_s, dtype=np.float64)
    if t.size == 0:
        return t.copy()
    if t.size == 1:
        return np.zeros(1)
    d = np.diff(t)
    med = float(np.median(d))
    if med > 0.0:
        d = np.minimum(d, MAX_HOLD_PERIODS * med)
    return np.append(d, med)


def time_in_states_s(t_s: ArrayLike, states: Iterable[int]) -> dict[int, float]:
    """Seconds spent in each state value (only values that occur)."""
    s = np.asarray(list(states), dtype=np.int64)
    d = sample_durations_s(t_s)
    if s.shape != d.shape:
        raise ValueError(f"time and state series differ in length: {d.shape} {s.shape}")
    return {int(k): float(np.sum(d[s == k])) for k in np.unique(s)}


def detection_window(detected: ArrayLike) -> slice | None:
    """The results from the first detection to the last one (None: nothing was detected)."""
    hit = np.flatnonzero(np.asarray(detected, dtype=bool))
    return slice(int(hit[0]), int(hit[-1]) + 1) if hit.size else None


def missed_detection_gaps(t_s: ArrayLike, detected: ArrayLike) -> list[Gap]:
    """Every run of misses between two detections in a series of detector results."""
    t = np.asarray(t_s, dtype=np.float64)
    hit = np.asarray(detected, dtype=bool)
    if t.shape != hit.shape:
        raise ValueError(f"time and detection series differ in length: {t.shape} {hit.shape}")
    window = detection_window(hit)
    if window is None:
        return []
    out: list[Gap] = []
    i, n = window.start, window.stop
    while i < n:
        if hit[i]:
            i += 1
            continue
        j = i
        while not hit[j + 1]:  # the window ends on a detection, so j + 1 < n
            j += 1
        out.append(Gap(float(t[i]), float(t[j + 1]), j - i + 1))
        i = j + 1
    return out


def detection_rate(detected: ArrayLike) -> float | None:
    """Fraction of the given detector results that saw the pole; None without results."""
    hit = np.asarray(detected, dtype=bool)
    return float(np.mean(hit)) if hit.size else None


def percentiles(
    values: ArrayLike, qs: Sequence[float] = (50.0, 90.0, 99.0)
) -> dict[str, float] | None:
    """``{"p50": .., "p90": .., "p99": .., "max": ..}`` of the finite values; None if none."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    out = {f"p{q:g}": float(np.percentile(v, q)) for q in qs}
    out["max"] = float(np.max(v))
    return out


def median_or_nan(values: ArrayLike) -> float:
    """Median of the finite values, NaN when there are none."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else math.nan


# --- usability: was the pilot's request delivered where it was safe? -----------------------------

STICK_DEFLECTED_FRACTION = 0.3  # of full stick (max_horizontal_speed_m_s)
STALL_SPEED_M_S = 0.1

STALL_CAUSES = ("unseen_space", "tzone", "column", "pole", "state1", "none")
"""What held the vehicle at a stalled sample (:func:`stall_cause`), first match in this order:

- ``unseen_space``: the unseen-space bound (the tick's ``constraints`` say ``unseen space``);
- ``tzone``: the T-zone's wire box, crossarm or swept disc (``wire box``, ``crossarm``,
  ``crossarm disc``, and their ``exit``, ``crossarm unseen``);
- ``column``: another column (``column N``);
- ``pole``: the pole's law in States 2-3 (the request was a threat or scaled down);
- ``state1``: State 1, where the guard bounds the request (no pole known: the speed bound, the
  turn to look), whether or not it changed it;
- ``none``: nothing limited the command (the vehicle's own response: lag, wind, the autopilot).
"""
CAUSE_LABELS = {
    "unseen_space": "unseen space",
    "tzone": "the T-zone",
    "column": "a column",
    "pole": "the pole's law",
    "state1": "State 1",
    "none": "nothing (response)",
}
"""What each of :data:`STALL_CAUSES` is called in tables and plots, one place for all of them."""


def format_held_by(stalled_by_s: dict[str, float] | None) -> str | None:
    """``stalled_by_s`` as one line (``unseen_space 3.93 s, pole 0.66 s``), causes that held
    the vehicle at all; None when none did (or no split is known)."""
    said = ", ".join(f"{k} {v:.2f} s" for k, v in (stalled_by_s or {}).items() if v > 0.0)
    return said or None


def format_not_delivered(lost_by_m: dict[str, float] | None, asked_m: float) -> str | None:
    """``lost_by_m`` as shares of the deliverable path (``tzone 2.4 %, none 5.9 %``).

    Causes under 0.05 % are left out (``none`` if every one is); None when nothing deliverable
    was asked or no split is known, so the caller prints no line.
    """
    if asked_m <= 0.0 or not lost_by_m:
        return None
    said = ", ".join(
        f"{k} {100.0 * v / asked_m:.1f} %" for k, v in lost_by_m.items() if abs(v) >= 5e-4 * asked_m
    )
    return said or "none"


# States whose samples count for the usability figures: Inspect outside State 4.
INTENT_STATES = (1, 2, 3)


@dataclass(frozen=True, slots=True)
class Intent:
    """The usability figures of one flight (module docstring)."""

    intent_delivered: float | None
    asked_m: float  # integral of |u_d|
    delivered_m: float  # integral of min(v . u_d_hat, |u_d|)
    stalled_s: float
    deflected_s: float
    stalled_by_s: dict[str, float] | None = None  # per STALL_CAUSES; None: causes not given
    lost_by_m: dict[str, float] | None = None  # asked - delivered, per STALL_CAUSES


def stall_cause(state: int, constraints: Iterable[str], threat: bool, scale: float) -> str:
    """What held the vehicle at one sample (:data:`STALL_CAUSES`), from the daemon's tick: its
    state, ``constraints`` (the protected volumes that changed the command), ``threat`` and
    ``scale`` (the law's magnitude factor; NaN: unknown)."""
    names = [str(c) for c in constraints]
    if "unseen space" in names:
        return "unseen_space"
    if any(n.startswith(("wire box", "crossarm")) for n in names):
        return "tzone"
    if any(n.startswith("column") for n in names):
        return "column"
    if state in (2, 3) and (threat or (math.isfinite(scale) and scale < 1.0 - 1e-3)):
        return "pole"
    if state == 1:
        return "state1"
    return "none"


def default_control_config(protection_radius_m: float) -> ControlConfig:
    """The control defaults with this r_z (the bound of a flight whose config is not at hand).

    An r_z the State-1 guard cannot work with (no room inside the sensor horizon) gets the
    guard off, as such a config would have to.
    """
    try:
        return ControlConfig(protection_radius_m=protection_radius_m)
    except ValueError:
        return ControlConfig.model_validate(
            {"protection_radius_m": protection_radius_m, "no_detection": {"enabled": False}}
        )


def heading_to_ne(xy: ArrayLike, yaw_rad: ArrayLike) -> NDArray[np.float64]:
    """Heading-frame horizontal vectors (n, 2) rotated into north/east by yaw (n,)."""
    v = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    y = np.asarray(yaw_rad, dtype=np.float64).reshape(-1)
    c, s = np.cos(y), np.sin(y)
    return np.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], axis=1)


def pole_direction_ne(bearing_rad: ArrayLike, yaw_rad: ArrayLike) -> NDArray[np.float64]:
    """Unit north/east vectors toward the pole from its heading-frame bearing (NaN: no pole)."""
    a = np.asarray(bearing_rad, dtype=np.float64) + np.asarray(yaw_rad, dtype=np.float64)
    return np.stack([np.cos(a), np.sin(a)], axis=1)


def approach_bounds_m_s(
    cfg: ControlConfig,
    state: ArrayLike,
    range_m: ArrayLike,
    measured_approach_m_s: ArrayLike,
    blind: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """The zone's bound per sample: the speed toward the pole that is still safe to deliver.

    Pole known (finite range): ``v_max(d)`` of the barrier with the measured approach
    (``laws.barrier_distance_m``), whichever law flew, so that both laws are scored against the
    same "safe". No pole and State 1: the State-1 speed bound when ``no_detection.enabled`` (a
    bound on the whole request's speed), else infinity. Anything else: infinity. Where
    ``blind`` (no camera delivers frames) with ``no_detection.enabled``: 0, in any state.
    """
    st = np.asarray(state, dtype=np.int64).reshape(-1)
    r = np.asarray(range_m, dtype=np.float64).reshape(-1)
    va = np.asarray(measured_approach_m_s, dtype=np.float64).reshape(-1)
    bl = np.zeros(r.shape, bool) if blind is None else np.asarray(blind, dtype=bool).reshape(-1)
    if not st.shape == r.shape == va.shape == bl.shape:
        raise ValueError(f"state, range and approach differ in length: {st.shape} {r.shape}")
    s1 = no_detection_speed_m_s(cfg) if cfg.no_detection.enabled else math.inf
    out = np.full(r.shape, math.inf)
    for i in range(r.size):
        if bl[i] and cfg.no_detection.enabled:
            out[i] = 0.0  # blind: nothing is seen, so no motion is known to be safe
        elif math.isfinite(r[i]):
            v = float(va[i]) if math.isfinite(va[i]) else 0.0
            out[i] = v_max_m_s(cfg, barrier_distance_m(cfg, float(r[i]), v))
        elif st[i] == 1:
            out[i] = s1
    return out


def deliverable_request(
    request_ne: ArrayLike, pole_dir_ne: ArrayLike, bound_m_s: ArrayLike
) -> NDArray[np.float64]:
    """The request less what the zone's bound refuses (module docstring), north/east (n, 2).

    A finite pole direction: the component toward the pole above the bound is removed (the rest,
    tangential and outward, is kept). No pole direction (NaN): the request's speed is limited to
    the bound. A NaN request is a zero request.
    """
    u = np.nan_to_num(np.asarray(request_ne, dtype=np.float64).reshape(-1, 2), nan=0.0)
    p = np.asarray(pole_dir_ne, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(bound_m_s, dtype=np.float64).reshape(-1)
    if not u.shape == p.shape or b.shape != (u.shape[0],):
        raise ValueError(f"request, pole direction and bound differ: {u.shape} {p.shape} {b.shape}")
    out = u.copy()
    known = np.all(np.isfinite(p), axis=1)
    radial = np.sum(u * np.where(known[:, None], p, 0.0), axis=1)
    excess = np.where(known, np.maximum(0.0, radial - np.maximum(b, 0.0)), 0.0)
    excess = np.nan_to_num(excess, nan=0.0, posinf=0.0)
    out -= excess[:, None] * np.where(known[:, None], p, 0.0)
    speed = np.hypot(out[:, 0], out[:, 1])
    cap = np.where(known, np.inf, np.maximum(b, 0.0))
    over = speed > cap
    if np.any(over):
        out[over] *= (cap[over] / speed[over])[:, None]
    return out


def intent(
    t_s: ArrayLike,
    state: ArrayLike,
    request_ne: ArrayLike,
    velocity_ne: ArrayLike,
    pole_dir_ne: ArrayLike,
    bound_m_s: ArrayLike,
    full_stick_m_s: float,
    cause: Sequence[str] | None = None,
) -> Intent:
    """``intent_delivered``, ``stalled_s`` and ``deflected_s`` of one flight (module docstring).

    All series on one time base: the request and the pole the daemon had at each sample, the
    vehicle's velocity then, and optionally each sample's :func:`stall_cause` (then
    ``stalled_by_s`` is filled). Samples with a non-finite velocity are left out.
    """
    if not full_stick_m_s > 0.0:
        raise ValueError(f"full stick speed must be > 0, got {full_stick_m_s}")
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    st = np.asarray(state, dtype=np.int64).reshape(-1)
    u = np.asarray(request_ne, dtype=np.float64).reshape(-1, 2)
    v = np.asarray(velocity_ne, dtype=np.float64).reshape(-1, 2)
    if not (t.size == st.size == u.shape[0] == v.shape[0]):
        raise ValueError("intent series differ in length")
    if t.size > 1 and bool(np.any(np.diff(t) < 0.0)):
        raise ValueError("time series must be non-decreasing")
    ud = deliverable_request(u, pole_dir_ne, bound_m_s)
    w = sample_durations_s(t)
    ok = np.isin(st, INTENT_STATES) & np.all(np.isfinite(v), axis=1)
    speed_d = np.hypot(ud[:, 0], ud[:, 1])
    along = np.zeros(t.size)
    nz = speed_d > 1e-9
    along[nz] = np.sum(v[nz] * ud[nz], axis=1) / speed_d[nz]
    delivered = np.minimum(along, speed_d)
    asked_m = float(np.sum((w * speed_d)[ok]))
    delivered_m = float(np.sum((w * delivered)[ok & nz]))
    req_speed = np.hypot(*np.nan_to_num(u, nan=0.0).T)
    deflected = ok & (req_speed > STICK_DEFLECTED_FRACTION * full_stick_m_s)
    vspeed = np.hypot(v[:, 0], v[:, 1])
    stalled = deflected & (speed_d >= STALL_SPEED_M_S) & (vspeed < STALL_SPEED_M_S)
    by: dict[str, float] | None = None
    lost: dict[str, float] | None = None
    if cause is not None:
        if len(cause) != t.size:
            raise ValueError(f"stall causes differ in length: {len(cause)} != {t.size}")
        unknown = set(cause) - set(STALL_CAUSES)
        if unknown:
            raise ValueError(f"unknown stall causes {sorted(unknown)}; known: {STALL_CAUSES}")
        c = np.asarray(cause, dtype=object)
        by = {k: float(np.sum(w[stalled & (c == k)])) for k in STALL_CAUSES}
        short = w * (speed_d - np.where(nz, delivered, 0.0))
        lost = {k: float(np.sum(short[ok & (c == k)])) for k in STALL_CAUSES}
    return Intent(
        intent_delivered=delivered_m / asked_m if asked_m > 1e-9 else None,
        asked_m=asked_m,
        delivered_m=delivered_m,
        stalled_s=float(np.sum(w[stalled])),
        deflected_s=float(np.sum(w[deflected])),
        stalled_by_s=by,
        lost_by_m=lost,
    )


@dataclass(frozen=True, slots=True)
class StickSegment:
    """A run of samples with one constant, non-zero stick request, and what the vehicle did."""

    start_s: float
    end_s: float
    request_xy_m_s: tuple[float, float]  # heading frame: forward, right
    asked_m: float  # |request| x duration
    flown_m: float  # horizontal path length flown
    along_m: float  # integral of the velocity along the request (north/east, at each sample)
    arc_deg: float  # angle swept about the pole (signed: + clockwise from above); NaN: no pole
    range_min_m: float
    range_max_m: float


def stick_segments(
    t_s: ArrayLike,
    stick_xy: ArrayLike,
    yaw_rad: ArrayLike,
    pos_ne: ArrayLike,
    velocity_ne: ArrayLike,
    range_m: ArrayLike,
    pole_ne: tuple[float, float] | None,
    min_duration_s: float = 2.0,
    tolerance_m_s: float = 1e-3,
) -> list[StickSegment]:
    """Every run of at least ``min_duration_s`` with a constant non-zero horizontal stick.

    A scripted pilot's segments come out one by one (e.g. paper-sim's orbit); a human pilot's
    stick rarely stays within ``tolerance_m_s`` that long. The path flown is the integral of the
    horizontal speed, the arc the integral of the angular rate about ``pole_ne`` (north/east).
    """
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    sx = np.asarray(stick_xy, dtype=np.float64).reshape(-1, 2)
    u = heading_to_ne(sx, yaw_rad)
    p = np.asarray(pos_ne, dtype=np.float64).reshape(-1, 2)
    v = np.asarray(velocity_ne, dtype=np.float64).reshape(-1, 2)
    r = np.asarray(range_m, dtype=np.float64).reshape(-1)
    if not (t.size == sx.shape[0] == p.shape[0] == v.shape[0] == r.size):
        raise ValueError("segment series differ in length")
    w = sample_durations_s(t)
    out: list[StickSegment] = []
    n, i = t.size, 0
    while i < n:
        if not np.all(np.isfinite(sx[i])) or math.hypot(*sx[i]) <= tolerance_m_s:
            i += 1
            continue
        j = i
        while j + 1 < n and np.all(np.abs(sx[j + 1] - sx[i]) <= tolerance_m_s):
            j += 1
        end = t[j + 1] if j + 1 < n else t[j] + w[j]
        if end - t[i] >= min_duration_s:
            sl = slice(i, j + 1)
            ww, vv, uu = w[sl], v[sl], u[sl]
            speed = float(math.hypot(*sx[i]))
            ok = np.all(np.isfinite(vv), axis=1)
            along = np.sum(vv * uu, axis=1) / speed
            arc = math.nan
            if pole_ne is not None:
                d = p[sl] - np.asarray(pole_ne, dtype=np.float64)
                r2 = np.sum(d * d, axis=1)
                rate = (d[:, 0] * vv[:, 1] - d[:, 1] * vv[:, 0]) / np.where(r2 > 1e-6, r2, np.inf)
                good = ok & np.all(np.isfinite(d), axis=1)
                arc = math.degrees(float(np.sum((ww * rate)[good])))
            rr = r[sl]
            fin = rr[np.isfinite(rr)]
            out.append(
                StickSegment(
                    start_s=float(t[i]),
                    end_s=float(end),
                    request_xy_m_s=(float(sx[i, 0]), float(sx[i, 1])),
                    asked_m=speed * float(end - t[i]),
                    flown_m=float(np.sum((ww * np.hypot(vv[:, 0], vv[:, 1]))[ok])),
                    along_m=float(np.sum((ww * along)[ok])),
                    arc_deg=arc,
                    range_min_m=float(np.min(fin)) if fin.size else math.nan,
                    range_max_m=float(np.max(fin)) if fin.size else math.nan,
                )
            )
        i = j + 1
    return out


def usability(
    cfg: ControlConfig,
    t_s: ArrayLike,
    state: ArrayLike,
    stick_xy: ArrayLike,
    yaw_rad: ArrayLike,
    range_m: ArrayLike,
    bearing_rad: ArrayLike,
    velocity_ne: ArrayLike,
    pos_ne: ArrayLike,
    segment_range_m: ArrayLike | None = None,
    pole_ne: tuple[float, float] | None = None,
    blind: ArrayLike | None = None,
    cause: Sequence[str] | None = None,
) -> tuple[Intent, list[StickSegment]]:
    """:func:`intent` and :func:`stick_segments` from the daemon's view and the motion.

    Per sample: the daemon's state, stick (heading frame), yaw, pole range and bearing (NaN: no
    pole), whether it was blind (no camera delivering frames; None: never), its
    :func:`stall_cause` (None: not split), and the vehicle's north/east velocity and position.
    The zone's bound uses ``cfg``; the segments' ranges are ``segment_range_m`` when given (the
    truth), else ``range_m``.
    """
    yaw = np.asarray(yaw_rad, dtype=np.float64).reshape(-1)
    stick = np.asarray(stick_xy, dtype=np.float64).reshape(-1, 2)
    vel = np.asarray(velocity_ne, dtype=np.float64).reshape(-1, 2)
    req = heading_to_ne(stick, yaw)
    pdir = pole_direction_ne(bearing_rad, yaw)
    approach = np.sum(np.nan_to_num(vel, nan=0.0) * np.nan_to_num(pdir, nan=0.0), axis=1)
    bound = approach_bounds_m_s(cfg, state, range_m, approach, blind)
    if blind is not None and cfg.no_detection.enabled:
        # blind, the bound (0) is on the whole request, pole known or not
        pdir = np.where(np.asarray(blind, dtype=bool).reshape(-1, 1), np.nan, pdir)
    it = intent(t_s, state, req, vel, pdir, bound, cfg.max_horizontal_speed_m_s, cause)
    seg_r = range_m if segment_range_m is None else segment_range_m
    segs = stick_segments(t_s, stick, yaw, pos_ne, vel, seg_r, pole_ne)
    return it, segs
