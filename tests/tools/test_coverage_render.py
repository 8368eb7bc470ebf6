"""The coverage footprint agrees with what the simulator's depth renderer sees of a flat plane."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely import contains_xy

from companiond.config.perception import CameraConfig, PerceptionConfig
from companiond.core.perception.camera import deproject, scale_camera
from companiond.sim.render import DepthNoise, render_rig
from companiond.sim.scene import Scene
from companiond.tools.coverage.footprint import Frustum, camera_pose, footprint

# The ground plane of an empty scene stands in for the crossarm plane: vehicle h metres above it.
GROUND_ONLY = Scene(pole=None, crossarm=None, wires=None, ground=True)


@pytest.mark.parametrize(
    ("mount_pitch_deg", "h_m", "pitch_deg"),
    [(-30.0, 1.5, 0.0), (-30.0, 1.8, 20.0), (0.0, 1.0, -20.0), (-90.0, 2.0, 0.0)],
)
def test_rendered_ground_matches_the_footprint(
    mount_pitch_deg: float, h_m: float, pitch_deg: float
) -> None:
    """Depth range model: every rendered ground point lies in the footprint, and the footprint
    (shrunk 5 cm) is seen; the paper's sphere model is a subset of it."""
    cam = scale_camera(
        CameraConfig(
            name="c", mount_pitch_deg=mount_pitch_deg, position_body_m=(0.1, 0.0, 0.05),
            min_range_m=0.3, max_range_m=4.0,
        ),
        4,
    )  # fmt: skip
    r_q = 3.0
    r, pos = camera_pose(cam, r_q, h_m, math.radians(pitch_deg))
    # camera_pose puts the plane at down = 0 with the vehicle at down = -dh, as the ground here.
    fp = footprint(Frustum.from_camera(cam), r, pos, range_model="depth")
    sphere = footprint(Frustum.from_camera(cam), r, pos, range_model="sphere")
    assert not sphere.is_empty
    assert sphere.difference(fp.buffer(1e-6)).area < 1e-9
    (frame,) = render_rig(
        GROUND_ONLY, PerceptionConfig(cameras=(cam,)), r_q, 0.0, -h_m, 0.0,
        math.radians(pitch_deg), math.pi, 0.0, None, DepthNoise.off(),
    )  # fmt: skip
    pts_cam = deproject(frame.depth, cam)
    assert pts_cam.shape[0] > 100
    pts = pts_cam @ r.T + pos
    assert np.all(np.abs(pts[:, 2]) < 0.02)  # on the plane
    grown = fp.buffer(0.03)
    assert bool(np.all(contains_xy(grown, pts[:, 0], pts[:, 1])))
    # Reverse: points well inside the footprint project onto valid depth pixels.
    inner = fp.buffer(-0.05)
    rng = np.random.default_rng(1)
    n0, e0, n1, e1 = inner.bounds
    cand = np.column_stack([rng.uniform(n0, n1, 4000), rng.uniform(e0, e1, 4000)])
    cand = cand[contains_xy(inner, cand[:, 0], cand[:, 1])][:300]
    assert cand.shape[0] > 50
    world = np.column_stack([cand, np.zeros(len(cand))])
    opt = (world - pos) @ r  # NED -> optical: R^T (p - t)
    u = np.rint(cam.fx * opt[:, 0] / opt[:, 2] + cam.cx).astype(int)
    v = np.rint(cam.fy * opt[:, 1] / opt[:, 2] + cam.cy).astype(int)
    assert np.all((u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height))
    assert np.all(frame.depth[v, u] > 0)
