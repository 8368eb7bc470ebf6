"""``companiond campaign``: rows consistent with their logs, the same on every engine, resumable,
and summarised from the file alone."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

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
            "8",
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


def _campaign(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict[str, Any]]:
    code = cli_main(["campaign", *argv, "--json"])
    out = capsys.readouterr().out.strip().splitlines()
    return code, (json.loads(out[-1]) if out else {})


@pytest.mark.slow
def test_ray_engine_writes_the_same_rows_as_the_local_pool(
    ray_cluster: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The same campaign on the local pool and on Ray writes byte-identical CSVs and equal
    summaries."""
    common = ["--runs", "2", "--seed", "8", "--duration", "3", "--workers", "2"]
    code, local = _campaign(capsys, *common, "--out", str(tmp_path / "l.csv"))
    assert code == 0
    code, ray = _campaign(capsys, *common, "--engine", "ray", "--out", str(tmp_path / "r.csv"))
    assert code == 0 and ray["engine"] == "ray"
    assert (tmp_path / "l.csv").read_bytes() == (tmp_path / "r.csv").read_bytes()
    assert ray["laws"] == local["laws"] and ray["by_pilot"] == local["by_pilot"]


@pytest.mark.slow
def test_a_stopped_campaign_resumed_gives_the_uninterrupted_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """4 flights in one go, and 2 flights + a torn journal line (a hard stop mid-write) resumed to
    4: the same CSV bytes, the same Parquet table and the same summary (table, bounds, per
    pilot); --summarise on the Parquet file alone gives it again; only missing flights re-fly."""
    import pyarrow.parquet as pq

    common = ["--law", "barrier", "--seed", "6", "--duration", "3", "--workers", "1"]
    code, full = _campaign(
        capsys, *common, "--runs", "4", "--out", str(tmp_path / "a.csv"), "--target-rate", "1e-3"
    )
    assert code == 0 and full["flown"] == 4
    b = tmp_path / "b.csv"
    code, _ = _campaign(capsys, *common, "--runs", "2", "--out", str(b))
    assert code == 0
    b.write_bytes(b.read_bytes()[:-9])  # the second flight's line torn: it must fly again
    code, resumed = _campaign(
        capsys, "--resume", str(b), "--runs", "4", "--law", "barrier", "--target-rate", "1e-3"
    )
    assert code == 0
    assert resumed["resumed"] == 1 and resumed["flown"] == 3
    assert resumed["seed"] == 6 and resumed["duration_s"] == 3.0  # taken from the file
    assert b.read_bytes() == (tmp_path / "a.csv").read_bytes()
    assert pq.read_table(tmp_path / "b.parquet").equals(pq.read_table(tmp_path / "a.parquet"))
    assert resumed["laws"] == full["laws"] and resumed["by_pilot"] == full["by_pilot"]
    assert full["laws"]["barrier"]["flights_needed_breach"] > 0
    code = cli_main(
        ["campaign", "--summarise", str(tmp_path / "b.parquet"), "--target-rate", "1e-3", "--json"]
    )
    summ = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0 and summ["laws"] == full["laws"] and summ["by_pilot"] == full["by_pilot"]
    code = cli_main(["campaign", "--summarise", str(tmp_path / "a.csv")])
    table = capsys.readouterr().out
    assert code == 0
    assert "rate, 95 % upper bound" in table and "95 % interval (m)" in table


def test_resume_refuses_another_campaign(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--resume with a different --seed or --duration than the file's is a usage error (exit 2)."""
    f = tmp_path / "c.csv"
    f.write_text("run,campaign_seed,law,campaign_duration_s\n0,3,barrier,12.0\n", encoding="utf-8")
    assert cli_main(["campaign", "--resume", str(f), "--seed", "4"]) == 2
    assert "seed" in capsys.readouterr().err
    assert cli_main(["campaign", "--resume", str(f), "--duration", "30"]) == 2
    assert "12" in capsys.readouterr().err
    # a file from before --pilots drew from the default set
    assert cli_main(["campaign", "--resume", str(f), "--pilots", "tzone"]) == 2
    err = capsys.readouterr().err
    assert "--pilots tzone, but" in err and "from default" in err
    assert cli_main(["campaign", "--runs", "1", "--pilots", "kamikaze"]) == 2
    assert "wire_seeker" in capsys.readouterr().err
    assert cli_main(["campaign", "--summarise", str(tmp_path / "none.csv")]) == 2
    assert cli_main(["campaign", "--target-rate", "2", "--summarise", str(f)]) == 2
