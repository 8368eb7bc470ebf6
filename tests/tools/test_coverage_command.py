"""Tests of ``companiond coverage``: outputs written, bounds printed, bad input a clear error."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from companiond.cli import main

CONFIG = Path(__file__).resolve().parents[2] / "config" / "companiond.yaml"


def test_coverage_writes_pngs_html_text_and_prints_bounds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A coarse run of the paper sensor writes every output and prints the bounds and the rule."""
    out = tmp_path / "cov"
    rc = main(
        ["coverage", "--rig", "paper-single", "--out", str(out), "--step-rq", "0.5",
         "--step-dh", "0.5"]
    )  # fmt: skip
    assert rc == 0
    text = capsys.readouterr().out
    assert "protection zone: r_z >= 0.50 m, h_z >= 4.00 m, d_z >= 2.20 m" in text
    assert "rule:" in text
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert "paper-single_pitch+0.png" in pngs and "paper-single_pitch-20.png" in pngs
    assert len(pngs) == 5  # summary, 3 attitudes, footprint
    page = (out / "coverage.html").read_text(encoding="utf-8")
    assert page.count("data:image/png;base64,") == 5
    assert 'src="http' not in page and "<link" not in page  # self-contained
    assert "A_s/A_p" in (out / "coverage.txt").read_text(encoding="utf-8")


def test_coverage_json_on_stdout(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--json prints a parseable summary with the bounds of every rig."""
    rc = main(
        ["coverage", "--rig", "paper-single", "--rig", "paper-dual", "--json", "--out",
         str(tmp_path), "--step-rq", "0.5", "--step-dh", "1.0", "--pitch", "0"]
    )  # fmt: skip
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["rig"] for r in doc["rigs"]] == ["paper-single", "paper-dual"]
    assert doc["rigs"][0]["likely_r_q_m"][0] == pytest.approx(0.5)


def test_config_rig_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--rig with a config YAML analyses its perception.cameras."""
    data = yaml.safe_load(CONFIG.read_text(encoding="utf-8"))
    data["perception"]["cameras"] = [{"name": "front", "max_range_m": 6.0}]
    cfg = tmp_path / "one.yaml"
    cfg.write_text(yaml.safe_dump(data), encoding="utf-8")
    rc = main(
        ["coverage", "--rig", str(cfg), "--out", str(tmp_path / "o"), "--step-rq", "1.0",
         "--step-dh", "1.0", "--pitch", "0"]
    )  # fmt: skip
    assert rc == 0
    assert "one.yaml rig (front)" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv",
    [
        ["--step-rq", "0"],
        ["--threshold", "2"],
        ["--crossarm-radius", "-1"],
    ],
)
def test_bad_arguments_are_clear_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    """Nonsense grid, threshold or scenario values exit 2 with a message, no traceback."""
    coarse = ["--step-rq", "1.0", "--step-dh", "2.0"]
    rc = main(["coverage", "--rig", "paper-single", "--out", str(tmp_path), *coarse, *argv])
    assert rc == 2
    assert "coverage:" in capsys.readouterr().err


def test_broken_config_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A config file with an invalid camera exits 2 naming the key."""
    data = yaml.safe_load(CONFIG.read_text(encoding="utf-8"))
    data["perception"]["cameras"][0]["fx"] = -3.0
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml.safe_dump(data), encoding="utf-8")
    assert main(["coverage", "--rig", str(cfg), "--out", str(tmp_path)]) == 2
    assert "fx" in capsys.readouterr().err
    assert main(["coverage", "--rig", str(tmp_path / "missing.yaml"), "--out", str(tmp_path)]) == 2


def test_bad_pitch_list_is_an_argparse_error(capsys: pytest.CaptureFixture[str]) -> None:
    """A pitch list that is not numbers is rejected by the parser (exit 2)."""
    with pytest.raises(SystemExit) as exc:
        main(["coverage", "--pitch", "up,down"])
    assert exc.value.code == 2


def test_empirical_panel_and_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--empirical adds the measured-probability panel's table to coverage.txt."""
    rc = main(
        ["coverage", "--rig", "paper-dual", "--out", str(tmp_path), "--step-rq", "1.0",
         "--step-dh", "1.0", "--pitch", "0", "--empirical", "--samples", "1", "--emp-step-rq",
         "4", "--emp-step-dh", "8", "--emp-scale", "2", "--jobs", "1", "--no-progress"]
    )  # fmt: skip
    assert rc == 0
    text = (tmp_path / "coverage.txt").read_text(encoding="utf-8")
    assert "measured P(detect within 0.5 m), 1 samples/cell" in text
    assert "measured (detector, P(detect) >= 0.9 at every pitch" in capsys.readouterr().out
    assert (tmp_path / "paper-dual_pitch+0.png").stat().st_size > 0


@pytest.mark.parametrize(
    "argv", [["--samples", "0"], ["--emp-scale", "0"], ["--emp-scale", "100"], ["--pitch", ""]]
)
def test_bad_empirical_arguments_exit_2_before_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    """Bad sample counts, binning factors or an empty pitch list are rejected with a message."""
    rc = main(
        ["coverage", "--rig", "paper-dual", "--out", str(tmp_path), "--step-rq", "1.0",
         "--step-dh", "2.0", "--empirical", "--no-progress", *argv]
    )  # fmt: skip
    assert rc == 2
    assert "coverage" in capsys.readouterr().err


def test_out_path_that_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """An --out that exists as a file is a clear error before any work."""
    f = tmp_path / "f"
    f.write_text("x", encoding="utf-8")
    assert main(["coverage", "--rig", "paper-single", "--out", str(f)]) == 2
    assert "cannot create" in capsys.readouterr().err
