"""``companiond demo``: runs both laws and prints the state sequence and minimum ranges."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from companiond.cli import main


def test_demo_both_laws_prints_minimum_ranges(capsys: pytest.CaptureFixture[str]) -> None:
    """Default demo exits 0 and prints a state sequence and a minimum range for each law."""
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    assert "approach states" in out and "S3@" in out
    found = dict(re.findall(r"minimum range, law (\w+): ([0-9.]+) m", out))
    assert set(found) == {"barrier", "paper"}
    assert float(found["barrier"]) >= 3.0 - 0.05  # the demo's r_z is 3 m


def test_demo_single_law(capsys: pytest.CaptureFixture[str]) -> None:
    """--law paper runs only the paper law."""
    assert main(["demo", "--law", "paper", "--approach-s", "5", "--orbit-s", "2"]) == 0
    out = capsys.readouterr().out
    assert "law paper" in out and "law barrier" not in out


def test_demo_bad_config_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A broken config file is reported and the demo exits 2."""
    p = tmp_path / "bad.yaml"
    p.write_text("control:\n  protection_radius_m: -1\n")
    assert main(["demo", "--config", str(p)]) == 2
    assert "protection_radius_m" in capsys.readouterr().err


def test_demo_rejects_bad_numbers(capsys: pytest.CaptureFixture[str]) -> None:
    """Non-positive rate is rejected with exit 2."""
    assert main(["demo", "--rate", "0"]) == 2


def test_demo_without_orbit(capsys: pytest.CaptureFixture[str]) -> None:
    """--orbit-s 0 runs the approach only and still prints the minimum range (no crash)."""
    assert main(["demo", "--law", "barrier", "--approach-s", "3", "--orbit-s", "0"]) == 0
    out = capsys.readouterr().out
    assert "approach min range" in out and "orbit arc" not in out
    assert "minimum range, law barrier:" in out


@pytest.mark.parametrize(
    "argv", [["--approach-s", "0"], ["--approach-s", "-1"], ["--orbit-s", "-1"]]
)
def test_demo_rejects_empty_or_negative_phases(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    """An approach shorter than one control period, or a negative orbit, exits 2 (no crash)."""
    assert main(["demo", *argv]) == 2
    assert "--approach-s" in capsys.readouterr().err
