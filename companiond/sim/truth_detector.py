"""Perfect perception from the scene itself: what an ideal detector would report, for a pose.

:class:`TruthDetector` has the flight :class:`~companiond.core.perception.detector.Detector`'s
``detect(frames, roll, pitch, time_s)`` shape but ignores the frames: it is told the true pose
before each call (:meth:`TruthDetector.at`) and reports, from the :class:`~companiond.sim.scene.
Scene`'s geometry, the pole, every vertical column (the pole and ``extra_poles``: trunks, masts),
the crossarm and the nearest obstacle per 5 degree sector (walls, blobs, columns, the crossarm and
the wires), all in the heading frame. What counts as seen: a point inside some camera's frustum
(its pinhole field of view and ``max_range_m``); occlusion is ignored. It exists to develop and
test the control side (the tracker, the law, the T-zone) on what perception should deliver,
separately from how well the real detector delivers it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from companiond.config.perception import PerceptionConfig
from companiond.core.geometry import rot_z, wrap_pi
from companiond.core.perception.camera import body_to_level, camera_to_body
from companiond.core.types import (
    OBSTACLE_SECTOR_DEG,
    OBSTACLE_SECTORS,
    ColumnObservation,
    CrossarmObservation,
    DepthFrame,
    PoleObservation,
    VehicleState,
)
from companiond.sim.render import wire_offsets_m
from companiond.sim.scene import Pole, Scene

SAMPLE_STEP_M = 0.1  # spacing of the points sampled on each object
GROUND_CLEARANCE_M = 0.3  # points lower than this above the ground are the ground: not obstacles
CROSSARM_SEEN_FRACTION = 0.2  # share of the crossarm's samples in view to report it


def _ned_to_heading(points: NDArray[np.float64], v: VehicleState) -> NDArray[np.float64]:
    """NED points (n, 3) to the vehicle's heading frame (x forward, y right, z down)."""
    rel = points - np.array([v.north_m, v.east_m, v.down_m])
    return rel @ rot_z(v.yaw_rad)  # row vectors: (R^T p)^T = p^T R


def _pole_axis(p: Pole, step: float) -> NDArray[np.float64]:
    n = max(2, int(p.height_m / step) + 1)
    s = np.linspace(0.0, p.height_m, n)[:, None]
    return np.asarray(p.base_ned_m) + s * np.asarray(p.axis_ned())


class TruthDetector:
    """An ideal detector (see the module docstring). Set the pose with :meth:`at` first."""

    def __init__(self, scene: Scene, perception: PerceptionConfig) -> None:
        self.scene = scene
        self.perception = perception
        self._cams = []
        for cam in perception.cameras:
            r, t = camera_to_body(cam)
            tan_h = (cam.width / 2.0) / cam.fx
            tan_v = (cam.height / 2.0) / cam.fy
            self._cams.append((r, t, tan_h, tan_v, cam.min_range_m, cam.max_range_m))
        self._pose: VehicleState | None = None
        self._objects = self._sample_objects()

    def at(self, pose: VehicleState) -> TruthDetector:
        """Use this true pose for the next :meth:`detect` (returns self)."""
        self._pose = pose
        return self

    # -- geometry --------------------------------------------------------------------------------
    def _sample_objects(self) -> list[tuple[str, NDArray[np.float64]]]:
        """Points (NED) on everything the sectors see, by kind."""
        sc, step = self.scene, SAMPLE_STEP_M
        out: list[tuple[str, NDArray[np.float64]]] = []
        for p in ((sc.pole,) if sc.pole is not None else ()) + tuple(sc.extra_poles):
            out.append(("column", _pole_axis(p, step)))
        for w in sc.walls:
            u = np.arange(-w.width_m / 2.0, w.width_m / 2.0 + 1e-9, step)
            h = np.arange(-w.height_m / 2.0, w.height_m / 2.0 + 1e-9, step)
            a = math.radians(w.yaw_deg)
            along = np.array([-math.sin(a), math.cos(a), 0.0])  # the wall's face runs across yaw
            uu, hh = np.meshgrid(u, h)
            pts = (
                np.asarray(w.centre_ned_m)
                + uu.reshape(-1, 1) * along
                + hh.reshape(-1, 1) * np.array([0.0, 0.0, -1.0])
            )
            out.append(("wall", pts))
        for b in sc.blobs:
            k = max(8, int(2 * math.pi * b.radius_m / step))
            th = np.linspace(0.0, 2 * math.pi, k, endpoint=False)
            ring = np.stack([np.cos(th), np.sin(th), np.zeros_like(th)], axis=1) * b.radius_m
            out.append(("blob", np.asarray(b.centre_ned_m) + ring))
        arm = self._crossarm_points()
        if arm is not None:
            out.append(("crossarm", arm))
        wires = self._wire_points()
        if wires is not None:
            out.append(("wire", wires))
        return out

    def _crossarm_frame(self) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """(centre NED, unit axis NED) of the crossarm, or None without one."""
        sc = self.scene
        if sc.pole is None or sc.crossarm is None:
            return None
        top = np.asarray(sc.pole.top_ned_m())
        centre = top + np.array([0.0, 0.0, sc.crossarm.below_top_m])
        a = math.radians(sc.crossarm.yaw_deg)
        return centre, np.array([math.cos(a), math.sin(a), 0.0])

    def _crossarm_points(self) -> NDArray[np.float64] | None:
        f = self._crossarm_frame()
        if f is None or self.scene.crossarm is None:
            return None
        centre, axis = f
        h = self.scene.crossarm.half_length_m
        s = np.arange(-h, h + 1e-9, SAMPLE_STEP_M)[:, None]
        return centre + s * axis

    def _wire_points(self) -> NDArray[np.float64] | None:
        sc = self.scene
        f = self._crossarm_frame()
        if f is None or sc.wires is None or sc.crossarm is None or sc.wires.count <= 0:
            return None
        centre, axis = f
        across = np.array([-axis[1], axis[0], 0.0])  # the wires run perpendicular to the arm
        offsets = wire_offsets_m(min(int(sc.wires.count), 4), sc.crossarm.half_length_m)
        s = np.arange(-sc.wires.length_m / 2.0, sc.wires.length_m / 2.0 + 1e-9, 0.25)[:, None]
        lift = np.array([0.0, 0.0, -(sc.crossarm.thickness_m / 2.0 + sc.wires.radius_m)])
        return np.concatenate([centre + lift + o * axis + s * across for o in offsets])

    def _seen(self, pts_heading: NDArray[np.float64], v: VehicleState) -> NDArray[np.bool_]:
        """Which heading-frame points some camera's frustum holds (occlusion ignored)."""
        body = pts_heading @ body_to_level(v.roll_rad, v.pitch_rad)  # level -> body (rows)
        seen = np.zeros(len(body), dtype=bool)
        for r, t, tan_h, tan_v, near, far in self._cams:
            cam = (body - t) @ r  # body -> optical: R^T (p - t)
            z = cam[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                ok = (
                    (z > 1e-6)
                    & (np.abs(cam[:, 0]) <= tan_h * z)
                    & (np.abs(cam[:, 1]) <= tan_v * z)
                    & (z >= near)
                    & (np.linalg.norm(cam, axis=1) <= far)
                )
            seen |= ok
        return seen

    def _above_ground(self, pts_ned: NDArray[np.float64]) -> NDArray[np.bool_]:
        if not self.scene.ground:
            return np.ones(len(pts_ned), dtype=bool)
        return pts_ned[:, 2] <= -GROUND_CLEARANCE_M

    # -- what the detector reports --------------------------------------------------------------
    def _column(self, p: Pole, v: VehicleState) -> ColumnObservation | None:
        axis = _pole_axis(p, SAMPLE_STEP_M)
        keep = self._above_ground(axis)
        h = _ned_to_heading(axis[keep], v)
        seen = self._seen(h, v)
        if not seen.any():
            return None
        # range and bearing to the axis at the vehicle's height (the nearest axis sample)
        k = int(np.argmin(np.abs(h[:, 2])))
        rng = float(math.hypot(h[k, 0], h[k, 1]))
        brg = wrap_pi(math.atan2(h[k, 1], h[k, 0]))
        vis = h[seen]
        top_seen = bool(seen[-1])
        extent = float(vis[:, 2].max() - vis[:, 2].min())
        return ColumnObservation(
            range_m=rng,
            bearing_rad=brg,
            radius_m=p.radius_m,
            extent_m=extent,
            confidence=1.0,
            top_above_vehicle_m=float(-h[-1, 2]) if top_seen else None,
            seen_above_vehicle_m=float(-vis[:, 2].min()),
        )

    def _crossarm(self, v: VehicleState) -> CrossarmObservation | None:
        sc = self.scene
        pts = self._crossarm_points()
        f = self._crossarm_frame()
        if pts is None or f is None or sc.crossarm is None:
            return None
        h = _ned_to_heading(pts, v)
        seen = self._seen(h, v)
        if seen.mean() < CROSSARM_SEEN_FRACTION:
            return None
        centre_h = _ned_to_heading(f[0][None, :], v)[0]
        az = (math.radians(sc.crossarm.yaw_deg) - v.yaw_rad) % math.pi
        wires = self._wire_points()
        wires_seen = wires is not None and bool(self._seen(_ned_to_heading(wires, v), v).any())
        return CrossarmObservation(
            height_above_vehicle_m=float(-centre_h[2]),
            azimuth_rad=az,
            half_length_m=sc.crossarm.half_length_m,
            confidence=1.0,
            wires_seen=wires_seen,
        )

    def _sectors(self, v: VehicleState) -> tuple[float, ...]:
        best = np.full(OBSTACLE_SECTORS, math.inf)
        for _kind, pts in self._objects:
            keep = self._above_ground(pts)
            h = _ned_to_heading(pts[keep], v)
            seen = self._seen(h, v)
            if not seen.any():
                continue
            h = h[seen]
            d = np.hypot(h[:, 0], h[:, 1])
            brg = np.degrees(np.arctan2(h[:, 1], h[:, 0])) % 360.0
            sec = np.minimum((brg / OBSTACLE_SECTOR_DEG).astype(int), OBSTACLE_SECTORS - 1)
            np.minimum.at(best, sec, d)
        # a sector no camera covers at any height is not seen (nan), not clear
        covered = self._covered_sectors(v)
        return tuple(float(b) if c else math.nan for b, c in zip(best, covered, strict=True))

    def _covered_sectors(self, v: VehicleState) -> NDArray[np.bool_]:
        """Sectors some camera sees at 2 m and some height within +-2 m of the vehicle."""
        centres = np.radians((np.arange(OBSTACLE_SECTORS) + 0.5) * OBSTACLE_SECTOR_DEG)
        covered = np.zeros(OBSTACLE_SECTORS, dtype=bool)
        for z in (-2.0, -1.0, 0.0, 1.0, 2.0):
            probe = np.stack(
                [2.0 * np.cos(centres), 2.0 * np.sin(centres), np.full_like(centres, z)], axis=1
            )
            covered |= self._seen(probe, v)
        return covered

    def detect(
        self,
        frames: Sequence[DepthFrame | None],
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        time_s: float | None = None,
    ) -> PoleObservation:
        """What an ideal detector sees from the pose given to :meth:`at` (frames ignored; with
        every frame missing, nothing is seen, as the real detector)."""
        t = 0.0 if time_s is None else float(time_s)
        v = self._pose
        if v is None or not any(f is not None for f in frames):
            return PoleObservation.none(t)
        sc = self.scene
        columns = [c for p in (sc.extra_poles or ()) if (c := self._column(p, v)) is not None]
        pole = self._column(sc.pole, v) if sc.pole is not None else None
        crossarm = self._crossarm(v)
        sectors = self._sectors(v)
        if pole is None:
            return PoleObservation(t, False, columns=tuple(columns), sectors_m=sectors)
        return PoleObservation(
            t,
            True,
            pole.range_m,
            pole.bearing_rad,
            pole.top_above_vehicle_m,
            n_points=1000,
            confidence=1.0,
            columns=(pole, *columns),
            crossarm=crossarm,
            sectors_m=sectors,
            seen_above_vehicle_m=pole.seen_above_vehicle_m,
        )
