"""Run logs: JSON lines, one file per run, never overwritten, NaN-safe, level filter; writes
that never stop the caller (full disk, I/O errors, a slow disk) and the folder's disk budget."""

from __future__ import annotations

import errno
import json
import math
import os
import shutil
import subprocess
import threading
from pathlib import Path

import pytest

from companiond.adapters.logs import RunLog, prune_logs
from companiond.adapters.mavlink import TlogWriter


def test_lines_have_common_keys(tmp_path: Path) -> None:
    """Every line is a JSON object with event, t, wall (ISO UTC) and level."""
    log = RunLog(tmp_path)
    log.write("run_start", 0.0, schema=1)
    log.record({"event": "tick", "t": 0.02, "mode": "manual", "cmd": None})
    log.write("failsafe", 0.04, "warning", kind="rc_stale", active=True)
    log.close()
    lines = [json.loads(x) for x in log.path.read_text().splitlines()]
    assert [r["event"] for r in lines] == ["run_start", "tick", "failsafe"]
    for r in lines:
        assert {"event", "t", "wall", "level"} <= set(r)
        assert r["wall"].endswith("Z")
    assert lines[2]["level"] == "warning" and lines[1]["t"] == 0.02


def test_nan_becomes_null(tmp_path: Path) -> None:
    """Non-finite floats are written as null, so every line stays valid JSON."""
    log = RunLog(tmp_path)
    log.write("detection", 1.0, range_m=math.nan, v=[1.0, math.inf])
    log.close()
    r = json.loads(log.path.read_text())
    assert r["range_m"] is None and r["v"] == [1.0, None]


def test_one_file_per_run_never_overwritten(tmp_path: Path) -> None:
    """Two runs in the same second get two files; the first is untouched."""
    a = RunLog(tmp_path)
    a.write("run_start", 0.0)
    a.close()
    before = a.path.read_text()
    b = RunLog(tmp_path)
    b.write("run_start", 0.0)
    b.close()
    assert a.path != b.path and a.path.read_text() == before
    assert b.tlog_path.suffix == ".tlog" and b.tlog_path.stem == b.path.stem


def test_level_filter(tmp_path: Path) -> None:
    """Lines below the configured level are dropped."""
    log = RunLog(tmp_path, level="warning")
    log.write("tick", 0.0)
    log.write("failsafe", 0.0, "warning")
    log.close()
    assert [json.loads(x)["event"] for x in log.path.read_text().splitlines()] == ["failsafe"]


def test_write_after_close_is_noop(tmp_path: Path) -> None:
    """Writing after close neither raises nor writes."""
    log = RunLog(tmp_path)
    log.close()
    log.write("tick", 0.0)
    assert log.path.read_text() == ""


# -- nothing on the ground stops the flight path ------------------------------------------------


class FakeDisk:
    """An injected opener whose files fail on demand (ENOSPC, EIO, EROFS) or take few bytes."""

    def __init__(self) -> None:
        self.files: dict[Path, bytearray] = {}
        self.fail: int | None = None  # errno raised by every write while set
        self.room: int | None = None  # bytes accepted before ENOSPC (a partial write)
        self.fail_open: int | None = None
        self.fail_close = False
        self.writes = 0

    def open(self, path: Path) -> FakeDisk.File:
        if self.fail_open is not None:
            raise OSError(self.fail_open, os.strerror(self.fail_open))
        if path in self.files:
            raise FileExistsError(path)
        self.files[path] = bytearray()
        return FakeDisk.File(self, path)

    class File:
        def __init__(self, disk: FakeDisk, path: Path) -> None:
            self.disk, self.path = disk, path

        def write(self, data: bytes | memoryview) -> int:
            d = self.disk
            d.writes += 1
            if d.fail is not None:
                raise OSError(d.fail, os.strerror(d.fail))
            if d.room is not None:
                if d.room == 0:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                n = min(len(data), d.room)
                d.room -= n
                d.files[self.path] += bytes(data[:n])
                return n
            d.files[self.path] += bytes(data)
            return len(data)

        def close(self) -> None:
            if self.disk.fail_close:
                raise OSError(errno.EIO, "close failed")


class Clock:
    """A monotonic clock the test moves (the writer's retry period runs on it)."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _lines(data: bytes) -> list[dict[str, object]]:
    return [json.loads(x) for x in data.decode().splitlines()]


@pytest.mark.parametrize(
    "err", [errno.ENOSPC, errno.EIO, errno.EROFS], ids=["ENOSPC", "EIO", "EROFS"]
)
def test_write_error_reported_once_never_raised(tmp_path: Path, err: int) -> None:
    """A failing disk: write/record/flush/close never raise, the error is reported once, the
    lost lines are counted, and logging resumes (with a log_gap line) when the disk recovers."""
    disk, clock = FakeDisk(), Clock()
    reports: list[str] = []
    log = RunLog(tmp_path, opener=disk.open, on_error=reports.append, retry_s=5.0, clock=clock)
    log.write("run_start", 0.0)
    assert log.sync()
    disk.fail = err
    for i in range(50):
        log.write("tick", float(i))
        log.record({"event": "tick", "t": float(i)})
        log.flush()
    assert log.sync()
    assert len(reports) == 1 and os.strerror(err) in reports[0] and str(log.path) in reports[0]
    assert log.writer.stats.degraded and log.writer.stats.dropped_error == 100
    disk.fail = None
    log.write("tick", 98.0)  # within the retry period: not tried, counted
    assert log.sync()
    assert log.writer.stats.dropped_error == 101
    clock.t += 5.0
    log.write("tick", 99.0)
    assert log.sync()
    assert not log.writer.stats.degraded
    log.write("run_end", 100.0)
    log.close()
    recs = _lines(bytes(disk.files[log.path]))
    assert recs[0]["event"] == "run_start" and recs[-1]["event"] == "run_end"
    assert [r["t"] for r in recs if r["event"] == "tick"] == [99.0]
    gap = next(r for r in recs if r["event"] == "log_gap")
    assert gap["lost_lines"] == 101 and os.strerror(err) in str(gap["error"])
    assert len(reports) == 1


def test_partial_write_never_tears_a_line_in_the_middle(tmp_path: Path) -> None:
    """A disk that fills mid-line: the rest of that line is written first when room returns, so
    every line of the file is whole JSON."""
    disk, clock = FakeDisk(), Clock()
    log = RunLog(tmp_path, opener=disk.open, on_error=lambda _m: None, clock=clock)
    log.write("run_start", 0.0)
    assert log.sync()
    disk.room = 7  # the next write stops 7 bytes into a line
    for i in range(20):
        log.write("tick", float(i), note="x" * 40)
    assert log.sync()
    disk.room = None
    clock.t += 10.0
    for i in range(20, 25):
        log.write("tick", float(i))
        assert log.sync()
    log.close()
    recs = _lines(bytes(disk.files[log.path]))  # raises if a line were torn
    ticks = [r["t"] for r in recs if r["event"] == "tick"]
    assert ticks[0] == 0.0 and ticks[-1] == 24.0
    assert log.writer.stats.dropped_error == 19


def test_full_queue_drops_and_counts(tmp_path: Path) -> None:
    """A writer stuck on a slow disk: lines beyond the queue bound are dropped and counted, the
    caller never waits, and a queue overflow is reported once."""
    gate = threading.Event()
    entered = threading.Event()

    class SlowFile:
        def write(self, data: bytes | memoryview) -> int:
            entered.set()
            gate.wait(10.0)
            return len(data)

        def close(self) -> None:
            pass

    reports: list[str] = []
    log = RunLog(tmp_path, opener=lambda p: SlowFile(), on_error=reports.append, max_queue=5)
    log.write("run_start", 0.0)
    log.flush()
    assert entered.wait(10.0)  # the writer is now inside a write that does not return
    for i in range(100):
        log.write("tick", float(i))
    assert log.writer.stats.dropped_full == 95
    assert len(reports) == 1 and "queue full" in reports[0]
    gate.set()
    log.close()


def test_close_never_raises(tmp_path: Path) -> None:
    """close() with a file whose close fails, twice, raises nothing."""
    disk = FakeDisk()
    disk.fail_close = True
    log = RunLog(tmp_path, opener=disk.open)
    log.write("run_start", 0.0)
    log.close()
    log.close()
    log.write("tick", 1.0)  # after close: a no-op


def test_log_folder_unwritable_at_start(tmp_path: Path) -> None:
    """A log file that cannot be created at start: RunLog still constructs (the daemon flies),
    reports once, and creates the file when it becomes possible."""
    disk, clock = FakeDisk(), Clock()
    disk.fail_open = errno.EROFS
    reports: list[str] = []
    log = RunLog(tmp_path, opener=disk.open, on_error=reports.append, clock=clock)
    assert len(reports) == 1 and "Read-only file system" in reports[0]
    log.write("run_start", 0.0)
    assert log.sync()
    disk.fail_open = None
    clock.t += 10.0
    log.write("tick", 1.0)
    assert log.sync()
    log.write("tick", 2.0)
    log.close()
    assert [r["event"] for r in _lines(bytes(disk.files[log.path]))][-1] == "tick"


def test_tlog_write_error_never_raises(tmp_path: Path) -> None:
    """TlogWriter on a failing disk: write and close never raise, one report, counted drops."""
    disk = FakeDisk()
    reports: list[str] = []
    tlog = TlogWriter(tmp_path / "x.tlog", opener=disk.open, on_error=reports.append)
    tlog.write(b"\xfd" + bytes(20))
    assert tlog.sync()
    disk.fail = errno.ENOSPC
    for _ in range(100):
        tlog.write(b"\xfd" + bytes(20))
    assert tlog.sync()
    tlog.close()
    assert len(reports) == 1 and "No space left" in reports[0]
    assert tlog.stats.written_records == 1 and tlog.stats.dropped_error == 100


def test_tlog_flushes_within_250_ms_by_default(tmp_path: Path) -> None:
    """The .tlog writer thread writes at least every 250 ms (what a SIGKILL can lose), and a
    flush() hands the queue to the file without waiting for the interval."""
    tlog = TlogWriter(tmp_path / "x.tlog")
    assert tlog._writer._interval_s <= 0.25
    tlog.write(b"\xfd" + bytes(20), unix_time_s=1.7e9)
    assert tlog.sync()
    assert (tmp_path / "x.tlog").stat().st_size == 8 + 21
    tlog.close()


def test_endpoint_dispatches_while_the_tlog_disk_is_full(tmp_path: Path) -> None:
    """Received packets are dispatched and sends go out while the .tlog cannot be written."""
    from companiond.adapters.mavlink import MavlinkEndpoint

    disk = FakeDisk()
    disk.fail = errno.ENOSPC
    tlog = TlogWriter(tmp_path / "x.tlog", opener=disk.open, on_error=lambda _m: None)
    ep = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 191, tlog=tlog)
    got: list[object] = []
    ep.on_message = got.append
    enc = MavlinkEndpoint("udpin:127.0.0.1:0", 1, 1)
    for _ in range(20):
        ep._on_bytes(bytes(enc.mav.heartbeat_encode(2, 3, 0, 4, 4).pack(enc.mav)))
        ep.mav.heartbeat_send(18, 8, 0, 0, 4)
    tlog.close()
    assert len(got) == 20 and ep.stats.tx_packets == 20


def _tiny_tmpfs(tmp_path: Path, size: str = "64k") -> Path:
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("a real full filesystem needs root (mount -t tmpfs); the fake disk covers it")
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mnt)],
        capture_output=True,
        check=False,
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    return mnt


def test_real_full_filesystem(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """On a real 64 kB tmpfs, through the API the daemon uses today (no callbacks): RunLog and
    TlogWriter fill it, never raise (write, flush, close), report once each on stderr, and the
    .jsonl holds only whole lines. Root only (mount); skipped otherwise."""
    mnt = _tiny_tmpfs(tmp_path)
    try:
        log = RunLog(mnt, "info")
        tlog = TlogWriter(log.tlog_path)
        for i in range(3000):
            log.write("tick", float(i), pad="y" * 100)
            log.record({"event": "tick", "t": float(i)})
            tlog.write(b"\xfd" + bytes(40))
            if i % 100 == 0:
                log.flush()
        assert log.sync() and tlog.sync()
        tlog.close()
        log.close()
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 2 and all("No space left on device" in e for e in err), err
        assert log.writer.stats.dropped_error > 0 and tlog.stats.dropped_error > 0
        text = log.path.read_bytes()
        whole = text[: text.rfind(b"\n") + 1]
        assert len(_lines(whole)) > 10
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


# -- the disk budget ----------------------------------------------------------------------------


def _old_run(directory: Path, stem: str, size: int, mtime: float) -> None:
    for suffix in (".jsonl", ".tlog"):
        p = directory / f"{stem}{suffix}"
        p.write_bytes(b"x" * size)
        os.utime(p, (mtime, mtime))


def test_prune_removes_oldest_runs_first_never_the_current(tmp_path: Path) -> None:
    """Over budget: whole runs go, oldest first, until the folder fits; the current run stays
    even when it alone is over; other files are not touched."""
    _old_run(tmp_path, "companiond-20240101-000000-1", 1000, 1_000_000)
    _old_run(tmp_path, "companiond-20240102-000000-2", 1000, 2_000_000)
    _old_run(tmp_path, "companiond-20240103-000000-3-1", 1000, 3_000_000)
    (tmp_path / "notes.txt").write_bytes(b"n" * 10_000)
    (tmp_path / "companiond-x.review").mkdir()
    removed = prune_logs(tmp_path, 4500, {"companiond-20240103-000000-3-1"})
    assert sorted(p.name for p in removed) == [
        "companiond-20240101-000000-1.jsonl",
        "companiond-20240101-000000-1.tlog",
    ]
    removed = prune_logs(tmp_path, 100, {"companiond-20240103-000000-3-1"})
    assert {p.name[:29] for p in removed} == {"companiond-20240102-000000-2."}
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == [
        "companiond-20240103-000000-3-1.jsonl",
        "companiond-20240103-000000-3-1.tlog",
        "companiond-x.review",
        "notes.txt",
    ]


def test_runlog_applies_the_budget(tmp_path: Path) -> None:
    """A RunLog with a budget prunes old runs from its writer thread, keeping its own files."""
    _old_run(tmp_path, "companiond-20240101-000000-1", 5000, 1_000_000)
    log = RunLog(tmp_path, max_total_bytes=2000)
    log.write("run_start", 0.0)
    assert log.sync()
    log.close()
    assert not (tmp_path / "companiond-20240101-000000-1.jsonl").exists()
    assert log.path.exists()


def test_from_config_applies_the_budget_in_mb(tmp_path: Path) -> None:
    """RunLog.from_config: the directory override, the level and max_total_mb (10^6 bytes)."""
    from companiond.config.service import LogConfig

    log = RunLog.from_config(LogConfig(max_total_mb=3, level="warning"), tmp_path)
    assert log.max_total_bytes == 3_000_000 and log.min_level == 30
    assert log.directory == tmp_path
    log.close()
    unbounded = RunLog.from_config(LogConfig(max_total_mb=None), tmp_path)
    assert unbounded.max_total_bytes is None
    unbounded.close()
