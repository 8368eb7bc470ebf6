"""``companiond run --config FILE``: the flight daemon."""

from __future__ import annotations

import argparse

HELP = "run the flight daemon (MAVLink link, cameras, perception, assisted control)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of run."""
    p.add_argument("--config", required=True, help="YAML config file (see config/companiond.yaml)")
    p.add_argument(
        "--log-dir", default=None, help="override service.log.directory (one log per run)"
    )
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="perceive, decide and log everything, but never send a setpoint (the bench check "
        "with the props off)",
    )


def main(args: argparse.Namespace) -> int:
    """Load the config and run the daemon until SIGTERM, SIGINT or SIGHUP."""
    import asyncio
    from pathlib import Path

    from companiond import resources
    from companiond.adapters.rc import make_rc_source
    from companiond.commands.compose import camera_source_and_detector
    from companiond.config import load_flight_config
    from companiond.errors import CompaniondError
    from companiond.service.daemon import Daemon
    from companiond.service.runtime import fast_gil_handover
    from companiond.sim.render import warm_frames

    # exactly what check-config validates; a ConfigError is reported by cli.main (exit 2)
    cfg = load_flight_config(args.config, resources.scene_path)
    log_dir = Path(args.log_dir) if args.log_dir else None
    sources, detector = camera_source_and_detector(cfg)
    try:
        daemon = Daemon(
            cfg,
            config_path=str(args.config),
            camera_source_factory=sources,
            detector=detector,
            rc_source_factory=make_rc_source,
            log_directory=log_dir,
            dry_run=args.dry_run,
            warm_frames=lambda: warm_frames(cfg.perception),
        )
        with fast_gil_handover():
            return asyncio.run(daemon.run())
    except OSError as exc:
        raise CompaniondError(f"cannot start: {exc}") from None
