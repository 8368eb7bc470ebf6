"""``companiond sitl``: fly a scenario closed-loop with the real daemon over UDP loopback."""

from __future__ import annotations

import argparse
import json
from typing import Any

HELP = "fly a SITL scenario: simulated autopilot + vehicle + scene, the real daemon over loopback"

DEFAULT_SPEEDUP = 4.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of sitl."""
    p.add_argument(
        "--scenario", default="paper-sim", help="name in sitl_fixtures/scenarios or path"
    )
    p.add_argument(
        "--law", choices=("paper", "barrier"), default=None, help="default: the config's"
    )
    p.add_argument(
        "--speedup", type=float, default=DEFAULT_SPEEDUP, help="simulated seconds per wall second"
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--config", default=None, help="base daemon config (default: shipped sitl.yaml)")
    p.add_argument("--log-dir", default=None, help="where the logs go (default: the config's)")
    p.add_argument(
        "--autopilot",
        default=None,
        metavar="ardupilot|CONNECTION",
        help="fly against ArduPilot's SITL instead of the simulated autopilot: 'ardupilot' starts "
        "the binary (--ardupilot-bin) itself; a CONNECTION (e.g. tcp:127.0.0.1:5760) uses one "
        "already running (see docs/sitl.md)",
    )
    p.add_argument(
        "--ardupilot-bin",
        default=None,
        metavar="PATH",
        help="with --autopilot ardupilot: the arducopter SITL binary (default $ARDUPILOT_SITL, "
        "else ../shared/ardupilot-sitl/arducopter from the project root)",
    )
    p.add_argument(
        "--daemon-connection",
        default=None,
        help="with --autopilot CONNECTION: the daemon's own connection to it (default: the same "
        "host, TCP port + 2, ArduPilot SITL's SERIAL1)",
    )
    p.add_argument("--verbose", action="store_true", help="let the daemon print to the terminal")
    p.add_argument(
        "--rc",
        choices=("mavlink", "crsf", "sbus"),
        default="mavlink",
        help="how the pilot's inspect transmitter reaches the daemon: the autopilot's RC_CHANNELS "
        "(default), or a simulated CRSF/SBUS receiver on a pseudo-terminal (rc.source)",
    )
    p.add_argument(
        "--truth-detector",
        action="store_true",
        help="perceive with the simulator's ideal detector (the scene's geometry: pole, columns, "
        "crossarm, obstacle sectors) instead of the flight detector "
        "(service.camera_source.truth_detector)",
    )
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="fly in lockstep on simulated time (the campaign's simulator, bit-exact replay) "
        "instead of the real-time daemon over loopback",
    )


def main(args: argparse.Namespace) -> int:
    """Load the scenario, fly it, print the summary."""
    import asyncio
    from pathlib import Path

    from companiond import resources
    from companiond.adapters import console
    from companiond.config import load_config
    from companiond.errors import CompaniondError, UsageError
    from companiond.sim.metrics import format_summary
    from companiond.sim.scenario import load_scenario, resolve_scenario

    # a ScenarioError or ConfigError is reported by cli.main (exit 2)
    scn = load_scenario(args.scenario)
    base = load_config(args.config or resources.config_path("sitl.yaml"))
    cfg = scn.config(base, args.law)
    if args.truth_detector:
        from companiond.config import with_overrides

        cfg = with_overrides(
            cfg,
            {"service.camera_source.kind": "scene", "service.camera_source.truth_detector": True},
            source="--truth-detector",
        )
    if not 0.1 <= args.speedup <= 50.0:
        raise UsageError("--speedup must be in [0.1, 50]")
    log_dir = Path(args.log_dir) if args.log_dir else Path(cfg.service.log.directory)
    try:
        if args.lockstep:
            from companiond.sim.montecarlo import fly_lockstep_logged

            summary = fly_lockstep_logged(scn, cfg, log_dir)
        elif args.autopilot is not None:
            summary = _fly_ardupilot(args, scn, cfg, log_dir)
        else:
            from companiond.sim.loopback import fly_loopback

            summary, _, _ = asyncio.run(
                fly_loopback(
                    scn,
                    resolve_scenario(args.scenario),
                    cfg,
                    args.speedup,
                    log_dir,
                    quiet=not args.verbose,
                    rc=args.rc,
                )
            )
    except (RuntimeError, ValueError, OSError) as exc:
        raise CompaniondError(str(exc)) from None
    if scn.scene.walls or scn.scene.extra_poles or scn.scene.blobs:
        from companiond.sim.metrics import closest_objects_m

        summary["closest_m"] = closest_objects_m(summary["sim_log"])
    if args.json:
        console.out(json.dumps(summary))
    else:
        console.out(format_summary(summary))
        console.out(
            f"logs              {summary['daemon_log']}\n                  {summary['sim_log']}"
        )
        console.out(
            f"wall              {summary.get('wall_flight_s', 0):.1f} s of flight "
            f"(speedup {summary.get('speedup')})"
        )
    return 0


def _fly_ardupilot(args: argparse.Namespace, scn: Any, cfg: Any, log_dir: Any) -> dict[str, Any]:
    """``--autopilot ardupilot`` (start the SITL binary) or ``--autopilot CONNECTION``."""
    import asyncio

    from companiond.adapters import console
    from companiond.errors import UsageError
    from companiond.sim.external import fly_external

    def progress(text: str) -> None:
        console.warn("sitl", text)

    if args.autopilot == "ardupilot":
        from companiond.sim.ardupilot import resolve_binary
        from companiond.sim.ardupilot_flight import fly_ardupilot_sitl

        if args.daemon_connection is not None:
            raise UsageError("sitl: --daemon-connection goes with --autopilot CONNECTION only")
        res = fly_ardupilot_sitl(
            scn,
            cfg,
            log_dir,
            resolve_binary(args.ardupilot_bin),
            args.speedup,
            quiet=not args.verbose,
            on_progress=progress,
        )
    else:
        if args.ardupilot_bin is not None:
            raise UsageError("sitl: --ardupilot-bin goes with --autopilot ardupilot only")
        res = asyncio.run(
            fly_external(
                scn,
                cfg,
                args.autopilot,
                args.daemon_connection,
                log_dir,
                quiet=not args.verbose,
                on_progress=progress,
            )
        )
    return res.summary
