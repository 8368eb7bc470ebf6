"""``companiond bench warmup``: the first detection of a new process, cold and after each
warm-up.

Numba loads each detector stage's compiled kernels from its cache the first time the stage
runs, so the first detection with a pole in view costs more than the rest. The daemon warms a
throwaway detector before ``ready`` (:func:`companiond.service.daemon.warm_detector`). This
bench measures what that buys: each trial is a new Python process that renders a pole 2.5 m
ahead (not the warm-up's pose), warms per its mode, and times the first and the second
detection on those frames with a new flight detector. Modes: ``none`` (no warm-up), ``empty``
(empty frames, which stop before the pole fit) and ``rendered`` (the frames ``companiond run``
warms on, :func:`companiond.sim.render.warm_frames`). The figure is the ratio of the
first detection to the second, within each process: no cross-run timing.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from typing import Any

from companiond.errors import CompaniondError, UsageError

MODES = ("none", "empty", "rendered")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of bench warmup."""
    p.add_argument("--trials", type=int, default=3, help="new processes per mode (default 3)")
    p.add_argument("--config", metavar="FILE", help="daemon config (default: shipped sitl.yaml)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def trial(mode: str, config: str | None) -> dict[str, float]:
    """One trial in this process (meant to be a new one): warm per ``mode``, then time a new
    detector's first and second detection of a pole 2.5 m ahead; milliseconds."""
    import numpy as np

    from companiond import resources
    from companiond.config import load_config
    from companiond.core.perception.detector import Detector
    from companiond.service.daemon import warm_detector
    from companiond.sim import render as simrender
    from companiond.sim.scene import Scene

    if mode not in MODES:
        raise UsageError(f"warmup: mode must be one of {', '.join(MODES)}")
    cfg = load_config(config or resources.config_path("sitl.yaml"))
    # the pole 2.5 m north of a vehicle facing north, 1.5 m up (the warm-up's pose is another)
    frames = simrender.render_rig(
        Scene(), cfg.perception, -2.5, 0.0, -1.5, 0.0, 0.0, 0.0, 0.0,
        np.random.default_rng(11), simrender.DepthNoise(),
    )  # fmt: skip
    warm_ms = 0.0
    if mode == "empty":
        warm_ms = 1000.0 * warm_detector(cfg)
    elif mode == "rendered":
        warm_ms = 1000.0 * warm_detector(cfg, simrender.warm_frames(cfg.perception))
    det = Detector(cfg.perception)
    out: list[float] = []
    for k in range(2):
        t0 = time.perf_counter()
        obs = det.detect(frames, 0.0, 0.0, k / 30.0)
        out.append(1000.0 * (time.perf_counter() - t0))
        if not obs.detected:
            raise CompaniondError("warmup: the bench's pole was not detected (a broken render?)")
    return {"warm_ms": warm_ms, "first_ms": out[0], "second_ms": out[1]}


def _run_trial(mode: str, config: str | None) -> dict[str, float]:
    cmd = [sys.executable, "-m", "companiond.tools.bench_warmup", mode]
    if config:
        cmd.append(config)
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=600)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise CompaniondError(f"warmup: a {mode} trial failed: {tail}")
    result: dict[str, float] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def main(args: argparse.Namespace) -> int:
    """Run ``--trials`` new processes per mode; print the medians and the first/second ratio."""
    from companiond.adapters import console

    if args.trials < 1:
        raise UsageError("warmup: --trials must be >= 1")
    rows: dict[str, dict[str, Any]] = {}
    for mode in MODES:
        runs = []
        for i in range(args.trials):
            console.warn("bench warmup", f"{mode} trial {i + 1}/{args.trials}")
            runs.append(_run_trial(mode, args.config))
        first = statistics.median(r["first_ms"] for r in runs)
        second = statistics.median(r["second_ms"] for r in runs)
        rows[mode] = {
            "trials": len(runs),
            "warm_ms": round(statistics.median(r["warm_ms"] for r in runs), 1),
            "first_ms": round(first, 1),
            "second_ms": round(second, 1),
            "first_over_second": round(
                statistics.median(r["first_ms"] / r["second_ms"] for r in runs), 1
            ),
        }
    if args.json:
        console.out(json.dumps(rows, indent=1))
        return 0
    console.out("warm-up     trials  warm-up (ms)  first (ms)  second (ms)  first/second")
    for mode, r in rows.items():
        console.out(
            f"{mode:<10} {r['trials']:>7} {r['warm_ms']:>13.1f} {r['first_ms']:>11.1f}"
            f" {r['second_ms']:>12.1f} {r['first_over_second']:>13.1f}"
        )
    console.out("medians over new processes; first/second: the same process's two detections")
    return 0


if __name__ == "__main__":  # a trial's own process: python -m companiond.tools.bench_warmup MODE
    print(json.dumps(trial(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else None)))
