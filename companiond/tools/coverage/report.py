"""Pictures and pages of the coverage analysis: heat maps in the paper's axes (r_q horizontal, dh
vertical), an example footprint, the recommended region, a self-contained HTML page and a text file.

matplotlib is used through :class:`matplotlib.figure.Figure` directly (no pyplot state, no GUI
backend), so this works headless and in worker processes.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from companiond.tools.coverage.analysis import (
    CoverageMaps,
    Recommendation,
    format_recommendation,
    format_table,
    likely_box,
    rule_text,
)
from companiond.tools.coverage.footprint import Frustum, camera_pose, disc, footprint
from companiond.tools.coverage.rigs import Rig

_CMAP = "RdBu"  # the paper's colours: red = 0 (no coverage) to blue = 1 (full coverage)


@dataclass(frozen=True)
class EmpiricalMaps:
    """Measured detection of one rig on a (coarser) grid: arrays shaped (pitch, dh, r_q).

    ``p_correct`` = fraction of samples with a detection within ``range_tol_m`` of the true range;
    ``p_detected`` = fraction with any detection (a wrong one included).
    """

    rig_key: str
    pitches_deg: tuple[float, ...]
    r_q_m: NDArray[np.float64]
    dh_m: NDArray[np.float64]
    p_correct: NDArray[np.float64]
    p_detected: NDArray[np.float64]
    samples: int
    range_tol_m: float


def empirical_summary(emp: EmpiricalMaps, threshold: float) -> dict[str, object]:
    """The likely box of the measured probability (same rule as the geometric one: P >= threshold
    at every pitch), JSON-friendly."""
    _, r_range, dh_range, fill = likely_box(emp.p_correct, emp.r_q_m, emp.dh_m, threshold)
    return {
        "rig": emp.rig_key,
        "samples_per_cell": emp.samples,
        "measured_likely_r_q_m": list(r_range) if r_range else None,
        "measured_likely_dh_m": list(dh_range) if dh_range else None,
        "box_fill": round(fill, 4),
    }


def format_empirical(emp: EmpiricalMaps, threshold: float) -> str:
    """One printed line: where the real detector found the pole with P >= threshold."""
    _, r, d, fill = likely_box(emp.p_correct, emp.r_q_m, emp.dh_m, threshold)
    head = (
        f"  measured (detector, P(detect) >= {threshold:g} at every pitch, "
        f"{emp.samples} samples/cell): "
    )
    if r is None or d is None:
        return head + "no cell"
    return (
        head + f"{r[0]:.2f} <= r_q <= {r[1]:.2f} m, {d[0]:+.2f} <= dh <= {d[1]:+.2f} m "
        f"({100.0 * fill:.0f}% of the box's cells)"
    )


def _edges(c: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cell edges around centres (uniform or not)."""
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def _heat(ax, r, dh, data, title):
    mesh = ax.pcolormesh(_edges(r), _edges(dh), data, cmap=_CMAP, vmin=0.0, vmax=1.0)
    ax.set_xlabel("r_q (m)")
    ax.set_ylabel("dh (m)")
    ax.set_title(title, fontsize=9)
    return mesh


def _draw_box(ax, rec: Recommendation) -> None:  # type: ignore[no-untyped-def]
    if rec.r_q_range_m is None or rec.dh_range_m is None:
        return
    (r0, r1), (d0, d1) = rec.r_q_range_m, rec.dh_range_m
    ax.plot(
        [r0, r1, r1, r0, r0], [d0, d0, d1, d1, d0], color="k", lw=1.5, ls="--",
        label="likely region (worst case over attitudes)",
    )  # fmt: skip
    ax.legend(loc="upper right", fontsize=7)


def _save(fig, path: Path) -> None:  # type: ignore[no-untyped-def]
    fig.savefig(path, dpi=100)


def heatmap_png(
    maps: CoverageMaps,
    pitch_index: int,
    path: Path,
    rec: Recommendation | None = None,
    empirical: EmpiricalMaps | None = None,
) -> Path:
    """One rig at one attitude: A_s/A_c and A_s/A_p (and the measured detection probability)."""
    from matplotlib.figure import Figure

    panels = 3 if empirical is not None else 2
    fig = Figure(figsize=(4.6 * panels, 4.0), layout="constrained")
    axes = fig.subplots(1, panels)
    pitch = maps.pitches_deg[pitch_index]
    _heat(axes[0], maps.r_q_m, maps.dh_m, maps.crossarm[pitch_index], "A_s/A_c (crossarm disc)")
    mesh = _heat(
        axes[1], maps.r_q_m, maps.dh_m, maps.pole[pitch_index], "A_s/A_p (pole detection disc)"
    )
    if rec is not None:
        _draw_box(axes[1], rec)
    if empirical is not None:
        k = empirical.pitches_deg.index(pitch) if pitch in empirical.pitches_deg else None
        if k is not None:
            _heat(
                axes[2],
                empirical.r_q_m,
                empirical.dh_m,
                empirical.p_correct[k],
                f"measured P(detect), {empirical.samples} samples/cell",
            )
        else:
            axes[2].set_axis_off()
            axes[2].text(0.5, 0.5, "not measured at this pitch", ha="center")
        for ax in axes[1:]:
            ax.set_xlim(axes[0].get_xlim())
            ax.set_ylim(axes[0].get_ylim())
    fig.colorbar(mesh, ax=list(axes), shrink=0.9)
    fig.suptitle(f"{maps.rig.title}, pitch {pitch:+g} deg", fontsize=10)
    _save(fig, path)
    return path


def summary_png(maps: CoverageMaps, rec: Recommendation, path: Path) -> Path:
    """Worst case over the attitudes of A_s/A_p, the likely cells and the likely-detection box."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.6, 4.2), layout="constrained")
    ax = fig.subplots()
    mesh = _heat(
        ax,
        maps.r_q_m,
        maps.dh_m,
        maps.pole.min(axis=0),
        "worst A_s/A_p over pitch {" + ", ".join(f"{p:+g}" for p in maps.pitches_deg) + "} deg",
    )
    ii, jj = np.nonzero(rec.likely)
    ax.plot(maps.r_q_m[jj], maps.dh_m[ii], "k.", ms=3, label=f">= {rec.threshold:g} (likely)")
    _draw_box(ax, rec)
    ax.legend(loc="upper right", fontsize=8)
    fig.colorbar(mesh, ax=ax)
    _save(fig, path)
    return path


def footprint_png(
    rig: Rig, r_q_m: float, dh_m: float, pitch_deg: float, crossarm_m: float, det_m: float,
    path: Path,
) -> Path:  # fmt: skip
    """Top view of the footprints at one position (as the paper's Fig. 4): the crossarm disc, the
    detection disc and each camera's footprint on the crossarm plane."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.0, 5.0), layout="constrained")
    ax = fig.subplots()
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:purple"]
    for i, cam in enumerate(rig.cameras):
        r, pos = camera_pose(cam, r_q_m, dh_m, math.radians(pitch_deg))
        fp = footprint(Frustum.from_camera(cam), r, pos)
        polys = getattr(fp, "geoms", [fp]) if not fp.is_empty else []
        for k, poly in enumerate(polys):
            x, y = poly.exterior.xy
            # Plot east to the right and north up (a map), with the vehicle to the north.
            ax.fill(y, x, alpha=0.3, color=colours[i % 4], label=cam.name if k == 0 else None)
    for radius, style, name in ((crossarm_m, "r-", "crossarm disc r_c"), (det_m, "g-", "r_d")):
        x, y = disc((0.0, 0.0), radius).exterior.xy
        ax.plot(y, x, style, lw=1, label=name)
    ax.plot([0.0], [r_q_m], "k^", label="vehicle")
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(
        f"{rig.title}\nfootprint at r_q={r_q_m:g}, dh={dh_m:+g}, pitch {pitch_deg:+g} deg",
        fontsize=9,
    )
    ax.legend(fontsize=7, loc="lower right")
    _save(fig, path)
    return path


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{html.escape(path.name)}">'


def write_html(
    path: Path,
    sections: Sequence[tuple[Rig, Recommendation, Sequence[Path]]],
    summary_text: str,
    tables_text: str,
    threshold: float,
    pitches_deg: Sequence[float],
) -> Path:
    """One self-contained page: the bounds, the rule, every picture inline, the text tables."""
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>companiond coverage</title>",
        "<style>body{font-family:sans-serif;margin:1em 2em}img{max-width:100%}"
        "pre{font-size:11px;background:#f4f4f4;padding:.5em;overflow-x:auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #999;padding:2px 6px}</style>",
        "</head><body><h1>Sensor coverage (paper Section IV.A)</h1>",
        f"<p>{html.escape(rule_text(threshold, pitches_deg))}</p>",
        "<table><tr><th>rig</th><th>likely r_q (m)</th><th>likely dh (m)</th><th>box fill</th>"
        "<th>r_z &ge; (m)</th><th>h_z &ge; (m)</th><th>d_z &ge; (m)</th></tr>",
    ]
    for rig, rec, _ in sections:

        def fmt(v: tuple[float, float] | None) -> str:
            return "-" if v is None else f"{v[0]:.2f} .. {v[1]:.2f}"

        def num(v: float | None) -> str:
            return "-" if v is None else f"{v:.2f}"

        parts.append(
            f"<tr><td>{html.escape(rig.title)}</td><td>{fmt(rec.r_q_range_m)}</td>"
            f"<td>{fmt(rec.dh_range_m)}</td><td>{100 * rec.box_fill:.0f}%</td>"
            f"<td>{num(rec.r_z_m)}</td><td>{num(rec.h_z_m)}</td><td>{num(rec.d_z_m)}</td></tr>"
        )
    parts.append("</table>")
    parts.append(f"<pre>{html.escape(summary_text)}</pre>")
    for rig, _, images in sections:
        parts.append(f"<h2>{html.escape(rig.title)}</h2>")
        parts.extend(_img(p) for p in images)
    parts.append("<h2>Tables</h2>")
    parts.append(f"<pre>{html.escape(tables_text)}</pre></body></html>")
    path.write_text("\n".join(parts), encoding="utf-8")
    return path


def tables_text(
    all_maps: Sequence[CoverageMaps],
    recs: Sequence[Recommendation],
    empirical: Sequence[EmpiricalMaps] = (),
) -> str:
    """Every metric of every rig and attitude as text, then the bounds."""
    out: list[str] = []
    for maps, rec in zip(all_maps, recs, strict=True):
        out.append(format_recommendation(maps.rig, rec))
        for k in range(len(maps.pitches_deg)):
            out += ["", format_table(maps, "crossarm", k), "", format_table(maps, "pole", k)]
        out.append("")
    for emp in empirical:
        for k, p in enumerate(emp.pitches_deg):
            out.append(
                f"{emp.rig_key}, pitch {p:+g} deg, measured P(detect within "
                f"{emp.range_tol_m:g} m), {emp.samples} samples/cell"
            )
            out.append("  dh\\r_q " + " ".join(f"{r:4.2f}" for r in emp.r_q_m))
            for i in reversed(range(emp.dh_m.size)):
                row = " ".join(f"{v:4.2f}" for v in emp.p_correct[k, i])
                out.append(f"{emp.dh_m[i]:+8.2f} {row}")
            out.append("")
    return "\n".join(out)
