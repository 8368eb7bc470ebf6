"""Measured detection probability over the coverage grid: render the scene with the simulator's
depth renderer and run the flight :class:`~companiond.core.perception.detector.Detector` on it.

Each cell (r_q, dh, pitch) is sampled ``samples`` times with a random crossarm orientation
``psi_c`` (uniform in [0, 360) deg) and fresh RealSense-like depth noise. A sample counts as a
detection when the detector reports a pole within ``range_tol_m`` of the true horizontal range (a
detection of something else is not a detection of the pole). Cells run in parallel worker
processes; every cell has its own seed, so the result does not depend on the number of workers.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

import numpy as np

from companiond.config.perception import CameraConfig, DetectorConfig
from companiond.errors import CompaniondError
from companiond.tools.coverage.analysis import Grid, Scenario
from companiond.tools.coverage.report import EmpiricalMaps
from companiond.tools.coverage.rigs import Rig

DEFAULT_GRID = Grid(r_step_m=0.5, dh_step_m=0.5)


class EmpiricalError(CompaniondError, RuntimeError):
    """The renderer or the detector failed on a cell (a bug there: the detector must not raise)."""


@dataclass(frozen=True)
class _Job:
    rig_index: int
    cameras: tuple[CameraConfig, ...]
    detector: DetectorConfig
    scale: int
    scenario: Scenario
    pitch_index: int
    pitch_deg: float
    dh_index: int
    dh_m: float
    r_index: int
    r_q_m: float
    samples: int
    seed: int
    range_tol_m: float
    noise: bool


# Per-process cache: (cameras, detector, scale) -> (PerceptionConfig, Detector, renderers).
_CACHE: dict[tuple[Any, ...], Any] = {}


def _setup(job: _Job) -> Any:
    key = (job.cameras, job.detector, job.scale)
    if key not in _CACHE:
        from companiond.config.perception import PerceptionConfig
        from companiond.core.perception.camera import scale_rig
        from companiond.core.perception.detector import Detector
        from companiond.sim.render import DepthRenderer

        cfg = scale_rig(PerceptionConfig(cameras=job.cameras, detector=job.detector), job.scale)
        _CACHE[key] = (cfg, Detector(cfg), [DepthRenderer(c) for c in cfg.cameras])
    return _CACHE[key]


def run_cell(job: _Job) -> tuple[_Job, int, int]:
    """``(job, correct, detected)`` counts over the job's samples (runs in a worker).

    Raises EmpiricalError naming the cell when rendering or detection raises.
    """
    try:
        return _run_cell(job)
    except Exception as exc:
        raise EmpiricalError(
            f"cell r_q={job.r_q_m:g} dh={job.dh_m:+g} pitch={job.pitch_deg:+g}: "
            f"{type(exc).__name__}: {exc}"
        ) from exc


def _run_cell(job: _Job) -> tuple[_Job, int, int]:
    from companiond.sim.render import DepthNoise, render_rig
    from companiond.sim.scene import Crossarm, Pole, Scene, Wires

    cfg, detector, renderers = _setup(job)
    rng = np.random.default_rng(
        [job.seed, job.rig_index, job.pitch_index, job.dh_index, job.r_index]
    )
    noise = DepthNoise() if job.noise else DepthNoise.off()
    sc = job.scenario
    correct = detected = 0
    for _ in range(job.samples):
        scene = Scene(
            pole=Pole(radius_m=sc.pole_radius_m, height_m=sc.pole_height_m),
            crossarm=Crossarm(
                half_length_m=sc.crossarm_radius_m, yaw_deg=float(rng.uniform(0.0, 360.0))
            ),
            wires=Wires(),
        )
        pitch = math.radians(job.pitch_deg)
        frames = render_rig(
            scene,
            cfg,
            job.r_q_m,
            0.0,
            -(sc.pole_height_m + job.dh_m),
            0.0,
            pitch,
            math.pi,  # nose toward the pole, as the geometric analysis
            0.0,
            rng,
            noise,
            renderers,
        )
        obs = detector.detect(frames, roll_rad=0.0, pitch_rad=pitch, time_s=0.0)
        if obs.detected:
            detected += 1
            if abs(obs.range_m - job.r_q_m) <= job.range_tol_m:
                correct += 1
    return job, correct, detected


def run_empirical(
    rigs: Sequence[Rig],
    scenario: Scenario | None = None,
    grid: Grid = DEFAULT_GRID,
    pitches_deg: Sequence[float] = (0.0, 20.0, -20.0),
    samples: int = 8,
    scale: int = 1,
    detector: DetectorConfig | None = None,
    jobs: int | None = None,
    seed: int = 0,
    range_tol_m: float = 0.5,
    noise: bool = True,
    progress: bool = True,
) -> list[EmpiricalMaps]:
    """Measured detection maps, one per rig. ``jobs`` = worker processes (default: all cores;
    1 runs in this process). ``scale`` bins every camera (same field of view, fewer pixels)."""
    if samples < 1:
        raise ValueError("samples must be >= 1")
    from companiond.core.perception.camera import scale_camera

    for rig in rigs:
        for cam in rig.cameras:
            scale_camera(cam, scale)  # ValueError for a bad factor, here rather than in a worker
    if not range_tol_m > 0.0:
        raise ValueError("range_tol_m must be > 0")
    scenario = scenario if scenario is not None else Scenario()
    if grid.dh_min_m <= -scenario.pole_height_m + 0.5:
        raise ValueError("grid reaches below 0.5 m above the ground")
    det = detector if detector is not None else DetectorConfig()
    rs, dhs = grid.r_values(), grid.dh_values()
    work = [
        _Job(
            ri,
            rig.cameras,
            rig.detector or det,
            scale,
            scenario,
            k,
            float(p),
            i,
            float(dh),
            j,
            float(r),
            samples,
            seed,
            range_tol_m,
            noise,
        )
        for ri, rig in enumerate(rigs)
        for k, p in enumerate(pitches_deg)
        for i, dh in enumerate(dhs)
        for j, r in enumerate(rs)
    ]
    shape = (len(rigs), len(pitches_deg), dhs.size, rs.size)
    correct = np.zeros(shape)
    found = np.zeros(shape)

    from tqdm import tqdm

    bar = tqdm(total=len(work), desc="empirical cells", unit="cell", disable=not progress)
    n_jobs = jobs if jobs is not None else (os.cpu_count() or 1)

    def store(res: tuple[_Job, int, int]) -> None:
        jb, c, d = res
        idx = (jb.rig_index, jb.pitch_index, jb.dh_index, jb.r_index)
        correct[idx], found[idx] = c / jb.samples, d / jb.samples
        bar.update(1)

    try:
        if n_jobs <= 1:
            for jb in work:
                store(run_cell(jb))
        else:
            import multiprocessing

            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=n_jobs, mp_context=ctx) as pool:
                futures = [pool.submit(run_cell, jb) for jb in work]
                for fut in as_completed(futures):
                    store(fut.result())
    finally:
        bar.close()
    return [
        EmpiricalMaps(
            rig.key,
            tuple(float(p) for p in pitches_deg),
            rs,
            dhs,
            correct[ri],
            found[ri],
            samples,
            range_tol_m,
        )
        for ri, rig in enumerate(rigs)
    ]
