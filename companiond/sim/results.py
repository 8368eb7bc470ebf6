"""A campaign's rows on disk: a CSV journal written as flights complete, and a Parquet file.

Crash safety: a Parquet file is valid only once it is closed, so the rows stream to a **CSV
journal** instead (``campaign.csv``: the header, then one line per flight written with one
``write`` and flushed as the flight completes, in completion order). A campaign killed hard loses
at most the flights in the air; a torn last line (no newline) is dropped when the journal is read
back. When the run ends (completed, interrupted with Ctrl-C, or after failed flights) the journal is
rewritten sorted by (run, law) and the **Parquet** file beside it (``campaign.parquet``) is written
from the same rows, each through a temporary file and an atomic rename, so neither is ever
half-written.

Types: every cell goes through its text form (as the CSV holds it) and each column is typed from
its cells (all integers: int64; all numbers: float64, an empty cell null; otherwise string), so a
Parquet file written from a fresh run and one written from a resumed journal are the same table.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from companiond.errors import UsageError

Row = dict[str, Any]
KEY_COLUMNS = ("run", "law")
_INT = re.compile(r"^-?\d+$")


class ResultsError(UsageError):
    """A results file that cannot be read or continued; the message names the file."""


def cell(v: Any) -> str:
    """A value as the CSV journal holds it (None -> empty; floats exactly as Python writes them)."""
    if v is None:
        return ""
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return str(v)


def row_key(row: Mapping[str, Any]) -> tuple[int, str]:
    """(run, law) of a row, whatever the cells' types."""
    return (int(row["run"]), str(row["law"]))


def parquet_path_of(csv_path: str | Path) -> Path:
    """``campaign.csv`` -> ``campaign.parquet``."""
    return Path(csv_path).with_suffix(".parquet")


def csv_path_of(path: str | Path) -> Path:
    """``campaign.parquet`` -> ``campaign.csv`` (the journal beside it)."""
    return Path(path).with_suffix(".csv")


def _column_type(cells: Sequence[str]) -> str:
    filled = [c for c in cells if c != ""]
    if not filled:
        return "string"
    if all(_INT.match(c) for c in filled):
        return "int"
    try:
        for c in filled:
            float(c)
    except ValueError:
        return "string"
    return "float"


def typed_rows(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> list[Row]:
    """Rows with each column typed from its text cells (module docstring, "Types")."""
    text = [[cell(r.get(c)) for c in columns] for r in rows]
    kinds = [_column_type([t[i] for t in text]) for i in range(len(columns))]
    out: list[Row] = []
    for t in text:
        row: Row = {}
        for c, kind, v in zip(columns, kinds, t, strict=True):
            if kind == "string":
                row[c] = v
            elif v == "":
                row[c] = None
            else:
                row[c] = int(v) if kind == "int" else float(v)
        out.append(row)
    return out


def columns_of(rows: Iterable[Mapping[str, Any]], first: Sequence[str] = ()) -> list[str]:
    """Every column, in first-seen order."""
    keys = list(first)
    seen = set(keys)
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                keys.append(k)
    return keys


def read_journal(path: str | Path) -> tuple[list[str], list[Row]]:
    """(columns, rows) of a CSV journal; a torn last line (a crash mid-write) is left out."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ResultsError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if data and not data.endswith(b"\n"):
        data = data[: data.rfind(b"\n") + 1]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ResultsError(f"{p}: not a campaign CSV (not UTF-8 text)") from None
    reader = csv.DictReader(io.StringIO(text, newline=""))
    columns = list(reader.fieldnames or [])
    if text and not set(KEY_COLUMNS) <= set(columns):
        raise ResultsError(f"{p}: not a campaign CSV (no run/law columns)")
    rows = []
    for i, r in enumerate(reader, start=2):
        if None in r or any(v is None for v in r.values()):
            raise ResultsError(f"{p}: line {i}: {len(columns)} fields expected")
        rows.append(dict(r))
    return columns, typed_rows(rows, columns)


def read_parquet(path: str | Path) -> tuple[list[str], list[Row]]:
    """(columns, rows) of a campaign Parquet file."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    p = Path(path)
    try:
        table = pq.read_table(p)
    except (OSError, pa.ArrowException) as exc:
        raise ResultsError(f"{p}: not a readable Parquet file: {exc}") from None
    columns = list(table.column_names)
    if not set(KEY_COLUMNS) <= set(columns):
        raise ResultsError(f"{p}: not a campaign results file (no run/law columns)")
    return columns, table.to_pylist()


def read_results(path: str | Path) -> tuple[list[str], list[Row]]:
    """(columns, rows) of a results file, CSV or Parquet; for a Parquet file its CSV journal
    beside it counts too (a campaign killed hard has its latest rows only there). One row per
    (run, law): a later duplicate is an error."""
    p = Path(path)
    if not p.exists():
        raise ResultsError(f"{p}: no such results file")
    if p.suffix == ".parquet":
        columns, rows = read_parquet(p)
        j = csv_path_of(p)
        if j.exists():
            jc, jr = read_journal(j)
            columns = columns_of([], columns + [c for c in jc if c not in columns])
            have = {row_key(r) for r in rows}
            rows = typed_rows(rows + [r for r in jr if row_key(r) not in have], columns)
    else:
        columns, rows = read_journal(p)
    seen: set[tuple[int, str]] = set()
    for r in rows:
        k = row_key(r)
        if k in seen:
            raise ResultsError(f"{p}: flight run {k[0]} law {k[1]} appears twice")
        seen.add(k)
    return columns, rows


def _replace_atomically(path: Path, write: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_csv(path: Path, columns: Sequence[str], rows: Iterable[Mapping[str, Any]]) -> None:
    """A complete CSV (atomically)."""

    def w(tmp: Path) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            dw = csv.writer(fh)
            dw.writerow(columns)
            for r in rows:
                dw.writerow([cell(r.get(c)) for c in columns])

    _replace_atomically(path, w)


def write_parquet(path: Path, columns: Sequence[str], rows: Sequence[Mapping[str, Any]]) -> None:
    """The Parquet file of ``rows`` (typed as in the module docstring), atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    typed = typed_rows(rows, columns)
    kinds = {c: _column_type([cell(r.get(c)) for r in rows]) for c in columns}
    pa_type = {"int": pa.int64(), "float": pa.float64(), "string": pa.string()}
    schema = pa.schema([(c, pa_type[kinds[c]]) for c in columns])
    table = pa.Table.from_pylist(typed, schema=schema)
    _replace_atomically(path, lambda tmp: pq.write_table(table, tmp))


class ResultsJournal:
    """The rows of one campaign: earlier ones (resumed) plus each new one as it completes.

    :meth:`add` appends one line to the CSV journal and flushes it; :meth:`close` writes the sorted
    CSV and the Parquet file from every row (module docstring).
    """

    def __init__(
        self,
        csv_path: str | Path,
        prior_columns: Sequence[str] = (),
        prior_rows: Sequence[Mapping[str, Any]] = (),
    ) -> None:
        self.csv_path = Path(csv_path)
        self.parquet_path = parquet_path_of(self.csv_path)
        self.columns: list[str] = list(prior_columns)
        self.rows: list[Row] = [dict(r) for r in prior_rows]
        self._fh: Any = None
        self._on_disk = False  # the journal file holds the header and every row so far
        if self.rows:
            # start the journal from the rows we have, so a crash now loses none of them
            self._rewrite()

    def _rewrite(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        self.csv_path.parent.mkdir(parents=True, exist_ok=True)
        write_csv(self.csv_path, self.columns, self.rows)
        self._on_disk = True

    def _write_line(self, cells: Sequence[str]) -> None:
        if self._fh is None:
            self.csv_path.parent.mkdir(parents=True, exist_ok=True)
            mode = "a" if self._on_disk else "w"
            self._fh = open(self.csv_path, mode, newline="", encoding="utf-8")  # noqa: SIM115
            if not self._on_disk:
                self._on_disk = True
                self._write_line(self.columns)
        buf = io.StringIO()
        csv.writer(buf).writerow(cells)
        self._fh.write(buf.getvalue())  # one write per line: a crash tears at most this line
        self._fh.flush()

    def add(self, row: Mapping[str, Any]) -> None:
        """Record one completed flight (journal line written and flushed now)."""
        new_cols = [k for k in row if k not in self.columns]
        if new_cols:  # a column the journal's header lacks: rewrite it with the wider header
            self.columns.extend(new_cols)
            if self.rows:
                self._rewrite()
        self.rows.append(dict(row))
        self._write_line([cell(row.get(c)) for c in self.columns])

    def sorted_rows(self) -> list[Row]:
        """Every row, sorted by (run, law)."""
        return sorted(self.rows, key=row_key)

    def close(self) -> None:
        """Rewrite the journal sorted and write the Parquet file (both atomically)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        if not self.rows:
            return
        rows = self.sorted_rows()
        write_csv(self.csv_path, self.columns, rows)
        write_parquet(self.parquet_path, self.columns, rows)
