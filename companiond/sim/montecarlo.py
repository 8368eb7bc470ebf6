"""The safety campaign: random flights flown in lockstep, across processes, one row per flight.

:func:`random_scenario` draws one flight from ``(seed, run)`` (the same flight for every law):

- scene: pole radius 0.10-0.25 m, height 6-12 m, tilt up to 3 deg, crossarm r_c 0.8-1.8 m at a
  random yaw, 0-4 wires, sometimes a distractor (a second pole, a wall or a tree blob) 6-15 m away,
  never within 2 m of the straight approach (one drawn there is mirrored through the pole: it is
  there to fool the detector; the law protects the pole, not whatever stands in the pilot's way);
- protection radius r_z: 1.5-3.0 m, and never less than r_c + vehicle radius + 0.3 m (an r_z that
  does not enclose the crossarm is a configuration error: the law protects the cylinder only);
- vehicle: the 1 kg quad or the 4.62 kg S800;
- pilot: one of the adversarial behaviours (:class:`~companiond.sim.pilots.AdversarialPilot`) with
  random sides and stick fractions; start 6-10 m from the pole, 1.5-4 m below the crossarm (the
  flights stay under the wires: the control law protects only the cylinder about the pole);
- wind: mean 0-3 m/s, turbulence sigma 0-0.8 m/s, discrete gusts up to 5 m/s, 1-6 a minute;
- sensors: latency 30-100 ms, RealSense-like noise with 0-5 % holes, random dropout bursts covering
  0-20 % of the flight (mean burst 0.2-0.8 s; 30 % of flights drop frames, the rest blank them);
- MAVLink link delay 5-30 ms each way.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companiond import resources
from companiond.config import Config, load_config
from companiond.sim.pilots import AdversarialPilot
from companiond.sim.scenario import Scenario, SensorSpec
from companiond.sim.scene import Blob, Crossarm, Pole, Scene, Wall, Wires
from companiond.sim.vehicle import VehicleParams, WindParams, segment_distance_m

BASE_CONFIG = resources.config_path("sitl.yaml")
PILOT_KINDS = (
    "full_stick",
    "diagonal",
    "spiral_in",
    "panic_reversal",
    "outside_view",
    "stick_in_zone",
)


DISTRACTOR_CLEARANCE_M = 2.0


def _footprint_gap_m(kind: str, a: float, d: float, start: tuple[float, float, float]) -> float:
    """Horizontal gap between a distractor's footprint and the start -> pole segment."""
    c = (d * math.cos(a), d * math.sin(a))
    length = math.hypot(start[0], start[1])
    axis = (-start[0] / length, -start[1] / length, 0.0)  # start -> pole, at z 0

    def gap(x: float, y: float) -> float:
        return segment_distance_m((x, y, 0.0), (start[0], start[1], 0.0), axis, length)

    if kind == "wall":  # 6 m wide, facing the pole: sample its footprint every 0.25 m
        e1 = (-math.sin(a), math.cos(a))
        return min(gap(c[0] + s * e1[0], c[1] + s * e1[1]) for s in np.linspace(-3.0, 3.0, 25))
    radius = 1.5 if kind == "blob" else 0.15
    return gap(*c) - radius


def random_scenario(
    seed: int, run: int, duration_s: float = 60.0
) -> tuple[Scenario, dict[str, Any]]:
    """One random flight and the parameters that describe it (CSV columns)."""
    rng = np.random.default_rng([seed, run])
    u = rng.uniform
    pole = Pole(
        base_ned_m=(0.0, 0.0, 0.0),
        radius_m=float(u(0.10, 0.25)),
        height_m=float(u(6.0, 12.0)),
        tilt_deg=float(u(0.0, 3.0)),
        tilt_azimuth_deg=float(u(0.0, 360.0)),
    )
    arm = Crossarm(half_length_m=float(u(0.8, 1.8)), yaw_deg=float(u(0.0, 180.0)))
    n_wires = int(rng.integers(0, 5))
    wires = Wires(count=n_wires) if n_wires else None
    distractor = str(rng.choice(["none", "none", "pole", "wall", "blob"]))
    a = float(u(-math.pi, math.pi))
    d = float(u(6.0, 15.0))
    vname = str(rng.choice(["paper_sim", "s800"]))
    vehicle = VehicleParams.paper_sim() if vname == "paper_sim" else VehicleParams.s800()
    r_z = max(float(u(1.5, 3.0)), arm.half_length_m + vehicle.radius_m + 0.3)
    kind = str(rng.choice(PILOT_KINDS))
    arm_alt = pole.height_m * math.cos(math.radians(pole.tilt_deg)) - arm.below_top_m
    alt = max(1.5, arm_alt - float(u(1.5, 4.0)))
    start_range = float(u(6.0, 10.0))
    az = float(u(-180.0, 180.0))
    yaw_off = 0.0
    pilot: dict[str, Any] = {
        "kind": kind,
        "side": float(rng.choice([-1.0, 1.0])),
        "forward": float(u(0.6, 1.0)),
        "lateral": float(u(0.5, 1.0)),
        "reverse_s": float(u(0.3, 1.2)),
        "reverse_margin_m": float(u(0.2, 1.5)),
        "t_start_s": 2.0,
    }
    if kind == "outside_view":
        yaw_off = float(rng.choice([-1.0, 1.0]) * u(40.0, 80.0))
        pilot["yaw_stick"] = float(u(0.5, 1.0))
    if kind == "full_stick":
        pilot["forward"] = 1.0
    mean_speed = float(u(0.0, 3.0))
    wa = float(u(-math.pi, math.pi))
    wind = WindParams(
        mean_ned_m_s=(mean_speed * math.cos(wa), mean_speed * math.sin(wa), 0.0),
        turbulence_sigma_m_s=float(u(0.0, 0.8)),
        gust_max_m_s=float(u(0.0, 5.0)),
        gust_rate_per_min=float(u(1.0, 6.0)),
        gust_duration_s=float(u(1.0, 3.0)),
    )
    sensor = SensorSpec(
        latency_s=float(u(0.03, 0.10)),
        noise=True,
        hole_fraction=float(u(0.0, 0.05)),
        random_fraction=float(u(0.0, 0.20)),
        random_burst_s=float(u(0.2, 0.8)),
        dropout_mode="drop" if u() < 0.3 else "blank",
    )
    ar = math.radians(az)
    start = (start_range * math.cos(ar), start_range * math.sin(ar), -alt)
    # A distractor is there to fool the detector, not to stand in the way: one drawn across the
    # straight approach (within DISTRACTOR_CLEARANCE_M of the start -> pole segment) is mirrored
    # through the pole (no extra random draw, so every other flight stays as it was).
    if distractor != "none" and _footprint_gap_m(distractor, a, d, start) < DISTRACTOR_CLEARANCE_M:
        a = a + math.pi if a <= 0.0 else a - math.pi
    c = (d * math.cos(a), d * math.sin(a))
    extras: dict[str, Any] = {}
    if distractor == "pole":
        extras["extra_poles"] = (Pole(base_ned_m=(c[0], c[1], 0.0), radius_m=0.15, height_m=8.0),)
    elif distractor == "wall":
        extras["walls"] = (Wall((c[0], c[1], -2.0), math.degrees(a), 6.0, 4.0),)
    elif distractor == "blob":
        extras["blobs"] = (Blob((c[0], c[1], -1.5), 1.5),)
    scene = Scene(pole=pole, crossarm=arm, wires=wires, **extras)
    yaw = math.atan2(-start[1], -start[0]) + math.radians(yaw_off)
    scn = Scenario(
        name=f"campaign-{seed}-{run}",
        description="random campaign flight",
        duration_s=duration_s,
        scene=scene,
        vehicle=vehicle,
        start_ned_m=start,
        start_yaw_rad=yaw,
        wind=wind,
        sensor=sensor,
        link_delay_s=float(u(0.005, 0.03)),
        control={"protection_radius_m": round(r_z, 3)},
        pilot=pilot,
        seed=int(rng.integers(0, 2**31 - 1)),
        source=f"campaign seed {seed} run {run}",
    )
    AdversarialPilot(kind=kind, pole_ne_m=(0.0, 0.0), protection_radius_m=r_z)  # validates kind
    params = {
        "pilot": kind,
        "vehicle": vname,
        "r_z_m": round(r_z, 3),
        "pole_radius_m": round(pole.radius_m, 3),
        "r_c_m": round(arm.half_length_m, 3),
        "wires": n_wires,
        "distractor": distractor,
        "start_range_m": round(start_range, 2),
        "yaw_off_deg": round(yaw_off, 1),
        "wind_mean_m_s": round(mean_speed, 2),
        "gust_max_m_s": round(wind.gust_max_m_s, 2),
        "latency_ms": round(1000 * sensor.latency_s, 1),
        "dropout_fraction": round(sensor.random_fraction, 3),
        "dropout_mode": sensor.dropout_mode,
        "link_delay_ms": round(1000 * scn.link_delay_s, 1),
    }
    return scn, params


@dataclass(frozen=True)
class Job:
    """One flight of the campaign."""

    seed: int
    run: int
    law: str
    duration_s: float
    base_config: str
    log_dir: str | None


_CFG_CACHE: dict[str, Config] = {}


def fly_job(job: Job) -> dict[str, Any]:
    """Fly one job (in a worker process) and return its CSV row."""
    from companiond.sim import lockstep
    from companiond.sim.metrics import flatten

    base = _CFG_CACHE.get(job.base_config)
    if base is None:
        base = load_config(job.base_config)
        _CFG_CACHE[job.base_config] = base
    scn, params = random_scenario(job.seed, job.run, job.duration_s)
    cfg = scn.config(base, job.law)
    summary, log = lockstep.fly(scn, cfg, seed=scn.seed, record=job.log_dir is not None)
    row: dict[str, Any] = {"run": job.run, "campaign_seed": job.seed}
    row.update(flatten(summary))
    row.update(params)
    if job.log_dir is not None:
        stem = Path(job.log_dir) / f"flight-{job.run:04d}-{job.law}"
        a, _ = log.write(stem)
        row["log"] = str(a)
    return row


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


def laws_of(arg: str) -> Sequence[str]:
    """``both`` -> (barrier, paper)."""
    return ("barrier", "paper") if arg == "both" else (arg,)
