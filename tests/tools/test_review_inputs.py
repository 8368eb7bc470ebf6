"""``companiond review`` on damaged, foreign and odd inputs, through the CLI ``main``."""

from __future__ import annotations

import json
import shutil
import struct
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from companiond import resources
from companiond.cli import main
from companiond.tools.review.reader import read_flight

LOGS = Path(__file__).resolve().parents[2] / "sitl_fixtures" / "logs"


def _review(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    rc = main(["review", *(str(a) for a in argv)])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return rc, out, err


def _lines(path: Path) -> list[bytes]:
    return path.read_bytes().splitlines(keepends=True)


@pytest.fixture
def breach_copy(tmp_path: Path) -> Path:
    """The clean sample run, alone (no tlog, no SITL truth) in a temporary directory."""
    p = tmp_path / "run.jsonl"
    shutil.copy(LOGS / "sample-breach.jsonl", p)
    return p


def test_empty_file_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """An empty log exits 2 with one error line naming the file."""
    p = tmp_path / "empty.jsonl"
    p.write_bytes(b"")
    rc, out, err = _review(capsys, p, "--no-plots")
    assert rc == 2
    assert "empty" in err and "empty.jsonl" in err
    assert out == ""


def test_whitespace_and_nul_only_file_is_empty(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A file of NUL padding and newlines (power loss before the first write) is empty."""
    p = tmp_path / "nul.jsonl"
    p.write_bytes(b"\x00" * 512 + b"\n\n")
    rc, _, err = _review(capsys, p, "--no-plots")
    assert rc == 2 and "empty" in err


@pytest.mark.parametrize(
    "content",
    [
        b"[tool.ruff]\nline-length = 100\n",  # a text file of another format
        b'{"a": 1}\n{"b": 2}\n',  # JSON lines, but not companiond records
        bytes(range(256)) * 8,  # binary
        b'{"event": "tick", "t": "soon"}\n',  # the right keys with the wrong types
    ],
    ids=["toml", "other-jsonl", "binary", "bad-types"],
)
def test_foreign_file_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes
) -> None:
    """A file that is not a companiond log exits 2 and says so."""
    p = tmp_path / "foreign.jsonl"
    p.write_bytes(content)
    rc, out, err = _review(capsys, p, "--no-plots")
    assert rc == 2
    assert "not a companiond log" in err
    assert out == ""


def test_missing_file_and_lonely_tlog_are_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A path that does not exist, or a .tlog without its .jsonl, exits 2."""
    rc, _, err = _review(capsys, tmp_path / "nope.jsonl", "--no-plots")
    assert rc == 2 and "no such file" in err
    shutil.copy(LOGS / "sample-breach.tlog", tmp_path / "x.tlog")
    rc, _, err = _review(capsys, tmp_path / "x.tlog", "--no-plots")
    assert rc == 2 and "x.jsonl" in err
    rc, _, err = _review(capsys, tmp_path, "--no-plots")
    assert rc == 2 and "no companiond" in err


def test_cut_mid_line_reads_up_to_the_damage(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A log cut mid-line is read up to the cut, with warnings on stderr and in the summary."""
    lines = _lines(breach_copy)
    keep = lines[:200]
    breach_copy.write_bytes(b"".join(keep) + lines[200][:37])
    rc, out, err = _review(capsys, breach_copy, "--no-plots", "--json")
    assert rc == 0
    s = json.loads(out)
    assert "cut off mid-line at line 201" in err
    assert "no run_end" in err
    assert any("cut off mid-line at line 201" in w for w in s["warnings"])
    assert s["clean_shutdown"] is False
    n_ticks = sum(1 for ln in keep if b'"event": "tick"' in ln)
    assert s["ticks"] == n_ticks


def test_single_partial_line_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A log whose only line was cut (power loss during the first write) cannot be reviewed."""
    p = tmp_path / "cut.jsonl"
    p.write_bytes(_lines(LOGS / "sample-breach.jsonl")[0][:40])
    rc, _, err = _review(capsys, p, "--no-plots")
    assert rc == 2 and "cut.jsonl" in err


def test_damaged_lines_in_the_middle_are_skipped_and_listed(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Corrupt lines mid-file (a bad SD block) are skipped, counted and named by line number."""
    lines = _lines(breach_copy)
    lines[10] = b"\x00\xff garbage \xfe\n"
    lines[11] = lines[11][: len(lines[11]) // 2] + b"\n"
    breach_copy.write_bytes(b"".join(lines))
    rc, out, err = _review(capsys, breach_copy, "--no-plots", "--json")
    assert rc == 0
    assert "skipped 2 damaged line(s): 11, 12" in err
    s = json.loads(out)
    assert s["clean_shutdown"] is True


def test_unknown_records_and_keys_are_ignored_with_a_warning(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Unknown events are counted in one warning; unknown keys change nothing."""
    base_rc, base_out, _ = _review(capsys, breach_copy, "--no-plots", "--json")
    assert base_rc == 0
    recs = [json.loads(ln) for ln in _lines(breach_copy)]
    mixed: list[bytes] = []
    for r in recs:
        r2 = dict(r, future_key={"nested": [1, 2]})
        mixed.append(json.dumps(r2).encode() + b"\n")
        if r["event"] == "state_change":
            mixed.append(json.dumps({"event": "ai_opinion", "t": r["t"]}).encode() + b"\n")
    breach_copy.write_bytes(b"".join(mixed))
    rc, out, err = _review(capsys, breach_copy, "--no-plots", "--json")
    assert rc == 0
    assert "ignored" in err and "ai_opinion x" in err
    base, got = json.loads(base_out), json.loads(out)
    for key in ("range", "breaches", "time_in_state_s", "detection", "failsafes", "latency_ms"):
        assert got[key] == base[key], key


def test_wrong_value_types_are_read_as_null_with_a_warning(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A tick with a string range or a bad state is not a crash: null, or skipped, and warned."""
    lines = _lines(breach_copy)
    idx = [i for i, ln in enumerate(lines) if b'"event": "tick"' in ln]
    r = json.loads(lines[idx[5]])
    r["range_m"] = "far"
    lines[idx[5]] = json.dumps(r).encode() + b"\n"
    r = json.loads(lines[idx[6]])
    r["state"] = 9
    lines[idx[6]] = json.dumps(r).encode() + b"\n"
    breach_copy.write_bytes(b"".join(lines))
    rc, out, err = _review(capsys, breach_copy, "--no-plots", "--json")
    assert rc == 0
    assert "range_m x1" in err and "state x1" in err
    assert json.loads(out)["ticks"] == len(idx) - 1


def test_bad_constraints_are_read_as_none_and_stalls_still_split(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A tick whose ``constraints`` is not a list of names is warned about and read as empty;
    the stall split still covers the whole stalled time."""
    lines = _lines(breach_copy)
    idx = [i for i, ln in enumerate(lines) if b'"event": "tick"' in ln]
    for k, bad in ((5, "wire box"), (6, [1, 2]), (7, {"a": 1})):
        r = json.loads(lines[idx[k]])
        r["constraints"] = bad
        lines[idx[k]] = json.dumps(r).encode() + b"\n"
    breach_copy.write_bytes(b"".join(lines))
    rc, out, err = _review(capsys, breach_copy, "--no-plots", "--json")
    assert rc == 0
    assert "constraints x3" in err
    u = json.loads(out)["usability"]
    # --json rounds every figure to 4 decimals: 6 causes and 2 totals, 1e-3 covers the rounding
    assert sum(u["stalled_by_s"].values()) == pytest.approx(u["stalled_s"], abs=1e-3)
    lost = sum(u["lost_by_m"].values())
    assert lost == pytest.approx(u["asked_m"] - u["delivered_m"], abs=1e-3)


def test_newer_schema_is_read_with_a_warning(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A run_start with a newer schema number is read by the keys this reader knows."""
    lines = _lines(breach_copy)
    r = json.loads(lines[0])
    r["schema"] = 2
    lines[0] = json.dumps(r).encode() + b"\n"
    breach_copy.write_bytes(b"".join(lines))
    rc, _, err = _review(capsys, breach_copy, "--no-plots")
    assert rc == 0 and "schema 2" in err


def test_garbage_tlog_is_ignored_not_fatal(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A .tlog beside the log that is not a tlog is a warning; the review still runs."""
    breach_copy.with_suffix(".tlog").write_bytes(b"hello, this is not a tlog\n" * 10)
    rc, out, err = _review(capsys, breach_copy, "--no-plots", "--json")
    assert rc == 0
    assert "not a MAVLink telemetry log" in err
    assert json.loads(out)["tlog"] is None


def test_bad_packet_in_tlog_is_counted(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A packet with a broken CRC is counted as bad; the rest of the tlog is still read."""
    data = bytearray((LOGS / "sample-breach.tlog").read_bytes())
    data[8 + 20] ^= 0xFF  # the first packet (a 21-byte HEARTBEAT): its CRC's last byte
    breach_copy.with_suffix(".tlog").write_bytes(bytes(data))
    rc, out, err = _review(capsys, breach_copy, "--no-plots", "--json")
    assert rc == 0
    t = json.loads(out)["tlog"]
    assert t["bad_packets"] == 1
    assert t["packets"] > 900
    assert "failed to decode" in err


def test_bad_option_values_are_rejected(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A non-positive radius option exits 2 before reading anything."""
    rc, _, err = _review(capsys, breach_copy, "--protection-radius-m", "-1", "--no-plots")
    assert rc == 2 and "--protection-radius-m" in err


def test_directory_and_sibling_paths_find_the_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A directory reviews its newest log; a .sim.jsonl or .tlog path reviews its .jsonl."""
    for suffix in (".jsonl", ".tlog", ".sim.jsonl"):
        shutil.copy(LOGS / f"sample-breach{suffix}", tmp_path / f"run{suffix}")
    for arg in (tmp_path, tmp_path / "run.tlog", tmp_path / "run.sim.jsonl"):
        rc, out, _ = _review(capsys, arg, "--no-plots", "--json")
        assert rc == 0
        s = json.loads(out)
        assert s["log"] == "run.jsonl"
        assert s["range"]["source"] == "sim truth"


def test_a_shipped_sample_by_name_reviews_into_the_current_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``review sample-breach`` reads the shipped sample (with its tlog and truth) and writes the
    report into the current folder, never into the installed package; a name that is no sample
    is still "no such file"."""
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in resources.logs_dir().iterdir())
    rc, out, _ = _review(capsys, "sample-breach")
    assert rc == 0 and "sample-breach.jsonl" in out
    assert (tmp_path / "sample-breach.review" / "report.html").is_file()
    assert sorted(p.name for p in resources.logs_dir().iterdir()) == before
    rc, _, err = _review(capsys, "sample-nope", "--no-plots")
    assert rc == 2 and "no such file" in err


def test_tlog_is_aligned_to_a_sped_up_log_clock(tmp_path: Path) -> None:
    """With t running twice as fast as the wall clock (sped-up SITL), tlog times map onto t."""

    recs = [json.loads(ln) for ln in _lines(LOGS / "sample-breach.jsonl")]
    w0 = datetime.fromisoformat(recs[0]["wall"]).timestamp()
    for r in recs:
        wall = datetime.fromtimestamp(w0 + r["t"] / 2.0, tz=UTC)
        r["wall"] = wall.isoformat(timespec="milliseconds").replace("+00:00", "Z")
    (tmp_path / "fast.jsonl").write_bytes(b"".join(json.dumps(r).encode() + b"\n" for r in recs))
    data = (LOGS / "sample-breach.tlog").read_bytes()
    out, i = bytearray(), 0
    t0_us = struct.unpack_from(">Q", data, 0)[0]
    while i < len(data):  # halve every timestamp's offset from the start; keep the packets
        (us,) = struct.unpack_from(">Q", data, i)
        size = 10 + data[i + 9] + 2  # MAVLink 2, unsigned (as the sample writes them)
        out += struct.pack(">Q", t0_us + (us - t0_us) // 2) + data[i + 8 : i + 8 + size]
        i += 8 + size
    (tmp_path / "fast.tlog").write_bytes(bytes(out))
    flight = read_flight(tmp_path / "fast.jsonl", with_sim=False)
    assert flight.tlog is not None and flight.tlog.aligned
    # LOCAL_POSITION_NED is sent once per tick in the sample, at the tick's own t
    n = min(len(flight.ticks), flight.tlog.pos_t_s.size)
    err = abs(flight.tlog.pos_t_s[:n] - flight.ticks.t_s[:n])
    assert float(err.max()) < 0.005  # ms wall resolution, doubled


@pytest.mark.parametrize("kind", ["start-only", "all-null"])
def test_degenerate_logs_still_draw_every_panel(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    """A log with no ticks, or ticks with every optional value null, still gets four panels; the
    side view (no positions, no pole) is left out."""
    p = tmp_path / "odd.jsonl"
    if kind == "start-only":
        p.write_bytes(_lines(LOGS / "sample-breach.jsonl")[0])
    else:
        recs = [
            {
                "event": "tick",
                "t": 0.1 * i,
                "mode": "inspect",
                "state": 1,
                "stick": None,
                "cmd": None,
                "range_m": None,
                "pos_ned": None,
                "detected": False,
            }
            for i in range(20)
        ]
        recs.append({"event": "failsafe", "t": 1.0, "kind": "rc_stale", "active": True})
        p.write_text("".join(json.dumps(r) + "\n" for r in recs))
    rc, _, err = _review(capsys, p, "--out", tmp_path / "rev")
    assert rc == 0, err
    assert "no run_end" in err
    for name in ("state", "control", "path", "range"):
        assert (tmp_path / "rev" / f"{name}.png").stat().st_size > 5_000
    assert not (tmp_path / "rev" / "side.png").exists()
    assert "Side view" not in (tmp_path / "rev" / "report.html").read_text()


def test_broken_sim_truth_is_ignored_with_a_warning(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An empty .sim.jsonl beside the log: a warning, and the figures come from the log."""
    breach_copy.with_name("run.sim.jsonl").write_bytes(b"")
    rc, out, err = _review(capsys, breach_copy, "--no-plots", "--json")
    assert rc == 0
    assert "SITL truth ignored" in err and "empty" in err
    s = json.loads(out)
    assert s["range"]["source"] == "log" and s["contacts"] is None


_SMALL = (LOGS / "sample-unknown.jsonl").read_bytes()


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    cut=st.integers(min_value=0, max_value=len(_SMALL)),
    flips=st.lists(
        st.tuples(st.integers(min_value=0, max_value=len(_SMALL) - 1), st.integers(0, 255)),
        max_size=12,
    ),
    junk=st.binary(max_size=64),
)
def test_mangled_logs_never_crash(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    cut: int,
    flips: list[tuple[int, int]],
    junk: bytes,
) -> None:
    """Any truncation, byte corruption and trailing junk: a review (0) or a clear error (2)."""
    data = bytearray(_SMALL)
    for pos, val in flips:
        data[pos] = val
    p = tmp_path / "mangled.jsonl"
    p.write_bytes(bytes(data[:cut]) + junk)
    rc, _, err = _review(capsys, p, "--no-plots", "--json")
    assert rc in (0, 2), err
    assert "internal error" not in err


def test_absurd_magnitudes_are_read_as_null(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A corrupt 1e308 in a position or a radius is not flight data: null, warned, drawn fine."""
    lines = _lines(breach_copy)
    first = json.loads(lines[0])
    first["protection_radius_m"] = 1e308
    first["scene"]["pole"]["base_ned_m"] = [1e308, 0.0, 0.0]
    lines[0] = json.dumps(first).encode() + b"\n"
    idx = [i for i, ln in enumerate(lines) if b'"event": "tick"' in ln]
    r = json.loads(lines[idx[3]])
    r["pos_ned"] = [1e308, -1e308, 0.0]
    lines[idx[3]] = json.dumps(r).encode() + b"\n"
    breach_copy.write_bytes(b"".join(lines))
    rc, out, err = _review(capsys, breach_copy, "--json", "--out", breach_copy.parent / "rev")
    assert rc == 0, err
    assert "pos_ned x1" in err and "protection_radius_m 1e+308 is not usable" in err
    s = json.loads(out)
    assert s["protection_radius_m"] is None and s["breaches"] is None
    assert s["pole"]["source"] == "detections"


def test_contained_errors_counted_from_their_running_count(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The daemon logs the first 10 errors per place, then every 100th: the count says how many."""
    recs = [{"event": "error", "t": 5.0 + i, "where": "perception", "count": n, "error": "E"}
            for i, n in enumerate([*range(1, 11), 100, 200])]  # fmt: skip
    recs.append({"event": "error", "t": 20.0, "where": "camera", "error": "E"})  # no count
    with breach_copy.open("ab") as fh:
        fh.write(b"".join(json.dumps(r).encode() + b"\n" for r in recs))
    rc, out, err = _review(capsys, breach_copy, "--no-plots", "--json")
    assert rc == 0, err
    s = json.loads(out)
    assert s["errors_by_where"] == {"camera": 1, "perception": 200}
    assert s["errors"] == 201


def test_tlog_times_across_a_service_clock_jump() -> None:
    """When t jumps to the autopilot clock (wall-based 0.5 s, then 60 s at 4x), a packet from
    just before the jump stays before it and later ones follow the sped-up clock."""
    from companiond.tools.review.reader import _wall_to_log_clock

    w0 = 1_800_000_000.0
    recs = [
        {"t": 0.0, "wall": w0},
        {"t": 0.5, "wall": w0 + 0.5},
        {"t": 60.0, "wall": w0 + 0.6},
        {"t": 64.0, "wall": w0 + 1.6},
    ]
    for r in recs:
        r["wall"] = datetime.fromtimestamp(r["wall"], tz=UTC).isoformat()
    to_t = _wall_to_log_clock(recs)
    assert to_t is not None
    got = to_t(np.array([w0 + 0.25, w0 + 0.55, w0 + 1.1, w0 + 2.6]))
    np.testing.assert_allclose(got, [0.25, 0.55, 62.0, 65.0], atol=1e-6)


def test_damaged_first_line_is_read_past(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A damaged first line (the run_start record on a bad SD block) is skipped with a warning;
    the rest of the log is reviewed."""
    lines = _lines(breach_copy)
    n_ticks = sum(1 for ln in lines if b'"event": "tick"' in ln)
    lines[0] = b"\x00\xffgarbage in the first block\xfe\n"
    breach_copy.write_bytes(b"".join(lines))
    rc, out, err = _review(capsys, breach_copy, "--no-plots", "--json")
    assert rc == 0
    assert "skipped 1 damaged line(s): 1" in err
    assert "no run_start record" in err
    assert json.loads(out)["ticks"] == n_ticks


def test_pathologically_nested_line_is_skipped(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A line of JSON nested 100k deep (json raises RecursionError) is skipped with a warning."""
    lines = _lines(breach_copy)
    lines.insert(5, b"[" * 100_000 + b"]" * 100_000 + b"\n")
    lines.insert(0, b'{"event": "tick", "t": 0.0, "x": ' + b"[" * 100_000 + b"]" * 100_000 + b"}\n")
    breach_copy.write_bytes(b"".join(lines))
    rc, out, err = _review(capsys, breach_copy, "--no-plots", "--json")
    assert rc == 0
    assert "skipped 2 line(s) nested too deeply to read: 1, 7" in err
    assert json.loads(out)["clean_shutdown"] is True


def _tlog_packets(data: bytes) -> int:
    """Records in an undamaged tlog, counted from the framing."""
    n, i = 0, 0
    while i + 10 < len(data):
        magic, length = data[i + 8], data[i + 9]
        sig = 13 if magic == 0xFD and data[i + 10] & 1 else 0
        i += 8 + (6 if magic == 0xFE else 10) + length + 2 + sig
        n += 1
    return n


@pytest.mark.parametrize(
    "damage",
    ["first-8-bytes", "first-stamp-and-magic", "junk-in-the-middle", "length-byte"],
)
def test_tlog_resynchronises_after_damage(
    breach_copy: Path, capsys: pytest.CaptureFixture[str], damage: str
) -> None:
    """Damage to a record (its time stamp, magic or length byte) or junk between records costs
    only the damaged packets: the reader finds the next record and reads the rest."""
    data = bytearray((LOGS / "sample-breach.tlog").read_bytes())
    total = _tlog_packets(bytes(data))
    if damage == "first-8-bytes":
        data[0:8] = b"\xff" * 8
    elif damage == "first-stamp-and-magic":
        data[0:9] = bytes(9)
    elif damage == "junk-in-the-middle":
        mid = len(data) // 2
        data[mid:mid] = bytes(range(256)) * 3 + b"\xfd\xfe" * 50
    else:  # the first packet's payload length: the framing runs into the next record
        data[9] = 0xF0
    breach_copy.with_suffix(".tlog").write_bytes(bytes(data))
    rc, out, err = _review(capsys, breach_copy, "--no-plots", "--json")
    assert rc == 0
    t = json.loads(out)["tlog"]
    assert t is not None
    assert t["packets"] + t["bad_packets"] >= total - 3
    assert t["packets"] >= total - 3
    assert "resynchronised" in err


def test_a_bad_threat_or_scale_is_counted_once(
    breach_copy: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A tick's bad ``threat`` and ``scale`` are each warned about once, though the stall cause
    reads them too."""
    lines = _lines(breach_copy)
    idx = [i for i, ln in enumerate(lines) if b'"event": "tick"' in ln]
    r = json.loads(lines[idx[5]])
    r["threat"], r["scale"] = "yes", "half"
    lines[idx[5]] = json.dumps(r).encode() + b"\n"
    breach_copy.write_bytes(b"".join(lines))
    rc, _out, err = _review(capsys, breach_copy, "--no-plots", "--json")
    assert rc == 0
    assert "threat x1" in err and "scale x1" in err
