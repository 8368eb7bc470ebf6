"""Read a companiond flight log (docs/log-format.md, schema 1) and its .tlog and SITL truth.

Damage is expected, not exceptional: a log cut off by a power loss ends mid-line (often followed by
NUL padding), an SD card can corrupt a block (the first line included), a newer daemon writes
records this reader does not know, a line can be pathological (JSON nested 100k deep). All of these
are skipped and reported as warnings in ``FlightLog.warnings``. A .tlog whose framing is lost (a
damaged timestamp or packet) is resynchronised at the next plausible record. Only a file that holds
no companiond record at all (empty, or some other format) raises :class:`ReviewError`.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import struct
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np
from numpy.typing import NDArray

from companiond.core.flight_metrics import stall_cause
from companiond.errors import UsageError

SCHEMA = 1
LOG_EVENTS = frozenset(
    {
        "run_start",
        "ready",
        "tick",
        "detection",
        "state_change",
        "mode_change",
        "failsafe",
        "link_stats",
        "error",
        "run_end",
        # link and log health (docs/log-format.md); read past, not reviewed
        "link_up",
        "link_down",
        "link_waiting",
        "peer_learned",
        "peer_foreign",
        "log_gap",
    }
)
SIM_EVENTS = frozenset({"sim_start", "sim_state", "contact", "sim_end"})
# Plausible tlog timestamps (UNIX microseconds, 2000-01-01 .. 2100-01-01): anything else means
# the file is not a tlog or we lost the packet framing.
_TLOG_US_MIN, _TLOG_US_MAX = 946_684_800_000_000, 4_102_444_800_000_000
_MAX_LISTED = 5  # damaged line numbers listed in a warning before summarising
# Larger magnitudes are corruption, not flight data (metres, seconds, m/s, ms): read as null.
_MAX_VALUE = 1e6
MAX_CLOCK_RATE = 100.0  # log seconds per wall second beyond which t jumped rather than ran
_MAX_CASE_CHARS = 32  # a T-zone case name (crossarm, operator, swept) is a short word
_MAX_T_S = 1e11  # ``t`` may be a UNIX-like clock; NaN and inf are not JSON, but 1e308 is


class ReviewError(UsageError):
    """The input cannot be reviewed at all (missing, empty or not a companiond log)."""


F64 = NDArray[np.float64]
BOOL = NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class Ticks:
    """The ``tick`` records as columns; NaN where the log had null or a bad value."""

    t_s: F64
    state: NDArray[np.int64]
    inspect: BOOL  # mode == "inspect"
    stick: F64  # (n, 4) vx, vy, vz, yaw_rate, heading frame
    cmd: F64  # (n, 4) command sent, heading frame; NaN rows: nothing sent
    range_m: F64
    bearing_rad: F64
    pole_held: BOOL
    detected: BOOL
    pos_ned_m: F64  # (n, 3)
    vel_ned_m_s: F64  # (n, 3) LOCAL_POSITION_NED velocity (NaN in logs older than the key)
    yaw_rad: F64
    threat: BOOL
    loop_ms: F64
    perception_ms: F64
    frame_to_setpoint_ms: F64  # only on the first setpoint after a detection, else NaN
    # the T-zone as enforced (``tzone``; docs/log-format.md): "" / NaN where it was not placed
    tzone_case: NDArray[np.str_]  # crossarm, operator, swept
    tzone_down_m: F64  # the box's centre height, NED down
    tzone_half_height_m: F64  # h_z / 2
    tzone_half_width_m: F64  # d_z
    # what held the vehicle at this tick (core.flight_metrics.stall_cause, from ``state``,
    # ``constraints``, ``threat`` and ``scale``)
    stall_cause: NDArray[np.str_]

    def __len__(self) -> int:
        return int(self.t_s.size)


@dataclass(frozen=True, slots=True)
class Detections:
    """The ``detection`` records as columns."""

    t_s: F64
    detected: BOOL
    range_m: F64
    bearing_rad: F64
    latency_ms: F64
    cameras_ok: F64

    def __len__(self) -> int:
        return int(self.t_s.size)


@dataclass(frozen=True, slots=True)
class Tlog:
    """What the review uses from the MAVLink telemetry log, on the daemon log's clock."""

    path: Path
    packets: int
    bad_packets: int
    by_type: dict[str, int]
    pos_t_s: F64  # LOCAL_POSITION_NED
    pos_ned_m: F64  # (n, 3)
    vel_ned_m_s: F64  # (n, 3)
    att_t_s: F64  # ATTITUDE
    yaw_rad: F64
    setpoint_t_s: F64  # SET_POSITION_TARGET_LOCAL_NED (what the companion sent)
    setpoint_vel_ned_m_s: F64  # (n, 3)
    statustext: list[tuple[float, int, str]]
    aligned: bool  # False: the log had no wall-clock times, tlog times start at the log's start


@dataclass(frozen=True, slots=True)
class SimTruth:
    """The simulator's ground truth (``*.sim.jsonl``)."""

    path: Path
    start: dict[str, Any]
    end: dict[str, Any] | None
    t_s: F64
    pos_ned_m: F64  # (n, 3)
    vel_ned_m_s: F64  # (n, 3)
    yaw_rad: F64
    range_true_m: F64
    clearance_m: F64
    contacts: list[dict[str, Any]]


@dataclass(slots=True)
class FlightLog:
    """One flight: the daemon log's records, plus the .tlog and SITL truth when found."""

    path: Path
    run_start: dict[str, Any] | None
    run_end: dict[str, Any] | None
    ticks: Ticks
    detections: Detections
    state_changes: list[dict[str, Any]]
    mode_changes: list[dict[str, Any]]
    failsafes: list[dict[str, Any]]
    link_stats: list[dict[str, Any]]
    errors: list[dict[str, Any]]
    t_first_s: float
    t_last_s: float
    tlog: Tlog | None = None
    sim: SimTruth | None = None
    warnings: list[str] = field(default_factory=list)


# ---------------------------------------------------------------------------------------------
# JSON lines


@dataclass(slots=True)
class _Lines:
    records: list[dict[str, Any]]
    warnings: list[str]


def _is_number(x: Any) -> TypeGuard[int | float]:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _read_records(path: Path, known: frozenset[str], what: str) -> _Lines:
    """Every well-formed record of a JSON-lines file, damaged lines skipped with a warning."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ReviewError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not data.strip(b" \t\r\n\x00"):
        raise ReviewError(f"{path}: empty file, not a {what}")
    # A power loss leaves a partial last line and often a run of NUL bytes after it.
    lines = data.split(b"\n")
    ends_cleanly = lines[-1] == b""
    if ends_cleanly:
        lines.pop()
    records: list[dict[str, Any]] = []
    warnings: list[str] = []
    damaged: list[int] = []
    too_deep: list[int] = []
    truncated_at: int | None = None
    unknown: Counter[str] = Counter()
    for i, raw in enumerate(lines, start=1):
        text = raw.strip(b"\x00").strip()
        if not text:
            continue
        try:
            rec = _parse_line(text)
        except RecursionError:
            too_deep.append(i)  # e.g. 100k nested brackets: skipped, never a crash
            continue
        if rec is None:
            if i == len(lines) and not ends_cleanly and (records or unknown):
                truncated_at = i
            else:
                damaged.append(i)
            continue
        if rec["event"] not in known:
            unknown[rec["event"]] += 1
            continue
        records.append(rec)
    if not records and not unknown:
        raise ReviewError(
            f"{path}: no line is a complete companiond record (a JSON object with 'event' and "
            f"'t'): not a {what}"
        )
    if truncated_at is not None:
        warnings.append(
            f"{path.name}: cut off mid-line at line {truncated_at} (power loss or crash?); "
            f"read the {len(records)} records before it"
        )
    if damaged:
        listed = ", ".join(str(n) for n in damaged[:_MAX_LISTED])
        more = f" and {len(damaged) - _MAX_LISTED} more" if len(damaged) > _MAX_LISTED else ""
        warnings.append(f"{path.name}: skipped {len(damaged)} damaged line(s): {listed}{more}")
    if too_deep:
        listed = ", ".join(str(n) for n in too_deep[:_MAX_LISTED])
        more = f" and {len(too_deep) - _MAX_LISTED} more" if len(too_deep) > _MAX_LISTED else ""
        warnings.append(
            f"{path.name}: skipped {len(too_deep)} line(s) nested too deeply to read: "
            f"{listed}{more}"
        )
    if unknown:
        kinds = ", ".join(f"{k} x{n}" for k, n in sorted(unknown.items()))
        warnings.append(f"{path.name}: ignored {sum(unknown.values())} unknown record(s): {kinds}")
    return _Lines(records, warnings)


def _parse_line(text: bytes) -> dict[str, Any] | None:
    """The record on one line, or None; a RecursionError (absurd nesting) propagates."""
    try:
        rec = json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return None
    if not isinstance(rec, dict):
        return None
    if not isinstance(rec.get("event"), str) or "t" not in rec:
        return None
    t = rec["t"]
    if t is not None and not (_is_number(t) and abs(t) <= _MAX_T_S):
        return None
    return rec


# ---------------------------------------------------------------------------------------------
# columns


class _Bad:
    """Counts values of the wrong type per key, for one warning at the end."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()

    def num(self, rec: dict[str, Any], key: str) -> float:
        v = rec.get(key)
        if v is None:
            return math.nan
        if _is_number(v) and abs(v) <= _MAX_VALUE:
            return float(v)
        self.counts[key] += 1
        return math.nan

    def vec(self, rec: dict[str, Any], key: str, n: int) -> list[float]:
        v = rec.get(key)
        if v is None:
            return [math.nan] * n
        if (
            isinstance(v, list)
            and len(v) >= n
            and all(x is None or (_is_number(x) and abs(x) <= _MAX_VALUE) for x in v[:n])
        ):
            return [math.nan if x is None else float(x) for x in v[:n]]
        self.counts[key] += 1
        return [math.nan] * n

    def flag(self, rec: dict[str, Any], key: str) -> bool:
        v = rec.get(key)
        if v is None or isinstance(v, bool):
            return bool(v)
        self.counts[key] += 1
        return False

    def names(self, rec: dict[str, Any], key: str) -> list[str]:
        """A list of strings (``constraints``); anything else is read as empty and counted."""
        v = rec.get(key)
        if v is None:
            return []
        if isinstance(v, list) and all(isinstance(x, str) for x in v):
            return v
        self.counts[key] += 1
        return []

    def tzone(self, rec: dict[str, Any]) -> tuple[str, float, float, float]:
        """(case, down_m, half_height_m, half_width_m) of a tick's ``tzone``; ("", NaN...) when
        it is null; a value of the wrong type is read as NaN (a bad case or object as not placed).
        """
        v = rec.get("tzone")
        if v is None:
            return "", math.nan, math.nan, math.nan
        case = v.get("case") if isinstance(v, dict) else None
        if not (isinstance(case, str) and 0 < len(case) <= _MAX_CASE_CHARS):
            self.counts["tzone"] += 1
            return "", math.nan, math.nan, math.nan
        out: list[float] = []
        for key in ("down_m", "half_height_m", "half_width_m"):
            x = v.get(key)
            ok = _is_number(x) and abs(x) <= _MAX_VALUE and (key == "down_m" or x >= 0.0)
            if x is not None and not ok:
                self.counts[f"tzone.{key}"] += 1
            out.append(float(x) if ok else math.nan)
        return case, out[0], out[1], out[2]

    def warning(self, name: str, kind: str) -> str | None:
        if not self.counts:
            return None
        keys = ", ".join(f"{k} x{n}" for k, n in sorted(self.counts.items()))
        return f"{name}: {kind} records with values of the wrong type (read as null): {keys}"


def _ticks(recs: list[dict[str, Any]], bad: _Bad) -> Ticks:
    n = len(recs)
    state = np.zeros(n, dtype=np.int64)
    for i, r in enumerate(recs):
        s = r.get("state")
        state[i] = s if isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= 4 else -1
        if state[i] < 0:
            bad.counts["state"] += 1
    tzones = [bad.tzone(r) for r in recs]
    # Each field is read (and a bad one counted) once; the stall cause is built from them.
    threat = np.array([bad.flag(r, "threat") for r in recs], dtype=bool)
    scale = [bad.num(r, "scale") for r in recs]
    return Ticks(
        t_s=np.array([float(r["t"]) for r in recs]),
        state=state,
        inspect=np.array([r.get("mode") == "inspect" for r in recs], dtype=bool),
        stick=np.array([bad.vec(r, "stick", 4) for r in recs]).reshape(n, 4),
        cmd=np.array([bad.vec(r, "cmd", 4) for r in recs]).reshape(n, 4),
        range_m=np.array([bad.num(r, "range_m") for r in recs]),
        bearing_rad=np.array([bad.num(r, "bearing_rad") for r in recs]),
        pole_held=np.array([bad.flag(r, "pole_held") for r in recs], dtype=bool),
        detected=np.array([bad.flag(r, "detected") for r in recs], dtype=bool),
        pos_ned_m=np.array([bad.vec(r, "pos_ned", 3) for r in recs]).reshape(n, 3),
        vel_ned_m_s=np.array([bad.vec(r, "vel_ned", 3) for r in recs]).reshape(n, 3),
        yaw_rad=np.array([bad.num(r, "yaw_rad") for r in recs]),
        threat=threat,
        loop_ms=np.array([bad.num(r, "loop_ms") for r in recs]),
        perception_ms=np.array([bad.num(r, "perception_ms") for r in recs]),
        frame_to_setpoint_ms=np.array([bad.num(r, "frame_to_setpoint_ms") for r in recs]),
        tzone_case=np.array([tz[0] for tz in tzones], dtype=np.str_).reshape(n),
        tzone_down_m=np.array([tz[1] for tz in tzones], dtype=np.float64).reshape(n),
        tzone_half_height_m=np.array([tz[2] for tz in tzones], dtype=np.float64).reshape(n),
        tzone_half_width_m=np.array([tz[3] for tz in tzones], dtype=np.float64).reshape(n),
        stall_cause=np.array(
            [
                stall_cause(int(state[i]), bad.names(r, "constraints"), bool(threat[i]), scale[i])
                for i, r in enumerate(recs)
            ],
            dtype=np.str_,
        ).reshape(n),
    )


def _detections(recs: list[dict[str, Any]], bad: _Bad) -> Detections:
    def when(r: dict[str, Any]) -> float:
        ft = r.get("frame_t")
        return float(ft) if _is_number(ft) and abs(ft) <= _MAX_T_S else float(r["t"])

    return Detections(
        t_s=np.array([when(r) for r in recs], dtype=np.float64),
        detected=np.array([bad.flag(r, "detected") for r in recs], dtype=bool),
        range_m=np.array([bad.num(r, "range_m") for r in recs], dtype=np.float64),
        bearing_rad=np.array([bad.num(r, "bearing_rad") for r in recs], dtype=np.float64),
        latency_ms=np.array([bad.num(r, "latency_ms") for r in recs], dtype=np.float64),
        cameras_ok=np.array([bad.num(r, "cameras_ok") for r in recs], dtype=np.float64),
    )


def _sorted_by_t(recs: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], bool]:
    ts = [float(r["t"]) for r in recs]
    if all(a <= b for a, b in itertools.pairwise(ts)):
        return recs, False
    return sorted(recs, key=lambda r: float(r["t"])), True


def _wall_unix_s(rec: dict[str, Any]) -> float | None:
    w = rec.get("wall")
    if not isinstance(w, str):
        return None
    try:
        return datetime.fromisoformat(w).timestamp()
    except ValueError:
        return None


# ---------------------------------------------------------------------------------------------
# public entry points


def find_log(path: str | Path) -> Path:
    """The daemon log to review for ``path``: itself, its sibling ``.jsonl`` when given a .tlog
    or .sim.jsonl, or the newest ``companiond-*.jsonl`` in a directory."""
    p = Path(path)
    if p.is_dir():
        logs = sorted(
            (q for q in p.glob("*.jsonl") if not q.name.endswith(".sim.jsonl")),
            key=lambda q: (q.stat().st_mtime, q.name),
        )
        if not logs:
            raise ReviewError(f"{p}: no companiond *.jsonl log in this directory")
        return logs[-1]
    if not p.exists():
        raise ReviewError(f"{p}: no such file")
    if p.name.endswith(".sim.jsonl"):
        sibling = p.with_name(p.name[: -len(".sim.jsonl")] + ".jsonl")
        return sibling if sibling.exists() else p
    if p.suffix == ".tlog":
        sibling = p.with_suffix(".jsonl")
        if not sibling.exists():
            raise ReviewError(
                f"{p}: a .tlog alone is not enough; expected {sibling.name} beside it"
            )
        return sibling
    return p


def stem_of(log: Path) -> str:
    """The run's stem: the file name without ``.jsonl``."""
    return log.name[: -len(".jsonl")] if log.name.endswith(".jsonl") else log.stem


def read_flight(path: str | Path, *, with_tlog: bool = True, with_sim: bool = True) -> FlightLog:
    """Read the daemon log at ``path`` and, when present beside it, the .tlog and .sim.jsonl."""
    log = find_log(path)
    lines = _read_records(log, LOG_EVENTS, "companiond log (docs/log-format.md)")
    warnings = list(lines.warnings)
    by: dict[str, list[dict[str, Any]]] = {k: [] for k in LOG_EVENTS}
    untimed = 0
    for r in lines.records:
        if r["t"] is None and r["event"] not in ("run_start", "run_end", "link_stats", "error"):
            untimed += 1  # cannot be placed on the timeline
            continue
        by[r["event"]].append(r)
    if untimed:
        warnings.append(f"{log.name}: skipped {untimed} timeline record(s) with t null")
    for kind in ("tick", "detection"):
        by[kind], unsorted = _sorted_by_t(by[kind])
        if unsorted:
            warnings.append(f"{log.name}: {kind} times go backwards (clock reset?); sorted by t")
    run_start = by["run_start"][0] if by["run_start"] else None
    run_end = by["run_end"][-1] if by["run_end"] else None
    if run_start is None:
        warnings.append(f"{log.name}: no run_start record: protection radius and scene unknown")
    else:
        rz = run_start.get("protection_radius_m")
        if not (_is_number(rz) and 0.0 < rz <= 1000.0):
            warnings.append(f"{log.name}: run_start protection_radius_m {rz!r} is not usable")
        schema = run_start.get("schema")
        if schema != SCHEMA:
            warnings.append(
                f"{log.name}: log schema {schema!r}, this reader knows {SCHEMA}: "
                "reading the keys it knows"
            )
    if run_end is None:
        warnings.append(f"{log.name}: no run_end record: the run did not shut down cleanly")
    bad = _Bad()
    ticks = _ticks(by["tick"], bad)
    if bool(np.any(ticks.state < 0)):
        keep = ticks.state >= 0
        ticks = Ticks(*(getattr(ticks, f.name)[keep] for f in dataclasses.fields(Ticks)))
    dets = _detections(by["detection"], bad)
    order = np.argsort(dets.t_s, kind="stable")
    dets = Detections(*(getattr(dets, f.name)[order] for f in dataclasses.fields(Detections)))
    if (w := bad.warning(log.name, "tick/detection")) is not None:
        warnings.append(w)
    if len(ticks) == 0:
        warnings.append(f"{log.name}: no tick records: nothing to plot over time")
    all_t = [float(r["t"]) for r in lines.records if r["t"] is not None]
    flight = FlightLog(
        path=log,
        run_start=run_start,
        run_end=run_end,
        ticks=ticks,
        detections=dets,
        state_changes=by["state_change"],
        mode_changes=by["mode_change"],
        failsafes=sorted(by["failsafe"], key=lambda r: float(r["t"])),
        link_stats=by["link_stats"],
        errors=by["error"],
        t_first_s=min(all_t) if all_t else 0.0,
        t_last_s=max(all_t) if all_t else 0.0,
        warnings=warnings,
    )
    stem = stem_of(log)
    if with_tlog:
        tpath = log.with_name(stem + ".tlog")
        if tpath.exists():
            to_log_t = _wall_to_log_clock(lines.records)
            flight.tlog = read_tlog(tpath, to_log_t, flight.t_first_s, flight.warnings)
    if with_sim:
        spath = log.with_name(stem + ".sim.jsonl")
        if spath.exists() and spath != log:
            try:
                flight.sim = read_sim(spath, flight.warnings)
            except ReviewError as exc:
                flight.warnings.append(f"SITL truth ignored: {exc}")
    return flight


def _wall_to_log_clock(recs: list[dict[str, Any]]) -> Callable[[F64], F64] | None:
    """Map UNIX seconds to the log's ``t`` through the log's own (``wall``, ``t``) pairs.

    Piecewise linear between the records, not one offset: with ``mavlink.clock: autopilot`` the
    service clock follows the wall clock until the autopilot is heard, then the autopilot's clock,
    which a sped-up SITL runs faster than the wall. Outside the records' span: the end offsets.
    """
    pairs = [
        (wall, float(r["t"]))
        for r in recs
        if r["t"] is not None and (wall := _wall_unix_s(r)) is not None
    ]
    if not pairs:
        return None
    w = np.array([p[0] for p in pairs])
    t = np.array([p[1] for p in pairs])
    order = np.argsort(w, kind="stable")
    w, t = w[order], t[order]
    # one t per distinct wall time (ms resolution: many records share one), increasing in both
    wu, first = np.unique(w, return_index=True)
    tu = np.maximum.accumulate(np.maximum.reduceat(t, first))
    if wu.size == 1:
        off = float(tu[0] - wu[0])
        return lambda x: x + off
    lo, hi = float(tu[0] - wu[0]), float(tu[-1] - wu[-1])
    w0, w1 = float(wu[0]), float(wu[-1])
    # A segment where t runs far faster than any SITL speedup is a clock jump (the service clock
    # switching to the autopilot's): packets in it belong before the jump, not spread across it.
    jump = np.diff(tu) > MAX_CLOCK_RATE * np.diff(wu)

    def to_t(x: F64) -> F64:
        x = np.asarray(x, dtype=np.float64)
        y = np.interp(x, wu, tu)
        seg = np.clip(np.searchsorted(wu, x, side="right") - 1, 0, wu.size - 2)
        y = np.where(jump[seg], x - wu[seg] + tu[seg], y)
        return np.where(x < w0, x + lo, np.where(x > w1, x + hi, y))

    return to_t


def read_tlog(
    path: Path,
    to_log_t: Callable[[F64], F64] | None,
    t_first_s: float,
    warnings: list[str],
) -> Tlog | None:
    """Decode a .tlog (8-byte big-endian UNIX microseconds, then one raw MAVLink packet).

    Packets are framed from their own header (MAVLink 1 ``0xFE`` or 2 ``0xFD``, with the 13-byte
    signature when the signed flag is set) and decoded with pymavlink's ardupilotmega dialect.
    Reading stops at the first frame that is cut off or has no MAVLink start byte. Returns None
    (with a warning) when the file is not a tlog.
    """
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    try:
        data = path.read_bytes()
    except OSError as exc:
        warnings.append(f"{path.name}: cannot read ({exc.strerror or exc}); tlog ignored")
        return None
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    i, n = 0, len(data)
    packets, bad = 0, 0
    by_type: Counter[str] = Counter()
    pos: list[tuple[float, float, float, float, float, float, float]] = []
    att: list[tuple[float, float]] = []
    sp: list[tuple[float, float, float, float]] = []
    text: list[tuple[float, int, str]] = []
    damage: str | None = None
    resyncs, skipped = 0, 0
    while i < n:
        size = _tlog_frame(data, i)
        if size is None or (size < 0 and i + 8 + 3 <= n):
            # framing lost here (a damaged stamp, magic or length): find the next record
            j = _tlog_resync(parser, data, i + 1)
            if j is None:
                if size is not None or n - i < 8 + 12:
                    damage = f"cut off at byte {i} (a partial packet)"
                else:
                    damage = f"no packet framing from byte {i} to the end"
                skipped += n - i
                break
            resyncs += 1
            skipped += j - i
            i = j
            continue
        if size < 0:
            damage = f"cut off at byte {i} (a partial packet)"
            break
        (us,) = struct.unpack_from(">Q", data, i)
        pkt = data[i + 8 : i + 8 + size]
        _reset_parser(parser)
        msgs = parser.parse_buffer(pkt) or []
        t_unix = us * 1e-6
        failed = False
        for m in msgs:
            kind = m.get_type()
            if kind == "BAD_DATA":
                bad += 1
                failed = True
                continue
            packets += 1
            by_type[kind] += 1
            if kind == "LOCAL_POSITION_NED":
                pos.append((t_unix, m.x, m.y, m.z, m.vx, m.vy, m.vz))
            elif kind == "ATTITUDE":
                att.append((t_unix, m.yaw))
            elif kind == "SET_POSITION_TARGET_LOCAL_NED":
                sp.append((t_unix, m.vx, m.vy, m.vz))
            elif kind == "STATUSTEXT":
                raw = m.text
                s = raw.decode("utf-8", "replace") if isinstance(raw, bytes) else str(raw)
                text.append((t_unix, int(m.severity), s.rstrip("\x00")))
        nxt = i + 8 + size
        if failed and nxt < n and _tlog_frame(data, nxt) is None:
            # a bad packet whose length byte may itself be damaged: do not trust it to find
            # the next record, look for one from just after this record's start
            j = _tlog_resync(parser, data, i + 1)
            if j is not None and j != nxt:
                resyncs += 1
                skipped += max(0, j - nxt)
                i = j
                continue
        i = nxt
    if packets == 0 and bad == 0:
        warnings.append(f"{path.name}: not a MAVLink telemetry log ({damage}); tlog ignored")
        return None
    if resyncs:
        warnings.append(
            f"{path.name}: packet framing lost {resyncs} time(s) ({skipped} bytes skipped); "
            "resynchronised at the next good packet each time"
        )
    if damage is not None:
        tail = f"read the {packets} packets before it" if not resyncs else f"read {packets} packets"
        warnings.append(f"{path.name}: {damage}; {tail}")
    if bad:
        warnings.append(f"{path.name}: {bad} packet(s) failed to decode (bad CRC or unknown id)")
    first_us = min([p[0] for p in pos] + [a[0] for a in att] + [s[0] for s in sp], default=0.0)
    aligned = to_log_t is not None
    if to_log_t is None:
        warnings.append(f"{path.name}: the log has no wall-clock times; tlog aligned at its start")

        def to_log_t(x: F64) -> F64:
            return x - first_us + t_first_s

    def col(rows: list[Any], k: int) -> F64:
        return np.array([r[k] for r in rows], dtype=np.float64)

    return Tlog(
        path=path,
        packets=packets,
        bad_packets=bad,
        by_type=dict(sorted(by_type.items())),
        pos_t_s=to_log_t(col(pos, 0)),
        pos_ned_m=np.array([p[1:4] for p in pos], dtype=np.float64).reshape(-1, 3),
        vel_ned_m_s=np.array([p[4:7] for p in pos], dtype=np.float64).reshape(-1, 3),
        att_t_s=to_log_t(col(att, 0)),
        yaw_rad=col(att, 1),
        setpoint_t_s=to_log_t(col(sp, 0)),
        setpoint_vel_ned_m_s=np.array([s[1:4] for s in sp], dtype=np.float64).reshape(-1, 3),
        statustext=[(float(to_log_t(np.array([t]))[0]), sev, s) for t, sev, s in text],
        aligned=aligned,
    )


def _tlog_frame(data: bytes, i: int) -> int | None:
    """The packet size of a plausible tlog record at ``i``; -size when it runs past the end;
    None when there is no record framing at ``i`` (implausible time, no MAVLink start byte)."""
    n = len(data)
    if i + 8 + 3 > n:
        return -1 if i < n else None
    (us,) = struct.unpack_from(">Q", data, i)
    magic = data[i + 8]
    if not _TLOG_US_MIN <= us <= _TLOG_US_MAX or magic not in (0xFE, 0xFD):
        return None
    length = data[i + 9]
    # MAVLink 1: 6-byte header, payload, CRC; MAVLink 2: 10-byte header, payload, CRC and
    # a 13-byte signature when incompat_flags has MAVLINK_IFLAG_SIGNED
    signature = 13 if magic == 0xFD and data[i + 10] & 0x01 else 0
    size = (6 if magic == 0xFE else 10) + length + 2 + signature
    return -size if i + 8 + size > n else size


def _reset_parser(parser: Any) -> None:
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = 8  # pymavlink's HEADER_LEN_V1 + 2
    parser.have_prefix_error = False


def _tlog_resync(parser: Any, data: bytes, start: int) -> int | None:
    """The first offset >= ``start`` where a record with a plausible time holds a packet of a
    known message with a good CRC (what a damaged byte cannot fake by chance), or None."""
    n = len(data)
    p = start + 8
    while p < n:
        a, b = data.find(b"\xfd", p), data.find(b"\xfe", p)
        hits = [x for x in (a, b) if x >= 0]
        if not hits:
            return None
        p = min(hits)
        j = p - 8
        size = _tlog_frame(data, j)
        if size is not None and size > 0:
            try:
                msg = parser.decode(bytearray(data[j + 8 : j + 8 + size]))
            except Exception:
                msg = None
            if msg is not None and not msg.get_type().startswith("UNKNOWN_"):
                return j
        p += 1
    return None


def read_sim(path: Path, warnings: list[str]) -> SimTruth:
    """Read the simulator's ground truth: ``sim_start``, ``sim_state``, ``contact``, ``sim_end``."""
    lines = _read_records(path, SIM_EVENTS, "SITL truth file")
    warnings.extend(lines.warnings)
    start = next((r for r in lines.records if r["event"] == "sim_start"), None)
    if start is None:
        warnings.append(f"{path.name}: no sim_start record: scene and vehicle radius unknown")
        start = {}
    end = next((r for r in reversed(lines.records) if r["event"] == "sim_end"), None)
    states, _ = _sorted_by_t(
        [r for r in lines.records if r["event"] == "sim_state" and r["t"] is not None]
    )
    bad = _Bad()
    n = len(states)
    truth = SimTruth(
        path=path,
        start=start,
        end=end,
        t_s=np.array([float(r["t"]) for r in states], dtype=np.float64),
        pos_ned_m=np.array([bad.vec(r, "pos_ned", 3) for r in states]).reshape(n, 3),
        vel_ned_m_s=np.array([bad.vec(r, "vel_ned", 3) for r in states]).reshape(n, 3),
        yaw_rad=np.array([bad.num(r, "yaw_rad") for r in states], dtype=np.float64),
        range_true_m=np.array([bad.num(r, "range_true_m") for r in states], dtype=np.float64),
        clearance_m=np.array([bad.num(r, "clearance_m") for r in states], dtype=np.float64),
        contacts=[r for r in lines.records if r["event"] == "contact" and r["t"] is not None],
    )
    if (w := bad.warning(path.name, "sim_state")) is not None:
        warnings.append(w)
    return truth


# ---------------------------------------------------------------------------------------------
# scene helpers (the run_start / sim_start ``scene`` object)


def scene_pole(scene: Any) -> tuple[float, float, float | None] | None:
    """(north, east, radius or None) of the pole in a logged scene, or None when absent.

    Accepts the nested shape of :class:`companiond.sim.scene.Scene` as a dict
    (``{"pole": {"base_ned_m": [...], "radius_m": ...}}``) and a flat one
    (``{"pole_base_ned_m": [...], "pole_radius_m": ...}``).
    """
    if not isinstance(scene, dict):
        return None
    pole = scene.get("pole")
    if isinstance(pole, dict):
        base = pole.get("base_ned_m", pole.get("base_ned"))
        radius = pole.get("radius_m")
    else:
        base = scene.get("pole_base_ned_m", scene.get("pole_base_ned"))
        radius = scene.get("pole_radius_m")
    if not (
        isinstance(base, list)
        and len(base) >= 2
        and all(_is_number(x) and abs(x) <= _MAX_VALUE for x in base[:2])
    ):
        return None
    r = float(radius) if _is_number(radius) and 0.0 < radius <= 100.0 else None
    return float(base[0]), float(base[1]), r
