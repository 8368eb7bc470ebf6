"""The review's summary of one flight: a JSON-ready dict and its text table.

The figures themselves are defined in :mod:`companiond.core.flight_metrics` (shared with the SITL
and campaign summaries); this module only chooses the series they are computed from:

- range, clearance and breaches from the SITL truth (``range_true_m``) when the run has one, else
  from the range the control law used (``tick.range_m``, which includes held, propagated ranges);
  the law's own view is always reported too, under ``perceived``;
- detection rate and gaps from the ``detection`` records (else the ticks' ``detected`` flag);
- latencies from ``tick.loop_ms``, ``detection.latency_ms`` (else ``tick.perception_ms``) and
  ``tick.frame_to_setpoint_ms`` (capture of a detection's frame to the setpoint that used it);
- usability (``intent_delivered``, ``stalled_s``, stick segments) from the ticks' request, state
  and pole estimate and the vehicle's velocity: the SITL truth's when the run has one (each truth
  sample with the tick in force then), else LOCAL_POSITION_NED from the .tlog, else the ticks'
  ``pos_ned`` differenced. The zone's bound uses the control defaults with the logged r_z (the
  log does not carry the control config).
"""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any

import numpy as np

from companiond.core import flight_metrics as fm
from companiond.core.types import InspectState
from companiond.tools.review.reader import FlightLog, Ticks, scene_pole

STATE_LABELS = {s.short: s for s in InspectState}


def _num(x: Any) -> float | None:
    return float(x) if isinstance(x, int | float) and not isinstance(x, bool) else None


def _radius(x: Any) -> float | None:
    """A logged radius when it is plausible (0, 1000] m, else None (corrupt or absent)."""
    r = _num(x)
    return r if r is not None and 0.0 < r <= 1000.0 else None


def protection_radius_m(flight: FlightLog, override: float | None = None) -> float | None:
    """r_z: the override, else run_start's, else the SITL truth's."""
    if override is not None:
        return override
    for rec in (flight.run_start, flight.sim.start if flight.sim else None):
        if rec and (r := _radius(rec.get("protection_radius_m"))) is not None:
            return r
    return None


def vehicle_radius_m(flight: FlightLog, override: float | None = None) -> float | None:
    """The vehicle's radius: the override, else the SITL truth's, else run_start's."""
    if override is not None:
        return override
    for rec in (flight.sim.start if flight.sim else None, flight.run_start):
        if rec and (r := _radius(rec.get("vehicle_radius_m"))) is not None:
            return r
    return None


def pole_estimate(flight: FlightLog) -> dict[str, Any] | None:
    """Where the pole is: the logged scene (SITL) when present, else the median of detections.

    A fresh detection (``detected`` and not ``pole_held``) places the pole at the vehicle position
    plus the range along heading ``yaw + bearing`` (the heading frame rotated into NED).
    """
    for source, rec in (
        ("sim truth", flight.sim.start if flight.sim else None),
        ("run_start scene", flight.run_start),
    ):
        if rec and (p := scene_pole(rec.get("scene"))) is not None:
            return {"source": source, "north_m": p[0], "east_m": p[1], "radius_m": p[2]}
    return pole_from_detections(flight.ticks)


def pole_from_detections(tk: Ticks) -> dict[str, Any] | None:
    """The pole's position as the median over the ticks' fresh detections (None without any)."""
    if len(tk) == 0:
        return None
    ok = tk.detected & ~tk.pole_held & np.isfinite(tk.range_m) & np.isfinite(tk.bearing_rad)
    ok &= np.isfinite(tk.yaw_rad) & np.all(np.isfinite(tk.pos_ned_m[:, :2]), axis=1)
    if not bool(np.any(ok)):
        return None
    heading = tk.yaw_rad[ok] + tk.bearing_rad[ok]
    north = tk.pos_ned_m[ok, 0] + tk.range_m[ok] * np.cos(heading)
    east = tk.pos_ned_m[ok, 1] + tk.range_m[ok] * np.sin(heading)
    return {
        "source": "detections",
        "north_m": float(np.median(north)),
        "east_m": float(np.median(east)),
        "radius_m": None,
        "n_detections": int(np.count_nonzero(ok)),
        # spread of the estimates: a large one means the pole moved (or several poles)
        "spread_m": float(np.median(np.hypot(north - np.median(north), east - np.median(east)))),
    }


def _windowed_rate(hit: Any) -> float | None:
    """Detection rate from the first detection to the last; 0 when nothing was ever detected."""
    if len(hit) == 0:
        return None
    window = fm.detection_window(hit)
    return 0.0 if window is None else fm.detection_rate(hit[window])


def _breach_block(t: Any, r: Any, r_z: float | None) -> dict[str, Any] | None:
    if r_z is None:
        return None
    found = fm.breaches(t, r, r_z)
    st = fm.breach_stats(found)
    return {
        "count": st.count,
        "deepest_m": st.deepest_m,
        "longest_s": st.longest_s,
        "total_s": st.total_s,
        "intervals": [
            {"start_s": b.start_s, "end_s": b.end_s, "depth_m": b.depth_m} for b in found
        ],
    }


def _in_inspect_at(flight: FlightLog, t: float) -> bool:
    """Whether the newest tick at or before ``t`` was in Inspect mode (False before any tick)."""
    tk = flight.ticks
    i = int(np.searchsorted(tk.t_s, t, side="right")) - 1
    return bool(tk.inspect[i]) if i >= 0 else False


def _failsafes(flight: FlightLog) -> dict[str, Any]:
    """Activations per kind, how many began in Inspect (the ones that held the vehicle), and how
    long each kind was active (still active at the end: until the end)."""
    by_kind: dict[str, dict[str, float]] = defaultdict(
        lambda: {"count": 0, "in_inspect": 0, "active_s": 0.0}
    )
    since: dict[str, float] = {}
    events: list[dict[str, Any]] = []
    for rec in flight.failsafes:
        kind = str(rec.get("kind", "unknown"))
        t = float(rec["t"])
        active = rec.get("active") is True
        events.append({"t_s": t, "kind": kind, "active": active, "detail": rec.get("detail")})
        if active and kind not in since:
            since[kind] = t
            by_kind[kind]["count"] += 1
            by_kind[kind]["in_inspect"] += int(_in_inspect_at(flight, t))
        elif not active and kind in since:
            by_kind[kind]["active_s"] += t - since.pop(kind)
    for kind, t0 in since.items():
        by_kind[kind]["active_s"] += flight.t_last_s - t0
    return {
        "activations": int(sum(v["count"] for v in by_kind.values())),
        "in_inspect": int(sum(v["in_inspect"] for v in by_kind.values())),
        "by_kind": {
            k: {
                "count": int(v["count"]),
                "in_inspect": int(v["in_inspect"]),
                "active_s": v["active_s"],
            }
            for k, v in sorted(by_kind.items())
        },
        "events": events,
    }


def _held(t_src: Any, t_at: Any) -> Any:
    """Index of the newest ``t_src`` sample at or before each ``t_at`` (-1: none yet)."""
    return np.searchsorted(t_src, t_at, side="right") - 1


def _take(a: Any, idx: Any) -> Any:
    """``a[idx]`` with NaN where ``idx`` is -1 (float arrays, 1-D or 2-D)."""
    out = np.asarray(a, dtype=np.float64)[np.maximum(idx, 0)]
    out[idx < 0] = np.nan
    return out


DIFF_HALF_WINDOW_S = 0.1


def _differenced(t: Any, pos: Any) -> Any:
    """Velocity from positions by a central difference over +-DIFF_HALF_WINDOW_S.

    Ticks come faster than LOCAL_POSITION_NED (every detection adds one), so consecutive ticks
    often carry the same position; differencing neighbours would alternate 0 and double speed.
    """
    t = np.asarray(t, dtype=np.float64)
    out = np.full(pos.shape, np.nan)
    if t.size < 2:
        return out
    lo, hi = t - DIFF_HALF_WINDOW_S, t + DIFF_HALF_WINDOW_S
    lo, hi = np.maximum(lo, t[0]), np.minimum(hi, t[-1])
    span = hi - lo
    for k in range(2):
        ok = np.isfinite(pos[:, k])
        if np.count_nonzero(ok) < 2:
            continue
        p_lo = np.interp(lo, t[ok], pos[ok, k])
        p_hi = np.interp(hi, t[ok], pos[ok, k])
        out[:, k] = np.where(span > 1e-6, (p_hi - p_lo) / np.where(span > 1e-6, span, 1.0), np.nan)
    return out


def _blind_at(flight: FlightLog, t: Any) -> Any:
    """Whether every camera was stale (``camera_stale`` failsafes active) at each time in ``t``;
    all False when run_start does not give the number of cameras."""
    n = (flight.run_start or {}).get("cameras")
    out = np.zeros(np.shape(t), dtype=bool)
    if not isinstance(n, int) or isinstance(n, bool) or n <= 0:
        return out
    stale = 0
    times, counts = [], []
    for rec in flight.failsafes:
        if rec.get("kind") != "camera_stale":
            continue
        # one event per camera going stale or fresh (a cleared one does not name its camera)
        stale = stale + 1 if rec.get("active") is True else max(0, stale - 1)
        times.append(float(rec["t"]))
        counts.append(stale)
    if not times:
        return out
    i = _held(np.asarray(times), t)
    return np.where(i >= 0, np.asarray(counts)[np.maximum(i, 0)] >= n, False)


def _flight_control(flight: FlightLog, r_z: float) -> Any:
    """The flight's own control settings from ``run_start.control`` (the bound it flew with),
    with this r_z; the control defaults when the log predates the key or the section is bad."""
    from companiond.config.control import ControlConfig

    section = flight.run_start.get("control") if flight.run_start else None
    if isinstance(section, dict):
        try:
            return ControlConfig.model_validate({**section, "protection_radius_m": r_z})
        except ValueError:
            pass
    return fm.default_control_config(r_z)


def _usability(
    flight: FlightLog, r_z: float | None, pole: dict[str, Any] | None
) -> dict[str, Any] | None:
    """The usability figures of the flight (module docstring); None without ticks or r_z."""
    tk, sim = flight.ticks, flight.sim
    if len(tk) == 0 or r_z is None:
        return None
    cfg = _flight_control(flight, r_z)
    tl = flight.tlog
    if sim is not None and sim.t_s.size:
        t = sim.t_s
        k = _held(tk.t_s, t)
        vel, pos, seg_r, src = (
            sim.vel_ned_m_s[:, :2],
            sim.pos_ned_m[:, :2],
            sim.range_true_m,
            ("sim truth"),
        )
    else:
        t = tk.t_s
        k = np.arange(len(tk))
        seg_r = tk.range_m
        if np.isfinite(tk.vel_ned_m_s[:, :2]).all(axis=1).mean() > 0.5:
            vel, pos = tk.vel_ned_m_s[:, :2], tk.pos_ned_m[:, :2]
            src = "tick vel_ned (LOCAL_POSITION_NED)"
        elif tl is not None and tl.aligned and tl.pos_t_s.size > 1:
            j = _held(tl.pos_t_s, t)
            vel, pos = _take(tl.vel_ned_m_s[:, :2], j), _take(tl.pos_ned_m[:, :2], j)
            src = "LOCAL_POSITION_NED (tlog)"
        else:
            pos = tk.pos_ned_m[:, :2]
            vel = _differenced(t, pos)
            src = "tick pos_ned, differenced"
    state = np.where(k >= 0, tk.state[np.maximum(k, 0)], 0)
    blind = _blind_at(flight, t)
    pole_ne = None if pole is None else (float(pole["north_m"]), float(pole["east_m"]))
    it, segs = fm.usability(
        cfg,
        t,
        state,
        _take(tk.stick[:, :2], k),
        _take(tk.yaw_rad, k),
        _take(tk.range_m, k),
        _take(tk.bearing_rad, k),
        vel,
        pos,
        seg_r,
        pole_ne,
        blind,
        [str(c) for c in np.where(k >= 0, tk.stall_cause[np.maximum(k, 0)], "none")],
    )
    t0 = float(sim.start.get("t") or 0.0) if sim is not None else 0.0
    return {
        "velocity_source": src,
        "bound": f"control defaults with r_z {r_z:g} m",
        "intent_delivered": it.intent_delivered,
        "asked_m": it.asked_m,
        "delivered_m": it.delivered_m,
        "stalled_s": it.stalled_s,
        "deflected_s": it.deflected_s,
        "stalled_by_s": it.stalled_by_s,
        "lost_by_m": it.lost_by_m,
        "segments": [
            {
                "start_s": g.start_s - t0,
                "end_s": g.end_s - t0,
                "stick_m_s": list(g.request_xy_m_s),
                "asked_m": g.asked_m,
                "flown_m": g.flown_m,
                "along_m": g.along_m,
                "arc_deg": g.arc_deg,
                "range_min_m": g.range_min_m,
                "range_max_m": g.range_max_m,
            }
            for g in segs
        ],
    }


def summarize(
    flight: FlightLog,
    *,
    protection_radius_override_m: float | None = None,
    vehicle_radius_override_m: float | None = None,
    pole_radius_override_m: float | None = None,
) -> dict[str, Any]:
    """The review's summary (JSON-ready; floats unrounded, None where a figure is unknown)."""
    tk, sim = flight.ticks, flight.sim
    r_z = protection_radius_m(flight, protection_radius_override_m)
    r_v = vehicle_radius_m(flight, vehicle_radius_override_m)
    pole = pole_estimate(flight)
    r_p = pole_radius_override_m
    if r_p is None and pole is not None:
        r_p = pole["radius_m"]
    start = flight.run_start or {}

    # Primary range: truth when present.
    if sim is not None and bool(np.any(np.isfinite(sim.range_true_m))):
        src, t_r, r = "sim truth", sim.t_s, sim.range_true_m
        clr = sim.clearance_m if bool(np.any(np.isfinite(sim.clearance_m))) else None
        if clr is None:
            clr = fm.clearance_m(r, r_p, r_v)
    else:
        src, t_r, r = "log", tk.t_s, tk.range_m
        clr = fm.clearance_m(r, r_p, r_v)

    in_state = fm.time_in_states_s(tk.t_s, tk.state) if len(tk) else {}
    if len(flight.detections):
        det_t, det_hit = flight.detections.t_s, flight.detections.detected
        det_src = "detection records"
    else:
        det_t, det_hit, det_src = tk.t_s, tk.detected, "tick records"
    gaps = fm.missed_detection_gaps(det_t, det_hit)
    longest = max(gaps, key=lambda g: g.duration_s, default=None)
    perception_ms = (
        flight.detections.latency_ms
        if bool(np.any(np.isfinite(flight.detections.latency_ms)))
        else tk.perception_ms
    )

    contacts: dict[str, Any] | None = None
    if sim is not None:
        depths = [d for c in sim.contacts if (d := _num(c.get("depth_m"))) is not None]
        objects: dict[str, int] = defaultdict(int)
        for c in sim.contacts:
            objects[str(c.get("object", "unknown"))] += 1
        contacts = {
            "count": len(sim.contacts),
            "deepest_m": max(depths) if depths else None,
            "by_object": dict(sorted(objects.items())),
            "first_t_s": float(sim.contacts[0]["t"]) if sim.contacts else None,
        }

    # the daemon logs the first 10 errors per place, then every 100th, each with its running
    # ``count``: the largest count is the number of exceptions there
    errors_by_where: dict[str, int] = defaultdict(int)
    for rec in flight.errors:
        where = str(rec.get("where", "unknown"))
        n = rec.get("count")
        n_int = int(n) if isinstance(n, int) and not isinstance(n, bool) and n > 0 else None
        errors_by_where[where] = (
            max(errors_by_where[where], n_int) if n_int else errors_by_where[where] + 1
        )
    errors_by_where = dict(sorted(errors_by_where.items()))

    tl = flight.tlog
    return {
        "log": flight.path.name,
        "kind": "sitl" if sim is not None or start.get("scene") else "flight",
        "version": start.get("version"),
        "law": start.get("law") or (sim.start.get("law") if sim else None),
        "scenario": sim.start.get("scenario") if sim else None,
        "clean_shutdown": flight.run_end is not None,
        "duration_s": flight.t_last_s - flight.t_first_s,
        "ticks": len(tk),
        "protection_radius_m": r_z,
        "vehicle_radius_m": r_v,
        "pole": pole,
        "time_in_state_s": {s.short: in_state.get(int(s), 0.0) for s in InspectState},
        # span of the ticks not covered by any (gaps longer than MAX_HOLD_PERIODS periods)
        "time_without_ticks_s": max(
            0.0,
            float(tk.t_s[-1] - tk.t_s[0] + fm.sample_durations_s(tk.t_s)[-1])
            - float(np.sum(fm.sample_durations_s(tk.t_s))),
        )
        if len(tk)
        else 0.0,
        "time_in_inspect_s": float(np.sum(fm.sample_durations_s(tk.t_s)[tk.inspect]))
        if len(tk)
        else 0.0,
        "range": {
            "source": src,
            "min_range_m": fm.nanmin_or_none(r),
            "min_clearance_m": fm.nanmin_or_none(clr) if clr is not None else None,
        },
        "breaches": _breach_block(t_r, r, r_z),
        "perceived": {
            "min_range_m": fm.nanmin_or_none(tk.range_m),
            "breaches": _breach_block(tk.t_s, tk.range_m, r_z),
        },
        "contacts": contacts,
        "detection": {
            "source": det_src,
            "results": int(det_hit.size),
            "rate": _windowed_rate(det_hit),
            "longest_gap_s": longest.duration_s if longest else 0.0,
            "longest_gap_start_s": longest.start_s if longest else None,
            "gaps": len(gaps),
        },
        "failsafes": _failsafes(flight),
        "errors": sum(errors_by_where.values()),
        "errors_by_where": errors_by_where,
        "latency_ms": {
            "control_loop": fm.percentiles(tk.loop_ms),
            "perception": fm.percentiles(perception_ms),
            "frame_to_setpoint": fm.percentiles(tk.frame_to_setpoint_ms),
        },
        "tlog": None
        if tl is None
        else {
            "file": tl.path.name,
            "packets": tl.packets,
            "bad_packets": tl.bad_packets,
            "setpoints": int(tl.setpoint_t_s.size),
            "statustext": [{"t_s": t, "severity": s, "text": x} for t, s, x in tl.statustext],
        },
        "usability": _usability(flight, r_z, pole),
        "sim_summary": sim.end if sim is not None else None,
        "warnings": list(flight.warnings),
    }


def rounded(obj: Any, digits: int = 4) -> Any:
    """A copy of a summary with floats rounded (stable, diff-friendly JSON); NaN becomes None."""
    if isinstance(obj, float):
        return None if not math.isfinite(obj) else round(obj, digits)
    if isinstance(obj, dict):
        return {k: rounded(v, digits) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [rounded(v, digits) for v in obj]
    return obj


def _f(x: Any, fmt: str = "{:.3f}", unit: str = "") -> str:
    return "n/a" if x is None else fmt.format(x) + unit


def format_summary(s: dict[str, Any]) -> str:
    """The summary as the aligned text table ``companiond review`` prints."""
    rows: list[tuple[str, str]] = []
    head = f"{s['log']} ({s['kind']}"
    head += f", law {s['law']}" if s.get("law") else ""
    head += f", scenario {s['scenario']}" if s.get("scenario") else ""
    head += ")"
    shutdown = "clean shutdown" if s["clean_shutdown"] else "NO clean shutdown"
    rows.append(("duration", f"{s['duration_s']:.1f} s ({s['ticks']} ticks, {shutdown})"))
    tis = s["time_in_state_s"]
    tis_txt = "  ".join(f"{k} {v:.1f} s" for k, v in tis.items())
    if s["time_without_ticks_s"] > 0.5:
        tis_txt += f"  (no ticks for {s['time_without_ticks_s']:.1f} s)"
    rows.append(("time in state", tis_txt))
    rz = s["protection_radius_m"]
    rng = s["range"]
    rows.append(("min range", f"{_f(rng['min_range_m'], unit=' m')} ({rng['source']})"))
    rows.append(("min clearance", _f(rng["min_clearance_m"], unit=" m")))
    b = s["breaches"]
    label = f"breaches of r_z {_f(rz, '{:g}', ' m')}"
    if b is None:
        rows.append((label, "n/a (protection radius unknown: --protection-radius-m)"))
    else:
        txt = f"{b['count']}"
        if b["count"]:
            txt += f": deepest {b['deepest_m']:.3f} m, longest {b['longest_s']:.2f} s"
        rows.append((label, txt + f" ({rng['source']})"))
    p = s["perceived"]
    if rng["source"] != "log":
        pb = p["breaches"]
        rows.append(
            (
                "as the law saw it",
                f"min range {_f(p['min_range_m'], unit=' m')}, "
                f"{'n/a' if pb is None else pb['count']} breach(es)",
            )
        )
    c = s["contacts"]
    rows.append(
        (
            "contacts",
            "n/a (no SITL truth)"
            if c is None
            else f"{c['count']}"
            + (
                f" (deepest {_f(c['deepest_m'], unit=' m')}, {c['by_object']})"
                if c["count"]
                else ""
            ),
        )
    )
    d = s["detection"]
    rate = "n/a" if d["rate"] is None else f"{100.0 * d['rate']:.1f} %"
    gap = f"longest gap {d['longest_gap_s']:.2f} s"
    if d["longest_gap_start_s"] is not None:
        gap += f" from t {d['longest_gap_start_s']:.1f} s"
    rows.append(("detection", f"{rate} of {d['results']} results; {gap}"))
    u = s.get("usability")
    if u is not None:
        share = (
            f"{100.0 * u['stalled_s'] / u['deflected_s']:.1f} %" if u["deflected_s"] > 0 else "-"
        )
        rows.append(
            (
                "intent delivered",
                ("n/a" if u["intent_delivered"] is None else f"{100 * u['intent_delivered']:.1f} %")
                + f" of {u['asked_m']:.1f} m deliverable; stalled {u['stalled_s']:.2f} s "
                f"({share} of {u['deflected_s']:.1f} s deflected > 30 %; {u['velocity_source']})",
            )
        )
        held = fm.format_held_by(u.get("stalled_by_s"))
        if held:
            rows.append(("  stalls held by", held))
        said = fm.format_not_delivered(u.get("lost_by_m"), float(u["asked_m"]))
        if said:
            rows.append(("  not delivered", said))
    fs = s["failsafes"]
    kinds = ", ".join(
        f"{k} x{v['count']} ({v['active_s']:.1f} s)" for k, v in fs["by_kind"].items()
    )
    rows.append(
        (
            "failsafes",
            f"{fs['activations']} ({fs['in_inspect']} in Inspect)"
            + (f": {kinds}" if kinds else ""),
        )
    )
    if s["errors"]:
        where = ", ".join(f"{k} x{v}" for k, v in s["errors_by_where"].items())
        rows.append(("contained errors", f"{s['errors']}: {where}"))
    for name, key in (
        ("control loop", "control_loop"),
        ("perception", "perception"),
        ("frame to setpoint", "frame_to_setpoint"),
    ):
        pc = s["latency_ms"][key]
        rows.append(
            (
                f"{name} latency",
                "n/a"
                if pc is None
                else f"p50 {pc['p50']:.2f}  p90 {pc['p90']:.2f}  p99 {pc['p99']:.2f}  "
                f"max {pc['max']:.2f} ms",
            )
        )
    if s["tlog"] is not None:
        t = s["tlog"]
        rows.append(
            ("tlog", f"{t['packets']} packets ({t['bad_packets']} bad), {t['setpoints']} setpoints")
        )
    pole = s["pole"]
    if pole is not None:
        rows.append(
            (
                "pole",
                f"N {pole['north_m']:.2f} E {pole['east_m']:.2f} m ({pole['source']})",
            )
        )
    rows.append(("warnings", str(len(s["warnings"])) if s["warnings"] else "none"))
    width = max(len(k) for k, _ in rows)
    return "\n".join([head] + [f"  {k:<{width}}  {v}" for k, v in rows])
