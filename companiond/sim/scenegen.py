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

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from companiond.config.perception import PerceptionConfig
from companiond.core.perception.camera import horizontal_fov_rad
from companiond.sim.scene import Blob, Crossarm, Fence, Pole, Scene, Tree, Wall, Wires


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
    # Drawn only when set (the default suite's draws stay as they were):
    min_attitude_deg: float = 0.0  # > 0: |roll| and |pitch| each in [this, max_attitude_deg]
    p_edge: float = 0.0  # chance the bearing is redrawn within edge_band_deg of the FOV's edge
    edge_band_deg: float = 6.0
    # (lo, hi): the vehicle this far below the pole top (negative: above it), instead of
    # altitude_m; the crossarm suite's views from under and over the crossarm
    below_top_m: tuple[float, float] | None = None


ABOVE_TOP = Envelope(altitude_m=(1.0, 1.5), above_top_only=True)
TILTED = Envelope(max_attitude_deg=15.0, min_attitude_deg=5.0)
"""The vehicle rolled and pitched 5-15 deg each way (attitude given to the detector)."""
NEAR_WALL = Envelope(range_m=(0.5, 3.5), p_distractor=0.0, p_edge=0.35)
"""The pole 0.1-0.8 m in front of or beside a wall or fence (:func:`generate_wall_scene`)."""
TREES = Envelope(p_distractor=0.0)
"""Trees (a trunk under a crown) beside the pole or alone (:func:`generate_tree_scene`)."""
CROSSARM = Envelope(
    range_m=(0.8, 3.5),
    p_distractor=0.0,
    max_attitude_deg=8.0,
    bearing_margin_deg=8.0,
    below_top_m=(0.0, 2.5),
)
"""Views of the crossarm from up to 2.5 m below the pole top (the up camera sees it)."""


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
    # The crossarm's centre height above the vehicle (positive up) and the azimuth of its axis
    # in the heading frame, in [0, pi) (nan without a pole or crossarm).
    crossarm_height_m: float = math.nan
    crossarm_azimuth_rad: float = math.nan
    # Range and bearing (heading frame) of every tree trunk's axis, at the vehicle's height.
    trunks: tuple[tuple[float, float], ...] = ()
    kind: str = "default"  # which generator drew it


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
    if env.min_attitude_deg > 0.0:
        lo_att = math.radians(env.min_attitude_deg)
        roll = math.copysign(float(rng.uniform(lo_att, att)), roll)
        pitch = math.copysign(float(rng.uniform(lo_att, att)), pitch)
    radius = _u(rng, env.radius_m)
    height = _u(rng, env.height_m)
    r_q = float(rng.uniform(max(env.range_m[0], radius + env.min_clearance_m), env.range_m[1]))
    bearing = float(rng.uniform(-half_fov, half_fov))
    if env.p_edge > 0.0 and rng.random() < env.p_edge:
        band = min(half_fov, math.radians(env.edge_band_deg))
        bearing = math.copysign(float(rng.uniform(half_fov - band, half_fov)), bearing)
    lo_alt = height if env.above_top_only else env.altitude_m[0]
    if env.below_top_m is not None:
        altitude = max(env.altitude_m[0], height - _u(rng, env.below_top_m))
    else:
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
    ca_h = ca_az = math.nan
    if pole is not None and crossarm is not None:
        top_up = height * math.cos(math.radians(tilt))
        ca_h = top_up - crossarm.below_top_m - altitude
        ca_az = (math.radians(crossarm.yaw_deg) - yaw) % math.pi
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
        crossarm_height_m=ca_h,
        crossarm_azimuth_rad=ca_az,
    )


def _heading(gs: GeneratedScene, ne: np.ndarray) -> tuple[float, float]:
    """Range and heading-frame bearing from the vehicle to a point (north, east)."""
    rel = ne - np.array([gs.north_m, gs.east_m])
    b = math.atan2(float(rel[1]), float(rel[0])) - gs.yaw_rad
    return math.hypot(float(rel[0]), float(rel[1])), math.atan2(math.sin(b), math.cos(b))


def _pole_ne(gs: GeneratedScene) -> np.ndarray:
    """Where the pole's centreline crosses the vehicle's height (north, east)."""
    az = gs.yaw_rad + gs.bearing_rad
    return np.array([gs.north_m, gs.east_m]) + gs.range_m * np.array([math.cos(az), math.sin(az)])


def _random_fence(rng: np.random.Generator, a: np.ndarray, b: np.ndarray) -> Fence:
    """A fence from a to b: a board fence (a plane with gaps) or posts and rails."""
    boards = bool(rng.random() < 0.6)
    return Fence(
        (float(a[0]), float(a[1])),
        (float(b[0]), float(b[1])),
        height_m=float(rng.uniform(1.0, 2.2)),
        post_spacing_m=float(rng.uniform(1.5, 2.5)),
        rails=int(rng.integers(1, 4)),
        board_width_m=float(rng.uniform(0.08, 0.15)) if boards else 0.0,
        board_gap_m=float(rng.uniform(0.0, 0.06)),
    )


def generate_wall_scene(
    rng: np.random.Generator,
    cfg: PerceptionConfig,
    with_pole: bool = True,
    env: Envelope | None = None,
    index: int = 0,
) -> GeneratedScene:
    """A pole 0.1-0.8 m in front of or beside a wall or a fence (:data:`NEAR_WALL`).

    The pose and the pole as :func:`generate_scene` (a third of the bearings at the edge of the
    view); then a wall (60%) or a fence (a board fence or posts and rails) whose plane passes
    0.1-0.8 m behind the pole's surface, turned up to 75 deg from facing the vehicle (from a wall
    right behind the pole to one running beside it), 2-8 m long with the pole in front of its
    middle or near one of its ends. In 30% of the scenes a low wall or fence also crosses the
    line of sight 0.3-1.2 m in front of the pole and hides its lower part. The vehicle stays at
    least 0.8 m from every wall. Without a pole: the same walls and fences about the spot where
    the pole would have stood.
    """
    env = env or NEAR_WALL
    for _attempt in range(50):
        gs = generate_scene(rng, cfg, True, env, index)
        assert gs.scene.pole is not None
        radius = gs.scene.pole.radius_m
        veh = np.array([gs.north_m, gs.east_m])
        p_c = _pole_ne(gs)
        to_veh = (veh - p_c) / max(1e-9, float(np.linalg.norm(veh - p_c)))
        phi = math.radians(float(rng.uniform(-75.0, 75.0)))
        c, s_ = math.cos(phi), math.sin(phi)
        n = np.array([c * to_veh[0] - s_ * to_veh[1], s_ * to_veh[0] + c * to_veh[1]])
        gap = float(rng.uniform(0.1, 0.8))
        # The plane passes radius + gap behind the pole's axis where the (leaning) axis comes
        # nearest to it, between the base and the top.
        pole = gs.scene.pole
        base = np.array(pole.base_ned_m[:2])
        top = np.array(pole.top_ned_m()[:2])
        offset = min(float(n @ base), float(n @ top)) - (radius + gap)
        foot = p_c - (float(n @ p_c) - offset) * n  # the point of the plane nearest p_c
        e = np.array([-n[1], n[0]])  # along the wall
        width = float(rng.uniform(2.0, 8.0))
        if rng.random() < 0.7:
            shift = float(rng.uniform(-0.3, 0.3)) * width
        else:  # an end of the wall near the pole
            shift = math.copysign(0.5 * width + float(rng.uniform(-0.5, 0.5)), rng.random() - 0.5)
        centre = foot + shift * e
        a_end, b_end = centre - 0.5 * width * e, centre + 0.5 * width * e
        if _seg_point_dist(veh, a_end, b_end) < 0.8:
            continue
        walls: list[Wall] = []
        fences: list[Fence] = []
        names: list[str] = []
        if rng.random() < 0.6:
            wh = float(rng.uniform(2.0, 6.0))
            w_yaw = math.degrees(math.atan2(n[1], n[0]))
            walls.append(Wall((float(centre[0]), float(centre[1]), -0.5 * wh), w_yaw, width, wh))
            names.append("wall")
        else:
            fences.append(_random_fence(rng, a_end, b_end))
            names.append("fence")
        if rng.random() < 0.3:
            # A low wall or fence across the line of sight, in front of the pole.
            d_front = radius + float(rng.uniform(0.3, 1.2))
            mid = p_c + d_front * to_veh
            if float(np.linalg.norm(veh - mid)) < 0.8 + 0.3:
                continue
            across = np.array([-to_veh[1], to_veh[0]])
            half = float(rng.uniform(0.5, 2.0))
            lo_a = mid - half * across + float(rng.uniform(-0.5, 0.5)) * across
            lo_b = lo_a + 2.0 * half * across
            if _seg_point_dist(veh, lo_a, lo_b) < 0.8:
                continue
            if rng.random() < 0.5:
                lh = float(rng.uniform(0.6, 1.6))
                lc = 0.5 * (lo_a + lo_b)
                yaw_f = math.degrees(math.atan2(to_veh[1], to_veh[0]))
                walls.append(Wall((float(lc[0]), float(lc[1]), -0.5 * lh), yaw_f, 2 * half, lh))
                names.append("low wall")
            else:
                fences.append(_random_fence(rng, lo_a, lo_b))
                names.append("low fence")
        scene = dataclasses.replace(gs.scene, walls=tuple(walls), fences=tuple(fences))
        if not with_pole:
            scene = dataclasses.replace(scene, pole=None, crossarm=None, wires=None)
            gs = dataclasses.replace(
                gs,
                has_pole=False,
                range_m=math.nan,
                bearing_rad=math.nan,
                crossarm_height_m=math.nan,
                crossarm_azimuth_rad=math.nan,
            )
        return dataclasses.replace(gs, scene=scene, distractors=tuple(names), kind="wall")
    raise RuntimeError("no wall scene kept the vehicle 0.8 m from the walls in 50 draws")


def generate_tree_scene(
    rng: np.random.Generator,
    cfg: PerceptionConfig,
    with_pole: bool = True,
    env: Envelope | None = None,
    index: int = 0,
) -> GeneratedScene:
    """One to three trees (a trunk of radius 0.06-0.2 m and 1-4 m under a crown of 0.8-2.5 m,
    or a bare trunk in 15%) in view (:data:`TREES`).

    With a pole: the first tree stands 0.6-3 m from the pole (beside it, in front or behind),
    the others anywhere in view. Without: the trees where the pole would have stood. The vehicle
    stays at least 0.5 m from every trunk and crown.
    """
    env = env or TREES
    half_fov = 0.5 * min(horizontal_fov_rad(c) for c in cfg.cameras)
    for _attempt in range(50):
        gs = generate_scene(rng, cfg, True, env, index)
        assert gs.scene.pole is not None
        veh = np.array([gs.north_m, gs.east_m])
        p_c = _pole_ne(gs)
        radius = gs.scene.pole.radius_m
        altitude = -gs.down_m
        trees: list[Tree] = []
        for i in range(int(rng.integers(1, 4))):
            for _t in range(30):
                tr = float(rng.uniform(0.06, 0.2))
                crown = 0.0 if rng.random() < 0.15 else float(rng.uniform(0.8, 2.5))
                th = float(rng.uniform(1.0, 4.0))
                if i == 0:
                    a = float(rng.uniform(0.0, 2.0 * math.pi))
                    c = p_c + float(rng.uniform(0.6, 3.0)) * np.array([math.cos(a), math.sin(a)])
                else:
                    a = gs.yaw_rad + float(rng.uniform(-half_fov, half_fov))
                    c = veh + float(rng.uniform(1.0, 4.0)) * np.array([math.cos(a), math.sin(a)])
                tree = Tree((float(c[0]), float(c[1]), 0.0), tr, th, crown)
                if with_pole and float(np.linalg.norm(c - p_c)) < radius + tr + 0.3:
                    continue
                if with_pole and crown > 0.0 and float(np.linalg.norm(c - p_c)) < radius + crown:
                    crown = 0.0  # no crown through the pole
                    tree = Tree((float(c[0]), float(c[1]), 0.0), tr, th, 0.0)
                if float(np.linalg.norm(c - veh)) < tr + 0.5:
                    continue
                if crown > 0.0:
                    cc = np.array(tree.crown_centre_ned_m())
                    if float(np.linalg.norm(cc - np.array([*veh, -altitude]))) < crown + 0.5:
                        continue
                if any(float(np.linalg.norm(c - np.array(t.base_ned_m[:2]))) < 0.5 for t in trees):
                    continue
                trees.append(tree)
                break
        if not trees:
            continue
        scene = dataclasses.replace(gs.scene, trees=tuple(trees))
        trunks = tuple(_heading(gs, np.array(t.base_ned_m[:2])) for t in trees)
        if not with_pole:
            scene = dataclasses.replace(scene, pole=None, crossarm=None, wires=None)
            gs = dataclasses.replace(
                gs,
                has_pole=False,
                range_m=math.nan,
                bearing_rad=math.nan,
                crossarm_height_m=math.nan,
                crossarm_azimuth_rad=math.nan,
            )
        return dataclasses.replace(
            gs, scene=scene, trunks=trunks, distractors=("tree",) * len(trees), kind="trees"
        )
    raise RuntimeError("no tree scene kept the vehicle clear of the trees in 50 draws")


Generator = Callable[
    [np.random.Generator, PerceptionConfig, bool, Envelope | None, int], GeneratedScene
]

GENERATORS: dict[str, tuple[Generator, Envelope]] = {
    "default": (generate_scene, Envelope()),
    "wall": (generate_wall_scene, NEAR_WALL),
    "tilted": (generate_scene, TILTED),
    "trees": (generate_tree_scene, TREES),
    "crossarm": (generate_scene, CROSSARM),
    "above-top": (generate_scene, ABOVE_TOP),
}
"""The suites of ``bench perception --accuracy``: generator and envelope by name."""


def generate_suite(
    seed: int,
    cfg: PerceptionConfig,
    n_pole: int,
    n_empty: int,
    env: Envelope | None = None,
    kind: str = "default",
) -> list[GeneratedScene]:
    """``n_pole`` scenes with a pole, then ``n_empty`` without, from one seed.

    ``kind`` names the generator (:data:`GENERATORS`); ``env`` overrides its envelope.
    """
    if kind not in GENERATORS:
        raise ValueError(f"unknown suite {kind!r}; known: {', '.join(GENERATORS)}")
    gen, default_env = GENERATORS[kind]
    env = env or default_env
    rng = np.random.default_rng(seed)
    out = [gen(rng, cfg, True, env, i) for i in range(n_pole)]
    out += [gen(rng, cfg, False, env, n_pole + i) for i in range(n_empty)]
    if kind != "default":
        out = [dataclasses.replace(g, kind=kind) for g in out]
    return out
