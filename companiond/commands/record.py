"""``companiond record --out FILE.db3``: record the depth streams in librealsense's format."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "record both depth streams to a librealsense .db3 (RealSense cameras or the simulator)"

REPO_ROOT = Path(__file__).resolve().parents[2]
SYSTEM_CONFIG = Path("/etc/companiond/companiond.yaml")


def default_config() -> Path:
    """/etc/companiond/companiond.yaml when it exists, else the shipped config/companiond.yaml."""
    return SYSTEM_CONFIG if SYSTEM_CONFIG.exists() else REPO_ROOT / "config" / "companiond.yaml"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of record."""
    p.add_argument("--out", required=True, type=Path, help="the recording to write (NAME.db3)")
    p.add_argument("--seconds", type=float, default=10.0, help="how long to record, s (default 10)")
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="companiond YAML: the rig, rate and RealSense settings (default "
        "/etc/companiond/companiond.yaml, else the shipped config/companiond.yaml)",
    )
    p.add_argument(
        "--source",
        choices=("realsense", "synthetic", "scene"),
        default="realsense",
        help="realsense: the rig's cameras; scene: the renderer along a scripted pass round the "
        "pole; synthetic: the renderer at a fixed pose 3 m from the pole (default realsense)",
    )
    p.add_argument(
        "--scene",
        type=Path,
        default=None,
        help="scene or scenario file for scene/synthetic (default: the config's "
        "service.camera_source.path if it is a scene source, else the default scene)",
    )
    p.add_argument(
        "--fast",
        action="store_true",
        help="scene/synthetic: render as fast as possible instead of in real time (the "
        "RealSense Viewer then plays the recording faster; companiond's replay is unaffected)",
    )


def main(args: argparse.Namespace) -> int:
    """Record, then print what was written."""
    from companiond.adapters import console
    from companiond.adapters.recording import RecordingError, sidecar_path
    from companiond.config import load_config
    from companiond.errors import CompaniondError, UsageError

    if not (args.seconds > 0.0 and args.seconds <= 86_400.0):
        raise UsageError("--seconds must be in (0, 86400]")
    out: Path = args.out
    if out.suffix != ".db3":
        raise UsageError(f"--out {out}: a librealsense recording ends in .db3")
    for p in (out, sidecar_path(out)):
        if p.exists():
            raise UsageError(f"{p} exists: a recording is never overwritten")
    cfg_path = args.config or default_config()
    cfg = load_config(cfg_path)
    console.warn("record", f"config {cfg_path}; source {args.source}; {args.seconds:g} s")
    try:
        if args.source == "realsense":
            from companiond.tools.record import record_realsense

            result = record_realsense(
                cfg, out, args.seconds, lambda line: console.warn("record", line)
            )
        else:
            from tqdm import tqdm

            from companiond.tools.record import record_rendered

            bar = tqdm(total=round(args.seconds * cfg.service.camera_source.rate_hz), unit="pair")

            def progress(done: int, total: int) -> None:
                bar.update(done - bar.n)

            try:
                result = record_rendered(
                    cfg,
                    out,
                    args.seconds,
                    args.source,
                    scene_path=args.scene,
                    realtime=not args.fast,
                    progress=progress,
                )
            finally:
                bar.close()
    except ImportError as exc:
        raise CompaniondError(
            f"pyrealsense2 is needed to record ({exc}): pip install 'companiond[realsense]'"
        ) from None
    except (RecordingError, ValueError, OSError) as exc:
        raise CompaniondError(str(exc)) from None
    console.out(
        f"{result.path}: {result.frames} frames ({result.pairs} frame pairs, "
        f"{result.poses} poses), {result.bytes / 1e6:.1f} MB; sidecar {sidecar_path(result.path)}"
    )
    return 0
