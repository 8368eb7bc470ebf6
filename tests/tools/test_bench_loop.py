"""``bench loop`` smoke test: the real daemon runs and one JSON object is printed (no timing)."""

from __future__ import annotations

import argparse
import json

import pytest

from companiond.tools import bench_loop


@pytest.mark.slow
def test_bench_loop_json(capsys: pytest.CaptureFixture[str]) -> None:
    """--json prints one object with every figure, the targets and a clean daemon exit."""
    p = argparse.ArgumentParser()
    bench_loop.add_arguments(p)
    assert bench_loop.main(p.parse_args(["--json", "--seconds", "3"])) == 0
    res = json.loads(capsys.readouterr().out)
    for key in ("rc_to_setpoint_ms", "setpoint_jitter_ms", "frame_to_setpoint_ms"):
        assert {"n", "p50", "p99", "max"} <= set(res[key])
    assert res["daemon_exit_code"] == 0 and res["detections"] > 0
    assert set(res["met"]) == set(bench_loop.TARGETS)
