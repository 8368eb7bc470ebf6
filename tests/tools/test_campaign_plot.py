"""The campaign's per-pilot usability chart (`companiond campaign --plot`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from companiond.cli import main as cli_main

pytest.importorskip("matplotlib")

from companiond.tools.campaign_plot import plot_by_pilot

BY_PILOT = {
    "barrier": {
        "full_stick": {"intent_delivered": 0.71, "stalled_share": 0.034},
        "spiral_in": {"intent_delivered": 0.50, "stalled_share": 0.10},
    },
    "ideal": {"full_stick": {"intent_delivered": 0.89, "stalled_share": None}},
}


def test_chart_is_written_in_the_format_of_its_suffix(tmp_path: Path) -> None:
    """A PNG and an SVG are written (nested folders made); a figure a law lacks is left out."""
    png = plot_by_pilot(BY_PILOT, "two laws", tmp_path / "a" / "c.png")
    svg = plot_by_pilot(BY_PILOT, "two laws", tmp_path / "c.svg")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in svg.read_bytes()[:400]


def test_nothing_to_draw_raises(tmp_path: Path) -> None:
    """No law, or no pilot kind: a ValueError, no file."""
    with pytest.raises(ValueError, match="no per-pilot figures"):
        plot_by_pilot({}, "none", tmp_path / "c.png")
    with pytest.raises(ValueError, match="no per-pilot figures"):
        plot_by_pilot({"barrier": {}}, "none", tmp_path / "c.png")
    assert not (tmp_path / "c.png").exists()


def test_summarise_draws_the_files_chart(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--summarise FILE --plot OUT draws the file's per-pilot figures (both columns of a
    campaign flown with --ideal) and says where."""
    rows = tmp_path / "c.csv"
    argv = ["campaign", "--runs", "1", "--seed", "1", "--duration", "4", "--law", "barrier",
            "--ideal", "--workers", "1", "--out", str(rows)]  # fmt: skip
    assert cli_main(argv) == 0
    capsys.readouterr()
    out = tmp_path / "chart.png"
    assert cli_main(["campaign", "--summarise", str(rows), "--plot", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG" and f"chart: {out}" in capsys.readouterr().out


def test_unknown_suffix_is_refused_before_any_flight(tmp_path: Path) -> None:
    """--plot with a format matplotlib is not asked to guess: exit 2, nothing flown."""
    out = tmp_path / "x.csv"
    code = cli_main(
        ["campaign", "--runs", "1", "--plot", str(tmp_path / "c.jpg"), "--out", str(out)]
    )
    assert code == 2 and not out.exists()


def test_a_chart_that_cannot_be_written_keeps_the_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The chart's file cannot be written (a folder stands there): the table is printed first,
    then a one-line error, exit 1; no traceback."""
    rows = tmp_path / "c.csv"
    argv = ["campaign", "--runs", "1", "--seed", "1", "--duration", "3", "--law", "barrier",
            "--workers", "1", "--out", str(rows)]  # fmt: skip
    assert cli_main(argv) == 0
    capsys.readouterr()
    (tmp_path / "taken.png").mkdir()
    code = cli_main(["campaign", "--summarise", str(rows), "--plot", str(tmp_path / "taken.png")])
    out, err = capsys.readouterr()
    assert code == 1
    assert "intent delivered" in out
    assert "the chart was not written" in err and "Traceback" not in err


def test_ideal_with_summarise_is_refused(tmp_path: Path) -> None:
    """--ideal asks for flights, --summarise flies none: a usage error (exit 2)."""
    code = cli_main(["campaign", "--summarise", str(tmp_path / "c.csv"), "--ideal"])
    assert code == 2
