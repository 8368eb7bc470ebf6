"""The paper's four review panels (its Figs. 8-9) and a side view, as matplotlib figures (Agg
backend, PNG).

1. state over time, with failsafes and breaches; 2. horizontal control, requested (the pilot's
stick, u~) vs applied (the command sent, u), heading-frame x and y; 3. the flight path seen from
above with the pole and the protection circle; 4. range to the pole over time, no-detection marked;
5. (not in the paper) the side view: height against range to the pole, with r_z, the T-zone as
the ticks enforced it and, from a SITL scene, the true crossarm, wires and wire box.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

from companiond.core import flight_metrics as fm
from companiond.core.geometry import ned_to_heading_xy
from companiond.tools.review.reader import FlightLog

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from companiond.config.control import ControlConfig
    from companiond.sim.scene import Scene

STATE_NAMES = {
    0: "Manual",
    1: "S1 no pole",
    2: "S2 pole seen",
    3: "S3 threat",
    4: "S4 inside $r_z$",
}
STATE_COLORS = {0: "#9e9e9e", 1: "#4c78a8", 2: "#54a24b", 3: "#f58518", 4: "#e45756"}
BREACH_COLOR = "#d62728"
DPI = 120
ENFORCED_COLOR = "#e0a526"  # the T-zone as the ticks enforced it
WIRE_BOX_COLOR = "#b8860b"  # the scene's wire box, as in the path from above
POLE_COLOR = "#5b3a1e"
TZONE_CASES = {
    "crossarm": "wire box, crossarm seen",
    "operator": "wire box, operator's azimuth",
    "swept": "disc, orientation unknown",
    "swept slab": "slab without end, orientation unknown",  # swept with no d_z (null width)
    "wires": "wire box on the wires seen, no pole yet",
}


def _figure(w: float, h: float, rows: int = 1, sharex: bool = True) -> tuple[Figure, Any]:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=DPI, layout="constrained")
    axes = fig.subplots(rows, 1, sharex=sharex, squeeze=False)[:, 0]
    return fig, axes


def _runs(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) of each run of True samples; a sample holds until the next one."""
    if t.size == 0:
        return []
    d = fm.sample_durations_s(t)
    out: list[tuple[float, float]] = []
    i = 0
    while i < t.size:
        if not mask[i]:
            i += 1
            continue
        j = i
        while j + 1 < t.size and mask[j + 1]:
            j += 1
        out.append((float(t[i]), float(t[j] + d[j])))
        i = j + 1
    return out


def _shade(
    ax: Axes, spans: Iterable[tuple[float, float]], color: str, alpha: float, label: str | None
) -> None:
    for k, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color=color, alpha=alpha, lw=0, label=label if k == 0 else None)


def _state_spans(flight: FlightLog, states: Iterable[int]) -> list[tuple[float, float]]:
    tk = flight.ticks
    return _runs(tk.t_s, np.isin(tk.state, list(states)))


def _primary_range(flight: FlightLog) -> tuple[np.ndarray, np.ndarray, str]:
    sim = flight.sim
    if sim is not None and bool(np.any(np.isfinite(sim.range_true_m))):
        return sim.t_s, sim.range_true_m, "true range (SITL)"
    return flight.ticks.t_s, flight.ticks.range_m, "range used by the law"


def _breach_spans(flight: FlightLog, r_z: float | None) -> list[tuple[float, float]]:
    if r_z is None:
        return []
    t, r, _ = _primary_range(flight)
    return [(b.start_s, b.end_s) for b in fm.breaches(t, r, r_z)]


def _legend_right(ax: Axes) -> None:
    """A legend outside the plot on the right, so it never hides a curve."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)


def _finish_time_axis(ax: Axes, flight: FlightLog) -> None:
    ax.set_xlim(flight.t_first_s, max(flight.t_last_s, flight.t_first_s + 1e-3))
    ax.set_xlabel("time t [s]")
    ax.grid(True, alpha=0.3)


def _tick_gaps(flight: FlightLog) -> list[tuple[float, float]]:
    """Holes in the ticks longer than the time-in-state hold (clock jumps, logging stopped)."""
    t = flight.ticks.t_s
    if t.size < 3:
        return []
    d = np.diff(t)
    med = float(np.median(d))
    if med <= 0.0:
        return []
    idx = np.flatnonzero(d > fm.MAX_HOLD_PERIODS * med)
    return [(float(t[i]), float(t[i + 1])) for i in idx]


def plot_state(flight: FlightLog, r_z: float | None) -> Figure:
    """Panel 1: the inspect state machine over time (a lane per state), failsafes above it."""
    fig, (ax,) = _figure(11.0, 3.4)
    tk = flight.ticks
    lanes: list[str] = []
    for s in range(5):
        runs = _runs(tk.t_s, tk.state == s)
        ax.broken_barh([(a, b - a) for a, b in runs], (s - 0.38, 0.76), color=STATE_COLORS[s])
        lanes.append(STATE_NAMES[s])
    if len(tk):
        ax.step(tk.t_s, tk.state, where="post", color="black", lw=0.8, alpha=0.6)
    kinds = sorted({str(r.get("kind", "unknown")) for r in flight.failsafes})
    # a failsafe of a few ms (start-up, before the first messages) must still be visible
    min_w = 0.003 * max(flight.t_last_s - flight.t_first_s, 1e-3)
    for k, kind in enumerate(kinds):
        row = 5 + k
        spans: list[tuple[float, float]] = []
        since: float | None = None
        for rec in flight.failsafes:
            if str(rec.get("kind", "unknown")) != kind:
                continue
            if rec.get("active") is True and since is None:
                since = float(rec["t"])
            elif rec.get("active") is not True and since is not None:
                spans.append((since, max(float(rec["t"]) - since, min_w)))
                since = None
        if since is not None:
            spans.append((since, max(flight.t_last_s - since, min_w)))
        ax.broken_barh(spans, (row - 0.38, 0.76), color="#7f3b08", hatch="//", alpha=0.8)
        lanes.append(f"failsafe {kind}")
    _shade(ax, _breach_spans(flight, r_z), BREACH_COLOR, 0.12, "breach of $r_z$")
    for k, (a, b) in enumerate(_tick_gaps(flight)):
        ax.axvspan(a, b, facecolor="#f7f7f7", edgecolor="#d0d0d0", hatch="//", lw=0, zorder=3,
                   label="no ticks logged" if k == 0 else None)  # fmt: skip
    ax.set_yticks(range(len(lanes)), lanes)
    ax.set_ylim(-0.6, len(lanes) - 0.4)
    ax.set_title("System state")
    _finish_time_axis(ax, flight)
    ax.grid(True, axis="y", alpha=0.0)
    _legend_right(ax)
    return fig


def _measured_heading_vel(
    flight: FlightLog,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str] | None:
    """The vehicle's own velocity in the heading frame: from the tlog (LOCAL_POSITION_NED rotated
    by the ATTITUDE yaw, else the ticks' yaw), else from the SITL truth."""
    tl, sim = flight.tlog, flight.sim
    if tl is not None and tl.pos_t_s.size:
        t, vel, label = tl.pos_t_s, tl.vel_ned_m_s, "vehicle (tlog)"
        ok = np.isfinite(flight.ticks.yaw_rad) if len(flight.ticks) else np.zeros(0, bool)
        if tl.att_t_s.size:
            yaw_t, yaw = tl.att_t_s, np.unwrap(tl.yaw_rad)
        elif bool(np.any(ok)):
            yaw_t, yaw = flight.ticks.t_s[ok], np.unwrap(flight.ticks.yaw_rad[ok])
        else:
            return None
        y = np.interp(t, yaw_t, yaw)
    elif sim is not None and sim.t_s.size:
        ok = np.isfinite(sim.yaw_rad) & np.all(np.isfinite(sim.vel_ned_m_s[:, :2]), axis=1)
        if not bool(np.any(ok)):
            return None
        t, vel, y, label = sim.t_s[ok], sim.vel_ned_m_s[ok], sim.yaw_rad[ok], "vehicle (SITL truth)"
    else:
        return None
    vx = np.empty_like(y)
    vy = np.empty_like(y)
    for i in range(y.size):
        vx[i], vy[i] = ned_to_heading_xy(float(vel[i, 0]), float(vel[i, 1]), float(y[i]))
    return t, vx, vy, label


# What held the command (core.flight_metrics.STALL_CAUSES; "none" is not drawn), a lane each.
CAUSE_LANES = {
    cause: (fm.CAUSE_LABELS[cause], color)
    for cause, color in (
        ("pole", "#4c78a8"),
        ("state1", "#9d755d"),
        ("column", "#72b7b2"),
        ("tzone", ENFORCED_COLOR),
        ("unseen_space", "#b279a2"),
    )
}


def plot_control(flight: FlightLog) -> Figure:
    """Panel 2: requested vs applied horizontal velocity, heading-frame x and y, and a lane per
    bound that changed the command (the ticks' ``constraints``, ``threat`` and ``scale``)."""
    from matplotlib.gridspec import GridSpec

    fig, _ = _figure(11.0, 5.8, rows=1)
    fig.clear()
    grid = GridSpec(3, 1, figure=fig, height_ratios=(3, 3, 1.6))
    axes = [fig.add_subplot(grid[0])]
    axes.append(fig.add_subplot(grid[1], sharex=axes[0]))
    lanes = fig.add_subplot(grid[2], sharex=axes[0])
    tk = flight.ticks
    meas = _measured_heading_vel(flight)
    s3 = _state_spans(flight, [3])
    s4 = _state_spans(flight, [4])
    for k, (ax, name) in enumerate(zip(axes, ("x (forward)", "y (right)"), strict=True)):
        _shade(ax, s3, STATE_COLORS[3], 0.12, "S3 threat")
        _shade(ax, s4, STATE_COLORS[4], 0.15, "S4 inside $r_z$")
        if meas is not None:
            ax.plot(meas[0], meas[1 + k], color="#54a24b", lw=0.9, alpha=0.8, label=meas[3])
        if len(tk):
            ax.step(
                tk.t_s,
                tk.stick[:, k],
                where="post",
                color="black",
                lw=1.1,
                ls="--",
                label="requested $\\tilde{u}$ (stick)",
            )
            ax.step(
                tk.t_s,
                tk.cmd[:, k],
                where="post",
                color="#1f77b4",
                lw=1.6,
                label="applied $u$ (sent)",
            )
        ax.axhline(0.0, color="grey", lw=0.6)
        ax.set_ylabel(f"$v_{'xy'[k]}$ {name}\n[m/s]")
        _finish_time_axis(ax, flight)
    axes[0].set_xlabel("")
    axes[1].set_xlabel("")
    axes[0].set_title("Horizontal control, heading frame: requested vs applied")
    _legend_right(axes[0])
    # In Inspect (states 1-3), which bound changed the command: a lane per cause.
    active = np.isin(tk.state, [1, 2, 3])
    for row, (cause, (_label, color)) in enumerate(CAUSE_LANES.items()):
        spans = _runs(tk.t_s, active & (tk.stall_cause == cause))
        lanes.broken_barh([(a, b - a) for a, b in spans], (row - 0.4, 0.8), color=color, lw=0)
    lanes.set_yticks(range(len(CAUSE_LANES)), [v[0] for v in CAUSE_LANES.values()], fontsize=7)
    lanes.set_ylim(-0.6, len(CAUSE_LANES) - 0.4)
    lanes.set_ylabel("held by", fontsize=8)
    _finish_time_axis(lanes, flight)
    return fig


def _state_along(flight: FlightLog, t: np.ndarray) -> np.ndarray:
    """The inspect state at each time (the nearest tick's, rounded), 1 without ticks."""
    tk = flight.ticks
    if not len(tk):
        return np.ones_like(t)
    return np.interp(t, tk.t_s, tk.state, left=tk.state[0], right=tk.state[-1]).round()


def _path(flight: FlightLog) -> tuple[np.ndarray, np.ndarray, np.ndarray, str] | None:
    """(t, north, east, source) of the flight path: ticks, else tlog, else SITL truth."""
    tk = flight.ticks
    if len(tk):
        ok = np.all(np.isfinite(tk.pos_ned_m[:, :2]), axis=1)
        if bool(np.any(ok)):
            return tk.t_s[ok], tk.pos_ned_m[ok, 0], tk.pos_ned_m[ok, 1], "log pos_ned"
    tl = flight.tlog
    if tl is not None and tl.pos_t_s.size:
        return tl.pos_t_s, tl.pos_ned_m[:, 0], tl.pos_ned_m[:, 1], "tlog LOCAL_POSITION_NED"
    sim = flight.sim
    if sim is not None and sim.t_s.size:
        return sim.t_s, sim.pos_ned_m[:, 0], sim.pos_ned_m[:, 1], "SITL truth"
    return None


def _xy(v: Any) -> tuple[float, float] | None:
    """(north, east) of a logged NED vector, or None (absent or not plausible)."""
    if isinstance(v, list) and len(v) >= 2:
        n, e = v[0], v[1]
        if all(isinstance(x, int | float) and abs(x) <= 1e6 for x in (n, e)):
            return float(n), float(e)
    return None


def _size(x: Any) -> float | None:
    """A logged size (radius, length) when plausible, (0, 1000] m; else None."""
    ok = isinstance(x, int | float) and not isinstance(x, bool) and 0.0 < x <= 1000.0
    return float(x) if ok else None


def _angle_deg(x: Any) -> float | None:
    """A logged angle in degrees when it is a plausible number, else None."""
    ok = isinstance(x, int | float) and not isinstance(x, bool) and abs(x) <= 1e4
    return float(x) if ok else None


def _draw_scene(ax: Axes, scene: Any, pole: dict[str, Any] | None) -> list[Any]:
    """The logged scene seen from above: crossarm, extra poles, walls, trees (SITL scenes).

    Reads the ``Scene`` dataclass as logged (``sim_start.scene``); unknown or implausible shapes
    are skipped. Returns legend handles.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    if not isinstance(scene, dict):
        return []
    grey = "#6b6b6b"
    handles: list[Any] = []
    ca = scene.get("crossarm")
    if isinstance(ca, dict) and pole is not None:
        half, yaw = _size(ca.get("half_length_m")), _angle_deg(ca.get("yaw_deg", 0.0))
        if half is not None and yaw is not None:
            # crossarm yaw is from north toward east (NED), centred on the pole top
            dn, de = half * math.cos(math.radians(yaw)), half * math.sin(math.radians(yaw))
            pn, pe = pole["north_m"], pole["east_m"]
            ax.plot(
                [pe - de, pe + de],
                [pn - dn, pn + dn],
                color="#5b3a1e",
                lw=3.0,
                solid_capstyle="butt",
                alpha=0.7,
                zorder=4,
            )
            handles.append(
                Line2D([], [], color="#5b3a1e", lw=3.0, alpha=0.7,
                       label=f"crossarm ($r_c$ = {half:.2f} m)")
            )  # fmt: skip
    n_other = 0
    for ep in scene.get("extra_poles") or []:
        if isinstance(ep, dict) and (b := _xy(ep.get("base_ned_m"))) is not None:
            r = _size(ep.get("radius_m")) or 0.2
            ax.add_patch(Circle((b[1], b[0]), r, color=grey, zorder=4))
            ax.update_datalim([(b[1] - 1.0, b[0] - 1.0), (b[1] + 1.0, b[0] + 1.0)])
            n_other += 1
    for wall in scene.get("walls") or []:
        if not isinstance(wall, dict) or (c := _xy(wall.get("centre_ned_m"))) is None:
            continue
        yaw, width = _angle_deg(wall.get("yaw_deg", 0.0)), _size(wall.get("width_m"))
        if yaw is not None and width is not None:
            # the wall faces yaw_deg: it extends along yaw + 90 deg
            y = math.radians(yaw)
            dn, de = -0.5 * width * math.sin(y), 0.5 * width * math.cos(y)
            ax.plot([c[1] - de, c[1] + de], [c[0] - dn, c[0] + dn], color=grey, lw=4.0, zorder=4)
            n_other += 1
    n_blobs = 0
    for blob in scene.get("blobs") or []:
        if isinstance(blob, dict) and (c := _xy(blob.get("centre_ned_m"))) is not None:
            r = _size(blob.get("radius_m")) or 1.0
            ax.add_patch(Circle((c[1], c[0]), r, color="#7fbf7f", alpha=0.5, zorder=2))
            ax.update_datalim([(c[1] - r, c[0] - r), (c[1] + r, c[0] + r)])
            n_blobs += 1
    if n_other:
        handles.append(Line2D([], [], color=grey, lw=4.0, label="other poles, walls (scene)"))
    if n_blobs:
        handles.append(
            Line2D([], [], marker="o", color="#7fbf7f", ms=9, ls="", label="trees (scene)")
        )
    return handles


def _scene_record(flight: FlightLog) -> dict[str, Any] | None:
    """The logged SITL scene: the truth's ``sim_start.scene``, else ``run_start.scene``."""
    for rec in (flight.sim.start if flight.sim else None, flight.run_start):
        if rec and isinstance(rec.get("scene"), dict):
            scene: dict[str, Any] = rec["scene"]
            return scene
    return None


def _draw_wire_box(
    ax: Axes, scene: Any, pole: dict[str, Any] | None, run_start: dict[str, Any] | None
) -> list[Any]:
    """The T-zone's wire box seen from above (SITL scenes with a crossarm, the T-zone on in the
    logged control section): the band within d_z of the pole across the wires, along the wires
    without end (docs/control.md, "T-zone"). Returns legend handles."""
    from matplotlib.lines import Line2D

    ctl = (run_start or {}).get("control")
    if pole is None or not isinstance(ctl, dict) or ctl.get("law") != "barrier":
        return []
    tz = ctl.get("tzone")
    ca = scene.get("crossarm") if isinstance(scene, dict) else None
    if not isinstance(tz, dict) or not tz.get("enabled") or not isinstance(ca, dict):
        return []
    d_z, yaw = _size(tz.get("box_half_width_m")), _angle_deg(ca.get("yaw_deg", 0.0))
    half = _size(ca.get("half_length_m")) or 0.0
    if d_z is None or yaw is None:
        return []
    d_z = max(d_z, half)
    a = math.radians(yaw)  # the crossarm's axis (NED, from north toward east): across the wires
    an, ae = math.cos(a), math.sin(a)
    wn, we = -ae, an  # along the wires
    pn, pe = pole["north_m"], pole["east_m"]
    for side in (-1.0, 1.0):
        cn, ce = pn + side * d_z * an, pe + side * d_z * ae
        # endless along the wires: axline does not widen the axes' limits
        ax.axline((ce, cn), (ce + we, cn + wn), color=WIRE_BOX_COLOR, lw=1.2, ls="-.", zorder=2)
    return [
        Line2D([], [], color=WIRE_BOX_COLOR, ls="-.", label=f"T-zone wire box ($d_z$ = {d_z:g} m)")
    ]


def plot_path(
    flight: FlightLog,
    r_z: float | None,
    pole: dict[str, Any] | None,
    vehicle_radius_m: float | None,
) -> Figure:
    """Panel 3: the path seen from above (east right, north up), coloured by state."""
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    fig, (ax,) = _figure(9.0, 6.4, sharex=False)
    path = _path(flight)
    handles: list[Any] = []
    if path is not None:
        t, n, e, src = path
        st = _state_along(flight, t)
        pts = np.column_stack([e, n])
        if pts.shape[0] >= 2:
            segs = np.stack([pts[:-1], pts[1:]], axis=1)
            colors = [STATE_COLORS.get(int(s), "black") for s in st[:-1]]
            ax.add_collection(LineCollection(list(segs), colors=colors, linewidths=2.2, zorder=3))
        ax.plot(e[0], n[0], "o", color="black", ms=7, mfc="white", zorder=5)
        ax.plot(e[-1], n[-1], "s", color="black", ms=7, zorder=5)
        handles += [
            Line2D([], [], marker="o", color="black", mfc="white", ls="", label="start"),
            Line2D([], [], marker="s", color="black", ls="", label="end"),
        ]
        present = sorted({int(s) for s in st})
        handles += [
            Line2D([], [], color=STATE_COLORS[s], lw=2.5, label=STATE_NAMES[s])
            for s in present
            if s in STATE_COLORS
        ]
        sim = flight.sim
        if sim is not None and sim.t_s.size and src != "SITL truth":
            ok = np.all(np.isfinite(sim.pos_ned_m[:, :2]), axis=1)
            handles.append(_true_path(ax, sim.pos_ned_m[ok, 1], sim.pos_ned_m[ok, 0], zorder=1))
        ax.update_datalim(pts)
        tc = _contact_times(flight)
        if tc.size:
            cn, ce = np.interp(tc, t, n), np.interp(tc, t, e)
            (h,) = ax.plot(ce, cn, "X", color="black", ms=10, zorder=7, label="contact (SITL)")
            handles.append(h)
    scene = _scene_record(flight)
    handles += _draw_scene(ax, scene, pole)
    handles += _draw_wire_box(ax, scene, pole, flight.run_start)
    if pole is not None:
        pe, pn = pole["east_m"], pole["north_m"]
        rp = pole.get("radius_m")
        if rp:
            ax.add_patch(Circle((pe, pn), rp, color="#5b3a1e", zorder=4))
        ax.plot(pe, pn, "+", color="#5b3a1e", ms=10, mew=2, zorder=5)
        handles.append(
            Line2D([], [], marker="o", color="#5b3a1e", ls="", label=f"pole ({pole['source']})")
        )
        if r_z is not None:
            ax.add_patch(
                Circle((pe, pn), r_z, fill=False, ec=BREACH_COLOR, lw=1.6, ls="--", zorder=3)
            )
            ax.add_patch(Circle((pe, pn), r_z, color=BREACH_COLOR, alpha=0.07, lw=0, zorder=2))
            handles.append(
                Line2D(
                    [],
                    [],
                    color=BREACH_COLOR,
                    ls="--",
                    label=f"protection circle $r_z$ = {r_z:g} m",
                )
            )
            ax.update_datalim([(pe - r_z, pn - r_z), (pe + r_z, pn + r_z)])
        if rp and vehicle_radius_m:
            ax.add_patch(
                Circle((pe, pn), rp + vehicle_radius_m, fill=False, ec="#5b3a1e", lw=0.8, ls=":")
            )
            handles.append(
                Line2D([], [], color="#5b3a1e", ls=":", label="contact (pole + vehicle radius)")
            )
        if pole["source"] != "detections":
            est = _detection_estimate(flight)
            if est is not None:
                (h,) = ax.plot(
                    est[1],
                    est[0],
                    "x",
                    color="#1f77b4",
                    ms=8,
                    mew=2,
                    zorder=6,
                    label="pole from detections",
                )
                handles.append(h)
    if path is None and pole is None:
        ax.text(
            0.5,
            0.5,
            "no positions in the log, tlog or SITL truth",
            transform=ax.transAxes,
            ha="center",
            va="center",
            color="grey",
        )
        ax.set_xticks([])
        ax.set_yticks([])
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.08)
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(
        "Flight path seen from above"
        + (f" (positions: {path[3]})" if path else ": no positions logged")
    )
    ax.grid(True, alpha=0.3)
    if handles:
        ax.legend(
            handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False
        )
    return fig


def _path_3d(
    flight: FlightLog,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, str] | None:
    """(t, north, east, down, source) of the path with heights: the ticks' ``pos_ned``, else the
    tlog, else the SITL truth; samples with a NaN coordinate are left out."""
    tk, tl, sim = flight.ticks, flight.tlog, flight.sim
    sources: list[tuple[np.ndarray, np.ndarray, str]] = [(tk.t_s, tk.pos_ned_m, "log pos_ned")]
    if tl is not None:
        sources.append((tl.pos_t_s, tl.pos_ned_m, "tlog LOCAL_POSITION_NED"))
    if sim is not None:
        sources.append((sim.t_s, sim.pos_ned_m, "SITL truth"))
    for t, p, src in sources:
        ok = np.isfinite(t) & np.all(np.isfinite(p), axis=1) if t.size else np.zeros(0, bool)
        if bool(np.any(ok)):
            return t[ok], p[ok, 0], p[ok, 1], p[ok, 2], src
    return None


def _plausible(x: Any, depth: int = 0) -> bool:
    """Every number in a logged record within +-10 km (anything else is corruption), nested at
    most a few levels."""
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return True
    if isinstance(x, int | float):
        return math.isfinite(x) and abs(x) <= 1e4
    if depth > 4:
        return False
    items = x.values() if isinstance(x, dict) else x if isinstance(x, list) else None
    return items is not None and all(_plausible(v, depth + 1) for v in items)


def _true_path(ax: Axes, x: Any, y: Any, zorder: int) -> Any:
    """The simulator's true path, dotted, under the logged one (both path views)."""
    (h,) = ax.plot(
        x, y, color="black", lw=0.6, ls=":", alpha=0.6, zorder=zorder, label="true path (SITL)"
    )
    return h


def _scene_obj(scene: dict[str, Any] | None) -> Scene | None:
    """The logged scene as a :class:`~companiond.sim.scene.Scene` (None: absent, implausible or
    unreadable)."""
    from companiond.sim.metrics import scene_of_record

    return scene_of_record(scene) if scene and _plausible(scene) else None


def _logged_control(flight: FlightLog) -> ControlConfig | None:
    """The control section the flight ran with (``run_start.control``), None when absent or not
    valid now."""
    from companiond.config.control import ControlConfig

    section = (flight.run_start or {}).get("control")
    if not isinstance(section, dict):
        return None
    try:
        return ControlConfig.model_validate(section, strict=False)
    except ValueError:
        return None


def _centreline_ne(
    down: np.ndarray, pole: dict[str, Any], scn: Scene | None
) -> tuple[np.ndarray, np.ndarray]:
    """Where the pole's centreline is (north, east) at each height: the scene's pole, tilted as
    it is, when it is the pole reviewed; else the vertical through the pole's position."""
    pn = np.full_like(down, pole["north_m"])
    pe = np.full_like(down, pole["east_m"])
    if scn is not None and scn.pole is not None and pole["source"] != "detections":
        ax = scn.pole.axis_ned()
        if ax[2] < -0.1:  # a pole within ~84 deg of upright; else the vertical through its base
            b = scn.pole.base_ned_m
            s = (down - b[2]) / ax[2]
            pn, pe = b[0] + s * ax[0], b[1] + s * ax[1]
    return pn, pe


def _ranges(
    n: np.ndarray, e: np.ndarray, d: np.ndarray, pole: dict[str, Any], scn: Scene | None
) -> np.ndarray:
    """Horizontal range of each point to the pole's centreline at the point's height."""
    pn, pe = _centreline_ne(d, pole, scn)
    return np.asarray(np.hypot(n - pn, e - pe))


def tzone_placements(flight: FlightLog) -> list[dict[str, Any]]:
    """The T-zone as the ticks enforced it: per case, in the order the cases were first placed,
    the newest placement with a usable height (``down_m``, ``half_height_m``, ``half_width_m``)
    and when that case was first (``t_first_s``) and last (``t_last_s``) in force."""
    tk = flight.ticks
    ok = (tk.tzone_case != "") & np.isfinite(tk.tzone_down_m) & np.isfinite(tk.tzone_half_height_m)
    out: dict[str, dict[str, Any]] = {}
    for i in np.flatnonzero(ok):
        case = str(tk.tzone_case[i])
        p = out.setdefault(case, {"case": case, "t_first_s": float(tk.t_s[i])})
        p.update(
            t_last_s=float(tk.t_s[i]),
            down_m=float(tk.tzone_down_m[i]),
            half_height_m=float(tk.tzone_half_height_m[i]),
            half_width_m=finite_or_none(float(tk.tzone_half_width_m[i])),
        )
    return list(out.values())


def _no_tzone_reason(flight: FlightLog) -> str:
    """Why a log has no enforced T-zone to draw."""
    ctl = (flight.run_start or {}).get("control")
    if not isinstance(ctl, dict):
        return "no T-zone in the log"
    if ctl.get("law") == "paper":
        return "paper law: no T-zone enforced"
    tz = ctl.get("tzone")
    if isinstance(tz, dict) and tz.get("enabled") is False:
        return "T-zone off (control.tzone.enabled false)"
    return "T-zone never placed in this log"


def _draw_band(
    ax: Axes,
    gid: str,
    y0: float,
    y1: float,
    half_width_m: float | None,
    endless: bool,
    x_max: float,
    filled: bool,
    color: str,
    label: str,
) -> list[Any]:
    """A horizontal band from height ``y0`` to ``y1``: solid out to the half-width (inside at
    every azimuth), fainter beyond it when ``endless`` (a box along the wires: inside only
    toward them). Returns legend handles."""
    from matplotlib.patches import Patch, Rectangle

    near = x_max if half_width_m is None else min(half_width_m, x_max)
    style: dict[str, Any] = (
        {"fc": color, "ec": color, "alpha": 0.35, "lw": 0.8}
        if filled
        else {"fill": False, "ec": color, "lw": 1.4, "ls": "-."}
    )
    ax.add_patch(Rectangle((0.0, y0), near, y1 - y0, zorder=1, gid=gid, **style))
    handles: list[Any] = [Patch(label=label, **style)]
    if endless and near < x_max:
        far: dict[str, Any] = (
            {**style, "alpha": 0.12, "hatch": "//"} if filled else {**style, "ls": ":", "lw": 1.0}
        )
        ax.add_patch(
            Rectangle((near, y0), x_max - near, y1 - y0, zorder=1, gid=f"{gid}-far", **far)
        )
        handles.append(Patch(label="  beyond $d_z$: inside only along the wires", **far))
    return handles


def _draw_true_t(
    ax: Axes, scn: Scene, pole: dict[str, Any], x_max: float
) -> tuple[list[Any], list[float]]:
    """The scene's pole, crossarm (its height and reach r_c) and wires (their height, from the
    range where they pass the pole) in range-height coordinates. Returns legend handles and the
    heights drawn (for the limits)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    from companiond.sim.render import BOX, CYLINDER, scene_solids

    handles: list[Any] = []
    heights: list[float] = []
    if scn.pole is not None and pole["source"] != "detections":
        base_up = -scn.pole.base_ned_m[2]
        top_up = -scn.pole.top_ned_m()[2]
        ax.add_patch(
            Rectangle(
                (0.0, base_up),
                scn.pole.radius_m,
                top_up - base_up,
                color=POLE_COLOR,
                alpha=0.85,
                lw=0,
                zorder=4,
                gid="pole",
            )
        )
        heights += [base_up, top_up]
        handles.append(
            Patch(color=POLE_COLOR, alpha=0.85, label=f"pole (scene, top {top_up:.2f} m)")
        )
    wires: list[tuple[float, float]] = []  # (height, range where it passes the pole)
    for solid in scene_solids(scn):
        p = solid.params
        if solid.kind == BOX and solid.label == "crossarm":
            up, r_c, half_t = -p[2], p[12], p[14]
            ax.add_patch(
                Rectangle(
                    (0.0, up - half_t),
                    r_c,
                    2.0 * half_t,
                    fc=POLE_COLOR,
                    ec=POLE_COLOR,
                    lw=2.5,
                    zorder=5,
                    gid="crossarm",
                )
            )
            heights.append(up)
            handles.append(
                Line2D(
                    [],
                    [],
                    color=POLE_COLOR,
                    lw=4.0,
                    label=f"crossarm (scene): {up:.2f} m, $r_c$ = {r_c:.2f} m",
                )
            )
        elif solid.kind == CYLINDER and solid.label == "wire":
            down = np.array([p[2]])
            cn, ce = _centreline_ne(down, pole, scn)
            # the wire's horizontal line passes the centreline at its perpendicular distance
            dn, de = float(cn[0]) - p[0], float(ce[0]) - p[1]
            wires.append((-p[2], abs(dn * p[4] - de * p[3])))
    for k, (up, r0) in enumerate(wires):
        ax.plot([r0, x_max], [up, up], color="black", lw=1.3, zorder=5, gid="wire")
        heights.append(up)
        if k == 0:
            ups = sorted({round(w[0], 2) for w in wires})
            handles.append(
                Line2D(
                    [],
                    [],
                    color="black",
                    lw=1.3,
                    label=f"wires (scene): {', '.join(f'{u:.2f}' for u in ups)} m, "
                    f"from range {min(w[1] for w in wires):.2f} m",
                )
            )
    if scn.ground:
        ax.axhline(0.0, color="#8c6d46", lw=2.0, zorder=2)
        heights.append(0.0)
        handles.append(Line2D([], [], color="#8c6d46", lw=2.0, label="ground (scene)"))
    return handles, heights


def _tzone_note(sim_end: dict[str, Any] | None) -> str:
    """The SITL summary's T-zone breach figures (``sim_end.tzone``) as a legend line, or ""."""
    tz = (sim_end or {}).get("tzone")
    if not isinstance(tz, dict) or not isinstance(tz.get("breaches"), int):
        return ""
    note = f"\n  {tz['breaches']} breach(es) under Inspect"
    if tz["breaches"] and isinstance(tz.get("deepest_m"), int | float):
        note += f", deepest {tz['deepest_m']:.2f} m"
    start = tz.get("start_inside_m")
    if isinstance(start, int | float) and start > 0.0:
        note += f";\n  started or flown in by hand {start:.2f} m deep"
    return note


def plot_side(
    flight: FlightLog,
    r_z: float | None,
    pole: dict[str, Any] | None,
    contact_range_m: float | None,
) -> Figure | None:
    """The side view: height above home against horizontal range to the pole, coloured by state,
    with r_z, the T-zone as enforced (the ticks' ``tzone``) and, from a SITL scene, the true
    crossarm, wires and wire box. None (no figure) without positions with heights or a pole."""
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    from companiond.sim.metrics import WireBox

    path = _path_3d(flight)
    if path is None or pole is None:
        return None
    t, n, e, d, src = path
    # the scene is where the pole is only when the pole came from it (not from the detections)
    scn = _scene_obj(_scene_record(flight)) if pole["source"] != "detections" else None
    ctl = _logged_control(flight)
    rng, up = _ranges(n, e, d, pole, scn), -d
    placed = tzone_placements(flight)
    box = WireBox.of(scn, ctl) if scn is not None and ctl is not None else None
    widths = [p["half_width_m"] or 0.0 for p in placed] + [box.half_width_m if box else 0.0]
    x_max = 1.08 * max(float(np.max(rng)), 1.25 * max([r_z or 0.0, *widths]), 1.0)
    if scn is not None and scn.crossarm is not None:
        x_max = max(x_max, 1.25 * scn.crossarm.half_length_m)

    fig, (ax,) = _figure(11.0, 6.0, sharex=False)
    handles: list[Any] = []
    heights = [float(np.min(up)), float(np.max(up))]
    for p in placed:
        y0, y1 = -p["down_m"] - p["half_height_m"], -p["down_m"] + p["half_height_m"]
        newest = p["t_last_s"] == max(q["t_last_s"] for q in placed)
        dz = "" if p["half_width_m"] is None else f", $d_z$ {p['half_width_m']:.2f} m"
        case = "swept slab" if p["case"] == "swept" and p["half_width_m"] is None else p["case"]
        what = TZONE_CASES.get(case, case)
        label = (
            f"T-zone enforced{'' if newest else ' (earlier)'}: {what}\n"
            f"  {-p['down_m']:.2f} $\\pm$ {p['half_height_m']:.2f} m{dz}, "
            f"from t {p['t_first_s']:.1f} s"
        )
        handles += _draw_band(
            ax,
            "tzone-enforced",
            y0,
            y1,
            p["half_width_m"],
            p["case"] != "swept",
            x_max,
            newest,
            ENFORCED_COLOR,
            label,
        )
        heights += [y0, y1]
    if box is not None:
        c_up = -box.centre_ned_m[2]
        y0, y1 = c_up - box.half_height_m, c_up + box.half_height_m
        handles += _draw_band(
            ax,
            "wire-box-true",
            y0,
            y1,
            box.half_width_m,
            True,
            x_max,
            False,
            WIRE_BOX_COLOR,
            f"true wire box (scene crossarm):\n  $h_z$ {2 * box.half_height_m:g} m, "
            f"$d_z$ {box.half_width_m:g} m",
        )
        heights += [y0, y1]
    if scn is not None:
        h, hs = _draw_true_t(ax, scn, pole, x_max)
        handles += h
        heights += hs
    elif pole.get("radius_m"):
        ax.axvspan(0.0, pole["radius_m"], color=POLE_COLOR, alpha=0.6, lw=0, zorder=4)
        handles.append(Line2D([], [], color=POLE_COLOR, lw=4.0, alpha=0.6, label="pole"))
    else:
        ax.axvline(0.0, color=POLE_COLOR, lw=2.0, zorder=4)
        handles.append(Line2D([], [], color=POLE_COLOR, lw=2.0, label="pole centreline"))

    st = _state_along(flight, t)
    pts = np.column_stack([rng, up])
    if pts.shape[0] >= 2:
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        colors = [STATE_COLORS.get(int(s), "black") for s in st[:-1]]
        ax.add_collection(
            LineCollection(list(segs), colors=colors, linewidths=2.2, zorder=6, gid="path")
        )
    ax.plot(rng[0], up[0], "o", color="black", ms=7, mfc="white", zorder=8)
    ax.plot(rng[-1], up[-1], "s", color="black", ms=7, zorder=8)
    handles += [
        Line2D([], [], marker="o", color="black", mfc="white", ls="", label="start"),
        Line2D([], [], marker="s", color="black", ls="", label="end"),
    ]
    handles += [
        Line2D([], [], color=STATE_COLORS[s], lw=2.5, label=STATE_NAMES[s])
        for s in sorted({int(s) for s in st})
        if s in STATE_COLORS
    ]
    sim = flight.sim
    if sim is not None and sim.t_s.size:
        ok = np.all(np.isfinite(sim.pos_ned_m), axis=1)
        sp = sim.pos_ned_m[ok]
        s_rng, s_up = _ranges(sp[:, 0], sp[:, 1], sp[:, 2], pole, scn), -sp[:, 2]
        if src != "SITL truth" and s_rng.size:
            handles.append(_true_path(ax, s_rng, s_up, zorder=5))
        if box is not None and s_rng.size:
            inside = np.array([box.depth_m(q) > 0.0 for q in sp], dtype=bool)
            if bool(np.any(inside)):
                (hl,) = ax.plot(
                    s_rng[inside],
                    s_up[inside],
                    "o",
                    color=BREACH_COLOR,
                    ms=6.0,
                    alpha=0.25,
                    mew=0,
                    zorder=5,
                    gid="tzone-inside",
                    label="inside the true wire box (SITL truth)" + _tzone_note(sim.end),
                )
                handles.append(hl)
    if placed:
        t0 = placed[0]["t_first_s"]
        if t[0] <= t0 <= t[-1]:
            ax.plot(
                np.interp(t0, t, rng),
                np.interp(t0, t, up),
                "D",
                color=ENFORCED_COLOR,
                mec="black",
                ms=8,
                zorder=9,
            )
            handles.append(
                Line2D(
                    [],
                    [],
                    marker="D",
                    color=ENFORCED_COLOR,
                    mec="black",
                    ls="",
                    label=f"T-zone placed (t {t0:.1f} s)",
                )
            )
    tc = _contact_times(flight)
    if tc.size:
        cr, cu = np.interp(tc, t, rng), np.interp(tc, t, up)
        (hl,) = ax.plot(
            cr, cu, "X", color="black", ms=10, zorder=10, label="contact (SITL)", gid="contact"
        )
        handles.append(hl)
        for c, x, y in zip(flight.sim.contacts if flight.sim else [], cr, cu, strict=False):
            ax.annotate(
                str(c.get("object", ""))[:16],
                (x, y),
                xytext=(5, 5),
                textcoords="offset points",
                fontsize=7,
                zorder=10,
            )
    if r_z is not None:
        ax.axvline(r_z, color=BREACH_COLOR, ls="--", lw=1.6, zorder=3)
        ax.axvspan(0.0, r_z, color=BREACH_COLOR, alpha=0.07, lw=0, zorder=0)
        handles.append(
            Line2D(
                [], [], color=BREACH_COLOR, ls="--", label=f"protection radius $r_z$ = {r_z:g} m"
            )
        )
    if contact_range_m is not None:
        ax.axvline(contact_range_m, color=POLE_COLOR, ls=":", lw=1.2, zorder=3)
        handles.append(
            Line2D([], [], color=POLE_COLOR, ls=":", label=f"contact range {contact_range_m:.2f} m")
        )
    lo, hi = min(heights), max(heights)
    pad = max(0.3, 0.06 * (hi - lo))
    ax.set_xlim(0.0, x_max)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlabel("horizontal range to the pole centreline [m]")
    ax.set_ylabel("height above home (up) [m]")
    title = f"Side view (positions: {src})"
    if not placed:
        title += f"\n{_no_tzone_reason(flight)}"
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False
    )
    return fig


def _detection_estimate(flight: FlightLog) -> tuple[float, float] | None:
    from companiond.tools.review.summary import pole_from_detections

    est = pole_from_detections(flight.ticks)
    return None if est is None else (est["north_m"], est["east_m"])


def _contact_times(flight: FlightLog) -> np.ndarray:
    """Times of the SITL truth's contact records."""
    sim = flight.sim
    if sim is None:
        return np.zeros(0)
    ts = [c.get("t") for c in sim.contacts]
    return np.array([float(t) for t in ts if isinstance(t, int | float)], dtype=np.float64)


def plot_range(
    flight: FlightLog,
    r_z: float | None,
    contact_range_m: float | None,
) -> Figure:
    """Panel 4: range to the pole over time; missed detections marked along the bottom."""
    fig, (ax,) = _figure(11.0, 3.8)
    tk, det = flight.ticks, flight.detections
    gaps = fm.missed_detection_gaps(det.t_s, det.detected) if len(det) else []
    _shade(ax, [(g.start_s, g.end_s) for g in gaps], "#bdbdbd", 0.35, "missed-detection gap")
    _shade(ax, _breach_spans(flight, r_z), BREACH_COLOR, 0.12, "breach of $r_z$")
    sim = flight.sim
    if sim is not None and bool(np.any(np.isfinite(sim.range_true_m))):
        ax.plot(sim.t_s, sim.range_true_m, color="black", lw=1.0, label="true range (SITL)")
    if len(tk):
        ax.plot(tk.t_s, tk.range_m, color="#1f77b4", lw=1.4, label="range used by the law")
        held = tk.pole_held & np.isfinite(tk.range_m)
        if bool(np.any(held)):
            ax.plot(
                tk.t_s[held],
                tk.range_m[held],
                ".",
                color="#ff7f0e",
                ms=3.5,
                label="held (propagated)",
            )
    if len(det):
        hit = det.detected & np.isfinite(det.range_m)
        ax.plot(
            det.t_s[hit],
            det.range_m[hit],
            ".",
            color="#1f77b4",
            ms=2.5,
            alpha=0.5,
            label="detections",
        )
    tc = _contact_times(flight)
    if tc.size and sim is not None and sim.t_s.size:
        rc = np.interp(tc, sim.t_s, sim.range_true_m)
        ax.plot(tc, rc, "X", color="black", ms=9, zorder=6, label="contact (SITL)")
    if r_z is not None:
        ax.axhline(r_z, color=BREACH_COLOR, ls="--", lw=1.4, label=f"$r_z$ = {r_z:g} m")
    if contact_range_m is not None:
        ax.axhline(
            contact_range_m,
            color="#5b3a1e",
            ls=":",
            lw=1.2,
            label=f"contact range {contact_range_m:.2f} m",
        )
    top = ax.get_ylim()[1]
    t_res, hit_res = (det.t_s, det.detected) if len(det) else (tk.t_s, tk.detected)
    misses = _runs(t_res, ~hit_res)
    if misses:
        # a strip along the bottom (axes coordinates), clear of the curves
        ax.broken_barh(
            [(a, b - a) for a, b in misses],
            (0.0, 0.04),
            transform=ax.get_xaxis_transform(),
            color=BREACH_COLOR,
            label="no detection",
        )
    ax.set_ylim(0.0, max(top, (r_z or 0.0) * 1.3, 1.0))
    ax.set_ylabel("horizontal range to the pole\ncentreline [m]")
    ax.set_title("Range to the pole")
    _finish_time_axis(ax, flight)
    _legend_right(ax)
    return fig


def save_png(fig: Figure, path: Any) -> None:
    """Write a figure as PNG (the Agg canvas; no GUI backend is ever touched)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.savefig(path, format="png", dpi=DPI)


def finite_or_none(x: float | None) -> float | None:
    """x when it is a finite number, else None."""
    return x if x is not None and math.isfinite(x) else None
