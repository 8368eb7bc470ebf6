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
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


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
    inside = r < protection_radius_m
    i, n = 0, r.size
    while i < n:
        if not inside[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and inside[j + 1]:
            j += 1
        end = t[j + 1] if j + 1 < n else t[j]
        rmin = float(np.min(r[i : j + 1]))
        out.append(Breach(float(t[i]), float(end), rmin, protection_radius_m - rmin))
        i = j + 1
    return out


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
