"""``companiond run --config FILE``: the flight daemon."""

from __future__ import annotations

import argparse
import sys

HELP = "run the flight daemon (MAVLink link, cameras, perception, assisted control)"
GIL_SWITCH_INTERVAL_S = 0.0005


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of run."""
    p.add_argument("--config", required=True, help="YAML config file (see config/companiond.yaml)")
    p.add_argument(
        "--log-dir", default=None, help="override service.log.directory (one log per run)"
    )


def main(args: argparse.Namespace) -> int:
    """Load the config and run the daemon until SIGTERM/SIGINT."""
    import asyncio
    from pathlib import Path

    from companiond.config import load_flight_config
    from companiond.service.daemon import Daemon

    # exactly what check-config validates; a ConfigError is reported by cli.main (exit 2)
    cfg = load_flight_config(args.config)
    log_dir = Path(args.log_dir) if args.log_dir else None
    # the perception thread runs Python between its kernels; by default the event loop thread
    # may then wait up to 5 ms for the GIL, which shows as setpoint jitter: hand it over sooner
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    try:
        daemon = Daemon(cfg, config_path=str(args.config), log_directory=log_dir)
        return asyncio.run(daemon.run())
    except OSError as exc:
        print(f"companiond: cannot start: {exc}", file=sys.stderr)
        return 1
