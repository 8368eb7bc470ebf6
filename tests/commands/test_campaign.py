"""``companiond campaign``: a few random flights, rows consistent with their logs."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from companiond.cli import main as cli_main
from companiond.sim.metrics import summarize_logs


def test_campaign_rows_match_their_logs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """2 random flights x 2 laws on 2 workers: 4 CSV rows; each row's safety figures are what
    its written logs recompute; the JSON summary has both laws."""
    out_csv = tmp_path / "c.csv"
    code = cli_main(
        [
            "campaign",
            "--runs",
            "2",
            "--seed",
            "5",
            "--law",
            "both",
            "--duration",
            "12",
            "--workers",
            "2",
            "--out",
            str(out_csv),
            "--logs",
            str(tmp_path / "logs"),
            "--json",
        ]
    )
    assert code == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(result["laws"]) == {"barrier", "paper"}
    assert result["laws"]["barrier"]["flights"] == 2
    with out_csv.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4
    assert {(r["run"], r["law"]) for r in rows} == {
        (str(i), law) for i in (0, 1) for law in ("barrier", "paper")
    }
    for r in rows:
        log = Path(r["log"])
        s = summarize_logs(log, log.with_suffix(".sim.jsonl"))
        assert s["law"] == r["law"]
        assert s["breaches"]["count"] == int(r["breaches_count"])
        assert s["breaches"]["deepest_m"] == pytest.approx(float(r["breaches_deepest_m"]))
        assert s["contacts"] == int(r["contacts"])
        assert s["min_range_m"] == pytest.approx(float(r["min_range_m"]))
    # the same seed flies the same flights
    a = [r for r in rows if r["law"] == "barrier"]
    b = [r for r in rows if r["law"] == "paper"]
    assert [x["pilot"] for x in a] == [x["pilot"] for x in b]


def test_campaign_rejects_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    """--runs 0 is a usage error."""
    assert cli_main(["campaign", "--runs", "0"]) == 2
    assert "--runs" in capsys.readouterr().err
