"""``companiond bench soak``: a short soak of the real daemon, its figures and its verdict."""

from __future__ import annotations

import asyncio
import gc
import json
import math
from typing import Any

import pytest

from companiond.service import metrics
from companiond.tools import soak

SHORT_SIM_S = 600.0  # ten simulated minutes
SHORT_SPEEDUP = 40.0  # in 15 wall seconds
# A five-minute second half cannot resolve memory as the two-hour run does: Python's allocator
# takes memory in 256 KiB arenas, and one more arena in five minutes already reads as 3 MiB/h.
# Descriptors, threads and tasks are counted exactly: they must not grow at all.
SHORT_BOUNDS = {"rss_mib": 32.0, "fds": 0.0, "threads": 0.0, "tasks": 0.0}


def test_short_soak_figures_are_finite_and_within_bounds(monkeypatch: pytest.MonkeyPatch) -> None:
    """Ten simulated minutes of the real daemon (signing, logs, .tlog, the scripted pilot): every
    figure is finite, descriptors, threads and tasks do not grow, memory stays within its bound,
    the log queues stay below their caps, setpoints flowed and the daemon exited 0."""
    # the daemon keeps its newest 100 000 timings (half an hour of flight to fill): keep 2000
    # here, so that ten minutes are past the warm-up as the second hour of the real soak is
    monkeypatch.setattr(metrics, "TIMINGS_KEPT", 2000)
    # The soak counts this process's descriptors: close what earlier tests in this process left
    # for the garbage collector first, or one closing mid-soak reads as a change (the suite runs
    # in pytest-xdist workers, in no fixed order).
    gc.collect()
    result = asyncio.run(soak.soak(SHORT_SIM_S, SHORT_SPEEDUP, samples=11, bounds=SHORT_BOUNDS))
    assert result["ok"], result["problems"]
    assert result["exit_code"] == 0
    samples = result["samples"]
    assert len(samples) == 11
    assert samples[-1]["sim_s"] >= SHORT_SIM_S
    for s in samples:
        assert all(math.isfinite(v) for v in s.values())
        assert s["fds"] > 0 and s["rss_mib"] > 0 and s["threads"] >= 3
        assert s["log_queue"] < 20_000 and s["tlog_queue"] < 50_000
        assert 0 < s["stream_table"] <= 256 or s["sim_s"] < 1.0
    first, last = samples[0], samples[-1]
    assert (last["fds"], last["threads"], last["tasks"]) == (
        first["fds"],
        first["threads"],
        first["tasks"],
    )
    # setpoints and detections flowed to the end: both grew over the second half (how many
    # depends on how fast this machine keeps up at the speed-up, which the soak reports and
    # the test does not judge)
    middle = samples[len(samples) // 2]
    assert last["setpoints"] > middle["setpoints"] > 0
    assert last["detections"] > middle["detections"] > 0
    assert last["log_mib"] > first["log_mib"]
    assert result["growth_per_hour"]["log_mib"] > 0
    text = soak.format_table(result)
    assert "start" in text and "middle" in text and "end" in text and text.endswith("ok")


def test_bench_soak_command_json_with_the_real_detector(capsys: pytest.CaptureFixture[str]) -> None:
    """``companiond bench soak --json --detector real`` runs the flight Detector on the blank
    frames and prints one JSON object whose verdict matches the exit code."""
    from companiond.cli import main

    argv = ["--sim-seconds", "30", "--speedup", "10", "--samples", "3", "--detector", "real"]
    code = main(["bench", "soak", *argv, "--json"])
    out = json.loads(capsys.readouterr().out)
    assert out["detector"] == "real" and len(out["samples"]) == 3
    assert (code == 0) == out["ok"]
    assert out["samples"][-1]["detections"] > 0


def _sample(t: float, **over: Any) -> soak.Sample:
    base: dict[str, Any] = {
        "sim_s": t, "wall_s": t / 20, "rss_mib": 60.0, "fds": 12, "threads": 5, "tasks": 7,
        "log_mib": t / 100, "log_queue": 0, "tlog_queue": 0, "log_dropped": 0,
        "stream_table": 1, "setpoints": int(t * 16), "steps": int(t * 50),
        "detections": int(t * 10),
    }  # fmt: skip
    base.update(over)
    return soak.Sample(**base)


def test_growth_is_the_second_half_slope_and_the_verdict_names_the_figure() -> None:
    """Growth per hour is the least-squares slope of the second half (warm-up excluded); a leak
    over its bound, a non-finite figure or a negative descriptor count fail by name."""
    warm = [_sample(t, rss_mib=50.0 + t / 100) for t in (0.0, 600.0, 1200.0)]
    flat = [_sample(t) for t in (1800.0, 2400.0, 3000.0, 3600.0)]
    g = soak._growth(warm + flat)
    assert g["rss_mib"] == pytest.approx(0.0, abs=1e-9) and g["fds"] == 0.0
    ok, problems = soak._verdict(warm + flat, g, soak.BOUNDS)
    assert ok and not problems
    leak = [
        _sample(t, fds=12 + int(t // 1800), rss_mib=60.0 + t / 360) for t in range(0, 7201, 600)
    ]
    g = soak._growth(leak)
    assert g["rss_mib"] == pytest.approx(10.0) and g["fds"] > soak.BOUNDS["fds"]
    ok, problems = soak._verdict(leak, g, soak.BOUNDS)
    assert not ok and any(p.startswith("rss_mib grows") for p in problems)
    assert any(p.startswith("fds grows") for p in problems)
    bad = [_sample(0.0), _sample(1.0, rss_mib=math.nan), _sample(2.0, fds=-1)]
    ok, problems = soak._verdict(bad, soak._growth(bad), soak.BOUNDS)
    assert not ok and any("rss_mib" in p for p in problems) and any("fds" in p for p in problems)


def test_slope_per_hour_degenerate_inputs() -> None:
    """Fewer than two points, or all at one instant, give a slope of 0 (no growth measured)."""
    assert soak.slope_per_hour([], []) == 0.0
    assert soak.slope_per_hour([5.0], [1.0]) == 0.0
    assert soak.slope_per_hour([5.0, 5.0], [1.0, 2.0]) == 0.0
    assert soak.slope_per_hour([0.0, 3600.0], [1.0, 3.0]) == pytest.approx(2.0)


@pytest.mark.parametrize(
    "argv",
    [
        ["--sim-seconds", "0"],
        ["--speedup", "0"],
        ["--speedup", "500"],
        ["--samples", "2"],
        ["--camera-hz", "nan"],
    ],
)
def test_bench_soak_bad_arguments_exit_2(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    """A soak that cannot be flown as asked is a usage error (exit 2) naming the argument."""
    from companiond.cli import main

    assert main(["bench", "soak", *argv]) == 2
    assert "bench soak" in capsys.readouterr().err


def test_process_figures_read_this_process() -> None:
    """RSS, descriptors and threads of this process are positive and plausible."""
    rss, fds, threads = soak.process_figures()
    assert 1.0 < rss < 24 * 1024 and fds >= 3 and threads >= 1
