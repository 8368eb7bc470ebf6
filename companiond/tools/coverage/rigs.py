"""The camera rigs the coverage analysis compares: the paper's two and any configured rig."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from companiond import resources
from companiond.config.perception import CameraConfig, DetectorConfig

# The paper's analysis sensor (Section IV.A): +-60 deg H and V, range R_C = 4 m, origin at the CoM.
_W, _H = 640, 480
_FX_60 = (_W / 2) / math.tan(math.radians(60.0))
_FY_60 = (_H / 2) / math.tan(math.radians(60.0))
# The flight rig (Remark 1): each camera +-30 deg H, +-23 deg V, optical axes pitched +-30 deg.
_FX_30 = (_W / 2) / math.tan(math.radians(30.0))
_FY_23 = (_H / 2) / math.tan(math.radians(23.0))
PAPER_RANGE_M = 4.0


@dataclass(frozen=True, slots=True)
class Rig:
    """A named camera rig: ``key`` is a file-name-safe label, ``title`` a human one.

    ``detector`` is the detector section the empirical run uses (None: the defaults).
    """

    key: str
    title: str
    cameras: tuple[CameraConfig, ...]
    detector: DetectorConfig | None = None


def paper_single_rig() -> Rig:
    """The paper's single forward sensor, +-60 x +-60 deg, range 4 m, no minimum range."""
    cam = CameraConfig(
        name="single60",
        width=_W,
        height=_H,
        fx=_FX_60,
        fy=_FY_60,
        min_range_m=0.0,
        max_range_m=PAPER_RANGE_M,
    )
    return Rig("paper-single", "paper single sensor (+-60 x +-60 deg, 4 m)", (cam,))


def paper_dual_rig() -> Rig:
    """The paper's dual rig: two +-30 x +-23 deg cameras pitched +30 / -30 deg, range 4 m, both at
    the CoM (the paper's assumption; the configured rig has real mount offsets)."""
    cams = tuple(
        CameraConfig(
            name=name,
            width=_W,
            height=_H,
            fx=_FX_30,
            fy=_FY_23,
            min_range_m=0.0,
            max_range_m=PAPER_RANGE_M,
            mount_pitch_deg=pitch,
        )
        for name, pitch in (("up", 30.0), ("down", -30.0))
    )
    return Rig("paper-dual", "paper dual rig (2 x +-30 x +-23 deg, pitched +-30 deg, 4 m)", cams)


def paper_realsense_rig() -> Rig:
    """One forward RealSense (+-30 x +-23 deg, range 4 m, axis along body x): the single
    non-gimballed sensor the paper's Remark 1 improves on."""
    cam = CameraConfig(
        name="forward", width=_W, height=_H, fx=_FX_30, fy=_FY_23, min_range_m=0.0,
        max_range_m=PAPER_RANGE_M,
    )  # fmt: skip
    return Rig("paper-realsense", "single forward RealSense (+-30 x +-23 deg, 4 m)", (cam,))


def config_rig(path: str | Path) -> Rig:
    """The ``perception.cameras`` of a companiond config file (ConfigError when it is invalid)."""
    from companiond.config import load_config

    p = Path(path)
    cfg = load_config(p)
    key = "config-" + "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in p.stem)
    names = ", ".join(c.name for c in cfg.perception.cameras)
    return Rig(key, f"{p.name} rig ({names})", cfg.perception.cameras, cfg.perception.detector)


def default_config_path() -> Path:
    """The shipped flight config (``config/companiond.yaml``): the configured rig by default."""
    return resources.config_path("companiond.yaml")
