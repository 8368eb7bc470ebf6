"""Random inspection scenes for the perception accuracy suite and the Monte Carlo campaign.

Each :class:`GeneratedScene` is a :class:`~companiond.sim.scene.Scene` plus a vehicle pose and the
ground truth the detector must recover: the horizontal range and heading-frame bearing from the
vehicle centre to the pole centreline *at the vehicle's height* (for a leaning pole that is where
the centreline crosses the vehicle's horizontal plane).

The envelope (:class:`Envelope`, docs/perception.md "Accuracy suite"): centreline range
0.5-4 m, but at least ``radius + min_clearance_m`` so that the visible surface lies beyond the
cameras' minimum range; bearing uniform across the rig's horizontal field of view (the centreline
may sit at the very edge, half the pole out of view); radius 0.2-0.4 m; height 6-10 m; lean up to
5 deg toward a random azimuth; random crossarm orientation and 0-4 wires; the vehicle alongside the
pole, anywhere from 1 m above the ground up to the pole top (``altitude_m``; :data:`ABOVE_TOP` is
the envelope of views from up to 1.5 m above the top, where the pole may show as little more than
its top cap: measured separately), rolled and pitched up to 10 deg. Ground,
distractors (a wall, a second pole farther away, a tree-like blob, none nearer than
``distractor_gap_m`` to the pole) and speckle are on in a configurable share of the scenes. Scenes
without a pole keep the ground and distractors other than poles. Everything comes from the
``np.random.Generator`` passed in, so a seed reproduces a suite exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companiond.config.perception import PerceptionConfig
from companiond.core.perception.camera import horizontal_fov_rad
from companiond.sim.scene import Blob, Crossarm, Pole, Scene, Wall, Wires


@dataclass(frozen=True)
class Envelope:
    """Ranges the generator draws from (uniform unless noted)."""

    range_m: tuple[float, float] = (0.5, 4.0)
    min_clearance_m: float = 0.35  # centreline range >= radius + this
    radius_m: tuple[float, float] = (0.2, 0.4)
    height_m: tuple[float, float] = (6.0, 10.0)
    max_tilt_deg: float = 5.0
    altitude_m: tuple[float, float] = (1.0, 0.0)  # (lowest above ground, highest above the top)
    above_top_only: bool = False  # draw the altitude between the top and altitude_m[1] above it
    max_attitude_deg: float = 10.0
    bearing_margin_deg: float = 0.0  # keep the centreline this far inside the horizontal FOV
    p_ground: float = 0.6
    p_distractor: float = 0.4  # each scene: chance of one to three distractors
    p_speckle: float = 0.5
    max_speckle: float = 0.01
    distractor_gap_m: float = 1.0  # distractor surface to pole centreline, at least


ABOVE_TOP = Envelope(altitude_m=(1.0, 1.5), above_top_only=True)


@dataclass(frozen=True)
class GeneratedScene:
    """One random scene, the vehicle pose to render it from, and the truth."""

    index: int
    scene: Scene
    north_m: float
    east_m: float
    down_m: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    has_pole: bool
    range_m: float  # truth, heading frame (nan without a pole)
    bearing_rad: float
    speckle_fraction: float
    distractors: tuple[str, ...]


def _u(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    return float(rng.uniform(lo_hi[0], lo_hi[1]))


def _seg_point_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def generate_scene(
    rng: np.random.Generator,
    cfg: PerceptionConfig,
    with_pole: bool = True,
    env: Envelope | None = None,
    index: int = 0,
) -> GeneratedScene:
    """Draw one scene inside the envelope (see the module docstring)."""
    env = env or Envelope()
    half_fov = 0.5 * min(horizontal_fov_rad(c) for c in cfg.cameras)
    half_fov -= math.radians(env.bearing_margin_deg)
    yaw = float(rng.uniform(-math.pi, math.pi))
    att = math.radians(env.max_attitude_deg)
    roll, pitch = float(rng.uniform(-att, att)), float(rng.uniform(-att, att))
    radius = _u(rng, env.radius_m)
    height = _u(rng, env.height_m)
    r_q = float(rng.uniform(max(env.range_m[0], radius + env.min_clearance_m), env.range_m[1]))
    bearing = float(rng.uniform(-half_fov, half_fov))
    lo_alt = height if env.above_top_only else env.altitude_m[0]
    altitude = float(rng.uniform(lo_alt, height + env.altitude_m[1]))
    # The vehicle at the origin of north/east; the centreline crosses its height at (r_q, bearing).
    veh = np.array([0.0, 0.0])
    az = yaw + bearing
    p_c = veh + r_q * np.array([math.cos(az), math.sin(az)])
    tilt = float(rng.uniform(0.0, env.max_tilt_deg))
    tilt_az = float(rng.uniform(0.0, 360.0))
    # Truth at the vehicle's height, or at the top when the vehicle is above it.
    lean = min(altitude, height * math.cos(math.radians(tilt))) * math.tan(math.radians(tilt))
    base = p_c - lean * np.array([math.cos(math.radians(tilt_az)), math.sin(math.radians(tilt_az))])
    ground = bool(rng.random() < env.p_ground)
    speckle = float(rng.uniform(0.0, env.max_speckle)) if rng.random() < env.p_speckle else 0.0
    pole = crossarm = wires = None
    if with_pole:
        pole = Pole((float(base[0]), float(base[1]), 0.0), radius, height, tilt, tilt_az)
        crossarm = Crossarm(
            half_length_m=float(rng.uniform(0.8, 1.6)), yaw_deg=float(rng.uniform(0.0, 180.0))
        )
        n_w = int(rng.integers(0, 5))
        wires = Wires(count=n_w) if n_w else None
    walls: list[Wall] = []
    extra: list[Pole] = []
    blobs: list[Blob] = []
    names: list[str] = []
    if rng.random() < env.p_distractor:
        for _ in range(int(rng.integers(1, 4))):
            kinds = ["wall", "blob"] + (["pole"] if with_pole else [])
            kind = kinds[int(rng.integers(0, len(kinds)))]
            for _attempt in range(20):
                d = float(rng.uniform(1.0, 6.0))
                a = yaw + float(rng.uniform(-1.3 * half_fov, 1.3 * half_fov))
                c = veh + d * np.array([math.cos(a), math.sin(a)])
                if kind == "wall":
                    w_yaw = float(rng.uniform(0.0, 360.0))
                    width = float(rng.uniform(1.0, 6.0))
                    wh = float(rng.uniform(2.0, 6.0))
                    e = np.array([-math.sin(math.radians(w_yaw)), math.cos(math.radians(w_yaw))])
                    a_end, b_end = c - 0.5 * width * e, c + 0.5 * width * e
                    gap = _seg_point_dist(p_c, a_end, b_end)
                    if with_pole and gap < env.distractor_gap_m + radius:
                        continue
                    if _seg_point_dist(veh, a_end, b_end) < 0.8:
                        continue
                    walls.append(Wall((float(c[0]), float(c[1]), -0.5 * wh), w_yaw, width, wh))
                elif kind == "blob":
                    br = float(rng.uniform(0.3, 1.0))
                    down = -float(rng.uniform(br, 4.0))
                    if with_pole and np.linalg.norm(c - p_c) < br + radius + env.distractor_gap_m:
                        continue
                    if np.linalg.norm(c - veh) < br + 0.6:
                        continue
                    blobs.append(Blob((float(c[0]), float(c[1]), down), br))
                else:
                    # A second pole, farther than the first: the nearer is the one to report.
                    if d < r_q + 1.5:
                        continue
                    er = float(rng.uniform(0.15, 0.4))
                    extra.append(Pole((float(c[0]), float(c[1]), 0.0), er, _u(rng, env.height_m)))
                names.append(kind)
                break
    scene = Scene(
        pole=pole,
        crossarm=crossarm,
        wires=wires,
        ground=ground,
        walls=tuple(walls),
        extra_poles=tuple(extra),
        blobs=tuple(blobs),
    )
    return GeneratedScene(
        index=index,
        scene=scene,
        north_m=0.0,
        east_m=0.0,
        down_m=-altitude,
        roll_rad=roll,
        pitch_rad=pitch,
        yaw_rad=yaw,
        has_pole=with_pole,
        range_m=r_q if with_pole else math.nan,
        bearing_rad=bearing if with_pole else math.nan,
        speckle_fraction=speckle,
        distractors=tuple(names),
    )


def generate_suite(
    seed: int,
    cfg: PerceptionConfig,
    n_pole: int,
    n_empty: int,
    env: Envelope | None = None,
) -> list[GeneratedScene]:
    """``n_pole`` scenes with a pole, then ``n_empty`` without, from one seed."""
    rng = np.random.default_rng(seed)
    out = [generate_scene(rng, cfg, True, env, i) for i in range(n_pole)]
    out += [generate_scene(rng, cfg, False, env, n_pole + i) for i in range(n_empty)]
    return out
