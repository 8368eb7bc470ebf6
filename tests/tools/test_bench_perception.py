"""Perception benchmark tool: the Open3D reference, the figures it reports, the CLI."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from companiond.cli import main as cli_main
from companiond.config.perception import PerceptionConfig
from companiond.tools import bench_perception as bp

CFG = PerceptionConfig()


def test_reference_finds_the_pole_bin() -> None:
    """The Open3D reference lands in the pole's surface bin: within a bin diagonal of truth."""
    pairs, r_true, b_true = bp.scenario_frames(bp.SCENARIOS[0], CFG, 1, 0)
    obs = bp.ReferenceDetector(CFG).detect(pairs[0])
    assert obs.detected
    assert abs(obs.range_m - r_true) <= CFG.detector.bin_m * math.sqrt(2)
    assert abs(obs.bearing_rad - b_true) < math.radians(10.0)


def test_reference_handles_missing_and_empty_frames() -> None:
    """No frames or all-invalid frames: the reference answers 'none' too."""
    ref = bp.ReferenceDetector(CFG)
    assert not ref.detect([None, None]).detected
    pairs, _, _ = bp.scenario_frames(bp.SCENARIOS[0], CFG, 1, 0)
    zero = [type(f)(f.camera, f.time_s, np.zeros_like(f.depth)) for f in pairs[0]]
    assert not ref.detect(zero).detected


def test_latency_benchmark_reports_both_pipelines() -> None:
    """Each scenario reports median/p99 for ours and the reference, the ratio and accuracy."""
    res = bp.latency_benchmark(CFG, repeats=3, n_pairs=1, seed=0)
    assert set(res) == {"A", "B"}
    for r in res.values():
        for key in ("ours_median_ms", "ours_p99_ms", "reference_median_ms", "reference_p99_ms"):
            assert r[key] > 0.0
        assert r["speedup"] == pytest.approx(r["reference_median_ms"] / r["ours_median_ms"])
        assert set(r["accuracy"]) == {"ours", "paper", "reference"}
        assert r["accuracy"]["ours"]["range_err_mean_m"] < 0.03
    text = bp.format_latency(res)
    assert "speedup" in text and "reference" in text


def test_accuracy_summary_counts() -> None:
    """The summary counts eligible scenes, detections and false detections per pipeline."""
    results, summary = bp.accuracy_suite(CFG, 5, n_pole=6, n_empty=3, with_reference=True)
    assert len(results) == 9 and set(summary) == {"ours", "paper", "reference"}
    s = summary["ours"]
    assert s["scenes_with_pole"] == 6 and s["scenes_without_pole"] == 3
    assert 0 <= s["detected"] <= s["eligible"] <= 6
    assert "detection rate" in bp.format_accuracy(summary)
    table = bp.errors_table(results, "ours")
    assert table.shape[1] == 3 and len(table) >= s["detected"]


def test_cli_json(capsys) -> None:  # type: ignore[no-untyped-def]
    """`companiond bench perception --json` prints one JSON object with latency and targets."""
    rc = cli_main(
        [
            "bench",
            "perception",
            "--json",
            "--repeats",
            "2",
            "--pairs",
            "1",
            "--accuracy",
            "--scenes",
            "3",
            "--empty",
            "2",
            "--no-progress",
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"latency", "targets", "accuracy", "reference_threads", "cpu_count"}
    assert set(out["targets"]) >= {"A_median_ms", "B_speedup", "detection_rate"}
    assert out["accuracy"]["pipelines"]["ours"]["scenes_with_pole"] == 3


def test_cli_text(capsys) -> None:  # type: ignore[no-untyped-def]
    """The text form prints the latency table and the targets."""
    rc = cli_main(["bench", "perception", "--repeats", "2", "--pairs", "1", "--no-progress"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "Latency per two-frame pair" in text and "Targets:" in text


def test_cli_rejects_bad_arguments(capsys) -> None:  # type: ignore[no-untyped-def]
    """--repeats 0 is refused with exit code 2; a broken config file too."""
    assert cli_main(["bench", "perception", "--repeats", "0"]) == 2
    assert cli_main(["bench", "perception", "--config", "/nonexistent.yaml"]) == 2


def test_bench_loop_missing_module_exits_2(monkeypatch, capsys) -> None:  # type: ignore[no-untyped-def]
    """Without companiond.tools.bench_loop, `bench loop` says so and exits 2."""
    monkeypatch.setitem(sys.modules, "companiond.tools.bench_loop", None)
    assert cli_main(["bench", "loop"]) == 2
    assert "bench_loop" in capsys.readouterr().err


def test_bench_loop_dispatches_to_the_tool(capsys) -> None:  # type: ignore[no-untyped-def]
    """`bench loop --help` reaches companiond.tools.bench_loop's own parser."""
    pytest.importorskip("companiond.tools.bench_loop")
    with pytest.raises(SystemExit) as exc:
        cli_main(["bench", "loop", "--help"])
    assert exc.value.code == 0
    assert "bench loop" in capsys.readouterr().out


def test_accuracy_rows_report_each_row() -> None:
    """Every row runs on its own few scenes: the wall row with its sector figures, trees with
    the trunk counts, crossarm with its errors; the table names every row."""
    rows = bp.accuracy_rows(CFG, 5, 2, 2)
    assert set(rows) == set(bp.ROWS)
    assert rows["wall"]["summary"]["scenes_with_pole"] == 1
    assert rows["wall"]["sectors"]["sectors_with_obstacle"] > 0
    assert rows["trees"]["trees"]["scenes_without_pole"] >= 1
    assert rows["crossarm"]["summary"]["scenes_without_pole"] == 0
    assert set(rows["crossarm"]["crossarm"]) >= {"detection_rate", "height_err_p95_m"}
    _, default = bp.accuracy_suite(CFG, 5, n_pole=1, n_empty=1)
    text = bp.format_rows(default["ours"], rows)
    assert all(name in text for name in ("default", *bp.ROWS))
    assert "Obstacle sectors" in text and "Crossarm" in text and "Trees" in text
    with pytest.raises(ValueError, match="unknown row"):
        bp.accuracy_rows(CFG, 5, 1, 1, rows=("forest",))


def test_cli_rejects_unknown_rows(capsys) -> None:  # type: ignore[no-untyped-def]
    """--rows with an unknown name exits 2 and names the known rows."""
    assert cli_main(["bench", "perception", "--rows", "wall,forest", "--no-progress"]) == 2
    assert "known: wall, tilted, trees, crossarm" in capsys.readouterr().err
