"""Flights against ArduPilot SITL processes this module starts: one scenario, or campaign flights.

:func:`fly_ardupilot_sitl` is ``companiond sitl --autopilot ardupilot``: a fresh ArduPilot
(:class:`~companiond.sim.ardupilot.ArduPilotSitl`, booted at :data:`BOOT_SPEEDUP` so that the EKF's
~40 simulated seconds cost ~2 s), a cold start, the scenario at the requested speed-up
(SIM_SPEEDUP), a landing, the process stopped whatever happens.

:class:`ArduPilotWorker` owns one ArduPilot per campaign worker process (instance ``k``) across
flights: the vehicle stays airborne between flights and the next flight's scene is placed where it
hovers (:func:`companiond.sim.external.relocate`), so a flight pays no EKF wait, no takeoff and no
landing; only the daemon's start-up, a climb or descent to the start height and a turn. If
ArduPilot dies or a flight fails, the worker starts a fresh one for the next flight.
:func:`fly_ardupilot` flies one campaign flight and returns the row the lockstep campaign's
``fly_job`` returns (same keys, plus the ArduPilot-specific ``wall_s``, ``ekf_error_*`` and
``truth``).
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import math
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond.config import Config
from companiond.errors import CompaniondError
from companiond.sim.ardupilot import ArduPilotSitl, resolve_binary
from companiond.sim.autopilot import AutopilotParams
from companiond.sim.external import (
    FlightResult,
    GcsLink,
    fly_external,
    fly_scenario,
    hover_frames,
    prepare_start,
)
from companiond.sim.pilots import RcEncoder
from companiond.sim.scenario import Scenario
from companiond.sim.vehicle import VehicleParams

BOOT_SPEEDUP = 20.0  # EKF wait, takeoff and positioning; the scenario flies at its own speed-up


def fly_ardupilot_sitl(
    scn: Scenario,
    cfg: Config,
    log_dir: Path,
    binary: Path,
    speedup: float,
    instance: int | None = None,
    quiet: bool = True,
    on_progress: Any = None,
) -> FlightResult:
    """Start ArduPilot, fly ``scn`` from a cold start, land, stop ArduPilot (module docstring).
    The scenario's ``ardupilot_parm`` is loaded after the shipped parameter files.

    Runs its own event loop (call it from synchronous code, the main thread). SIGTERM ends it as
    Ctrl-C does (SystemExit through the ``with``): ArduPilot is stopped, its folder deleted."""
    boot = max(speedup, BOOT_SPEEDUP)
    extra = () if scn.ardupilot_parm is None else (scn.ardupilot_parm,)
    with (
        _sigterm_exits(),
        ArduPilotSitl(binary, instance, speedup=boot, extra_defaults=extra) as sitl,
    ):
        if on_progress is not None:
            on_progress(f"ArduPilot SITL instance {sitl.instance} in {sitl.workdir}")
        try:
            return asyncio.run(
                fly_external(
                    scn,
                    cfg,
                    sitl.gcs_connection,
                    sitl.daemon_connection,
                    log_dir,
                    quiet=quiet,
                    speedup=speedup,
                    ground_speedup=boot,
                    autopilot_cpu_s=sitl.cpu_s,
                    mode_label=f"ardupilot SITL -I {sitl.instance}",
                    on_progress=on_progress,
                )
            )
        except CompaniondError as exc:
            if not sitl.alive():
                raise CompaniondError(f"{exc}; ArduPilot exited: {sitl.output_tail(600)}") from exc
            raise


@contextlib.contextmanager
def _sigterm_exits() -> Iterator[None]:
    """SIGTERM raises SystemExit meanwhile (main thread only; elsewhere nothing changes)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _exit(signum: int, _frame: Any) -> None:
        raise SystemExit(128 + signum)

    old = signal.signal(signal.SIGTERM, _exit)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


class ArduPilotWorker:
    """One ArduPilot SITL kept across the flights of a campaign worker (module docstring).
    ``instance`` None: the first free one at each boot (a worker on a host of its own)."""

    def __init__(
        self,
        instance: int | None,
        speedup: float,
        log_dir: Path,
        binary: Path | None = None,
        ap_params: AutopilotParams | None = None,
    ) -> None:
        self.instance = instance
        self.speedup = speedup
        self.log_dir = log_dir
        self.binary = binary or resolve_binary(None)
        self.ap_params = ap_params or AutopilotParams()
        self.sitl: ArduPilotSitl | None = None
        self.gcs: GcsLink | None = None
        self._runner = asyncio.Runner()
        self.boots = 0
        self.last_timing: dict[str, float] = {}

    def close(self) -> None:
        """Stop ArduPilot and the event loop."""
        self._drop()
        self._runner.close()

    def _drop(self) -> None:
        if self.gcs is not None:
            with contextlib.suppress(Exception):
                self._runner.run(self.gcs.close())
            self.gcs = None
        if self.sitl is not None:
            self.sitl.stop()
            self.sitl = None

    async def _boot(self, cfg: Config) -> None:
        assert self.sitl is not None
        m = cfg.mavlink
        self.gcs = GcsLink(
            self.sitl.gcs_connection, m.target_system, m.target_component, m.own_component
        )
        await self.gcs.start()
        await self.gcs.wait_ready()

    async def _fly(self, scn: Scenario, cfg: Config) -> FlightResult:
        assert self.sitl is not None and self.gcs is not None
        gcs = self.gcs
        t = time.monotonic()
        await gcs.set_param("SIM_SPEEDUP", max(self.speedup, BOOT_SPEEDUP))
        enc = RcEncoder(cfg.rc, self.ap_params)
        _, air = hover_frames(enc, self.ap_params)
        gcs.set_rc(air)
        rel = await prepare_start(gcs, scn, cfg, self.ap_params)
        await gcs.set_param("SIM_SPEEDUP", self.speedup)
        self.last_timing["position_wall_s"] = round(time.monotonic() - t, 2)
        t = time.monotonic()
        res = await fly_scenario(
            gcs, rel, cfg, self.sitl.daemon_connection, self.log_dir,
            mode_label=f"ardupilot SITL -I {self.sitl.instance} (campaign worker)",
            autopilot_cpu_s=self.sitl.cpu_s,
        )  # fmt: skip
        self.last_timing["scenario_wall_s"] = round(time.monotonic() - t, 2)
        return res

    def fly(self, scn: Scenario, cfg: Config) -> FlightResult:
        """Fly one scenario (booting ArduPilot first when there is none or it died)."""
        t0 = time.monotonic()
        self.last_timing = {}
        if self.sitl is None or not self.sitl.alive():
            self._drop()
            self.sitl = ArduPilotSitl(
                self.binary, self.instance, speedup=max(self.speedup, BOOT_SPEEDUP)
            )
            self.sitl.start()
            self.boots += 1
            self._runner.run(self._boot(cfg))
            self.last_timing["boot_wall_s"] = round(time.monotonic() - t0, 2)
        try:
            res = self._runner.run(self._fly(scn, cfg))
        except BaseException:
            self._drop()  # a failed flight leaves the vehicle in an unknown state: start afresh
            raise
        self.last_timing["total_wall_s"] = round(time.monotonic() - t0, 2)
        return res


# --- the campaign on ArduPilot ------------------------------------------------------------------

_WORKERS: dict[int, ArduPilotWorker] = {}
_WORKER_CFG: dict[str, Any] = {}


def _row_extras(res: FlightResult, r_z: float) -> dict[str, Any]:
    """The lockstep row's extra keys, recomputed from the two logs: breaches split by what the
    daemon knew (its state at each truth sample), setpoints sent, dropout bursts."""
    import numpy as np

    from companiond.sim.lockstep import breach_causes
    from companiond.sim.metrics import read_jsonl

    sim = [r for r in read_jsonl(res.sim_log) if r.get("event") == "sim_state"]
    ticks = [r for r in read_jsonl(res.daemon_log) if r.get("event") == "tick"]
    t = [float(r["t"]) for r in sim]
    rng = [float(r["range_true_m"]) for r in sim]
    tt = np.array([float(r["t"]) for r in ticks])
    ts = [int(r["state"]) for r in ticks]
    states = [ts[max(0, int(np.searchsorted(tt, x, side="right")) - 1)] if ts else 0 for x in t]
    return breach_causes(t, rng, states, r_z)


def fly_ardupilot(
    scn: Scenario,
    cfg: Config,
    instance: int,
    speedup: float,
    log_dir: Path | None = None,
    binary: Path | None = None,
) -> dict[str, Any]:
    """Fly one (campaign) scenario on the ArduPilot of ``instance`` in this process, started on
    first use and kept for the next call; returns the summary flattened to a CSV row with the
    lockstep row's keys (``breach_deepest_pole_known_m``, ... and ``seed``, ``setpoints``,
    ``dropout_bursts``). ``log_dir`` None: the flight's logs go to a temporary folder, deleted."""
    import shutil
    import tempfile

    from companiond.sim.metrics import flatten
    from companiond.sim.scenario import dropout_schedule

    tmp = None if log_dir is not None else Path(tempfile.mkdtemp(prefix="companiond-ap-flight-"))
    logs = log_dir if log_dir is not None else tmp
    assert logs is not None
    w = _WORKERS.get(instance)
    if w is None:
        w = ArduPilotWorker(instance, speedup, logs, binary)
        _WORKERS[instance] = w
    w.speedup = speedup
    w.log_dir = logs
    try:
        res = w.fly(scn, cfg)
        summary = dict(res.summary)
        summary.update(_row_extras(res, cfg.control.protection_radius_m))
        summary["seed"] = scn.seed
        summary["setpoints"] = summary.pop("setpoints_sent", 0)
        summary["dropout_bursts"] = len(dropout_schedule(scn.sensor, scn.duration_s, scn.seed + 2))
        summary.update(w.last_timing)
        if tmp is not None:
            for key in ("daemon_log", "sim_log"):
                summary.pop(key, None)
        return flatten(summary)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def fly_ardupilot_job(job: Any) -> dict[str, Any]:
    """One campaign job (:class:`companiond.sim.montecarlo.Job`) on this worker's ArduPilot:
    the row ``fly_job`` returns for the lockstep campaign."""
    from companiond.config import load_config
    from companiond.sim.montecarlo import pilots_label, random_scenario

    base = _WORKER_CFG.get("base")
    if base is None or _WORKER_CFG.get("base_path") != job.base_config:
        base = load_config(job.base_config)
        _WORKER_CFG.update(base=base, base_path=job.base_config)
    scn, params = random_scenario(job.seed, job.run, job.duration_s, job.pilots)
    cfg = scn.config(base, job.law)
    log_dir = None if job.log_dir is None else Path(job.log_dir)
    row: dict[str, Any] = {"run": job.run, "campaign_seed": job.seed}
    row.update(
        fly_ardupilot(
            scn, cfg, _WORKER_CFG.get("instance", 0), _WORKER_CFG.get("speedup", 4.0),
            log_dir, _WORKER_CFG.get("binary"),
        )
    )  # fmt: skip
    row.update(params)
    row["campaign_duration_s"] = job.duration_s
    row["campaign_pilots"] = pilots_label(job.pilots)
    if log_dir is not None:
        row["log"] = row.get("daemon_log")
    return row


# --- the velocity step: ArduPilot's shaping lag beside the simulated vehicle's -------------------

STEP_SPEED_M_S = 2.0  # the daemon's full-stick horizontal speed
STEP_HOLD_S = 6.0
STEP_AFTER_S = 5.0
STEP_RATES_HZ = {
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
    mavlink2.MAVLINK_MSG_ID_SIM_STATE: 50.0,
}


def step_figures(
    t: Sequence[float], v: Sequence[float], x: Sequence[float], speed: float, hold_s: float
) -> dict[str, float]:
    """Figures of a velocity step (``speed`` from t = 0 to ``hold_s``, then zero): the times the
    velocity first reaches 50 % and 95 % of the step, its peak, and after the stop command the
    distance still flown and the time until it is below 0.05 m/s."""
    ta, va, xa = np.asarray(t), np.asarray(v), np.asarray(x)

    def first(mask: Any) -> float:
        idx = np.flatnonzero(mask)
        return float(ta[idx[0]]) if idx.size else math.nan

    on = (ta >= 0.0) & (ta < hold_s)
    after = ta >= hold_s
    i_stop = int(np.searchsorted(ta, hold_s))
    return {
        "t50_s": round(first(on & (va >= 0.5 * speed)), 2),
        "t95_s": round(first(on & (va >= 0.95 * speed)), 2),
        "peak_m_s": round(float(va[on].max()), 3),
        "stop_m": round(float(xa[after].max() - xa[i_stop]), 3),
        "stop_s": round(first(after & (np.abs(va) < 0.05)) - hold_s, 2),
    }


def simulated_velocity_step(
    params: VehicleParams, speed: float = STEP_SPEED_M_S, hold_s: float = STEP_HOLD_S
) -> dict[str, float]:
    """:func:`step_figures` of the simulated vehicle (companiond.sim.vehicle) for the same step."""
    from companiond.sim.vehicle import Vehicle

    veh = Vehicle(params, (0.0, 0.0, -5.0), 0.0)
    t, v, x = [], [], []
    k, dt = 0, 0.01
    while k * dt < hold_s + STEP_AFTER_S:
        veh.set_velocity_request(speed if k * dt < hold_s else 0.0, 0.0, 0.0, 0.0)
        k += 1
        veh.advance(k * dt)
        t.append(k * dt)
        v.append(veh.truth.vel[0])
        x.append(veh.truth.pos[0])
    return step_figures(t, v, x, speed, hold_s)


async def _ardupilot_step(gcs: GcsLink, speed: float, hold_s: float) -> dict[str, float]:
    samples: list[tuple[float, float, float]] = []
    t0 = [math.nan]

    def on_truth(tr: Any) -> None:
        samples.append((tr.time_s - t0[0], tr.vel[0], tr.pos[0]))

    gcs.request_streams(STEP_RATES_HZ)
    gcs.set_velocity_target(0.0, 0.0, 0.0)
    await gcs.until(lambda: _rest(gcs), 30.0, "the vehicle at rest")
    t0[0] = (gcs.time_boot_s or 0.0) + 0.02  # the next sample is the first after the command
    gcs.set_velocity_target(speed, 0.0, 0.0)
    gcs.on_truth = on_truth
    await gcs.until(lambda: (gcs.time_boot_s or 0.0) - t0[0] >= hold_s, hold_s + 10.0, "the step")
    gcs.set_velocity_target(0.0, 0.0, 0.0)
    end = hold_s + STEP_AFTER_S
    await gcs.until(lambda: (gcs.time_boot_s or 0.0) - t0[0] >= end, end + 10.0, "the stop")
    gcs.on_truth = None
    t, v, x = zip(*samples, strict=True)
    return step_figures(t, v, x, speed, hold_s)


def _rest(gcs: GcsLink) -> bool:
    tr = gcs.truth
    return tr is not None and math.sqrt(sum(c * c for c in tr.vel)) < 0.05


def ardupilot_velocity_step(
    binary: Path,
    speed: float = STEP_SPEED_M_S,
    hold_s: float = STEP_HOLD_S,
    cfg: Config | None = None,
    step_speedup: float = 2.0,
) -> dict[str, float]:
    """:func:`step_figures` of ArduPilot itself: a fresh SITL, takeoff to 5 m, GUIDED velocity
    targets (LOCAL_NED, 0x05C7, as the daemon sends them) of ``speed`` north for ``hold_s``, then
    zero; the truth is SIM_STATE at 50 Hz. The step runs at ``step_speedup``: this process's own
    reaction time, multiplied by the speed-up, would otherwise delay the commands in simulated
    time (5 ms of wall time at 20x is 0.1 s)."""
    from companiond import resources
    from companiond.config import load_config

    cfg = cfg or load_config(resources.config_path("sitl.yaml"))
    params = AutopilotParams()
    enc = RcEncoder(cfg.rc, params)
    ground, air = hover_frames(enc, params)

    async def run(sitl: ArduPilotSitl) -> dict[str, float]:
        gcs = GcsLink(sitl.gcs_connection)
        await gcs.start()
        try:
            await gcs.wait_ready()
            await gcs.take_off(5.0, ground, air)
            await gcs.set_param("SIM_SPEEDUP", step_speedup)
            return await _ardupilot_step(gcs, speed, hold_s)
        finally:
            await gcs.close()

    with ArduPilotSitl(binary, speedup=BOOT_SPEEDUP) as sitl:
        return asyncio.run(run(sitl))


# --- the campaign engines' hook: one ArduPilot per worker ----------------------------------------


class CampaignAutopilot:
    """A campaign worker's ArduPilot SITL: the resource the engine hands to each of its flights.

    Made once per worker by the engine (``setup(worker_index)``): the instance number is probed
    free from ``worker_index`` on (other ArduPilots may run on the machine), ArduPilot itself is
    started on the first flight and kept for the next; :meth:`close` stops it when the worker
    retires.
    """

    def __init__(self, worker_index: int, speedup: float, binary: str | None) -> None:
        from companiond.sim.ardupilot import find_free_instance

        self.instance = find_free_instance(worker_index)
        self.speedup = speedup
        self.binary = None if binary is None else Path(binary)

    def close(self) -> None:
        """Stop this worker's ArduPilot."""
        w = _WORKERS.pop(self.instance, None)
        if w is not None:
            w.close()


def ardupilot_worker_setup(speedup: float, binary: str | None) -> Any:
    """The engines' per-worker set-up for an ArduPilot campaign (a picklable callable)."""
    resolve_binary(binary)  # a missing binary: UsageError before any worker starts
    return functools.partial(CampaignAutopilot, speedup=speedup, binary=binary)


def fly_campaign_job(job: Any, autopilot: CampaignAutopilot) -> dict[str, Any]:
    """One campaign job on the worker's ArduPilot: the row ``fly_job`` gives in lockstep."""
    _WORKER_CFG.update(
        instance=autopilot.instance, speedup=autopilot.speedup, binary=autopilot.binary
    )
    return fly_ardupilot_job(job)
