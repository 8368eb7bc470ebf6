"""``companiond bench warmup``: one trial's figures, the command's table, bad arguments."""

from __future__ import annotations

import json
import math

import pytest

from companiond import cli
from companiond.errors import UsageError
from companiond.tools.bench_warmup import MODES, trial


def test_a_trial_times_a_detected_pole_after_its_warm_up() -> None:
    """A trial (in this process) gives finite, positive times for the warm-up (zero without
    one) and both detections; the pole 2.5 m ahead is detected (a trial raises otherwise)."""
    for mode in MODES:
        r = trial(mode, None)
        assert all(math.isfinite(v) and v >= 0.0 for v in r.values())
        assert r["first_ms"] > 0.0 and r["second_ms"] > 0.0
        assert (r["warm_ms"] == 0.0) == (mode == "none")


def test_the_command_runs_one_new_process_per_mode_and_trial(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """--trials 1 --json: one row per mode with the medians and the first/second ratio, and a
    progress line per trial on stderr."""
    assert cli.main(["bench", "warmup", "--trials", "1", "--json"]) == 0
    out, err = capsys.readouterr()
    rows = json.loads(out)
    assert list(rows) == list(MODES)
    for r in rows.values():
        assert r["trials"] == 1 and r["first_ms"] > 0.0 and r["first_over_second"] > 0.0
    assert err.count("trial 1/1") == len(MODES)


def test_bad_arguments_are_usage_errors(capsys: pytest.CaptureFixture[str]) -> None:
    """--trials 0 exits 2 naming the option; an unknown mode is refused by the trial."""
    assert cli.main(["bench", "warmup", "--trials", "0"]) == 2
    assert "--trials must be >= 1" in capsys.readouterr().err
    with pytest.raises(UsageError, match="mode must be one of"):
        trial("lukewarm", None)
