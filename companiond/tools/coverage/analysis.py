"""The coverage grid over (r_q, dh, pitch) and the protection-zone bounds derived from it.

The rule (docs/coverage.md, "The rule"); the paper (Section IV.A) states its conclusions but not how
it reached them, so this is our reconstruction, stated so that it can be checked:

1. A cell (r_q, dh) is *likely* when the pole-detection metric A_s/A_p is at least ``threshold``
   (default 0.9) at EVERY attitude of the envelope (pitch 0 and +-20 deg: the worst case, since the
   pilot may be pitching either way at that spot).
2. The likely-detection region is the box spanned by the likely cells: r_q in [min, max] and
   dh in [min, max] over the likely cells. Not every cell inside the box is likely (directly above
   or below the crossarm close in is blind); ``box_fill`` says what fraction is.
3. ``r_z = max(r_d, min r_q of the region)``: the protection cylinder keeps the vehicle out of the
   range it can not see the pole from, and never smaller than the detection disc itself.
4. ``h_z = dh_max - dh_min`` of the region: the wire box is as tall as the band of heights in which
   the crossarm plane is reliably seen.
5. ``d_z = r_c + r_z + r_p``: the half-width of the wire box (across the wires, from the pole
   centreline): the outermost wire, at the crossarm tip r_c, plus the protection radius r_z plus
   the pole radius r_p. The paper gives no rule for d_z; this one reproduces its 2.2 m and is not
   derived from the coverage maps. Add the vehicle's half-span for a real zone.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from companiond.tools.coverage.footprint import coverage_metrics, rig_footprint
from companiond.tools.coverage.rigs import Rig

DEFAULT_PITCHES_DEG: tuple[float, ...] = (0.0, 20.0, -20.0)
DEFAULT_THRESHOLD = 0.9


@dataclass(frozen=True, slots=True)
class Scenario:
    """The infrastructure of the analysis (paper Section IV.A defaults)."""

    crossarm_radius_m: float = 1.5  # r_c
    detection_radius_m: float = 0.5  # r_d
    pole_radius_m: float = 0.2  # r_p
    pole_height_m: float = 6.0  # h_p (the crossarm plane; used by the empirical scene)


@dataclass(frozen=True, slots=True)
class Grid:
    """Cell centres: r_q from ``r_min`` to ``r_max``, dh ``dh_min`` to ``dh_max``, inclusive."""

    r_min_m: float = 0.5
    r_max_m: float = 5.0
    r_step_m: float = 0.25
    dh_min_m: float = -4.0
    dh_max_m: float = 4.0
    dh_step_m: float = 0.25

    def __post_init__(self) -> None:
        for name in ("r_min_m", "r_max_m", "r_step_m", "dh_min_m", "dh_max_m", "dh_step_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"grid {name} is not finite")
        if self.r_step_m <= 0.0 or self.dh_step_m <= 0.0:
            raise ValueError("grid steps must be > 0")
        if self.r_min_m <= 0.0 or self.r_max_m < self.r_min_m or self.dh_max_m < self.dh_min_m:
            raise ValueError("grid needs 0 < r_min <= r_max and dh_min <= dh_max")
        if self.r_values().size * self.dh_values().size > 200_000:
            raise ValueError("grid too fine (more than 200000 cells)")

    def r_values(self) -> NDArray[np.float64]:
        """r_q of the columns."""
        n = math.floor((self.r_max_m - self.r_min_m) / self.r_step_m + 1e-9) + 1
        return np.round(self.r_min_m + self.r_step_m * np.arange(n), 9)

    def dh_values(self) -> NDArray[np.float64]:
        """dh of the rows (ascending)."""
        n = math.floor((self.dh_max_m - self.dh_min_m) / self.dh_step_m + 1e-9) + 1
        return np.round(self.dh_min_m + self.dh_step_m * np.arange(n), 9)


@dataclass(frozen=True)
class CoverageMaps:
    """Metrics of one rig: arrays shaped (pitch, dh, r_q)."""

    rig: Rig
    scenario: Scenario
    pitches_deg: tuple[float, ...]
    r_q_m: NDArray[np.float64]
    dh_m: NDArray[np.float64]
    crossarm: NDArray[np.float64]  # A_s/A_c
    pole: NDArray[np.float64]  # A_s/A_p
    range_model: str = "sphere"


def compute_maps(
    rig: Rig,
    scenario: Scenario = Scenario(),
    grid: Grid = Grid(),
    pitches_deg: Sequence[float] = DEFAULT_PITCHES_DEG,
    range_model: str = "sphere",
) -> CoverageMaps:
    """Both metrics at every grid cell and attitude (pure geometry, roughly 1 ms per cell).

    ``range_model``: "sphere" (the paper's) or "depth" (the RealSense z cut), see
    :func:`companiond.tools.coverage.footprint.footprint`.
    """
    if not pitches_deg:
        raise ValueError("need at least one pitch")
    for p in pitches_deg:
        if not (math.isfinite(p) and -89.0 <= p <= 89.0):
            raise ValueError(f"pitch {p} deg outside [-89, 89]")
    rs, dhs = grid.r_values(), grid.dh_values()
    ca = np.zeros((len(pitches_deg), dhs.size, rs.size))
    po = np.zeros_like(ca)
    for k, p in enumerate(pitches_deg):
        for i, dh in enumerate(dhs):
            for j, r in enumerate(rs):
                fp = rig_footprint(rig.cameras, float(r), float(dh), math.radians(p), range_model)
                m = coverage_metrics(fp, scenario.crossarm_radius_m, scenario.detection_radius_m)
                ca[k, i, j], po[k, i, j] = m.crossarm, m.pole
    return CoverageMaps(
        rig, scenario, tuple(float(p) for p in pitches_deg), rs, dhs, ca, po, range_model
    )


@dataclass(frozen=True)
class Recommendation:
    """Protection-zone bounds and the likely-detection region of one rig (None: no likely cell)."""

    rig_key: str
    threshold: float
    pitches_deg: tuple[float, ...]
    likely: NDArray[np.bool_] = field(repr=False)  # (dh, r_q)
    r_q_range_m: tuple[float, float] | None
    dh_range_m: tuple[float, float] | None
    box_fill: float
    r_z_m: float | None
    h_z_m: float | None
    d_z_m: float | None

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly summary."""
        return {
            "rig": self.rig_key,
            "threshold": self.threshold,
            "pitches_deg": list(self.pitches_deg),
            "likely_r_q_m": list(self.r_q_range_m) if self.r_q_range_m else None,
            "likely_dh_m": list(self.dh_range_m) if self.dh_range_m else None,
            "box_fill": round(self.box_fill, 4),
            "r_z_min_m": self.r_z_m,
            "h_z_min_m": self.h_z_m,
            "d_z_min_m": self.d_z_m,
        }


RULE_TEXT = (
    "rule: a cell is likely when A_s/A_p >= {tau:g} at every pitch in {pitches}; "
    "region = box spanned by the likely cells; r_z = max(r_d, min r_q of region); "
    "h_z = dh_max - dh_min of region; d_z (half-width across the wires) = r_c + r_z + r_p "
    "(d_z is a reconstruction that matches the paper, not derived from coverage)"
)


def rule_text(threshold: float, pitches_deg: Sequence[float]) -> str:
    """The rule, in one line, with its parameters filled in."""
    pitches = "{" + ", ".join(f"{p:+g}" for p in pitches_deg) + "} deg"
    return RULE_TEXT.format(tau=threshold, pitches=pitches)


def likely_box(
    values: NDArray[np.float64],
    r_q_m: NDArray[np.float64],
    dh_m: NDArray[np.float64],
    threshold: float,
) -> tuple[NDArray[np.bool_], tuple[float, float] | None, tuple[float, float] | None, float]:
    """``(likely mask, r_q range, dh range, box fill)`` of a (pitch, dh, r_q) array: a cell is
    likely when its value is >= threshold at every pitch; the ranges span the likely cells."""
    if not (math.isfinite(threshold) and 0.0 < threshold <= 1.0):
        raise ValueError(f"threshold {threshold} outside (0, 1]")
    # The metrics are areas of polygons: allow for round-off at "fully covered".
    likely = values.min(axis=0) >= threshold - 1e-9
    if not likely.any():
        return likely, None, None, 0.0
    ii, jj = np.nonzero(likely)
    box = likely[ii.min() : ii.max() + 1, jj.min() : jj.max() + 1]
    return (
        likely,
        (float(r_q_m[jj].min()), float(r_q_m[jj].max())),
        (float(dh_m[ii].min()), float(dh_m[ii].max())),
        float(box.mean()),
    )


def recommend(maps: CoverageMaps, threshold: float = DEFAULT_THRESHOLD) -> Recommendation:
    """Apply the rule of this module's docstring to one rig's maps."""
    likely, r_range, dh_range, fill = likely_box(maps.pole, maps.r_q_m, maps.dh_m, threshold)
    sc = maps.scenario
    if r_range is None or dh_range is None:
        return Recommendation(
            maps.rig.key, threshold, maps.pitches_deg, likely, None, None, 0.0, None, None, None
        )
    (r_lo, _), (d_lo, d_hi) = r_range, dh_range
    r_z = max(sc.detection_radius_m, r_lo)
    return Recommendation(
        rig_key=maps.rig.key,
        threshold=threshold,
        pitches_deg=maps.pitches_deg,
        likely=likely,
        r_q_range_m=r_range,
        dh_range_m=dh_range,
        box_fill=fill,
        r_z_m=round(r_z, 6),
        h_z_m=round(d_hi - d_lo, 6),
        d_z_m=round(sc.crossarm_radius_m + r_z + sc.pole_radius_m, 6),
    )


def format_recommendation(rig: Rig, rec: Recommendation) -> str:
    """The bounds as printed by ``companiond coverage``."""
    lines = [f"{rig.title}:"]
    if rec.r_q_range_m is None or rec.dh_range_m is None:
        lines.append(
            f"  no cell reaches A_s/A_p >= {rec.threshold:g} at every attitude: no bounds derived"
        )
        return "\n".join(lines)
    lines += [
        f"  likely detection: {rec.r_q_range_m[0]:.2f} <= r_q <= {rec.r_q_range_m[1]:.2f} m, "
        f"{rec.dh_range_m[0]:+.2f} <= dh <= {rec.dh_range_m[1]:+.2f} m "
        f"({100.0 * rec.box_fill:.0f}% of the box's cells are likely)",
        f"  protection zone: r_z >= {rec.r_z_m:.2f} m, h_z >= {rec.h_z_m:.2f} m, "
        f"d_z >= {rec.d_z_m:.2f} m",
    ]
    return "\n".join(lines)


def format_table(maps: CoverageMaps, metric: str, pitch_index: int) -> str:
    """One metric at one attitude as a text table: dh rows (top = highest), r_q columns."""
    data = {"crossarm": maps.crossarm, "pole": maps.pole}[metric][pitch_index]
    label = {"crossarm": "A_s/A_c", "pole": "A_s/A_p"}[metric]
    head = (
        f"{maps.rig.title}, pitch {maps.pitches_deg[pitch_index]:+g} deg, {label} "
        "(rows dh m, columns r_q m)"
    )
    cols = "  dh\\r_q " + " ".join(f"{r:4.2f}" for r in maps.r_q_m)
    rows = [
        f"{dh:+8.2f} " + " ".join(f"{v:4.2f}" for v in data[i])
        for i, dh in reversed(list(enumerate(maps.dh_m)))
    ]
    return "\n".join([head, cols, *rows])
