"""Pole detector: accuracy on known scenes, robustness to bad frames, clutter rejection."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companiond.config.perception import DetectorConfig, PerceptionConfig
from companiond.core.perception import kernels as k
from companiond.core.perception.camera import scale_rig
from companiond.core.perception.detector import (
    Detector,
    DetectorParams,
    _straight_length,
    _View,
)
from companiond.core.types import DepthFrame
from companiond.sim.render import DepthNoise, DepthRenderer, render_rig
from companiond.sim.scene import Blob, Crossarm, Fence, Pole, Scene, Tree, Wall

CFG = PerceptionConfig()
RANGE_TOL_M = 0.03  # the range target of `companiond bench perception --accuracy` (p95)
BEARING_TOL_RAD = math.radians(0.5)


@pytest.fixture(scope="module")
def det() -> Detector:
    return Detector(CFG)


@pytest.fixture(scope="module")
def renderers() -> list[DepthRenderer]:
    return [DepthRenderer(c) for c in CFG.cameras]


def _frames(  # type: ignore[no-untyped-def]
    scene,
    renderers,
    north=-2.0,
    east=0.0,
    alt=3.0,
    roll=0.0,
    pitch=0.0,
    yaw=0.0,
    seed=1,
    noise=None,
    t=5.0,
):
    noise = noise if noise is not None else DepthNoise()
    return render_rig(
        scene,
        CFG,
        north,
        east,
        -alt,
        roll,
        pitch,
        yaw,
        t,
        np.random.default_rng(seed),
        noise,
        renderers,
    )


def _truth(north: float, east: float, yaw: float) -> tuple[float, float]:
    """Range and heading-frame bearing of a vertical pole at the origin."""
    rng = math.hypot(north, east)
    b = math.atan2(-east, -north) - yaw
    return rng, math.atan2(math.sin(b), math.cos(b))


POLE = Scene(pole=Pole(radius_m=0.25, height_m=8.0))


@pytest.mark.parametrize(
    ("north", "east", "yaw"),
    [(-2.0, 0.0, 0.0), (-3.5, 1.0, 0.1), (-0.8, -0.3, -0.2), (1.5, 1.5, -2.0)],
)
def test_pole_range_and_bearing_to_the_centreline(det, renderers, north, east, yaw) -> None:  # type: ignore[no-untyped-def]
    """A noisy pole is found at its centreline: range within 3 cm, bearing within 0.5 deg."""
    obs = det.detect(_frames(POLE, renderers, north, east, yaw=yaw))
    rng, brg = _truth(north, east, yaw)
    assert obs.detected
    assert obs.range_m == pytest.approx(rng, abs=RANGE_TOL_M)
    assert abs(obs.bearing_rad - brg) < BEARING_TOL_RAD
    assert 0.0 <= obs.confidence <= 1.0 and obs.n_points >= CFG.detector.min_points


def test_exact_frames_give_the_exact_centreline(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """Without noise the fitted centreline is within 3 mm and the radius within 3 mm."""
    d = det.detect_detail(_frames(POLE, renderers, -2.3, 0.4, noise=DepthNoise.off()))
    rng, brg = _truth(-2.3, 0.4, 0.0)
    assert d.observation.range_m == pytest.approx(rng, abs=0.003)
    assert abs(d.observation.bearing_rad - brg) < math.radians(0.1)
    assert d.radius_m == pytest.approx(0.25, abs=0.003)


def test_beats_the_papers_raw_peak_bin(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """The paper's peak bin is quantised and on the surface (> 5 cm off); ours is within 3 cm."""
    d = det.detect_detail(_frames(POLE, renderers, -2.0, 0.0))
    assert d.paper.detected
    assert abs(d.paper.range_m - 2.0) > 0.05
    assert abs(d.observation.range_m - 2.0) < RANGE_TOL_M


@pytest.mark.parametrize("which", [0, 1])
def test_one_camera_carries_the_detection(det, renderers, which) -> None:  # type: ignore[no-untyped-def]
    """With the other camera missing (None) one camera alone still finds the pole."""
    frames = _frames(POLE, renderers, -2.0, 0.0)
    only = [f if i == which else None for i, f in enumerate(frames)]
    obs = det.detect(only)
    assert obs.detected
    assert obs.range_m == pytest.approx(2.0, abs=RANGE_TOL_M)


def test_no_frames_is_a_valid_none(det) -> None:  # type: ignore[no-untyped-def]
    """Both cameras missing, an empty list, or a non-sequence: a 'none' observation."""
    for frames in ([None, None], [], None, 42):
        obs = det.detect(frames, time_s=3.0)  # type: ignore[arg-type]
        assert not obs.detected and obs.time_s == 3.0


def test_all_invalid_depth_is_a_valid_none(det) -> None:  # type: ignore[no-untyped-def]
    """Frames of zeros, of 65535 (beyond range) or just below min range give 'none'."""
    for value in (0, 65535, 150):
        frames = [DepthFrame(i, 1.0, np.full((480, 640), value, np.uint16)) for i in range(2)]
        obs = det.detect(frames)
        assert not obs.detected and obs.n_points == 0


def test_nan_depth_is_invalid_not_fatal(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """A float depth image (depth units) with NaN, inf and negative pixels still detects."""
    frames = _frames(POLE, renderers, -2.0, 0.0)
    bad = []
    for f in frames:
        d = f.depth.astype(np.float64)
        d[::7, ::3] = np.nan
        d[1::11, :] = np.inf
        d[2::13, :] = -5.0
        bad.append(DepthFrame(f.camera, f.time_s, d))  # type: ignore[arg-type]
    obs = det.detect(bad)
    assert obs.detected and obs.range_m == pytest.approx(2.0, abs=RANGE_TOL_M)
    all_nan = [DepthFrame(i, 0.0, np.full((480, 640), np.nan)) for i in range(2)]
    assert not det.detect(all_nan).detected  # type: ignore[arg-type]


def test_bad_frames_are_rejected_with_a_reason(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """Wrong shape, wrong dtype, unknown camera index, a duplicate: skipped, reasons given."""
    good = _frames(POLE, renderers, -2.0, 0.0)
    frames = [
        DepthFrame(0, 0.0, np.zeros((240, 320), np.uint16)),  # wrong shape
        DepthFrame(1, 0.0, np.zeros((480, 640), np.complex64)),  # type: ignore[arg-type]
        DepthFrame(7, 0.0, good[0].depth),  # no such camera
        good[1],
        good[1],  # the same camera twice
        "garbage",
    ]
    d = det.detect_detail(frames)  # type: ignore[arg-type]
    assert d.observation.detected  # camera 1 alone
    assert len(d.rejected) == 5
    assert any("shape" in r for r in d.rejected) and any("unknown camera" in r for r in d.rejected)


def test_time_defaults_to_the_newest_frame(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """Without time_s the observation carries the newest usable frame's capture time."""
    a, b = _frames(POLE, renderers, -2.0, 0.0)
    frames = [DepthFrame(0, 4.0, a.depth), DepthFrame(1, 4.5, b.depth)]
    assert det.detect(frames).time_s == 4.5
    assert det.detect(frames, time_s=9.0).time_s == 9.0
    assert math.isnan(det.detect([None, None]).time_s)


def test_levelling_with_attitude(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """Rolled 8 deg and pitched -10 deg, the levelled range is within 3 cm; unlevelled it is not
    needed to be, and a NaN attitude falls back to no levelling without raising."""
    frames = _frames(POLE, renderers, -2.5, 0.0, roll=math.radians(8), pitch=math.radians(-10))
    obs = det.detect(frames, math.radians(8), math.radians(-10))
    assert obs.detected and obs.range_m == pytest.approx(2.5, abs=RANGE_TOL_M)
    d = det.detect_detail(frames, math.nan, 0.0)
    assert any("attitude" in r for r in d.rejected)


def test_ground_and_speckle_do_not_outvote_the_pole(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """Ground 1.5 m below and 1% speckle: the pole still wins, within 3 cm."""
    frames = _frames(POLE, renderers, -3.0, 0.5, alt=1.5, noise=DepthNoise(speckle_fraction=0.01))
    obs = det.detect(frames)
    rng, _ = _truth(-3.0, 0.5, 0.0)
    assert obs.detected and obs.range_m == pytest.approx(rng, abs=RANGE_TOL_M)


@pytest.mark.parametrize(
    "scene",
    [
        Scene(pole=None, ground=True),
        Scene(pole=None, ground=True, walls=(Wall((2.0, 0.0, -2.0), 180.0, 4.0, 4.0),)),
        Scene(pole=None, ground=False, walls=(Wall((2.5, 0.5, -2.5), 140.0, 3.0, 5.0),)),
        Scene(pole=None, ground=True, blobs=(Blob((2.0, 0.3, -1.0), 0.6),)),
        Scene(pole=None, ground=True, blobs=(Blob((1.6, -0.2, -2.5), 0.9),)),
    ],
    ids=["ground", "wall-facing", "wall-oblique", "blob", "big-blob"],
)
def test_clutter_without_a_pole_is_not_a_pole(det, renderers, scene) -> None:  # type: ignore[no-untyped-def]
    """Ground, walls and tree-like blobs alone are not reported as a pole."""
    frames = _frames(scene, renderers, 0.0, 0.0, alt=2.5, noise=DepthNoise(speckle_fraction=0.005))
    assert not det.detect(frames).detected


def test_ground_first_matches_the_full_cloud(renderers) -> None:  # type: ignore[no-untyped-def]
    """Ground 2 m below and speckle: leaving the ground out of the voxel pass (found on the
    coarse pass first) gives the full cloud's answer; the paper's answer and the cloud sizes are
    still the full cloud's, and detect and detect_detail agree."""
    frames = _frames(POLE, renderers, -2.0, 0.3, alt=2.0, noise=DepthNoise(speckle_fraction=0.01))
    fast = Detector(CFG)
    full = Detector(CFG)
    # The full cloud and the voxel ground test.
    full.params = dataclasses.replace(full.params, skip_ground=False)
    cams = fast.params.cameras
    views = [_View(c, f.depth, c.r_cb, c.t_cb) for c, f in zip(cams, frames, strict=True)]
    assert math.isfinite(fast._coarse_ground(views))  # the ground-first path is taken
    a = fast.detect_detail(frames)
    b = full.detect_detail(frames)
    assert a.observation == fast.detect(frames)
    assert a.observation.detected and b.observation.detected
    assert a.observation.range_m == pytest.approx(b.observation.range_m, abs=0.005)
    assert abs(a.observation.bearing_rad - b.observation.bearing_rad) < math.radians(0.1)
    assert a.paper == b.paper
    assert (a.n_points, a.n_voxels, a.n_kept) == (b.n_points, b.n_voxels, b.n_kept)


def test_pole_in_front_of_a_wall(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """A wall 1.5 m behind the pole does not pull the answer off the pole."""
    scene = Scene(
        pole=Pole(radius_m=0.25, height_m=8.0), walls=(Wall((1.8, 0.0, -2.5), 180.0, 6.0, 5.0),)
    )
    obs = det.detect(_frames(scene, renderers, -2.0, 0.0))
    assert obs.detected and obs.range_m == pytest.approx(2.0, abs=RANGE_TOL_M)


def test_nearest_of_two_poles(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """Two poles in view: the nearer one (the one the vehicle can hit) is reported."""
    scene = Scene(
        pole=Pole(radius_m=0.25, height_m=8.0), extra_poles=(Pole((1.5, -1.0, 0.0), 0.3, 9.0),)
    )
    obs = det.detect(_frames(scene, renderers, -1.5, 0.0))
    assert obs.detected and obs.range_m == pytest.approx(1.5, abs=RANGE_TOL_M)


def test_pole_top_height_when_seen(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """The top 1 m above the vehicle at 3 m is reported (0.25 m); a top out of view is None."""
    scene = Scene(pole=Pole(radius_m=0.25, height_m=6.0))
    obs = det.detect(_frames(scene, renderers, -3.0, 0.0, alt=5.0))
    assert obs.detected and obs.top_above_vehicle_m is not None
    assert obs.top_above_vehicle_m == pytest.approx(1.0, abs=0.25)
    # with the top in view the highest point seen is the top
    assert obs.seen_above_vehicle_m == pytest.approx(obs.top_above_vehicle_m, abs=1e-9)
    tall = Scene(pole=Pole(radius_m=0.25, height_m=20.0), crossarm=None, wires=None)
    obs = det.detect(_frames(tall, renderers, -2.0, 0.0, alt=5.0))
    assert obs.detected and obs.top_above_vehicle_m is None


def test_leaning_pole_centreline_at_vehicle_height(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """Leaning 5 deg: the range is to the centreline where it crosses the vehicle's height."""
    pole = Pole(
        base_ned_m=(0.0, 0.0, 0.0), radius_m=0.3, height_m=9.0, tilt_deg=5.0, tilt_azimuth_deg=90.0
    )
    alt = 4.0
    lean = alt * math.tan(math.radians(5.0))  # east of the base at the vehicle's height
    obs = det.detect(_frames(Scene(pole=pole), renderers, -2.5, 0.0, alt=alt))
    rng = math.hypot(2.5, lean)
    assert obs.detected and obs.range_m == pytest.approx(rng, abs=RANGE_TOL_M)
    assert abs(obs.bearing_rad - math.atan2(lean, 2.5)) < BEARING_TOL_RAD


def test_deterministic(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """The same frames give the same observation (no hidden state between calls)."""
    frames = _frames(POLE, renderers, -2.0, 0.3)
    a = det.detect(frames)
    det.detect(_frames(Scene(pole=None), renderers))
    b = det.detect(frames)
    assert a == b


@pytest.mark.parametrize("refine", ["centroid", "none"])
def test_other_refinements(renderers, refine) -> None:  # type: ignore[no-untyped-def]
    """'centroid' is within 6 cm (prior radius 0.3 vs 0.25), 'none' is the paper's raw bin."""
    cfg = CFG.model_copy(update={"detector": DetectorConfig(refine=refine)})
    d = Detector(cfg).detect_detail(_frames(POLE, renderers, -2.0, 0.0))
    assert d.observation.detected
    if refine == "none":
        assert d.observation == d.paper
    else:
        assert d.observation.range_m == pytest.approx(2.0, abs=0.06)


def test_low_resolution_rig() -> None:
    """The 160x120 binned rig (campaign) still finds the pole within 3 cm."""
    cfg = scale_rig(CFG, 4)
    rends = [DepthRenderer(c) for c in cfg.cameras]
    frames = render_rig(
        POLE,
        cfg,
        -2.0,
        0.0,
        -3.0,
        0.0,
        0.0,
        0.0,
        0.0,
        np.random.default_rng(2),
        DepthNoise(),
        rends,
    )
    obs = Detector(cfg).detect(frames)
    assert obs.detected and obs.range_m == pytest.approx(2.0, abs=RANGE_TOL_M)


def test_parameters_are_built_once_from_config_and_rig(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """DetectorParams holds the config's values and the rig's tables; detecting does not
    rebuild or change them."""
    p = det.params
    d = CFG.detector
    assert len(p.cameras) == len(CFG.cameras)
    for i, (cam, c) in enumerate(zip(p.cameras, CFG.cameras, strict=True)):
        assert cam.index == i and cam.shape == (c.height, c.width)
        assert cam.pixels.stride == d.pixel_stride
        assert cam.pixels.ray_x.size == math.ceil(c.width / d.pixel_stride)
        assert cam.coarse.stride == d.pixel_stride * cam.coarse_step
        assert cam.coarse.ray_y.size == math.ceil(cam.pixels.ray_y.size / cam.coarse_step)
        assert cam.pixels.record["inv_voxel_m"][0] == 1.0 / d.voxel_m
        assert cam.pixels.record["max_range_m"][0] == c.max_range_m
    rec = p.kernel[0]
    assert rec["bin_m"] == d.bin_m and rec["half_extent_m"] == p.half_extent_m
    assert p.half_extent_m / d.bin_m == round(p.half_extent_m / d.bin_m)  # whole bins
    assert rec["pole_radius_m"] == d.pole_radius_m and rec["trim_m"] == d.trim_m
    assert rec["column_min_slices"] == math.ceil(d.column_min_height_m / d.slice_m)
    assert p.min_slices == math.ceil(d.min_extent_m / d.slice_m)
    assert p.skip_ground  # 640x480 rig, cylinder refinement
    before = (p.kernel.tobytes(), [c.pixels.record.tobytes() for c in p.cameras])
    det.detect(_frames(POLE, renderers, -2.0, 0.0))
    assert det.params is p
    assert (p.kernel.tobytes(), [c.pixels.record.tobytes() for c in p.cameras]) == before
    with pytest.raises(ValueError):
        p.kernel["bin_m"] = 1.0  # read-only: the kernels see what was built


def test_ground_first_off_where_it_cannot_pay() -> None:
    """No ground-first pass for refine 'none', the binned campaign rig, or a ground clearance
    within the radius neighbourhood (the skip would change what the filter sees)."""
    none = CFG.model_copy(update={"detector": DetectorConfig(refine="none")})
    assert not DetectorParams.from_config(none).skip_ground
    assert not DetectorParams.from_config(scale_rig(CFG, 4)).skip_ground
    low = CFG.model_copy(update={"detector": DetectorConfig(ground_clearance_m=0.2)})
    assert DetectorParams.from_config(low).skip_margin_m < 0.0
    assert not DetectorParams.from_config(low).skip_ground
    assert (
        k.N_SLICES * CFG.detector.slice_m
        == -2.0 * DetectorParams.from_config(CFG).kernel[0]["z0_m"]
    )


# -- clutter: walls, fences, trees; the obstacle sectors ------------------------------------------


@pytest.mark.parametrize("gap_m", [0.1, 0.3, 0.6])
def test_pole_just_in_front_of_a_wall(det, renderers, gap_m) -> None:  # type: ignore[no-untyped-def]
    """A pole 0.1-0.6 m in front of a wall (surface to wall) is found within 3 cm / 0.5 deg,
    and the wall is found as a plane, not a column."""
    r = 0.15
    wall = Wall((r + gap_m, 0.0, -2.5), 180.0, 6.0, 5.0)
    scene = Scene(pole=Pole(radius_m=r, height_m=8.0), walls=(wall,))
    d = det.detect_detail(_frames(scene, renderers, -2.0, 0.3))
    rng, brg = _truth(-2.0, 0.3, 0.0)
    obs = d.observation
    assert obs.detected and obs.range_m == pytest.approx(rng, abs=RANGE_TOL_M)
    assert abs(obs.bearing_rad - brg) < BEARING_TOL_RAD
    assert len(d.planes) >= 1
    assert len(obs.columns) == 1


def test_pole_in_front_of_a_board_fence(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """A board fence 0.2 m behind the pole's surface: the pole within 3 cm; no fence post is
    called the pole."""
    fence = Fence((0.4, -3.0), (0.4, 3.0), height_m=1.8)
    scene = Scene(pole=Pole(radius_m=0.2, height_m=8.0), fences=(fence,))
    obs = det.detect(_frames(scene, renderers, -2.0, 0.0, alt=2.0))
    assert obs.detected and obs.range_m == pytest.approx(2.0, abs=RANGE_TOL_M)


def test_a_wall_alone_is_not_a_column(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """A wall 2 m ahead and nothing else: no pole, no column, one plane."""
    scene = Scene(pole=None, walls=(Wall((0.0, 0.0, -2.5), 180.0, 6.0, 5.0),))
    d = det.detect_detail(_frames(scene, renderers, -2.0, 0.0))
    assert not d.observation.detected and d.observation.columns == ()
    assert len(d.planes) == 1


def test_sectors_see_a_wall_at_its_distance(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """A wall 2.5 m ahead: each forward sector reads the wall's nearest distance in it, never
    more than 3 cm farther and at most 10 cm nearer (the third-nearest voxel lies in the near
    tail of the depth noise); the sectors behind are not seen (nan)."""
    scene = Scene(pole=None, walls=(Wall((0.0, 0.0, -2.5), 180.0, 8.0, 5.0),))
    obs = det.detect(_frames(scene, renderers, -2.5, 0.0))
    s = obs.sectors_m
    assert s is not None and len(s) == 72
    for i in (*range(0, 5), *range(67, 72)):  # 0-25 deg either side of the nose
        near_edge = math.radians(min(abs(5 * i), abs(5 * (i + 1) - 360), abs(5 * i - 360)))
        want = 2.5 / math.cos(near_edge)
        assert want - 0.10 <= s[i] <= want + 0.03, i
    assert all(math.isnan(x) for x in s[12:60])


def test_sectors_carry_the_pole_and_a_trunk(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """The pole 2 m ahead: its sector reads its surface (1.85 m, within 5 cm); open sectors
    in view read 'nothing there' (inf)."""
    obs = det.detect(_frames(Scene(pole=Pole(radius_m=0.15, height_m=8.0)), renderers, -2.0, 0.0))
    s = obs.sectors_m
    assert s is not None
    assert min(s[0], s[71]) == pytest.approx(1.85, abs=0.05)
    assert math.isinf(s[4]) and math.isinf(s[67])


def test_blind_or_broken_frames_leave_the_sectors_unseen(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """All-zero, all-NaN (float) or no frames: no pole, no exception, every sector unseen (nan),
    never 'nothing there'."""
    zeros = [DepthFrame(i, 1.0, np.zeros((480, 640), np.uint16)) for i in range(2)]
    nans = [DepthFrame(i, 1.0, np.full((480, 640), np.nan, np.float32)) for i in range(2)]  # type: ignore[arg-type]
    for frames in (zeros, nans, [None, None], []):
        obs = det.detect(frames)
        assert not obs.detected
        assert obs.sectors_m is not None and all(math.isnan(x) for x in obs.sectors_m)
    # One camera blinded, the other sees the pole: the pole and the sectors it covers.
    good = _frames(POLE, renderers, -2.0, 0.0)
    obs = det.detect([good[0], zeros[1]])
    assert obs.detected and obs.sectors_m is not None
    assert math.isfinite(min(obs.sectors_m[0], obs.sectors_m[71]))


def test_trunk_beside_the_pole_is_a_column_not_the_pole(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """A pole with its crossarm (across the view) in view and a tree (a trunk under a crown)
    1.2 m from it: the pole is reported (3 cm) with its crossarm (height 3 cm, azimuth 3 deg);
    the trunk is a crowned column, less pole-like."""
    pole = Pole(radius_m=0.15, height_m=6.0)
    tree = Tree((0.62, -1.03, 0.0), trunk_radius_m=0.12, trunk_height_m=3.5, crown_radius_m=0.8)
    scene = Scene(pole=pole, crossarm=Crossarm(yaw_deg=90.0), trees=(tree,))
    obs = det.detect(_frames(scene, renderers, -2.2, 0.0, alt=4.2))
    assert obs.detected and obs.range_m == pytest.approx(2.2, abs=RANGE_TOL_M)
    assert obs.crossarm is not None
    assert obs.crossarm.height_above_vehicle_m == pytest.approx(6.0 - 0.15 - 4.2, abs=0.03)
    assert obs.crossarm.azimuth_rad == pytest.approx(math.pi / 2.0, abs=math.radians(3.0))
    trunk_rng = math.hypot(2.2 + 0.62, 1.03)
    trunks = [c for c in obs.columns if abs(c.range_m - trunk_rng) < 0.05]
    assert len(obs.columns) == 2 and len(trunks) == 1
    assert trunks[0].crowned
    assert trunks[0].pole_likeness < 0.5 * max(c.pole_likeness for c in obs.columns)


def test_a_tree_alone_is_a_column_not_a_pole(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """A tree in view, no pole: no pole reported, the trunk among the columns (an obstacle)."""
    tree = Tree((0.0, 0.0, 0.0), trunk_radius_m=0.15, trunk_height_m=3.0, crown_radius_m=1.2)
    obs = det.detect(_frames(Scene(pole=None, trees=(tree,)), renderers, -2.0, 0.0, alt=3.5))
    assert not obs.detected
    assert len(obs.columns) == 1 and obs.columns[0].crowned
    assert obs.columns[0].range_m == pytest.approx(2.0, abs=0.05)


def test_straight_length_counts_flat_pieces_not_curved_faces() -> None:
    """A flat 1 m run of points counts as 1 m (one 5 cm cell); the faces of a 0.3 m pole and a
    0.8 m blob beside each other (arcs within 5 cm of their common tangent) count as nothing."""
    rng = np.random.default_rng(2)
    s = rng.uniform(0.0, 1.0, 4000)
    assert _straight_length(s, rng.normal(0.0, 0.005, s.size), 0.05) == pytest.approx(1.0, abs=0.05)
    arcs = []
    for centre, r in ((0.0, 0.3), (0.9, 0.8)):
        half = math.sqrt(2.0 * r * 0.05)
        u = rng.uniform(-half, half, 2000)
        arcs.append((centre + u, u * u / (2.0 * r)))
    s_arc = np.concatenate([a[0] for a in arcs])
    d_arc = np.concatenate([a[1] for a in arcs])
    assert _straight_length(s_arc, d_arc, 0.05) == 0.0
    assert _straight_length(np.array([]), np.array([]), 0.05) == 0.0


def test_the_end_of_the_depth_range_is_not_the_pole_top(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """A 20 m pole 3.5 m away: its view ends where the depth range does (about 2 m up), well
    inside the cameras' field of view; that is not its top (the T-zone's box was placed there
    and sank with a descending vehicle)."""
    cams = {c.max_range_m for c in CFG.cameras}
    assert cams == {4.0}  # the geometry below assumes it
    tall = Scene(pole=Pole(radius_m=0.2, height_m=20.0), crossarm=None, wires=None)
    obs = det.detect(_frames(tall, renderers, -3.5, 0.0, alt=5.0))
    assert obs.detected and obs.top_above_vehicle_m is None
    assert all(c.top_above_vehicle_m is None for c in obs.columns)
    # what it did see is reported as the highest point seen: sqrt(4^2 - 3.3^2) = 2.3 m to the
    # pole's near face at the depth range, within 0.5 m (the voxel and the face's spread)
    assert obs.seen_above_vehicle_m == pytest.approx(2.3, abs=0.5)


def test_wires_are_found_far_along_them_from_a_pole_out_of_range(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """Wires are reported without a pole: 6 m along them from the pole (beyond the cameras'
    4 m), 1.9 m under them and 1.5 m across, nose along them: in each of ten frames at least
    one wire runs with the nose (within 5 deg) at its height (within 0.1 m), and no pole."""
    pole = Pole(radius_m=0.14, height_m=7.8)
    scene = Scene(pole=pole, crossarm=Crossarm(half_length_m=1.4, yaw_deg=90.0))
    # the crossarm runs east, the wires north; the vehicle 6 m south of the pole, nose north
    wire_down = -pole.height_m + 0.15 - 0.05 - 0.012  # on the arm's top face
    alt = -wire_down - 1.9
    for seed in range(10):
        frames = _frames(scene, renderers, north=-6.0, east=1.5, alt=alt, seed=seed)
        obs = det.detect(frames)
        assert not obs.detected
        ok = [
            w
            for w in obs.wires
            if abs(((w.azimuth_rad + math.pi / 2) % math.pi) - math.pi / 2) < math.radians(5.0)
            and abs(w.above_vehicle_m - 1.9) < 0.1
        ]
        assert ok, obs.wires


def test_no_wire_is_reported_in_a_bare_pole_or_a_tree(det, renderers) -> None:  # type: ignore[no-untyped-def]
    """A pole without crossarm or wires, and a tree, in view: no wire."""
    for scene in (
        Scene(crossarm=None, wires=None),
        Scene(pole=None, crossarm=None, wires=None, trees=(Tree((2.0, 0.0, 0.0)),)),
    ):
        obs = det.detect(_frames(scene, renderers))
        assert obs.wires == ()


def test_the_wire_search_can_be_left_out(renderers) -> None:  # type: ignore[no-untyped-def]
    """Detector(wires=False) reports no wires where the search finds them, and the same pole
    (the search changes nothing else)."""
    scene = Scene(pole=Pole(radius_m=0.14, height_m=7.8), crossarm=Crossarm(half_length_m=1.4))
    frames = _frames(scene, renderers, north=-3.0, alt=6.0)
    on, off = Detector(CFG).detect(frames), Detector(CFG, wires=False).detect(frames)
    assert on.wires and off.wires == ()
    assert (off.detected, off.range_m, off.bearing_rad) == (on.detected, on.range_m, on.bearing_rad)
