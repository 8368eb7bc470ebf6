"""``companiond check-config FILE``: validate a config file.

Beyond validation, the configured protection zone is compared with what ``companiond coverage``
derives for the configured camera rig (the same rule and grid, docs/coverage.md): a configured
r_z, h_z or d_z below it is a warning (the file is still valid; exit 0).
"""

from __future__ import annotations

import argparse
from typing import Any

from companiond.adapters import console

HELP = "validate a config file: print 'ok' (exit 0) or every error with its key (exit 2)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of check-config."""
    p.add_argument("file", help="YAML config file")


def main(args: argparse.Namespace) -> int:
    """Load the file; print ok or the errors; warn about a zone smaller than coverage derives."""
    from companiond import resources
    from companiond.config import load_flight_config

    # the same validation `run` does; a ConfigError is reported by cli.main: every problem, exit 2
    cfg = load_flight_config(args.file, resources.scene_path)
    for line in zone_warnings(cfg):
        console.warn("check-config", line)
    console.out("ok")
    return 0


def zone_warnings(cfg: Any) -> list[str]:
    """The configured r_z, h_z, d_z that are smaller than ``companiond coverage`` recommends for
    the config's own cameras (``perception.cameras``), one line each; a note when the analysis
    cannot run (the ``tools`` extra missing, no likely-detection region)."""
    try:
        from companiond.tools.coverage.analysis import compute_maps, recommend
        from companiond.tools.coverage.rigs import Rig
    except ImportError as exc:
        return [f"protection zone not compared with the coverage analysis ({exc.name} missing: "
                "install the tools extra)"]  # fmt: skip
    p = cfg.perception
    names = ", ".join(c.name for c in p.cameras)
    rec = recommend(compute_maps(Rig("config", f"configured rig ({names})", p.cameras, p.detector)))
    if rec.r_z_m is None or rec.h_z_m is None or rec.d_z_m is None:
        return ["the coverage analysis finds no likely-detection region for the configured "
                "cameras: protection zone not compared"]  # fmt: skip
    ctl = cfg.control
    tz = ctl.tzone
    out = []
    for key, have, need in (
        ("control.protection_radius_m (r_z)", ctl.protection_radius_m, rec.r_z_m),
        ("control.tzone.box_height_m (h_z)", tz.box_height_m, rec.h_z_m),
        ("control.tzone.box_half_width_m (d_z)", tz.box_half_width_m, rec.d_z_m),
    ):
        if have < need - 1e-9:
            out.append(
                f"{key} {have:g} m is below the {need:.2f} m `companiond coverage` derives for "
                f"the configured cameras ({names}; docs/coverage.md)"
            )
    if out and not tz.enabled:
        out.append("control.tzone.enabled is false: only r_z is enforced")
    return out
