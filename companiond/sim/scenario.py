"""SITL scenarios and scene files: YAML loading and validation (docs/sitl.md, "Scenario format").

A *scene file* (``sitl_fixtures/scenes/*.yaml``) describes a :class:`~companiond.sim.scene.Scene`:
``pole``, ``crossarm``, ``wires`` (each a mapping of the dataclass fields, or null), ``ground``,
``walls``, ``extra_poles``, ``blobs``, ``trees``, ``fences``. A *scenario*
(``sitl_fixtures/scenarios/*.yaml``) adds the vehicle, its start, the wind, the sensors
(latency, resolution, noise, dropout bursts), the link delay, the control overrides (e.g.
``protection_radius_m``) and the pilot. Every error names the file and the key. A bare name
(``paper-sim``) resolves to the shipped ``sitl_fixtures/scenarios/<name>.yaml`` (scenes:
``sitl_fixtures/scenes/<name>.yaml``) through :mod:`companiond.resources`; a path is taken as
it is.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from companiond import resources
from companiond.config import Config, with_overrides
from companiond.errors import UsageError
from companiond.sim.pilots import AdversarialPilot, PilotFn, ScriptedPilot, Segment, parse_segments
from companiond.sim.scene import Blob, Crossarm, Fence, Pole, Scene, Tree, Wall, Wires
from companiond.sim.vehicle import VehicleParams, WindParams

SCENARIOS_DIR = resources.scenarios_dir()
SCENES_DIR = resources.scenes_dir()


class ScenarioError(UsageError, ValueError):
    """A scenario or scene file that cannot be used; the message names the file and key."""


def _dc_from(cls: type, data: Any, where: str) -> Any:
    """Build a frozen dataclass from a mapping, rejecting unknown keys; lists become tuples."""
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{where}: expected a mapping, got {type(data).__name__}")
    names = {f.name for f in fields(cls) if not f.name.startswith("_")}
    extra = set(data) - names
    if extra:
        raise ScenarioError(f"{where}: unknown key(s) {sorted(extra)}; allowed {sorted(names)}")
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    try:
        return cls(**kw)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def scene_from_dict(d: Mapping[str, Any], where: str = "scene") -> Scene:
    """A Scene from its YAML mapping (missing keys keep the dataclass defaults; null removes)."""
    if not isinstance(d, Mapping):
        raise ScenarioError(f"{where}: expected a mapping")
    allowed = {
        "pole", "crossarm", "wires", "ground", "walls", "extra_poles", "blobs", "trees", "fences",
        "name",
    }  # fmt: skip
    extra = set(d) - allowed
    if extra:
        raise ScenarioError(f"{where}: unknown key(s) {sorted(extra)}")
    kw: dict[str, Any] = {}
    for key, cls in (("pole", Pole), ("crossarm", Crossarm), ("wires", Wires)):
        if key in d:
            kw[key] = None if d[key] is None else _dc_from(cls, d[key], f"{where}.{key}")
    if "ground" in d:
        if not isinstance(d["ground"], bool):
            raise ScenarioError(f"{where}.ground: a boolean is required")
        kw["ground"] = d["ground"]
    lists: tuple[tuple[str, type], ...] = (
        ("walls", Wall), ("extra_poles", Pole), ("blobs", Blob), ("trees", Tree), ("fences", Fence),
    )  # fmt: skip
    for key, lcls in lists:
        items = d.get(key) or []
        if not isinstance(items, list):
            raise ScenarioError(f"{where}.{key}: a list is required")
        kw[key] = tuple(_dc_from(lcls, it, f"{where}.{key}[{i}]") for i, it in enumerate(items))
    scene = Scene(**kw)
    if scene.pole is not None and not (scene.pole.radius_m > 0 and scene.pole.height_m > 0):
        raise ScenarioError(f"{where}.pole: radius_m and height_m must be > 0")
    return scene


def _read_yaml(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{path}: top level must be a mapping")
    return data


def resolve_scene(name_or_path: str | Path) -> Path:
    """``paper-sim`` -> the shipped sitl_fixtures/scenes/paper-sim.yaml; a path is taken as is."""
    p = resources.scene_path(name_or_path)
    if p != Path(name_or_path) and not p.exists():  # a name, not shipped (a path: _read_yaml says)
        shipped = ", ".join(resources.shipped_names(SCENES_DIR, ".yaml"))
        raise ScenarioError(f"scene {str(name_or_path)!r}: no such file {p}; shipped: {shipped}")
    return p


def load_scene(path: str | Path) -> Scene:
    """A scene file (or a shipped scene's name), or the ``scene`` of a scenario file (so either can
    feed the camera source)."""
    p = resolve_scene(path)
    data = _read_yaml(p)
    if "pilot" in data or "duration_s" in data:
        return load_scenario(p).scene
    return scene_from_dict(data, where=str(p))


@dataclass(frozen=True, slots=True)
class Dropout:
    """A burst of missed detections: frames from ``start_s`` for ``duration_s`` are lost."""

    start_s: float
    duration_s: float


@dataclass(frozen=True, slots=True)
class SensorSpec:
    """The simulated cameras: rate, latency, resolution, noise and dropout bursts.

    ``dropout_mode`` ``blank``: the frames arrive but hold no valid depth (a missed detection, the
    camera stays healthy); ``drop``: the frames do not arrive at all (camera staleness).
    ``random_fraction`` of the flight's time is lost in bursts of mean ``random_burst_s``.
    """

    rate_hz: float = 30.0
    latency_s: float = 0.03
    width: int | None = 160  # render/detect resolution (intrinsics scaled); None = config's
    height: int | None = 120
    pixel_stride: int | None = 1
    flight_width: int = 640  # width of the flight camera the reduced render stands in for
    noise: bool = True
    hole_fraction: float = 0.01
    speckle_fraction: float = 0.0
    dropouts: tuple[Dropout, ...] = ()
    random_fraction: float = 0.0
    random_burst_s: float = 0.5
    dropout_mode: str = "blank"

    def __post_init__(self) -> None:
        if not 1.0 <= self.rate_hz <= 120.0:
            raise ValueError(f"rate_hz must be in [1, 120], got {self.rate_hz}")
        if not 0.0 <= self.latency_s <= 1.0:
            raise ValueError(f"latency_s must be in [0, 1], got {self.latency_s}")
        if not 0.0 <= self.random_fraction < 1.0:
            raise ValueError(f"random_fraction must be in [0, 1), got {self.random_fraction}")
        if self.dropout_mode not in ("blank", "drop"):
            raise ValueError(f"dropout_mode must be blank or drop, got {self.dropout_mode!r}")
        if (self.width is None) != (self.height is None):
            raise ValueError("width and height go together")
        if self.width is not None and not (16 <= self.width <= 4096 and 16 <= self.height <= 4096):  # type: ignore[operator]
            raise ValueError("width/height must be in [16, 4096]")
        if not self.random_burst_s > 0:
            raise ValueError("random_burst_s must be > 0")


def dropout_schedule(spec: SensorSpec, duration_s: float, seed: int) -> tuple[Dropout, ...]:
    """The scripted bursts plus random ones covering about ``random_fraction`` of the flight."""
    out = list(spec.dropouts)
    if spec.random_fraction > 0.0:
        rng = np.random.default_rng(seed)
        f, mean_on = spec.random_fraction, spec.random_burst_s
        mean_off = mean_on * (1.0 - f) / f
        t = float(rng.exponential(mean_off))
        while t < duration_s:
            d = float(rng.exponential(mean_on))
            out.append(Dropout(t, d))
            t += d + float(rng.exponential(mean_off))
    return tuple(sorted(out, key=lambda x: x.start_s))


def in_dropout(bursts: tuple[Dropout, ...], t: float) -> bool:
    """True when ``t`` falls in a burst."""
    return any(b.start_s <= t < b.start_s + b.duration_s for b in bursts)


@dataclass(frozen=True)
class Scenario:
    """One SITL flight: everything but the law (chosen per run)."""

    name: str
    description: str
    duration_s: float
    scene: Scene
    vehicle: VehicleParams
    start_ned_m: tuple[float, float, float]
    start_yaw_rad: float
    wind: WindParams = field(default_factory=WindParams)
    gusts: tuple[tuple[float, tuple[float, float, float], float], ...] = ()  # (t, vec, dur)
    sensor: SensorSpec = field(default_factory=SensorSpec)
    link_delay_s: float = 0.01
    control: Mapping[str, Any] = field(default_factory=dict)
    pilot: Mapping[str, Any] = field(default_factory=dict)
    seed: int = 0
    source: str = "<dict>"
    # against ArduPilot's SITL (``--autopilot ardupilot``): a parameter file loaded after the
    # shipped ones (e.g. proximity avoidance); the simulated autopilot ignores it
    # (left out of the repr: the campaign's seeded scenarios hash their repr, and have none)
    ardupilot_parm: Path | None = field(default=None, repr=False)

    @property
    def protection_radius_m(self) -> float | None:
        """r_z of this scenario (None: the config's)."""
        v = self.control.get("protection_radius_m")
        return float(v) if v is not None else None

    def pole_ne_m(self) -> tuple[float, float]:
        """North/east of the main pole's base (the adversarial pilots aim at it)."""
        if self.scene.pole is None:
            return (math.inf, math.inf)
        return (self.scene.pole.base_ned_m[0], self.scene.pole.base_ned_m[1])

    def make_pilot(self, protection_radius_m: float) -> PilotFn:
        """A fresh pilot (pilots keep state, one per flight)."""
        p = dict(self.pilot)
        kind = p.pop("kind", "script")
        if kind == "script":
            segs: tuple[Segment, ...] = p["segments"]
            return ScriptedPilot(segs)
        return AdversarialPilot(
            kind=kind, pole_ne_m=self.pole_ne_m(), protection_radius_m=protection_radius_m, **p
        )

    def config(self, base: Config, law: str | None = None) -> Config:
        """The daemon config for this scenario: ``base`` with the scenario's control overrides, the
        law, and the cameras at the scenario's render resolution (intrinsics scaled)."""
        over: dict[str, Any] = {f"control.{k}": v for k, v in self.control.items()}
        if law is not None:
            over["control.law"] = law
        s = self.sensor
        if s.width is not None and s.height is not None:
            over["perception.cameras"] = tuple(
                cam.model_copy(
                    update={
                        "width": s.width,
                        "height": s.height,
                        "fx": cam.fx * s.width / cam.width,
                        "fy": cam.fy * s.height / cam.height,
                        "cx": (cam.cx + 0.5) * s.width / cam.width - 0.5,
                        "cy": (cam.cy + 0.5) * s.height / cam.height - 0.5,
                    }
                ).model_dump()
                for cam in base.perception.cameras
            )
        if s.pixel_stride is not None:
            over["perception.detector.pixel_stride"] = s.pixel_stride
        over["service.camera_source.rate_hz"] = s.rate_hz
        over["service.camera_source.latency_s"] = s.latency_s
        return with_overrides(base, over, source=f"{self.source} over the base config")


def _num(d: Mapping[str, Any], key: str, where: str, default: float | None = None) -> float:
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ScenarioError(f"{where}.{key}: a finite number is required, got {v!r}")
    return float(v)


_TOP = {
    "name",
    "description",
    "duration_s",
    "scene",
    "vehicle",
    "start",
    "wind",
    "sensor",
    "link_delay_s",
    "control",
    "pilot",
    "seed",
    "ardupilot_parm",
}
ARDUPILOT_DIR = resources.data_path("sitl_fixtures", "ardupilot")


def resolve_parm(value: Any, base_dir: Path, where: str) -> Path:
    """``ardupilot_parm``: a shipped parameter set's name (``proximity-avoidance`` ->
    sitl_fixtures/ardupilot/proximity-avoidance.parm) or a path relative to the scenario file."""
    if not isinstance(value, str) or not value:
        raise ScenarioError(f"{where}.ardupilot_parm: a parameter file name or path is required")
    named = not (Path(value).suffix or "/" in value)
    path = (ARDUPILOT_DIR / f"{value}.parm" if named else base_dir / value).resolve()
    if not path.is_file():
        shipped = ", ".join(resources.shipped_names(ARDUPILOT_DIR, ".parm"))
        raise ScenarioError(f"{where}.ardupilot_parm: no such file {path}; shipped: {shipped}")
    return path


def scenario_from_dict(d: Mapping[str, Any], base_dir: Path, where: str) -> Scenario:
    """Validate and build a Scenario from its YAML mapping (paths relative to ``base_dir``)."""
    extra = set(d) - _TOP
    if extra:
        raise ScenarioError(f"{where}: unknown key(s) {sorted(extra)}; allowed {sorted(_TOP)}")
    duration = _num(d, "duration_s", where)
    if not 1.0 <= duration <= 3600.0:
        raise ScenarioError(f"{where}.duration_s: must be in [1, 3600], got {duration}")
    sc = d.get("scene")
    if isinstance(sc, str):
        # a path relative to the scenario file, or a shipped scene's bare name (``paper-sim``)
        local = base_dir / sc
        named = not (Path(sc).suffix or "/" in sc or local.exists())
        scene = load_scene(sc if named else local.resolve())
    elif isinstance(sc, Mapping):
        scene = scene_from_dict(sc, where=f"{where}.scene")
    else:
        raise ScenarioError(f"{where}.scene: a scene file path or a mapping is required")
    veh = dict(d.get("vehicle") or {})
    preset = veh.pop("preset", "paper_sim")
    if preset not in ("paper_sim", "s800"):
        raise ScenarioError(f"{where}.vehicle.preset: paper_sim or s800, got {preset!r}")
    basev = VehicleParams.paper_sim() if preset == "paper_sim" else VehicleParams.s800()
    vd = {f.name: getattr(basev, f.name) for f in fields(VehicleParams)}
    unknown = set(veh) - set(vd)
    if unknown:
        raise ScenarioError(f"{where}.vehicle: unknown key(s) {sorted(unknown)}")
    vd.update(veh)
    vehicle = _dc_from(VehicleParams, vd, f"{where}.vehicle")
    start = d.get("start")
    if not isinstance(start, Mapping):
        raise ScenarioError(f"{where}.start: a mapping is required")
    pole_ne = (0.0, 0.0) if scene.pole is None else scene.pole.base_ned_m[:2]
    if "ned_m" in start:
        ned = start["ned_m"]
        if not (isinstance(ned, list) and len(ned) == 3):
            raise ScenarioError(f"{where}.start.ned_m: [north, east, down] required")
        start_ned = (float(ned[0]), float(ned[1]), float(ned[2]))
    else:
        rng = _num(start, "range_m", f"{where}.start")
        azd = _num(start, "azimuth_deg", f"{where}.start", 180.0)
        alt = _num(start, "altitude_m", f"{where}.start")
        a = math.radians(azd)  # from the pole to the vehicle, clockwise from north
        start_ned = (pole_ne[0] + rng * math.cos(a), pole_ne[1] + rng * math.sin(a), -alt)
    if "yaw_deg" in start:
        yaw = math.radians(_num(start, "yaw_deg", f"{where}.start"))
    else:  # face the pole, offset by yaw_off_deg
        off = math.radians(_num(start, "yaw_off_deg", f"{where}.start", 0.0))
        yaw = math.atan2(pole_ne[1] - start_ned[1], pole_ne[0] - start_ned[0]) + off
    unknown = set(start) - {
        "ned_m",
        "range_m",
        "azimuth_deg",
        "altitude_m",
        "yaw_deg",
        "yaw_off_deg",
    }
    if unknown:
        raise ScenarioError(f"{where}.start: unknown key(s) {sorted(unknown)}")
    w = dict(d.get("wind") or {})
    gusts_raw = w.pop("gusts", []) or []
    wind = _dc_from(WindParams, w, f"{where}.wind")
    gusts = []
    for i, g in enumerate(gusts_raw):
        gw = f"{where}.wind.gusts[{i}]"
        if not isinstance(g, Mapping) or set(g) - {"t_s", "vel_ned_m_s", "duration_s"}:
            raise ScenarioError(f"{gw}: {{t_s, vel_ned_m_s, duration_s}} required")
        vec = g.get("vel_ned_m_s")
        if not (isinstance(vec, list) and len(vec) == 3):
            raise ScenarioError(f"{gw}.vel_ned_m_s: [n, e, d] required")
        gusts.append(
            (
                _num(g, "t_s", gw),
                (float(vec[0]), float(vec[1]), float(vec[2])),
                _num(g, "duration_s", gw),
            )
        )
    s = dict(d.get("sensor") or {})
    drops = s.pop("dropouts", []) or []
    sensor_kw = dict(s)
    sensor_kw["dropouts"] = [
        _dc_from(Dropout, x, f"{where}.sensor.dropouts[{i}]") for i, x in enumerate(drops)
    ]
    sensor = _dc_from(SensorSpec, sensor_kw, f"{where}.sensor")
    ctl = d.get("control") or {}
    if not isinstance(ctl, Mapping):
        raise ScenarioError(f"{where}.control: a mapping of control config keys is required")
    pilot = dict(d.get("pilot") or {})
    kind = pilot.get("kind", "script")
    if kind == "script":
        extra = set(pilot) - {"kind", "segments"}
        if extra:
            raise ScenarioError(f"{where}.pilot: unknown key(s) {sorted(extra)}")
        try:
            pilot["segments"] = parse_segments(
                pilot.get("segments") or [], f"{where}.pilot.segments"
            )
        except ValueError as exc:
            raise ScenarioError(str(exc)) from None
    else:
        names = {f.name for f in fields(AdversarialPilot)} - {
            "kind",
            "pole_ne_m",
            "protection_radius_m",
        }
        names = {n for n in names if not n.startswith("_")}
        extra = set(pilot) - names - {"kind"}
        if extra:
            raise ScenarioError(f"{where}.pilot: unknown key(s) {sorted(extra)}")
        if kind not in AdversarialPilot.KINDS:
            raise ScenarioError(
                f"{where}.pilot.kind: script or one of {', '.join(AdversarialPilot.KINDS)}"
            )
    link = _num(d, "link_delay_s", where, 0.01)
    if not 0.0 <= link <= 1.0:
        raise ScenarioError(f"{where}.link_delay_s: must be in [0, 1]")
    seed = d.get("seed", 0)
    if not isinstance(seed, int):
        raise ScenarioError(f"{where}.seed: an integer is required")
    parm = d.get("ardupilot_parm")
    parm_path = None if parm is None else resolve_parm(parm, base_dir, where)
    return Scenario(
        name=str(d.get("name", Path(where).stem)),
        description=str(d.get("description", "")),
        duration_s=duration,
        scene=scene,
        vehicle=vehicle,
        start_ned_m=start_ned,
        start_yaw_rad=yaw,
        wind=wind,
        gusts=tuple(gusts),
        sensor=sensor,
        link_delay_s=link,
        control=dict(ctl),
        pilot=pilot,
        seed=seed,
        source=where,
        ardupilot_parm=parm_path,
    )


def resolve_scenario(name_or_path: str) -> Path:
    """``paper-sim`` -> the shipped sitl_fixtures/scenarios/paper-sim.yaml; a path is taken as it
    is."""
    return resources.resolve(name_or_path, SCENARIOS_DIR, ".yaml")


def available_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return resources.shipped_names(SCENARIOS_DIR, ".yaml")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and validate a scenario by name or path."""
    p = resolve_scenario(str(name_or_path))
    if not p.exists():
        raise ScenarioError(
            f"scenario {name_or_path!r}: no such file {p}; "
            f"available: {', '.join(available_scenarios())}"
        )
    return scenario_from_dict(_read_yaml(p), p.parent, str(p))
