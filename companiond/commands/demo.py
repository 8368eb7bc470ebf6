"""``companiond demo``: the control core flown closed-loop on a kinematic vehicle, both laws."""

from __future__ import annotations

import argparse

HELP = (
    "closed-loop demo of the control core on a kinematic vehicle: full stick at the pole from "
    "6 m, then a lateral-stick orbit; prints the state sequence and the minimum range per law"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of demo."""
    p.add_argument("--law", choices=["paper", "barrier", "both"], default="both")
    p.add_argument("--config", help="take the control: section from this YAML config file")
    p.add_argument(
        "--protection-radius",
        type=float,
        default=None,
        help="r_z in m (default: the config's, or 3.0 as config/companiond.yaml)",
    )
    p.add_argument("--tau", type=float, default=0.3, help="vehicle velocity/yaw lag, s")
    p.add_argument("--delay", type=float, default=0.2, help="vehicle command delay, s")
    p.add_argument("--rate", type=float, default=50.0, help="control rate, Hz")
    p.add_argument("--start", type=float, default=6.0, help="start range, m")
    p.add_argument("--approach-s", type=float, default=30.0, help="full-stick phase, s")
    p.add_argument("--orbit-s", type=float, default=20.0, help="lateral-stick phase, s")
    p.add_argument(
        "--orbit-stick", type=float, default=0.3, help="lateral stick in the orbit, fraction"
    )


def main(args: argparse.Namespace) -> int:
    """Run the scenario for each law and print what happened."""
    import math

    from companiond.adapters import console
    from companiond.config import load_config, with_overrides
    from companiond.config.control import ControlConfig
    from companiond.core.types import InspectState, StickRequest
    from companiond.errors import UsageError
    from companiond.testing.kinematic import (
        KinematicVehicle,
        TraceRow,
        run_closed_loop,
        swept_arc_rad,
    )

    if args.config:
        base = load_config(args.config).control
    else:
        base = ControlConfig(protection_radius_m=3.0)
    if args.protection_radius is not None:
        base = with_overrides(base, {"protection_radius_m": args.protection_radius})
    if not (
        args.tau >= 0
        and args.delay >= 0
        and args.orbit_s >= 0
        and args.rate > 0
        and args.start > 0
        and args.approach_s * args.rate >= 1  # at least one control step of approach
    ):
        raise UsageError(
            "--tau, --delay, --orbit-s >= 0 and --rate, --start, --approach-s > 0 "
            "(at least one control period) required"
        )
    laws = ["barrier", "paper"] if args.law == "both" else [args.law]
    r_z = base.protection_radius_m
    full = base.max_horizontal_speed_m_s
    lateral = args.orbit_stick * full
    console.out(
        f"companiond demo: kinematic vehicle (velocity/yaw lag {args.tau:g} s, command delay "
        f"{args.delay:g} s), control {args.rate:g} Hz, perfect perception, r_z {r_z:g} m"
    )
    console.out(
        f"  approach: full stick ({full:g} m/s) at the pole from {args.start:g} m for "
        f"{args.approach_s:g} s; orbit: lateral stick {lateral:g} m/s for {args.orbit_s:g} s"
    )

    def sequence(rows: list[TraceRow], prev: InspectState | None) -> list[str]:
        out = []
        for r in rows:
            if r.state is not prev:
                out.append(f"{r.state.short}@{r.time_s:.2f}s")
                prev = r.state
        return out

    half_step = 0.5 / args.rate
    summary = []
    for law in laws:
        cfg = with_overrides(base, {"law": law})
        v = KinematicVehicle(
            north_m=-args.start, tau_s=args.tau, yaw_tau_s=args.tau, delay_s=args.delay
        )
        approach = run_closed_loop(
            cfg,
            v,
            lambda t, s: StickRequest(full, 0.0, 0.0, 0.0),
            args.approach_s,
            rate_hz=args.rate,
            inspect_enabled=lambda t: t >= half_step,  # one Manual step, then Inspect
        )
        # The orbit continues from where the approach left the vehicle (fresh core state:
        # the pilot re-arms Inspect), nose on the pole, lateral stick only.
        orbit = run_closed_loop(
            cfg,
            v,
            lambda t, s: StickRequest(0.0, lateral, 0.0, 0.0),
            args.orbit_s,
            rate_hz=args.rate,
        )
        a_min = min(approach, key=lambda r: r.range_m)
        o_rng = [r.range_m for r in orbit]
        arc = math.degrees(abs(swept_arc_rad(orbit)))
        console.out(f"\nlaw {law}")
        seq = sequence(approach, None)
        console.out(f"  approach states ({len(seq)} changes): " + " ".join(seq[:40]))
        if len(seq) > 40:
            console.out(f"    ... {len(seq) - 40} more")
        console.out(
            f"  approach min range {a_min.range_m:.4f} m at t {a_min.time_s:.2f} s "
            f"(r_z {r_z:g} m, {a_min.range_m - r_z:+.4f} m), final {approach[-1].range_m:.3f} m"
        )
        overall = a_min.range_m
        if orbit:  # --orbit-s 0 skips the orbit
            seq = sequence(orbit, None)
            console.out(f"  orbit states ({len(seq)} changes): " + " ".join(seq[:40]))
            console.out(
                f"  orbit arc {arc:.1f} deg, range {min(o_rng):.3f}..{max(o_rng):.3f} m "
                f"(start {o_rng[0]:.3f} m), max |bearing| "
                f"{math.degrees(max(abs(r.bearing_rad) for r in orbit)):.1f} deg"
            )
            overall = min(overall, min(o_rng))
        summary.append((law, overall))
    console.out()
    for law, r_min in summary:
        console.out(
            f"minimum range, law {law}: {r_min:.4f} m (r_z {r_z:g} m, {r_min - r_z:+.4f} m)"
        )
    return 0
