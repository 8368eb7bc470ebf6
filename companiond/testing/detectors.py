"""Stand-in detectors and frame sources for service tests and benchmarks (dependency injection).

They honour the detector contract of ``companiond.core.perception.detector.Detector.detect``
(frames per camera, None = missing/stale; returns a PoleObservation) without doing perception.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from companiond.adapters.cameras import Clock, SyntheticCameraSource
from companiond.core.types import DepthFrame, PoleObservation


class FixedDetector:
    """Sees a pole at a fixed range/bearing whenever at least one frame is present."""

    def __init__(self, range_m: float = math.nan, bearing_rad: float = 0.0) -> None:
        self.range_m = range_m
        self.bearing_rad = bearing_rad
        self.calls: list[tuple[bool, ...]] = []  # per call: which cameras had a frame

    def detect(
        self,
        frames: Sequence[DepthFrame | None],
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        time_s: float | None = None,
    ) -> PoleObservation:
        """A detection at (range_m, bearing_rad), or none when no frame or range_m is NaN."""
        self.calls.append(tuple(f is not None for f in frames))
        t = 0.0 if time_s is None else time_s
        if not any(f is not None for f in frames) or not math.isfinite(self.range_m):
            return PoleObservation.none(t)
        return PoleObservation(t, True, self.range_m, self.bearing_rad, None, 400, 0.9)


class FailingDetector(FixedDetector):
    """Raises on every call (tests that perception errors are contained)."""

    def detect(
        self,
        frames: Sequence[DepthFrame | None],
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        time_s: float | None = None,
    ) -> PoleObservation:
        """Always raises RuntimeError."""
        self.calls.append(tuple(f is not None for f in frames))
        raise RuntimeError("detector exploded (test)")


def blank_source(
    n_cameras: int, clock: Clock, rate_hz: float = 30.0, shape: tuple[int, int] = (16, 16)
) -> SyntheticCameraSource:
    """A synthetic source of tiny empty depth images (frames for staleness, no rendering)."""
    img = np.zeros(shape, dtype=np.uint16)
    return SyntheticCameraSource(n_cameras, lambda _k: [img] * n_cameras, clock, rate_hz)
