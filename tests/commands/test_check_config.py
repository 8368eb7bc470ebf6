"""check-config compares the configured protection zone with the coverage analysis."""

from __future__ import annotations

from pathlib import Path

import pytest

from companiond import resources
from companiond.cli import main as cli_main


def test_shipped_config_meets_the_coverage_bounds(capsys: pytest.CaptureFixture[str]) -> None:
    """The shipped flight config's r_z, h_z and d_z are at least what coverage derives: no
    warning."""
    assert cli_main(["check-config", str(resources.config_path("companiond.yaml"))]) == 0
    out = capsys.readouterr()
    assert out.out.strip() == "ok" and "coverage" not in out.err


def test_a_zone_below_the_coverage_bounds_warns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """r_z and d_z below what coverage derives for the rig: one warning naming each key, the
    file still valid (exit 0)."""
    text = resources.config_path("companiond.yaml").read_text(encoding="utf-8")
    text = text.replace("  protection_radius_m: 3.0 ", "  protection_radius_m: 1.0 ", 1)
    text = text.replace("    box_half_width_m: 4.5 ", "    box_half_width_m: 2.2 ", 1)
    small = tmp_path / "small.yaml"
    small.write_text(text, encoding="utf-8")
    assert cli_main(["check-config", str(small)]) == 0
    out = capsys.readouterr()
    assert out.out.strip() == "ok"
    assert "control.protection_radius_m (r_z) 1 m is below the 2.75 m" in out.err
    assert "control.tzone.box_half_width_m (d_z) 2.2 m is below the 4.45 m" in out.err
    assert "box_height_m" not in out.err
