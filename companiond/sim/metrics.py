"""The flight summary of a SITL or campaign flight, from the simulator's truth and the daemon's log.

Definitions come from :mod:`companiond.core.flight_metrics` (shared with ``companiond review``):
breaches of ``r_z`` are measured on the TRUE horizontal range to the pole centreline; clearance is
the true range minus the pole radius minus the vehicle radius; a contact is the vehicle's sphere
touching any scene object (pole, crossarm, wires, ...). Time in each state comes from the daemon's
``tick`` records. The *detection rate* is the fraction of detector results that saw the pole among
those captured while the pole was within the cameras' range (``max_range_m``) of the vehicle:
out-of-range results are not misses. The usability figures (``intent_delivered``, ``stalled_s``,
the stick segments) pair each truth sample's true velocity with the daemon's newest ``tick``
record at that time (its request, state and pole estimate): :class:`IntentSeries`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from companiond.config.control import ControlConfig
from companiond.core import flight_metrics as fm
from companiond.core.control.tzone import CASES
from companiond.core.types import InspectState
from companiond.sim.scene import Scene

STATE_KEYS = {int(s): s.short for s in InspectState}
CONTACT_KINDS = ("pole", "crossarm", "wire")  # always reported, with any other kind touched


def object_kind(name: str) -> str:
    """A scene object's kind from its solid name: ``wire2`` -> ``wire``."""
    return name.rstrip("0123456789") or name


@dataclass(frozen=True, slots=True)
class WireBox:
    """The true T-zone's wire box of a scene (docs/control.md, "T-zone"), NED: centred on the
    crossarm's axis, ``half_width_m`` across the wires (along the crossarm; d_z, at least the
    crossarm's half-length), ``half_height_m`` (h_z / 2), without end along the wires."""

    centre_ned_m: tuple[float, float, float]
    axis_ne: tuple[float, float]  # the crossarm's axis (unit, north/east)
    half_width_m: float
    half_height_m: float

    @staticmethod
    def of(scene: Scene, control: ControlConfig) -> WireBox | None:
        """The box of ``scene``'s crossarm with ``control``'s h_z and d_z (None: no crossarm)."""
        if scene.pole is None or scene.crossarm is None:
            return None
        arm = scene.crossarm
        top = scene.pole.top_ned_m()
        a = math.radians(arm.yaw_deg)
        return WireBox(
            (top[0], top[1], top[2] + arm.below_top_m),
            (math.cos(a), math.sin(a)),
            max(control.tzone.box_half_width_m, arm.half_length_m),
            0.5 * control.tzone.box_height_m,
        )

    def depth_m(self, pos_ned_m: Sequence[float]) -> float:
        """How deep a point is inside the box (> 0), or minus its distance to it (<= 0)."""
        c = self.centre_ned_m
        a = abs((pos_ned_m[0] - c[0]) * self.axis_ne[0] + (pos_ned_m[1] - c[1]) * self.axis_ne[1])
        z = abs(pos_ned_m[2] - c[2])
        da, dz = a - self.half_width_m, z - self.half_height_m
        if da <= 0.0 and dz <= 0.0:
            return min(-da, -dz)
        return -math.hypot(max(da, 0.0), max(dz, 0.0))


def tzone_figures(
    t_s: Sequence[float], depth_m: Sequence[float], manual: Sequence[bool] | None = None
) -> dict[str, Any]:
    """T-zone breaches from the true depth inside the wire box per sample.

    A breach is a run of samples inside (depth > 0) entered under Inspect; one already under way
    at the first sample (the flight started inside) or entered in Manual (``manual`` per sample:
    the pilot flew it in by hand) is reported as ``start_inside_m`` (the deepest such) and
    ``start_inside_s`` (the longest) and not counted.
    ``min_distance_m`` is the closest the vehicle's centre came to the box from outside (0 when
    it was inside).
    """
    d = np.asarray(depth_m, dtype=np.float64)
    t = np.asarray(t_s, dtype=np.float64)
    out: dict[str, Any] = {
        "breaches": 0,
        "deepest_m": 0.0,
        "longest_s": 0.0,
        "start_inside_m": 0.0,
        "start_inside_s": 0.0,
        "min_distance_m": None,
    }
    if d.size == 0:
        return out
    inside = d > 0.0
    out["min_distance_m"] = round(float(max(0.0, -np.max(d))), 4)
    for i, j in fm.inside_runs(inside):
        end = t[j + 1] if j + 1 < d.size else t[j]
        deep = float(np.max(d[i : j + 1]))
        if i == 0 or (manual is not None and manual[i]):
            out["start_inside_m"] = round(max(out["start_inside_m"], deep), 4)
            out["start_inside_s"] = round(max(out["start_inside_s"], float(end - t[i])), 3)
        else:
            out["breaches"] += 1
            out["deepest_m"] = round(max(out["deepest_m"], deep), 4)
            out["longest_s"] = round(max(out["longest_s"], float(end - t[i])), 3)
    return out


def object_clearances_m(
    scene: Scene, pos_ned: Sequence[Sequence[float]], vehicle_radius_m: float
) -> dict[str, float]:
    """The smallest clearance (surface distance less the vehicle radius) to each kind of object
    of :data:`CONTACT_KINDS` in the scene, over the positions."""
    from companiond.sim.vehicle import SceneGeometry

    geo = SceneGeometry(scene)
    best: dict[str, float] = {}
    for p in pos_ned:
        for name, dist in geo.distances((float(p[0]), float(p[1]), float(p[2]))).items():
            kind = object_kind(name)
            if kind in CONTACT_KINDS:
                best[kind] = min(best.get(kind, math.inf), dist - vehicle_radius_m)
    return {k: round(v, 4) for k, v in best.items()}


def case_times_s(tick_t: Sequence[float], tick_case: Sequence[str | None]) -> dict[str, float]:
    """Seconds of ticks in each T-zone case (each tick holds until the next; the last one holds
    for the median period); ticks without a placement are not counted."""
    if not tick_t:
        return {}
    t = np.asarray(tick_t, dtype=np.float64)
    dt = np.diff(t, append=t[-1] + (float(np.median(np.diff(t))) if t.size > 1 else 0.0))
    out: dict[str, float] = {}
    for case, w in zip(tick_case, dt, strict=True):
        if case:
            out[case] = out.get(case, 0.0) + float(w)
    return {k: round(v, 3) for k, v in sorted(out.items())}


def _f(x: Any) -> float:
    return float(x) if isinstance(x, int | float) and not isinstance(x, bool) else math.nan


@dataclass
class IntentSeries:
    """Per truth sample: the daemon's newest ``tick`` record then and the vehicle's true motion.

    :meth:`add` takes the tick record as the daemon logs it (``state``, ``stick`` heading frame,
    ``yaw_rad``, ``range_m``, ``bearing_rad``; None before the first tick), so the lockstep run
    (records in memory) and :func:`summarize_logs` (records from the log) build the same series.
    """

    t: list[float] = field(default_factory=list)
    state: list[int] = field(default_factory=list)
    stick: list[tuple[float, float]] = field(default_factory=list)
    yaw: list[float] = field(default_factory=list)
    range_m: list[float] = field(default_factory=list)
    bearing: list[float] = field(default_factory=list)
    pos: list[tuple[float, float]] = field(default_factory=list)
    vel: list[tuple[float, float]] = field(default_factory=list)
    blind: list[bool] = field(default_factory=list)
    cause: list[str] = field(default_factory=list)  # fm.stall_cause of the tick in force
    n_cameras: int = 0  # blind = every one of them in the tick's ``camera_stale`` failsafes

    def add(
        self,
        t: float,
        tick: Mapping[str, Any] | None,
        pos_ned: Sequence[float],
        vel_ned: Sequence[float],
    ) -> None:
        """One truth sample with the tick record in force at ``t``."""
        tick = tick or {}
        stick = tick.get("stick")
        ok = isinstance(stick, list | tuple) and len(stick) >= 2
        self.t.append(float(t))
        self.state.append(int(tick.get("state") or 0))
        self.stick.append((_f(stick[0]), _f(stick[1])) if ok else (math.nan, math.nan))  # type: ignore[index]
        self.yaw.append(_f(tick.get("yaw_rad")))
        self.range_m.append(_f(tick.get("range_m")))
        self.bearing.append(_f(tick.get("bearing_rad")))
        stale = sum(1 for f in tick.get("failsafes") or () if str(f).startswith("camera_stale"))
        self.blind.append(self.n_cameras > 0 and stale >= self.n_cameras)
        scale = tick.get("scale")
        self.cause.append(
            fm.stall_cause(
                int(tick.get("state") or 0),
                tick.get("constraints") or (),
                bool(tick.get("threat")),
                _f(scale) if scale is not None else math.nan,
            )
        )
        self.pos.append((float(pos_ned[0]), float(pos_ned[1])))
        self.vel.append((float(vel_ned[0]), float(vel_ned[1])))

    def figures(
        self,
        control: ControlConfig,
        pole_ne_m: tuple[float, float] | None,
        range_true_m: Sequence[float] | None = None,
        t0_s: float = 0.0,
    ) -> dict[str, Any]:
        """``intent_delivered``, ``stalled_s``, ``deflected_s`` and the stick segments.

        Segment times are scenario times (``t - t0_s``); their ranges are ``range_true_m`` when
        given (one per sample), else the daemon's estimate.
        """
        if not self.t:
            return {"intent_delivered": None, "stalled_s": 0.0, "deflected_s": 0.0, "segments": []}
        it, segs = fm.usability(
            control,
            self.t,
            self.state,
            self.stick,
            self.yaw,
            self.range_m,
            self.bearing,
            self.vel,
            self.pos,
            range_true_m,
            pole_ne_m,
            self.blind,
            self.cause,
        )
        return usability_record(it, segs, t0_s)


def usability_record(
    it: fm.Intent, segs: Sequence[fm.StickSegment], t0_s: float = 0.0
) -> dict[str, Any]:
    """The usability figures as summary keys (segment times relative to ``t0_s``)."""
    return {
        "intent_delivered": _r(it.intent_delivered),
        "intent_asked_m": round(it.asked_m, 3),
        "intent_delivered_m": round(it.delivered_m, 3),
        "stalled_s": round(it.stalled_s, 3),
        "deflected_s": round(it.deflected_s, 3),
        **(
            {}
            if it.stalled_by_s is None
            else {"stalled_by_s": {k: round(v, 3) for k, v in it.stalled_by_s.items()}}
        ),
        **(
            {}
            if it.lost_by_m is None
            else {"intent_lost_m": {k: round(v, 3) for k, v in it.lost_by_m.items()}}
        ),
        "segments": [
            {
                "start_s": round(g.start_s - t0_s, 2),
                "end_s": round(g.end_s - t0_s, 2),
                "stick_m_s": [round(g.request_xy_m_s[0], 3), round(g.request_xy_m_s[1], 3)],
                "asked_m": round(g.asked_m, 2),
                "flown_m": round(g.flown_m, 2),
                "along_m": round(g.along_m, 2),
                "arc_deg": None if not math.isfinite(g.arc_deg) else round(g.arc_deg, 1),
                "range_min_m": _r(g.range_min_m if math.isfinite(g.range_min_m) else None),
                "range_max_m": _r(g.range_max_m if math.isfinite(g.range_max_m) else None),
            }
            for g in segs
        ],
    }


def summarize(
    *,
    scenario: str,
    law: str,
    protection_radius_m: float,
    pole_radius_m: float | None,
    vehicle_radius_m: float,
    sim_t: Sequence[float],
    range_true_m: Sequence[float],
    contacts: Sequence[Mapping[str, Any]],
    tick_t: Sequence[float],
    tick_state: Sequence[int],
    det_t: Sequence[float],
    det_detected: Sequence[bool],
    det_in_range: Sequence[bool],
    extra: Mapping[str, Any] | None = None,
    intent: IntentSeries | None = None,
    control: ControlConfig | None = None,
    pole_ne_m: tuple[float, float] | None = None,
    t0_s: float = 0.0,
    pos_ned: Sequence[Sequence[float]] | None = None,
    scene: Scene | None = None,
    tick_tzone: Sequence[str | None] | None = None,
) -> dict[str, Any]:
    """One flight's summary as a plain JSON-able dict (the ``sim_end`` record and CSV row).

    With ``intent`` (one sample per ``sim_t``) and ``control`` the usability figures are added
    (:meth:`IntentSeries.figures`). With the true positions ``pos_ned`` (one per ``sim_t``), the
    ``scene`` and ``control``: the clearance to the pole, the crossarm and the wires, and the
    T-zone breaches (:func:`tzone_figures`, the wire box of :class:`WireBox`, whatever the law
    enforces); with ``tick_tzone`` (each tick's T-zone case) the time in each case.
    """
    t = np.asarray(sim_t, dtype=np.float64)
    r = np.asarray(range_true_m, dtype=np.float64)
    br = fm.breaches(t, r, protection_radius_m) if t.size else []
    bs = fm.breach_stats(br)
    clr = fm.clearance_m(r, pole_radius_m, vehicle_radius_m)
    tis = fm.time_in_states_s(tick_t, tick_state) if len(tick_t) else {}
    det = np.asarray(det_detected, dtype=bool)
    inr = np.asarray(det_in_range, dtype=bool)
    rate = fm.detection_rate(det[inr]) if det.size else None
    out: dict[str, Any] = {
        "scenario": scenario,
        "law": law,
        "duration_s": round(float(t[-1] - t[0]), 3) if t.size > 1 else 0.0,
        "time_in_state_s": {STATE_KEYS[k]: round(v, 3) for k, v in sorted(tis.items())},
        "min_range_m": _r(fm.nanmin_or_none(r)),
        "min_clearance_m": None if clr is None else _r(fm.nanmin_or_none(clr)),
        "protection_radius_m": protection_radius_m,
        "breaches": {
            "count": bs.count,
            "deepest_m": round(bs.deepest_m, 4),
            "longest_s": round(bs.longest_s, 3),
        },
        "contacts": len(contacts),
        "contact_objects": sorted({str(c["object"]) for c in contacts}),
        "contacts_by_object": _contacts_by_kind(contacts),
        "deepest_contact_m": round(max((float(c["depth_m"]) for c in contacts), default=0.0), 4),
        "detection_rate": None if rate is None else round(rate, 4),
        "detections": int(det.size),
        "detections_in_range": int(inr.sum()),
    }
    if intent is not None and control is not None:
        same = len(intent.t) == len(sim_t)
        out.update(intent.figures(control, pole_ne_m, range_true_m if same else None, t0_s))
    if pos_ned is not None and scene is not None and len(pos_ned) == len(sim_t):
        ok = [i for i, p in enumerate(pos_ned) if all(math.isfinite(float(x)) for x in p[:3])]
        pos = [pos_ned[i] for i in ok]
        out["min_clearance_by_object_m"] = object_clearances_m(scene, pos, vehicle_radius_m)
        box = None if control is None else WireBox.of(scene, control)
        if box is not None:
            man = _manual_at([sim_t[i] for i in ok], tick_t, tick_state)
            out["tzone"] = tzone_figures([sim_t[i] for i in ok], [box.depth_m(p) for p in pos], man)
            # measured whether or not the law protected it (control.tzone.enabled): say which
            out["tzone"]["enabled"] = bool(control is not None and control.tzone.enabled)
    if tick_tzone is not None and len(tick_tzone) == len(tick_t):
        out["tzone_case_s"] = case_times_s(tick_t, tick_tzone)
    if extra:
        out.update(extra)
    return out


def _manual_at(
    t_s: Sequence[float], tick_t: Sequence[float], tick_state: Sequence[int]
) -> list[bool]:
    """Per time: whether the newest tick at or before it was in Manual (no tick yet: Manual)."""
    if not len(tick_t) or len(tick_t) != len(tick_state):
        return [True] * len(t_s)
    k = np.searchsorted(np.asarray(tick_t, dtype=np.float64), np.asarray(t_s), side="right") - 1
    manual = int(InspectState.MANUAL)
    return [bool(j < 0 or int(tick_state[j]) == manual) for j in k]


def _contacts_by_kind(contacts: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """Contacts per kind of object: always the pole, the crossarm and the wires, then any other
    kind touched."""
    out = dict.fromkeys(CONTACT_KINDS, 0)
    for c in contacts:
        k = object_kind(str(c["object"]))
        out[k] = out.get(k, 0) + 1
    return out


def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(x, nd)


def read_jsonl(path: str | Path) -> list[dict[str, Any]]:
    """Every JSON object of a JSON-lines file (blank or broken lines are skipped)."""
    out = []
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(obj, dict):
                out.append(obj)
    return out


def summarize_logs(
    daemon_log: str | Path,
    sim_log: str | Path,
    max_range_m: float = 4.0,
    control: ControlConfig | None = None,
) -> dict[str, Any]:
    """Recompute a flight's summary from its daemon log and its ``.sim.jsonl`` truth.

    Detector results are matched to the truth at their capture time (``frame_t``) to decide
    whether the pole was within range. ``control`` is the flight's control config for the
    usability figures' bound (default: the defaults with the logged r_z).
    """
    sim = read_jsonl(sim_log)
    dae = read_jsonl(daemon_log)
    start = next((r for r in sim if r.get("event") == "sim_start"), None)
    if start is None:
        raise ValueError(f"{sim_log}: no sim_start record")
    states = [r for r in sim if r.get("event") == "sim_state"]
    st_t = [float(r["t"]) for r in states]
    st_r = [
        float(r["range_true_m"]) if r.get("range_true_m") is not None else math.nan for r in states
    ]
    contacts = [r for r in sim if r.get("event") == "contact"]
    # the daemon runs before and after the scenario (start-up, shutdown): only the flight counts
    t_lo = st_t[0] if st_t else -math.inf
    t_hi = st_t[-1] if st_t else math.inf
    ticks = [r for r in dae if r.get("event") == "tick" and t_lo <= float(r["t"]) <= t_hi]
    dets = [
        r
        for r in dae
        if r.get("event") == "detection" and t_lo <= float(r.get("frame_t") or r["t"]) <= t_hi
    ]
    det_t = [float(d.get("frame_t") or d.get("t") or 0.0) for d in dets]
    rr = np.interp(det_t, st_t, st_r) if st_t and det_t else np.zeros(len(det_t))
    scene = start.get("scene") or {}
    pole = scene.get("pole") or {}
    r_z = float(start["protection_radius_m"])
    run_start = next((r for r in dae if r.get("event") == "run_start"), {})
    if control is None:
        control = _logged_control(run_start.get("control")) or fm.default_control_config(r_z)
    cams = run_start.get("cameras")
    series = IntentSeries(n_cameras=cams if isinstance(cams, int) and cams > 0 else 0)
    k = -1
    for r in states:
        while k + 1 < len(ticks) and float(ticks[k + 1]["t"]) <= float(r["t"]):
            k += 1
        series.add(
            float(r["t"]),
            ticks[k] if k >= 0 else None,
            r.get("pos_ned") or (math.nan, math.nan),
            r.get("vel_ned") or (math.nan, math.nan),
        )
    base = pole.get("base_ned_m")
    pole_ne = (float(base[0]), float(base[1])) if isinstance(base, list | tuple) else None
    return summarize(
        scenario=str(start.get("scenario")),
        law=str(start.get("law")),
        protection_radius_m=float(start["protection_radius_m"]),
        pole_radius_m=pole.get("radius_m"),
        vehicle_radius_m=float(start["vehicle_radius_m"]),
        sim_t=st_t,
        range_true_m=st_r,
        contacts=contacts,
        tick_t=[float(r["t"]) for r in ticks],
        tick_state=[int(r["state"]) for r in ticks],
        det_t=det_t,
        det_detected=[bool(d.get("detected")) for d in dets],
        det_in_range=[bool(x <= max_range_m) for x in rr],
        intent=series,
        control=control,
        pole_ne_m=pole_ne,
        t0_s=float(start.get("t") or 0.0),
        pos_ned=[r.get("pos_ned") or (math.nan,) * 3 for r in states],
        scene=scene_of_record(scene),
        tick_tzone=[_case_of(r.get("tzone")) for r in ticks],
    )


def _logged_control(data: Any) -> ControlConfig | None:
    """The control config a daemon logged in ``run_start`` (None: absent or not valid now)."""
    if not isinstance(data, Mapping):
        return None
    try:
        return ControlConfig.model_validate(data, strict=False)
    except ValueError:
        return None


def scene_of_record(data: Any) -> Scene | None:
    """The scene of a ``sim_start`` (or ``run_start``) record (None: absent or not readable)."""
    from companiond.sim.scenario import ScenarioError, scene_from_dict

    if not isinstance(data, Mapping) or not data:
        return None
    try:
        return scene_from_dict({k: v for k, v in data.items() if k != "name"}, "sim_start.scene")
    except (ScenarioError, TypeError, ValueError):
        return None


def _case_of(tzone: Any) -> str | None:
    """The T-zone case of a tick record's ``tzone`` (None: not placed)."""
    return str(tzone.get("case")) if isinstance(tzone, Mapping) and tzone.get("case") else None


def is_column_text(text: str) -> bool:
    """Whether a companion STATUSTEXT names a column ("OBST column 2.1m", "POLE now 3.2m"): the
    summary's ``column_texts``."""
    return text.startswith(("OBST ", "POLE "))


def closest_objects_m(sim_log: str | Path) -> dict[str, float]:
    """Per object of the flight's scene (not the ground), the closest its surface came to the
    vehicle's, from the ``.sim.jsonl`` truth: distance less the vehicle radius, negative in
    contact (the scene as ``sim_start`` recorded it, i.e. where it stood in the autopilot's
    frame)."""
    from companiond.sim.scenario import scene_from_dict
    from companiond.sim.vehicle import SceneGeometry

    recs = read_jsonl(sim_log)
    start = next((r for r in recs if r.get("event") == "sim_start"), None)
    if start is None or not isinstance(start.get("scene"), Mapping):
        return {}
    radius = float(start.get("vehicle_radius_m") or 0.0)
    geo = SceneGeometry(scene_from_dict(start["scene"], where=f"{sim_log}: sim_start.scene"))
    best: dict[str, float] = {}
    for r in recs:
        pos = r.get("pos_ned") if r.get("event") == "sim_state" else None
        if not isinstance(pos, list) or len(pos) != 3:
            continue
        for name, d in geo.distances((float(pos[0]), float(pos[1]), float(pos[2]))).items():
            if name != "ground":
                best[name] = min(best.get(name, math.inf), d - radius)
    return {k: round(v, 4) for k, v in sorted(best.items())}


def format_summary(s: Mapping[str, Any]) -> str:
    """The human-readable summary ``companiond sitl`` prints."""
    b = s["breaches"]
    tis = ", ".join(f"{k} {v:.1f} s" for k, v in s["time_in_state_s"].items()) or "-"
    rate = s.get("detection_rate")
    mc = s.get("min_clearance_m")
    lines = [
        f"scenario          {s['scenario']}  (law {s['law']}, r_z {s['protection_radius_m']} m)",
        f"duration          {s['duration_s']:.1f} s",
        f"time in state     {tis}",
        f"min range         {_fmt(s.get('min_range_m'))} m (to the pole centreline)",
        f"min clearance     {_fmt(mc)} m (to the pole surface, vehicle radius included)",
        f"breaches of r_z   {b['count']} (deepest {b['deepest_m']:.3f} m, "
        f"longest {b['longest_s']:.2f} s)",
        f"contacts          {s['contacts']}"
        + (f" ({', '.join(s['contact_objects'])})" if s.get("contact_objects") else ""),
        f"detection rate    {'-' if rate is None else f'{100 * rate:.1f} %'} "
        f"({s.get('detections_in_range', 0)} results with the pole in range, "
        f"{s.get('detections', 0)} in all)",
    ]
    near = s.get("min_clearance_by_object_m")
    if near and not s.get("closest_m"):  # the per-object line below when there is one
        lines.append(
            "closest           "
            + ", ".join(f"{k} {v:.2f} m" for k, v in near.items())
            + " (surface to surface, vehicle radius included)"
        )
    tz = s.get("tzone")
    if tz and tz.get("enabled") is False:
        lines.append(
            f"wire box          entered {tz['breaches']} time(s) under Inspect, deepest "
            f"{tz['deepest_m']:.3f} m (not protected: control.tzone.enabled is false)"
        )
    elif tz:
        cases = ", ".join(f"{k} {v:.1f} s" for k, v in (s.get("tzone_case_s") or {}).items())
        lines.append(
            f"T-zone breaches   {tz['breaches']} (deepest {tz['deepest_m']:.3f} m; started or "
            f"flown in by hand {tz['start_inside_m']:.2f} m deep); placed: {cases or 'never'}"
        )
    if s.get("closest_m"):
        near = ", ".join(f"{k} {v:.2f} m" for k, v in s["closest_m"].items())
        lines.append(f"closest           {near} (surface to surface, vehicle radius included)")
    if s.get("column_texts"):
        said = ", ".join(f'{t:.1f} s "{x}"' for t, x in s["column_texts"][:6])
        more = len(s["column_texts"]) - 6
        lines.append(f"GCS told          {said}" + (f" (+{more})" if more > 0 else ""))
    if s.get("autopilot_proximity_reports"):
        lines.append(
            f"autopilot prox    {s['autopilot_proximity_reports']} DISTANCE_SENSOR faces "
            f"with an obstacle; nearest {s['autopilot_proximity_min_m']:.2f} m at "
            f"{s['autopilot_proximity_min_face_deg']} deg, "
            f"t {s['autopilot_proximity_min_t_s']:.1f} s"
        )
    if "intent_delivered" in s:
        it = s.get("intent_delivered")
        defl = float(s.get("deflected_s") or 0.0)
        stalled = float(s.get("stalled_s") or 0.0)
        share = f"{100.0 * stalled / defl:.1f} %" if defl > 0.0 else "-"
        lines.append(
            f"intent delivered  {'-' if it is None else f'{100.0 * it:.1f} %'} of the "
            f"deliverable request ({s.get('intent_asked_m', 0.0):.1f} m asked, States 1-3)"
        )
        lines.append(
            f"stalled           {stalled:.2f} s ({share} of {defl:.1f} s with the stick "
            "deflected > 30 %)"
        )
        held = fm.format_held_by(s.get("stalled_by_s"))
        if held:
            lines.append(f"  held by         {held}")
        lost = fm.format_not_delivered(
            s.get("intent_lost_m"), float(s.get("intent_asked_m") or 0.0)
        )
        if lost:
            lines.append(f"  not delivered   {lost} (of the deliverable request)")
    segs = s.get("segments") or []
    if segs:
        lines.append(
            "stick segments    t (s)        stick (m/s)     asked  flown  along   arc  range (m)"
        )
        for g in segs:
            arc = "-" if g.get("arc_deg") is None else f"{g['arc_deg']:+.0f}"
            lines.append(
                f"                  {g['start_s']:5.1f}-{g['end_s']:5.1f}  "
                f"({g['stick_m_s'][0]:+.2f}, {g['stick_m_s'][1]:+.2f})  "
                f"{g['asked_m']:5.1f}  {g['flown_m']:5.1f}  {g['along_m']:5.1f}  {arc:>4}  "
                f"{_fmt(g.get('range_min_m'))}..{_fmt(g.get('range_max_m'))}"
            )
    return "\n".join(lines)


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def flatten(s: Mapping[str, Any]) -> dict[str, Any]:
    """One CSV row from a summary (nested keys joined with ``_``)."""
    row: dict[str, Any] = {}
    for k, v in s.items():
        if k == "segments":
            continue  # per-segment detail: the JSON summary has it, a CSV row cannot
        if isinstance(v, Mapping):
            for k2, v2 in v.items():
                row[f"{k}_{k2}"] = v2
        elif isinstance(v, list | tuple):
            row[k] = ";".join(str(x) for x in v)
        else:
            row[k] = v
    for key in STATE_KEYS.values():
        row.setdefault(f"time_in_state_s_{key}", 0.0)
    return row


def aggregate(rows: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """The campaign table for one law: breach rate, deepest breach, clearance percentiles,
    contacts, detection rate."""
    rows = list(rows)
    n = len(rows)
    if n == 0:
        return {"flights": 0}
    deep = np.array([float(r["breaches_deepest_m"]) for r in rows])
    cnt = np.array([int(r["breaches_count"]) for r in rows])
    clr = np.array(
        [
            math.nan if r["min_clearance_m"] in (None, "") else float(r["min_clearance_m"])
            for r in rows
        ]
    )
    con = np.array([int(r["contacts"]) for r in rows])
    det = np.array(
        [
            math.nan if r["detection_rate"] in (None, "") else float(r["detection_rate"])
            for r in rows
        ]
    )
    pct = fm.percentiles(clr, (1.0, 5.0, 50.0)) or {}
    out: dict[str, Any] = {
        "flights": n,
        "breach_rate": round(float(np.mean(cnt > 0)), 4),
        "breaches_over_0.1m": int(np.sum(deep > 0.1)),
        "deepest_breach_m": round(float(np.max(deep)), 4),
        "breach_depth_p95_m": round(float(np.percentile(deep, 95)), 4),
        "min_clearance_m": round(float(np.nanmin(clr)), 4) if np.isfinite(clr).any() else None,
        "min_clearance_p1_m": _r(pct.get("p1")),
        "min_clearance_p5_m": _r(pct.get("p5")),
        "min_clearance_p50_m": _r(pct.get("p50")),
        "contacts": int(con.sum()),
        "flights_with_contact": int(np.sum(con > 0)),
        "detection_rate_mean": round(float(np.nanmean(det)), 4) if np.isfinite(det).any() else None,
    }
    out.update(aggregate_intent(rows))
    out.update(aggregate_tzone(rows))
    if rows and "breach_deepest_pole_known_m" in rows[0]:
        known = np.array([float(r["breach_deepest_pole_known_m"]) for r in rows])
        lost = np.array([float(r["breach_deepest_after_loss_m"]) for r in rows])
        out["deepest_breach_pole_known_m"] = round(float(np.max(known)), 4)
        out["breaches_over_0.1m_pole_known"] = int(np.sum(known > 0.1))
        out["deepest_breach_after_loss_m"] = round(float(np.max(lost)), 4)
        out["breaches_over_0.1m_after_loss"] = int(np.sum(lost > 0.1))
    return out


def _cell(r: Mapping[str, Any], key: str) -> float:
    v = r.get(key)
    return math.nan if v in (None, "") else float(v)


def aggregate_tzone(rows: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """The T-zone over flights (empty when no flight had a crossarm in its scene): contacts per
    object, flights with a true wire-box breach deeper than 0.1 m under Inspect and the deepest,
    and in how many flights each placement case (docs/control.md, "T-zone") held at some time
    (``tzone_never``: the T never placed)."""
    rows = [r for r in rows if r.get("tzone_breaches") not in (None, "")]
    if not rows:
        return {}
    deep = np.array([_cell(r, "tzone_deepest_m") for r in rows])
    deep = np.where(np.isfinite(deep), deep, 0.0)
    out: dict[str, Any] = {
        f"contacts_{k}": int(sum(int(_cell(r, f"contacts_by_object_{k}") or 0) for r in rows))
        for k in CONTACT_KINDS
    }
    out["tzone_breaches_over_0.1m"] = int(np.sum(deep > 0.1))
    out["tzone_deepest_m"] = round(float(np.max(deep)), 4)
    placed = np.zeros(len(rows), dtype=bool)
    for case in CASES:
        s = np.array([_cell(r, f"tzone_case_s_{case}") for r in rows])
        has = np.isfinite(s) & (s > 0.0)
        placed |= has
        out[f"tzone_flights_{case}"] = int(np.sum(has))
    out["tzone_flights_never"] = int(np.sum(~placed))
    # the table's combined lines
    out["contacts_by_object"] = " / ".join(str(out[f"contacts_{k}"]) for k in CONTACT_KINDS)
    out["tzone_flights_other"] = " / ".join(
        str(out[f"tzone_flights_{k}"]) for k in ("operator", "swept", "never")
    )
    return out


def aggregate_intent(rows: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Usability over flights: delivered over asked summed over the flights (each flight weighs
    its asked path), the 10th percentile of the flights' ``intent_delivered``, and the stalled
    time over the time with the stick deflected, summed (empty when the rows have none)."""
    rows = [r for r in rows if r.get("intent_asked_m") not in (None, "")]
    if not rows:
        return {}
    asked = np.array([float(r["intent_asked_m"]) for r in rows])
    got = np.array([float(r.get("intent_delivered_m") or 0.0) for r in rows])
    per = np.array(
        [
            math.nan if r.get("intent_delivered") in (None, "") else float(r["intent_delivered"])
            for r in rows
        ]
    )
    stalled = np.array([float(r.get("stalled_s") or 0.0) for r in rows])
    defl = np.array([float(r.get("deflected_s") or 0.0) for r in rows])
    fin = per[np.isfinite(per)]
    # the stalled share split by cause (fm.STALL_CAUSES), each over the same deflected time;
    # rows of an older campaign without the split leave it out
    by: dict[str, Any] = {}
    if defl.sum() > 0 and any(r.get("stalled_by_s_none") not in (None, "") for r in rows):
        for k in fm.STALL_CAUSES:
            cell = np.array([_cell(r, f"stalled_by_s_{k}") for r in rows])
            by[f"stalled_share_{k}"] = round(float(np.nansum(cell) / defl.sum()), 4)
    if asked.sum() > 0 and any(r.get("intent_lost_m_none") not in (None, "") for r in rows):
        for k in fm.STALL_CAUSES:
            cell = np.array([_cell(r, f"intent_lost_m_{k}") for r in rows])
            by[f"intent_lost_{k}"] = round(float(np.nansum(cell) / asked.sum()), 4)
    return {
        **by,
        "intent_delivered": round(float(got.sum() / asked.sum()), 4) if asked.sum() > 0 else None,
        "intent_delivered_p10": round(float(np.percentile(fin, 10)), 4) if fin.size else None,
        "intent_delivered_min": round(float(np.min(fin)), 4) if fin.size else None,
        "stalled_s": round(float(stalled.sum()), 2),
        "stalled_share": round(float(stalled.sum() / defl.sum()), 4) if defl.sum() > 0 else None,
        "stalled_s_max": round(float(stalled.max()), 2),
    }


def sim_state_record(
    t: float,
    truth: Any,
    range_true_m: float,
    pole_radius_m: float | None,
    vehicle_radius_m: float,
    mode: int,
    wind_ned: Sequence[float] | None = None,
) -> dict[str, Any]:
    """One ``sim_state`` truth record (docs/log-format.md, "SITL truth"), as both runners write it.

    ``truth`` is the vehicle's true state (``pos``, ``vel``, ``yaw_rad``), ``mode`` the simulated
    autopilot's custom_mode; ``clearance_m`` is
    range minus pole radius minus vehicle radius (None without a pole).
    """
    rec: dict[str, Any] = {
        "event": "sim_state",
        "t": round(t, 4),
        "pos_ned": [round(x, 4) for x in truth.pos],
        "vel_ned": [round(x, 4) for x in truth.vel],
        "yaw_rad": round(truth.yaw_rad, 5),
        "range_true_m": round(range_true_m, 4),
        "clearance_m": None
        if pole_radius_m is None
        else round(range_true_m - pole_radius_m - vehicle_radius_m, 4),
    }
    if wind_ned is not None:
        rec["wind_ned"] = [round(x, 3) for x in wind_ned]
    rec["mode"] = mode
    return rec
