"""In-process lockstep SITL on simulated time: no sockets, no wall clock, the daemon's own code.

One flight drives the SAME :class:`~companiond.adapters.mavlink.codec.ControllerLink` (the
controller behind the MAVLink codec), :class:`companiond.core.perception.detector.Detector` and
renderer (:func:`companiond.sim.render.render_rig`) as ``companiond run`` / ``companiond sitl``,
against the :class:`~companiond.sim.autopilot.AutopilotCore` (the simulated autopilot's logic
without its MAVLink endpoint). The two exchange pymavlink message objects in memory instead of
bytes; everything else is what flies. Time advances in 5 ms steps; inside each the autopilot and
vehicle run at 400 Hz. Delays modelled: camera capture-to-detection latency (``sensor.latency_s``,
frames delivered then) and the MAVLink link delay both ways (``link_delay_s``).

Per step: the pilot's sticks -> the receiver channels; due messages from the daemon -> the
autopilot; the autopilot's telemetry -> the daemon's codec (after the link delay); camera captures
at ``sensor.rate_hz`` rendered from the true pose, delivered after the latency to the detector; a
control tick at ``service.control_rate_hz`` and whenever the controller's next scheduled setpoint
is due, as the daemon's timer does; truth (range, clearance, contacts) sampled at 100 Hz.
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from companiond.adapters.mavlink.codec import ControllerLink, Emission
from companiond.config import Config
from companiond.controller.events import CameraFrame, Detection, Event, Tick
from companiond.core.types import DepthFrame, PoleObservation, VehicleState
from companiond.sim.autopilot import AutopilotCore, AutopilotParams
from companiond.sim.metrics import IntentSeries, is_column_text, sim_state_record, summarize
from companiond.sim.pilots import RcEncoder
from companiond.sim.scenario import Scenario, dropout_schedule, in_dropout
from companiond.sim.vehicle import ContactMonitor, Vehicle, Wind, horizontal_range_m

STEP_S = 0.005
RADIO_PERIOD_S = 0.02  # RC frames at 50 Hz
TRUTH_RATE_HZ = 100.0
SIM_LOG_RATE_HZ = TRUTH_RATE_HZ  # every truth sample: the summary is what the log recomputes

DetectFn = Callable[[Sequence[DepthFrame | None], float, float, float], PoleObservation]


@dataclass
class FlightLog:
    """What a lockstep flight recorded (kept in memory; :meth:`write` puts it on disk)."""

    daemon: list[dict[str, Any]] = field(default_factory=list)
    sim: list[dict[str, Any]] = field(default_factory=list)

    def write(self, stem: Path) -> tuple[Path, Path]:
        """``<stem>.jsonl`` (daemon-format records) and ``<stem>.sim.jsonl`` (truth)."""
        stem.parent.mkdir(parents=True, exist_ok=True)
        a, b = stem.with_suffix(".jsonl"), stem.with_suffix(".sim.jsonl")
        for path, recs in ((a, self.daemon), (b, self.sim)):
            with open(path, "w", encoding="utf-8") as fh:
                for r in recs:
                    fh.write(json.dumps(r, separators=(",", ":")) + "\n")
        return a, b


def scene_record(scn: Scenario) -> dict[str, Any]:
    """The scene as JSON (``sim_start.scene``, ``run_start.scene``)."""
    return json.loads(json.dumps(asdict(scn.scene)))


LOSS_WINDOW_S = 2.0


def breach_causes(
    t: Sequence[float], r: Sequence[float], states: Sequence[int], r_z: float
) -> dict[str, Any]:
    """Split the breaches by what the daemon knew: a breach is *after a loss* when the daemon was
    in Manual or State 1 (no pole known: the request passes unchanged) at any sample from
    ``LOSS_WINDOW_S`` before it to its end; otherwise the law had the pole all along."""
    from companiond.core import flight_metrics as fm

    known, lost, n_lost = 0.0, 0.0, 0
    for b in fm.breaches(t, r, r_z) if len(t) else []:
        i0 = int(np.searchsorted(t, b.start_s - LOSS_WINDOW_S))
        i1 = int(np.searchsorted(t, b.end_s, side="right"))
        if any(s in (0, 1) for s in states[i0:i1]):
            lost, n_lost = max(lost, b.depth_m), n_lost + 1
        else:
            known = max(known, b.depth_m)
    return {
        "breach_deepest_pole_known_m": round(known, 4),
        "breach_deepest_after_loss_m": round(lost, 4),
        "breaches_after_loss": n_lost,
    }


class LockstepLink:
    """The daemon as the lockstep runner drives it: message objects and events in, what the
    daemon would send and log out. Simulated seconds are the service clock and its uptime."""

    def __init__(self, cfg: Config) -> None:
        self.link = ControllerLink(cfg)
        self.controller = self.link.controller

    def message(self, msg: Any, t_s: float) -> Emission:
        """A message from the autopilot arriving at ``t_s``."""
        return self.link.on_message(msg, t_s, int(t_s * 1000.0))

    def event(self, event: Event) -> Emission:
        """A camera frame, a detection or a tick."""
        return self.link.on_event(event, int(event.time_s * 1000.0))


def sensor_noise(scn: Scenario) -> Any:
    """The scenario's depth noise. A reduced render resolution stands in for the flight camera
    (``sensor.flight_width`` px wide), so the disparity noise is the flight camera's:
    ``subpixel_px`` is scaled by the resolution factor (sigma_z = z^2 subpixel / (fx B) then
    matches the flight camera's)."""
    from companiond.sim.render import DepthNoise

    s = scn.sensor
    if not s.noise:
        return DepthNoise.off()
    scale = 1.0 if s.width is None else s.width / s.flight_width
    return DepthNoise(
        subpixel_px=0.08 * min(1.0, scale),
        hole_fraction=s.hole_fraction,
        speckle_fraction=s.speckle_fraction,
    )


def scenario_vehicle(scn: Scenario, seed: int) -> Vehicle:
    """The scenario's vehicle at its start, in its wind and gusts (the wind's noise drawn from
    ``seed + 1``): the same vehicle for every flight of ``scn`` with that seed."""
    wind = Wind(scn.wind, np.random.default_rng(seed + 1))
    for t_g, vec, dur in scn.gusts:
        wind.add_gust(t_g, vec, dur)
    return Vehicle(scn.vehicle, scn.start_ned_m, scn.start_yaw_rad, wind)


def fly(
    scn: Scenario,
    cfg: Config,
    seed: int = 0,
    record: bool = True,
    detect: DetectFn | None = None,
    ap_params: AutopilotParams | None = None,
    truth_detect: bool | None = None,
) -> tuple[dict[str, Any], FlightLog]:
    """Fly one scenario in lockstep with the daemon config ``cfg`` (already the scenario's, see
    :meth:`Scenario.config`); return the summary and the logs (``record`` False keeps only what
    the summary needs).

    ``truth_detect`` (None: ``service.camera_source.truth_detector`` of ``cfg``): perception is
    :class:`~companiond.sim.truth_detector.TruthDetector` at the true pose of each capture
    instead of the detector on rendered frames (nothing is rendered; a capture in a dropout
    burst is seen as no frames); ``detect`` is then ignored."""
    from companiond.sim.render import DepthRenderer, render_rig

    if truth_detect is None:
        truth_detect = cfg.service.camera_source.truth_detector

    truth_pose: dict[float, VehicleState | None] = {}  # capture time -> true pose (truth_detect)
    if truth_detect:
        from companiond.sim.truth_detector import TruthDetector

        truth = TruthDetector(scn.scene, cfg.perception)

        def detect(frames: Sequence[DepthFrame | None], r: float, p: float, t: float) -> Any:
            pose = truth_pose.pop(t, None)
            if pose is None:
                return truth.detect([None] * len(frames), r, p, time_s=t)
            return truth.at(pose).detect(frames, r, p, time_s=t)

    elif detect is None:
        from companiond.core.control.wires import wires_wanted
        from companiond.core.perception.detector import Detector

        det = Detector(cfg.perception, wires=wires_wanted(cfg.control))

        def detect(frames: Sequence[DepthFrame | None], r: float, p: float, t: float) -> Any:
            return det.detect(frames, r, p, time_s=t)

    law = cfg.control.law
    r_z = cfg.control.protection_radius_m
    rng = np.random.default_rng(seed)
    vehicle = scenario_vehicle(scn, seed)
    ap = ap_params or AutopilotParams()
    core = AutopilotCore(vehicle, ap)
    link = LockstepLink(cfg)
    ctl = link.controller
    enc = RcEncoder(cfg.rc, ap)
    pilot = scn.make_pilot(r_z)
    renderers = [DepthRenderer(c) for c in cfg.perception.cameras]
    noise = sensor_noise(scn)
    bursts = dropout_schedule(scn.sensor, scn.duration_s, seed + 2)
    contacts = ContactMonitor(scn.scene, scn.vehicle.radius_m)
    pole_r = scn.scene.pole.radius_m if scn.scene.pole is not None else None
    max_range = max(c.max_range_m for c in cfg.perception.cameras)
    n_cams = len(cfg.perception.cameras)
    log = FlightLog()
    link_delay = scn.link_delay_s
    to_daemon: deque[tuple[float, Any]] = deque()
    to_ap: deque[tuple[float, Any]] = deque()
    frames_due: deque[tuple[float, float, list[DepthFrame]]] = deque()
    cam_period = 1.0 / scn.sensor.rate_hz
    latency = scn.sensor.latency_s
    next_cap = 0.0
    ctl_period = 1.0 / cfg.service.control_rate_hz
    next_tick = 0.0
    truth_period = 1.0 / TRUTH_RATE_HZ
    next_truth = 0.0
    next_radio = 0.0
    log_every = round(TRUTH_RATE_HZ / SIM_LOG_RATE_HZ)
    n_truth = 0
    sim_t: list[float] = []
    sim_r: list[float] = []
    sim_state: list[int] = []
    sim_pos: list[tuple[float, float, float]] = []
    tick_tz: list[str | None] = []  # each tick's T-zone case
    tick_t: list[float] = []
    tick_s: list[int] = []
    det_t: list[float] = []
    det_hit: list[bool] = []
    det_in: list[bool] = []
    cap_range: dict[float, float] = {}
    setpoints = 0
    column_texts: list[list[Any]] = []  # the STATUSTEXTs naming columns, [t, text]
    frame_no = 0
    intent = IntentSeries(n_cameras=n_cams)  # per truth sample: newest tick, true motion
    last_tick: dict[str, Any] | None = None

    if record:
        log.sim.append(
            {
                "event": "sim_start",
                "t": 0.0,
                "scenario": scn.name,
                "law": law,
                "seed": seed,
                "scene": scene_record(scn),
                "vehicle_radius_m": scn.vehicle.radius_m,
                "protection_radius_m": r_z,
                "mode": "lockstep",
            }
        )
        log.daemon.append(
            {
                "event": "run_start",
                "t": 0.0,
                "schema": 1,
                "law": law,
                "protection_radius_m": r_z,
                "control": cfg.control.model_dump(mode="json"),
                "connection": "lockstep",
                "cameras": n_cams,
                "scene": scene_record(scn),
            }
        )

    def route(t: float, em: Emission) -> None:
        """What the daemon would put on the link and in its log, after one input."""
        nonlocal setpoints, last_tick
        for msg in em.messages:
            to_ap.append((t + link_delay, msg))
            if msg.get_type() == "STATUSTEXT":
                text = (
                    msg.text.decode("utf-8", "replace") if isinstance(msg.text, bytes) else msg.text
                )
                if is_column_text(text):
                    column_texts.append([round(t, 2), text])
        setpoints += len(em.setpoints)
        for rec in em.records:
            if rec.event == "tick":
                tick_t.append(rec.time_s)
                tick_s.append(int(rec.fields["state"]))
                tz = rec.fields.get("tzone")
                tick_tz.append(tz.get("case") if isinstance(tz, dict) else None)
                last_tick = rec.as_dict()
                if record:
                    log.daemon.append(last_tick)
            elif record:
                log.daemon.append(rec.as_dict())

    t = 0.0
    end = scn.duration_s
    while t < end - 1e-9:
        # pilot -> receiver, at the radio's 50 Hz frame rate
        if t + 1e-9 >= next_radio:
            next_radio += RADIO_PERIOD_S
            core.set_radio(enc.channels(pilot(t, vehicle.state())))
        # the daemon's messages arriving at the autopilot (its replies go back with the delay)
        while to_ap and to_ap[0][0] <= t + 1e-9:
            for reply in core.handle(to_ap.popleft()[1]):
                to_daemon.append((t + link_delay, reply))
        t_next = min(end, t + STEP_S)
        for tel in core.advance(t_next):
            to_daemon.append((core.time_s + link_delay, tel))
        # telemetry arriving at the daemon (service clock = autopilot clock)
        while to_daemon and to_daemon[0][0] <= t_next + 1e-9:
            ta, tel = to_daemon.popleft()
            route(ta, link.message(tel, ta))
        t = t_next
        pos = tuple(vehicle.truth.pos)
        # camera capture from the true pose
        while next_cap <= t + 1e-9:
            tc = next_cap
            next_cap += cam_period
            truth_range = horizontal_range_m(scn.scene, pos)  # type: ignore[arg-type]
            cap_range[tc] = truth_range
            if in_dropout(bursts, tc):
                if scn.sensor.dropout_mode == "drop":
                    continue
                empty = [np.zeros((c.height, c.width), np.uint16) for c in cfg.perception.cameras]
                frames = [DepthFrame(i, tc, d, frame_no) for i, d in enumerate(empty)]
                if truth_detect:
                    truth_pose[tc] = None  # blank frames: the ideal detector sees nothing either
            elif truth_detect:
                s = vehicle.truth
                truth_pose[tc] = VehicleState(
                    tc, s.pos[0], s.pos[1], s.pos[2], s.vel[0], s.vel[1], s.vel[2],
                    s.roll_rad, s.pitch_rad, s.yaw_rad,
                )  # fmt: skip
                frames = [
                    DepthFrame(i, tc, np.zeros((1, 1), np.uint16), frame_no)
                    for i in range(len(cfg.perception.cameras))
                ]
            else:
                s = vehicle.truth
                frames = render_rig(
                    scn.scene,
                    cfg.perception,
                    s.pos[0],
                    s.pos[1],
                    s.pos[2],
                    s.roll_rad,
                    s.pitch_rad,
                    s.yaw_rad,
                    tc,
                    rng,
                    noise,
                    renderers,
                    frame_no,
                )
            frame_no += 1
            frames_due.append((tc + latency, tc, frames))
        # frames arriving at the detector
        while frames_due and frames_due[0][0] <= t + 1e-9:
            _, tc, frames = frames_due.popleft()
            for f in frames:
                route(t, link.event(CameraFrame(t, f.camera, tc)))
            ok = ctl.cameras_ok(t)
            use = [f if ok[f.camera] else None for f in frames]
            pose = ctl.vehicle(t)
            roll, pitch = (0.0, 0.0) if pose is None else (pose.roll_rad, pose.pitch_rad)
            obs = detect(use, roll, pitch, tc)
            route(t, link.event(Detection(t, obs, tc)))
            det_t.append(tc)
            det_hit.append(bool(obs.detected))
            det_in.append(bool(cap_range.pop(tc, math.inf) <= max_range))
        # control: the daemon's timer, and the controller's scheduled setpoint
        due = ctl.next_wakeup_s
        if t + 1e-9 >= next_tick or (due is not None and t + 1e-9 >= due):
            route(t, link.event(Tick(t)))
            if t + 1e-9 >= next_tick:
                next_tick += ctl_period
        # truth
        if t + 1e-9 >= next_truth:
            next_truth += truth_period
            rq = horizontal_range_m(scn.scene, pos)  # type: ignore[arg-type]
            sim_t.append(t)
            sim_r.append(rq)
            sim_state.append(int(ctl.state))
            sim_pos.append(pos)  # type: ignore[arg-type]
            intent.add(t, last_tick, vehicle.truth.pos, vehicle.truth.vel)
            for c in contacts.check(t, pos):  # type: ignore[arg-type]
                if record:
                    log.sim.append(
                        {"event": "contact", "t": t, "object": c.object, "depth_m": c.depth_m}
                    )
            if record and n_truth % log_every == 0:
                s = vehicle.truth
                log.sim.append(
                    sim_state_record(
                        t, s, rq, pole_r, scn.vehicle.radius_m, core.mode, vehicle.wind_ned
                    )
                )
            n_truth += 1

    # contacts: deepest overlap known only at their end
    contact_recs = contacts.records()
    if record:
        # rewrite contact records with their final depth
        log.sim = [r for r in log.sim if r.get("event") != "contact"]
        log.sim.extend({"event": "contact", **c} for c in contact_recs)
    summary = summarize(
        scenario=scn.name,
        law=law,
        protection_radius_m=r_z,
        pole_radius_m=pole_r,
        vehicle_radius_m=scn.vehicle.radius_m,
        sim_t=sim_t,
        range_true_m=sim_r,
        contacts=contact_recs,
        tick_t=tick_t,
        tick_state=tick_s,
        det_t=det_t,
        det_detected=det_hit,
        det_in_range=det_in,
        intent=intent,
        control=cfg.control,
        pole_ne_m=scn.pole_ne_m() if scn.scene.pole is not None else None,
        pos_ned=sim_pos,
        scene=scn.scene,
        tick_tzone=tick_tz,
        extra={
            "seed": seed,
            "setpoints": setpoints,
            "dropout_bursts": len(bursts),
            "column_texts": column_texts,
            **breach_causes(sim_t, sim_r, sim_state, r_z),
        },
    )
    if record:
        log.sim.append({"event": "sim_end", "t": t, **summary})
        log.daemon.append(
            {
                "event": "run_end",
                "t": t,
                "reason": "scenario end",
                "ticks": len(tick_t),
                "duration_s": t,
            }
        )
    return summary, log
