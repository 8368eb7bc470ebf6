"""The campaign's results files: the CSV journal survives a crash, CSV and Parquet hold the same
typed rows, and a resumed journal gives the same files as an uninterrupted one."""

from __future__ import annotations

from pathlib import Path

import pytest

from companiond.sim.results import (
    ResultsError,
    ResultsJournal,
    read_journal,
    read_parquet,
    read_results,
    typed_rows,
)

ROWS = [
    {"run": 1, "law": "barrier", "min_clearance_m": 0.5, "contacts": 0, "objs": ""},
    {"run": 0, "law": "barrier", "min_clearance_m": None, "contacts": 2, "objs": "pole;wire"},
    {"run": 0, "law": "paper", "min_clearance_m": 0.1 + 0.2, "contacts": 1, "objs": "pole"},
]


def test_journal_then_sorted_csv_and_parquet_with_the_same_rows(tmp_path: Path) -> None:
    """Rows stream to the journal as added; close() sorts it and writes Parquet; both read back
    to the same typed rows (floats exact, None for an empty number, ints as ints)."""
    j = ResultsJournal(tmp_path / "c.csv")
    for r in ROWS:
        j.add(r)
        assert len(read_journal(tmp_path / "c.csv")[1]) == ROWS.index(r) + 1  # flushed now
    j.close()
    cols, from_csv = read_journal(tmp_path / "c.csv")
    _, from_pq = read_parquet(tmp_path / "c.parquet")
    assert cols == ["run", "law", "min_clearance_m", "contacts", "objs"]
    assert from_csv == from_pq
    assert [(r["run"], r["law"]) for r in from_pq] == [(0, "barrier"), (0, "paper"), (1, "barrier")]
    assert from_pq[1]["min_clearance_m"] == 0.1 + 0.2
    assert from_pq[0]["min_clearance_m"] is None and from_pq[0]["contacts"] == 2
    assert from_pq[2]["objs"] == ""


def test_a_torn_last_line_is_dropped_and_resuming_gives_the_same_files(tmp_path: Path) -> None:
    """A journal cut mid-line (a crash while writing) reads back without that row; continuing it
    with the missing rows writes the same CSV bytes and Parquet rows as an uninterrupted run."""
    full = ResultsJournal(tmp_path / "full.csv")
    for r in ROWS:
        full.add(r)
    full.close()
    part = ResultsJournal(tmp_path / "part.csv")
    for r in ROWS[:2]:
        part.add(r)
    part._fh.close()  # a hard stop: no close(), and the last line half-written
    p = tmp_path / "part.csv"
    p.write_bytes(p.read_bytes()[:-7])
    cols, rows = read_results(p)
    assert [(r["run"], r["law"]) for r in rows] == [(1, "barrier")]
    resumed = ResultsJournal(p, cols, rows)
    for r in ROWS[1:]:
        resumed.add(r)
    resumed.close()
    assert p.read_bytes() == (tmp_path / "full.csv").read_bytes()
    assert read_parquet(tmp_path / "part.parquet") == read_parquet(tmp_path / "full.parquet")


def test_a_new_column_widens_the_journal() -> None:
    """Typed rows: a column of integers, of numbers, of text; an empty cell is None or ''."""
    rows = typed_rows(
        [{"a": "1", "b": "2.5", "c": "x"}, {"a": "", "b": "3", "c": ""}], ["a", "b", "c"]
    )
    assert rows == [{"a": 1, "b": 2.5, "c": "x"}, {"a": None, "b": 3.0, "c": ""}]


def test_widened_header_keeps_every_row(tmp_path: Path) -> None:
    """A row with a column the journal lacks rewrites it with the wider header."""
    j = ResultsJournal(tmp_path / "w.csv")
    j.add({"run": 0, "law": "paper"})
    j.add({"run": 1, "law": "paper", "log": "x.jsonl"})
    cols, rows = read_journal(tmp_path / "w.csv")
    assert cols == ["run", "law", "log"]
    assert rows == [
        {"run": 0, "law": "paper", "log": ""},
        {"run": 1, "law": "paper", "log": "x.jsonl"},
    ]
    j.close()


def test_bad_results_files_are_named_errors(tmp_path: Path) -> None:
    """Missing file, a CSV without run/law, a duplicated flight and a non-Parquet file raise
    ResultsError naming the file."""
    with pytest.raises(ResultsError, match="no such"):
        read_results(tmp_path / "none.csv")
    (tmp_path / "x.csv").write_text("a,b\n1,2\n", encoding="utf-8")
    with pytest.raises(ResultsError, match="run/law"):
        read_results(tmp_path / "x.csv")
    (tmp_path / "d.csv").write_text("run,law\n0,paper\n0,paper\n", encoding="utf-8")
    with pytest.raises(ResultsError, match="twice"):
        read_results(tmp_path / "d.csv")
    (tmp_path / "b.parquet").write_text("not parquet", encoding="utf-8")
    with pytest.raises(ResultsError, match=r"b\.parquet"):
        read_results(tmp_path / "b.parquet")
