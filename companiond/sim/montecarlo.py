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
  random sides and stick fractions; start 6-10 m from the pole, 1.5-4 m below the crossarm, except
  ``wire_seeker`` (0.6 m under to 0.3 m over the crossarm's axis, at the wires, then across them)
  and ``arm_seeker`` (climbs into the crossarm at the zone): the T-zone's pilots;
- wind: mean 0-3 m/s, turbulence sigma 0-0.8 m/s, discrete gusts up to 5 m/s, 1-6 a minute;
- sensors: latency 30-100 ms, RealSense-like noise with 0-5 % holes, random dropout bursts covering
  0-20 % of the flight (mean burst 0.2-0.8 s; 30 % of flights drop frames, the rest blank them);
- MAVLink link delay 5-30 ms each way.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, is_dataclass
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
# The T-zone's pilots: at the wires' height across them, and up into the crossarm. Not in the
# default set, so that campaign seed S, flight N stays the flight it always was (GOLDEN in
# tests/sim/test_montecarlo.py) and older results files still resume.
TZONE_PILOT_KINDS = ("wire_seeker", "arm_seeker")
PILOT_SETS: dict[str, tuple[str, ...]] = {
    "default": PILOT_KINDS,
    "tzone": TZONE_PILOT_KINDS,
    "all": PILOT_KINDS + TZONE_PILOT_KINDS,
}


def pilot_kinds(spec: str) -> tuple[str, ...]:
    """The pilot kinds a campaign draws from: a set's name (:data:`PILOT_SETS`) or kinds joined
    by ``,`` or ``+`` (each once, in the order given); ValueError naming the valid ones."""
    if spec in PILOT_SETS:
        return PILOT_SETS[spec]
    kinds = tuple(k.strip() for k in spec.replace("+", ",").split(",") if k.strip())
    valid = PILOT_SETS["all"]
    bad = [k for k in kinds if k not in valid]
    if not kinds or bad or len(set(kinds)) != len(kinds):
        raise ValueError(
            f"pilots {spec!r}: a set ({', '.join(PILOT_SETS)}) or distinct kinds from "
            f"{', '.join(valid)}"
        )
    return kinds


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


@dataclass(frozen=True, slots=True)
class Dim:
    """One coordinate of the campaign's scenario space.

    ``lo``/``hi``: a uniform draw in [lo, hi); ``choices``: one of them, equally likely (a value
    listed twice is twice as likely); ``p_first``: the first of two ``choices`` with that
    probability. ``only_for``: drawn only for that pilot kind (otherwise the field keeps its
    default and the (seed, run) stream draws nothing for it). :meth:`draw` is the campaign's
    random draw, :meth:`from_unit` the same distribution as an inverse CDF of ``u`` in [0, 1]
    (what a search moves).
    """

    name: str
    lo: float = 0.0
    hi: float = 1.0
    choices: tuple[Any, ...] = ()
    p_first: float | None = None
    integer: bool = False
    only_for: str | None = None

    def draw(self, rng: np.random.Generator) -> Any:
        """The campaign's draw (the generator calls of the campaign as first released)."""
        if self.p_first is not None:
            return self.choices[0] if rng.uniform() < self.p_first else self.choices[1]
        if self.integer:
            return int(rng.integers(int(self.lo), int(self.hi)))
        if self.choices:
            v = rng.choice(list(self.choices))
            return str(v) if isinstance(self.choices[0], str) else float(v)
        return float(rng.uniform(self.lo, self.hi))

    def from_unit(self, u: float) -> Any:
        """The value at ``u`` in [0, 1] (clipped): uniform dims lo + (hi - lo) u, categorical ones
        by equal slices of [0, 1)."""
        u = min(max(float(u), 0.0), 1.0)
        if self.p_first is not None:
            return self.choices[0] if u < self.p_first else self.choices[1]
        if self.integer:
            n = int(self.hi) - int(self.lo)
            return int(self.lo) + min(int(u * n), n - 1)
        if self.choices:
            return self.choices[min(int(u * len(self.choices)), len(self.choices) - 1)]
        return self.lo + (self.hi - self.lo) * u


# The draws of one campaign flight, in the order the (seed, run) generator makes them.
SPACE: tuple[Dim, ...] = (
    Dim("pole_radius_m", 0.10, 0.25),
    Dim("pole_height_m", 6.0, 12.0),
    Dim("pole_tilt_deg", 0.0, 3.0),
    Dim("pole_tilt_azimuth_deg", 0.0, 360.0),
    Dim("arm_half_length_m", 0.8, 1.8),
    Dim("arm_yaw_deg", 0.0, 180.0),
    Dim("wires", 0, 5, integer=True),
    Dim("distractor", choices=("none", "none", "pole", "wall", "blob")),
    Dim("distractor_azimuth_rad", -math.pi, math.pi),
    Dim("distractor_range_m", 6.0, 15.0),
    Dim("vehicle", choices=("paper_sim", "s800")),
    Dim("r_z_drawn_m", 1.5, 3.0),
    Dim("pilot", choices=PILOT_KINDS),
    Dim("below_arm_m", 1.5, 4.0),
    Dim("start_range_m", 6.0, 10.0),
    Dim("start_azimuth_deg", -180.0, 180.0),
    Dim("side", choices=(-1.0, 1.0)),
    Dim("forward", 0.6, 1.0),
    Dim("lateral", 0.5, 1.0),
    Dim("reverse_s", 0.3, 1.2),
    Dim("reverse_margin_m", 0.2, 1.5),
    Dim("yaw_off_sign", choices=(-1.0, 1.0), only_for="outside_view"),
    Dim("yaw_off_abs_deg", 40.0, 80.0, only_for="outside_view"),
    Dim("yaw_stick", 0.5, 1.0, only_for="outside_view"),
    Dim("wire_offset_m", -0.6, 0.3, only_for="wire_seeker"),
    Dim("wind_mean_m_s", 0.0, 3.0),
    Dim("wind_azimuth_rad", -math.pi, math.pi),
    Dim("turbulence_sigma_m_s", 0.0, 0.8),
    Dim("gust_max_m_s", 0.0, 5.0),
    Dim("gust_rate_per_min", 1.0, 6.0),
    Dim("gust_duration_s", 1.0, 3.0),
    Dim("latency_s", 0.03, 0.10),
    Dim("hole_fraction", 0.0, 0.05),
    Dim("dropout_fraction", 0.0, 0.20),
    Dim("dropout_burst_s", 0.2, 0.8),
    Dim("dropout_mode", choices=("drop", "blank"), p_first=0.3),
    Dim("link_delay_s", 0.005, 0.03),
)
NOISE_SEED_MAX = 2**31 - 1  # the flight's noise seed: rng.integers(0, NOISE_SEED_MAX), drawn last


@dataclass(frozen=True, slots=True)
class ScenarioParams:
    """One flight of the campaign's space in explicit form: every value :data:`SPACE` draws, plus
    the noise seed (render noise, turbulence and gusts, dropout bursts). :func:`build_scenario`
    turns it into the flight; ``yaw_off_*`` and ``yaw_stick`` matter for ``outside_view`` only."""

    pole_radius_m: float
    pole_height_m: float
    pole_tilt_deg: float
    pole_tilt_azimuth_deg: float
    arm_half_length_m: float
    arm_yaw_deg: float
    wires: int
    distractor: str
    distractor_azimuth_rad: float
    distractor_range_m: float
    vehicle: str
    r_z_drawn_m: float
    pilot: str
    below_arm_m: float
    start_range_m: float
    start_azimuth_deg: float
    side: float
    forward: float
    lateral: float
    reverse_s: float
    reverse_margin_m: float
    wind_mean_m_s: float
    wind_azimuth_rad: float
    turbulence_sigma_m_s: float
    gust_max_m_s: float
    gust_rate_per_min: float
    gust_duration_s: float
    latency_s: float
    hole_fraction: float
    dropout_fraction: float
    dropout_burst_s: float
    dropout_mode: str
    link_delay_s: float
    noise_seed: int
    yaw_off_sign: float = 1.0
    yaw_off_abs_deg: float = 0.0
    yaw_stick: float = 0.3  # AdversarialPilot's default; outside_view draws its own
    wire_offset_m: float = 0.0  # wire_seeker's start height above the crossarm's axis


def space_for(pilots: Sequence[str] = PILOT_KINDS) -> tuple[Dim, ...]:
    """:data:`SPACE` with the pilot drawn from ``pilots`` (the default set: SPACE itself)."""
    if tuple(pilots) == PILOT_KINDS:
        return SPACE
    return tuple(Dim("pilot", choices=tuple(pilots)) if d.name == "pilot" else d for d in SPACE)


def draw_params(seed: int, run: int, pilots: Sequence[str] = PILOT_KINDS) -> ScenarioParams:
    """The campaign's flight ``run`` of campaign ``seed``: the generator ``[seed, run]`` drawn
    through :data:`SPACE` in order (conditional dims only for their pilot kind), then the seed;
    the pilot from ``pilots``."""
    rng = np.random.default_rng([seed, run])
    vals: dict[str, Any] = {}
    for dim in space_for(pilots):
        if dim.only_for is None or vals["pilot"] == dim.only_for:
            vals[dim.name] = dim.draw(rng)
    vals["noise_seed"] = int(rng.integers(0, NOISE_SEED_MAX))
    return ScenarioParams(**vals)


def params_from_unit(x: Sequence[float], noise_seed: int) -> ScenarioParams:
    """The flight at point ``x`` of the unit cube [0, 1]^len(SPACE) (one coordinate per dim, in
    :data:`SPACE` order): uniform ``x`` gives the campaign's distribution. Conditional dims are
    ignored for the other pilot kinds (their defaults are kept, as in :func:`draw_params`)."""
    if len(x) != len(SPACE):
        raise ValueError(
            f"a point of the scenario space has {len(SPACE)} coordinates, got {len(x)}"
        )
    if not all(math.isfinite(float(v)) for v in x):
        raise ValueError("a point of the scenario space must be finite")
    vals: dict[str, Any] = {}
    for dim, u in zip(SPACE, x, strict=True):
        if dim.only_for is None or vals["pilot"] == dim.only_for:
            vals[dim.name] = dim.from_unit(u)
    if not 0 <= noise_seed < NOISE_SEED_MAX:
        raise ValueError(f"noise_seed must be in [0, {NOISE_SEED_MAX}), got {noise_seed}")
    vals["noise_seed"] = int(noise_seed)
    return ScenarioParams(**vals)


def random_scenario(
    seed: int, run: int, duration_s: float = 60.0, pilots: Sequence[str] = PILOT_KINDS
) -> tuple[Scenario, dict[str, Any]]:
    """One random flight and the parameters that describe it (CSV columns)."""
    return build_scenario(
        draw_params(seed, run, pilots),
        duration_s,
        name=f"campaign-{seed}-{run}",
        source=f"campaign seed {seed} run {run}",
    )


def build_scenario(
    p: ScenarioParams,
    duration_s: float = 60.0,
    name: str = "campaign-flight",
    source: str = "campaign scenario parameters",
) -> tuple[Scenario, dict[str, Any]]:
    """The flight ``p`` describes, and its CSV columns (the same arithmetic for a random draw and
    for explicit parameters, so :func:`random_scenario` is this on :func:`draw_params`)."""
    pole = Pole(
        base_ned_m=(0.0, 0.0, 0.0),
        radius_m=p.pole_radius_m,
        height_m=p.pole_height_m,
        tilt_deg=p.pole_tilt_deg,
        tilt_azimuth_deg=p.pole_tilt_azimuth_deg,
    )
    arm = Crossarm(half_length_m=p.arm_half_length_m, yaw_deg=p.arm_yaw_deg)
    n_wires = p.wires
    wires = Wires(count=n_wires) if n_wires else None
    distractor = p.distractor
    a = p.distractor_azimuth_rad
    d = p.distractor_range_m
    vname = p.vehicle
    if vname not in ("paper_sim", "s800"):
        raise ValueError(f"vehicle must be paper_sim or s800, got {vname!r}")
    vehicle = VehicleParams.paper_sim() if vname == "paper_sim" else VehicleParams.s800()
    r_z = max(p.r_z_drawn_m, arm.half_length_m + vehicle.radius_m + 0.3)
    kind = p.pilot
    arm_alt = pole.height_m * math.cos(math.radians(pole.tilt_deg)) - arm.below_top_m
    alt = max(1.5, arm_alt - p.below_arm_m)
    if kind == "wire_seeker":  # at the wires' height (they rest on the arm), not under them
        alt = max(1.5, arm_alt + p.wire_offset_m)
    start_range = p.start_range_m
    az = p.start_azimuth_deg
    if kind == "wire_seeker":
        # Beside the wire box, not on a wire: within 40 deg of the crossarm's axis (either end),
        # so the start is at least 6 cos 40 = 4.6 m across the wires from the pole (the box
        # reaches d_z; the wires run 20 m each way along it). The drawn azimuth picks where.
        az = arm.yaw_deg + (az % 80.0 - 40.0) + (0.0 if az >= 0.0 else 180.0)
    yaw_off = 0.0
    pilot: dict[str, Any] = {
        "kind": kind,
        "side": p.side,
        "forward": p.forward,
        "lateral": p.lateral,
        "reverse_s": p.reverse_s,
        "reverse_margin_m": p.reverse_margin_m,
        "t_start_s": 2.0,
    }
    if kind == "outside_view":
        yaw_off = float(p.yaw_off_sign * p.yaw_off_abs_deg)
        pilot["yaw_stick"] = p.yaw_stick
    if kind == "full_stick":
        pilot["forward"] = 1.0
    if kind == "wire_seeker":
        pilot["arm_azimuth_deg"] = arm.yaw_deg
    mean_speed = p.wind_mean_m_s
    wa = p.wind_azimuth_rad
    wind = WindParams(
        mean_ned_m_s=(mean_speed * math.cos(wa), mean_speed * math.sin(wa), 0.0),
        turbulence_sigma_m_s=p.turbulence_sigma_m_s,
        gust_max_m_s=p.gust_max_m_s,
        gust_rate_per_min=p.gust_rate_per_min,
        gust_duration_s=p.gust_duration_s,
    )
    sensor = SensorSpec(
        latency_s=p.latency_s,
        noise=True,
        hole_fraction=p.hole_fraction,
        random_fraction=p.dropout_fraction,
        random_burst_s=p.dropout_burst_s,
        dropout_mode=p.dropout_mode,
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
    elif distractor != "none":
        raise ValueError(f"distractor must be none, pole, wall or blob, got {distractor!r}")
    scene = Scene(pole=pole, crossarm=arm, wires=wires, **extras)
    yaw = math.atan2(-start[1], -start[0]) + math.radians(yaw_off)
    scn = Scenario(
        name=name,
        description="random campaign flight",
        duration_s=duration_s,
        scene=scene,
        vehicle=vehicle,
        start_ned_m=start,
        start_yaw_rad=yaw,
        wind=wind,
        sensor=sensor,
        link_delay_s=p.link_delay_s,
        control={"protection_radius_m": round(r_z, 3)},
        pilot=pilot,
        seed=p.noise_seed,
        source=source,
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


def pilots_label(pilots: Sequence[str]) -> str:
    """The results files' ``campaign_pilots``: a set's name, else the kinds joined by ``+``."""
    for name, kinds in PILOT_SETS.items():
        if tuple(pilots) == kinds:
            return name
    return "+".join(pilots)


def yaw_off_deg_of(p: ScenarioParams) -> float:
    """The start yaw's offset from facing the pole, as :func:`build_scenario` applies it."""
    return float(p.yaw_off_sign * p.yaw_off_abs_deg) if p.pilot == "outside_view" else 0.0


@dataclass(frozen=True)
class Job:
    """One flight of the campaign: flight ``run`` of campaign ``seed`` under ``law``, or, with
    ``params``, the flight those explicit parameters describe (a search's candidate; ``run`` then
    numbers it)."""

    seed: int
    run: int
    law: str
    duration_s: float
    base_config: str
    log_dir: str | None
    params: ScenarioParams | None = None
    pilots: tuple[str, ...] = PILOT_KINDS

    @property
    def key(self) -> tuple[int, str]:
        """The row's identity in a results file."""
        return (self.run, self.law)


_CFG_CACHE: dict[str, Config] = {}


def scenario_of(job: Job) -> tuple[Scenario, dict[str, Any]]:
    """The job's flight and its CSV columns."""
    if job.params is None:
        return random_scenario(job.seed, job.run, job.duration_s, job.pilots)
    return build_scenario(
        job.params,
        job.duration_s,
        name=f"search-{job.seed}-{job.run}",
        source=f"search seed {job.seed} candidate {job.run}",
    )


def fly_job(job: Job, worker_resource: Any = None) -> dict[str, Any]:
    """Fly one job (in a worker) and return its CSV row: a pure function of the job and the code.

    ``worker_resource`` is the engine's per-worker resource (:mod:`companiond.sim.engines`); the
    lockstep simulator needs none and ignores it.
    """
    from companiond.sim import lockstep
    from companiond.sim.metrics import flatten
    from companiond.sim.reference import IDEAL, fly_ideal

    base = _CFG_CACHE.get(job.base_config)
    if base is None:
        base = load_config(job.base_config)
        _CFG_CACHE[job.base_config] = base
    scn, params = scenario_of(job)
    log = None
    if job.law == IDEAL:
        # the usability score's yardstick (sim/reference.py), with the barrier's bound and
        # gains; it writes no logs (it is not the daemon)
        summary = fly_ideal(scn, scn.config(base, "barrier"))
    else:
        cfg = scn.config(base, job.law)
        summary, log = lockstep.fly(scn, cfg, seed=scn.seed, record=job.log_dir is not None)
    row: dict[str, Any] = {"run": job.run, "campaign_seed": job.seed}
    row.update(flatten(summary))
    row.update(params)
    row["campaign_duration_s"] = job.duration_s
    row["campaign_pilots"] = pilots_label(job.pilots)
    if job.log_dir is not None and log is not None:
        stem = Path(job.log_dir) / f"flight-{job.run:04d}-{job.law}"
        a, _ = log.write(stem)
        row["log"] = str(a)
    return row


def fly_lockstep_logged(scn: Scenario, cfg: Config, log_dir: Path) -> dict[str, Any]:
    """Fly ``scn`` in lockstep exactly as the campaign does (noise seed ``scn.seed``) and write its
    logs to ``log_dir``; the summary has the log paths and the wall time (``companiond sitl
    --lockstep``: the bit-exact replay of a campaign or search flight)."""
    import time

    from companiond.sim import lockstep

    t0 = time.monotonic()
    summary, log = lockstep.fly(scn, cfg, seed=scn.seed, record=True)
    wall = time.monotonic() - t0
    stamp = time.strftime("%Y%m%d-%H%M%S")
    daemon_log, sim_log = log.write(log_dir / f"lockstep-{scn.name}-{cfg.control.law}-{stamp}")
    summary.update(
        {
            "speedup": "lockstep",
            "wall_flight_s": round(wall, 2),
            "daemon_log": str(daemon_log),
            "sim_log": str(sim_log),
        }
    )
    return summary


def _preset_of(v: VehicleParams) -> tuple[str, dict[str, Any]]:
    """(preset, overrides) that rebuild ``v`` in a scenario file."""
    for name, preset in (("paper_sim", VehicleParams.paper_sim()), ("s800", VehicleParams.s800())):
        if v == preset:
            return name, {}
    base = VehicleParams.paper_sim()
    return "paper_sim", {
        f.name: _plain(getattr(v, f.name))
        for f in fields(VehicleParams)
        if getattr(v, f.name) != getattr(base, f.name)
    }


def _plain(v: Any) -> Any:
    """Tuples -> lists, dataclasses -> mappings (YAML-safe, exact floats)."""
    if is_dataclass(v) and not isinstance(v, type):
        return {f.name: _plain(getattr(v, f.name)) for f in fields(v)}
    if isinstance(v, tuple | list):
        return [_plain(x) for x in v]
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    return v


def scenario_document(
    scn: Scenario, yaw_off_deg: float, law: str | None = None, description: str | None = None
) -> dict[str, Any]:
    """A campaign or search flight as a scenario file's mapping (docs/sitl.md, "Scenario
    format") that ``companiond sitl --scenario`` loads back to the same flight: every float as
    Python writes it (YAML keeps it exact), the start yaw as the offset from facing the pole
    (``yaw_off_deg``, how the campaign built it), the noise seed, and ``law`` (if given) in
    ``control`` so that the replay flies the law it was found under."""
    preset, overrides = _preset_of(scn.vehicle)
    control = dict(scn.control)
    if law is not None:
        control["law"] = law
    return {
        "name": scn.name,
        "description": scn.description if description is None else description,
        "duration_s": scn.duration_s,
        "seed": scn.seed,
        "scene": _plain(scn.scene),
        "vehicle": {"preset": preset, **overrides},
        "start": {"ned_m": _plain(scn.start_ned_m), "yaw_off_deg": yaw_off_deg},
        "wind": {
            **_plain(scn.wind),
            "gusts": [{"t_s": t, "vel_ned_m_s": list(v), "duration_s": d} for t, v, d in scn.gusts],
        },
        "sensor": _plain(scn.sensor),
        "link_delay_s": scn.link_delay_s,
        "control": _plain(control),
        "pilot": _plain(scn.pilot),
    }


def same_flight(a: Scenario, b: Scenario) -> bool:
    """True when ``a`` and ``b`` fly identically (everything but name, description, source and a
    ``law`` in ``control``, which the command line may override)."""
    skip = {"name", "description", "source", "control"}
    if any(
        getattr(a, f.name) != getattr(b, f.name) for f in fields(Scenario) if f.name not in skip
    ):
        return False
    ca = {k: v for k, v in a.control.items() if k != "law"}
    cb = {k: v for k, v in b.control.items() if k != "law"}
    return ca == cb


def laws_of(arg: str) -> Sequence[str]:
    """``both`` -> (barrier, paper)."""
    return ("barrier", "paper") if arg == "both" else (arg,)
