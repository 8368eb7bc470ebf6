"""Fuzz targets: one function per input boundary, ``target(data: bytes) -> None``.

Each target feeds arbitrary bytes to a parser that meets the outside world and checks what must
hold for any input: no exception escapes except the documented refusal (``ConfigError``,
``ReviewError``), and the safety invariants (with signing on, only packets signed with our key are
dispatched; a udpin peer is set only by a packet from the autopilot's ids).

The same targets run in the test suite (Hypothesis, a fixed modest budget: test_fuzz.py) and in
long runs (``make fuzz``: coverage-guided with atheris, see run.py). :data:`TARGETS` is the list
both use, and :data:`SEEDS` their starting inputs.

Adding a target: write ``def fuzz_x(data: bytes) -> None``, add it to :data:`TARGETS` and seeds to
:data:`SEEDS`. The RC receiver decoders (``companiond/adapters/rc/``) belong here: one target per
decoder (e.g. ``"rc_sbus": fuzz_rc_sbus`` feeding the bytes to the SBUS frame decoder, checking
that every decoded channel is within its protocol's range and that garbage yields no frame).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond.adapters.mavlink import MavlinkEndpoint
from companiond.config import ConfigError, load_config
from companiond.tools.review.reader import ReviewError, read_flight

ROOT = Path(__file__).resolve().parents[2]
KEY = bytes(range(1, 33))
AUTOPILOT = (1, 1)
_TMP = Path(tempfile.mkdtemp(prefix="companiond-fuzz-"))


# -- MAVLink input path ---------------------------------------------------------------------------


def _encoder(sysid: int = 1, compid: int = 1, key: bytes | None = None) -> MavlinkEndpoint:
    enc = MavlinkEndpoint("udpin:127.0.0.1:0", sysid, compid)
    if key is not None:
        enc.setup_signing(key, link_id=1)
    return enc


def mavlink_seeds() -> list[bytes]:
    """Valid packets: unsigned and signed, MAVLink 1 and 2, several message types."""
    out: list[bytes] = []
    for key in (None, KEY, bytes(range(101, 133))):
        enc = _encoder(key=key)
        mav = enc.mav
        for msg in (
            mav.heartbeat_encode(2, 3, 0x81, 4, 4),
            mav.rc_channels_encode(1000, 8, *([1500] * 18), 255),
            mav.attitude_encode(1234, 0.1, -0.2, 1.5, 0.0, 0.0, 0.3),
            mav.set_position_target_local_ned_encode(
                0, 1, 1, mavlink2.MAV_FRAME_LOCAL_NED, 0x05C7, 0, 0, 0, 1.0, 0.5, 0, 0, 0, 0, 0, 0.1
            ),
            mav.statustext_encode(4, b"hello"),
        ):
            out.append(bytes(msg.pack(mav)))
    enc = _encoder(2, 1)
    out.append(bytes(enc.mav.heartbeat_encode(2, 3, 0, 4, 4).pack(enc.mav, force_mavlink1=True)))
    return out


def _check_endpoint(ep: MavlinkEndpoint, got: list[Any], signed: bool) -> None:
    s = ep.stats
    assert min(s.rx_packets, s.rx_bad, s.rx_rejected, s.rx_not_peer) >= 0
    assert s.rx_packets == len(got)
    for msg in got:
        assert not msg.get_type().startswith(("BAD_DATA", "UNKNOWN_"))
        if signed:
            assert msg.get_signed(), "an unsigned packet was dispatched with signing on"
    assert len(ep.mav.stream_table) <= ep.mav.max_streams
    peer = getattr(ep.link, "peer", None)
    if peer is not None:
        assert any((m.get_srcSystem(), m.get_srcComponent()) == AUTOPILOT for m in got), (
            "the udpin peer was set without a packet from the autopilot"
        )


def _feed(data: bytes, signed: bool) -> None:
    """Split ``data`` into datagrams (udpin) or stream chunks (tcp) by its first byte."""
    if not data:
        return
    mode, body = data[0], data[1:]
    stream = bool(mode & 0x80)
    conn = "tcp:127.0.0.1:1" if stream else "udpin:127.0.0.1:0"
    ep = MavlinkEndpoint(
        conn, 1, 191, peer_ids=AUTOPILOT, pin_peer=bool(mode & 0x40), max_streams=4
    )
    if signed:
        ep.setup_signing(KEY)
    got: list[Any] = []
    ep.on_message = got.append
    size = (mode & 0x3F) * 4 or len(body) or 1  # 0: all in one datagram/chunk, else 4..252
    addr = ("127.0.0.1", 14550 + (mode & 0x3))
    for i in range(0, len(body), size):
        ep._on_bytes(body[i : i + size], None if stream else addr)
    _check_endpoint(ep, got, signed)


def fuzz_mavlink(data: bytes) -> None:
    """The endpoint's receive path, signing off: garbage never raises or dispatches junk."""
    _feed(data, signed=False)


def fuzz_mavlink_signed(data: bytes) -> None:
    """The endpoint's receive path, signing on: only our key's packets are dispatched."""
    _feed(data, signed=True)


# -- the config loader ----------------------------------------------------------------------------


def config_seeds() -> list[bytes]:
    """The shipped configs and a minimal one."""
    return [
        (ROOT / "config" / "sitl.yaml").read_bytes(),
        (ROOT / "config" / "companiond.yaml").read_bytes(),
        b"control: {protection_radius_m: 2.0}\nmavlink: {connection: 'udpin:127.0.0.1:1'}\n",
        b"a: &a [1, 2]\nb: *a\ncontrol: {<<: {protection_radius_m: 2.0}}\n",
    ]


def fuzz_config(data: bytes) -> None:
    """load_config on any bytes: a Config or a ConfigError, nothing else."""
    path = _TMP / "fuzz.yaml"
    path.write_bytes(data)
    try:
        cfg = load_config(path)
    except ConfigError as exc:
        assert exc.errors and all(isinstance(e, str) and e for e in exc.errors)
        return
    assert cfg.control.protection_radius_m > 0.0


# -- the review reader ----------------------------------------------------------------------------


def review_seeds() -> list[bytes]:
    """Beginnings of the sample logs (JSON lines, then a separator and the .tlog)."""
    logs = ROOT / "sitl_fixtures" / "logs"
    jsonl = b"".join((logs / "sample-breach.jsonl").read_bytes().splitlines(keepends=True)[:30])
    tlog = (logs / "sample-breach.tlog").read_bytes()[:3000]
    return [jsonl, jsonl + SEPARATOR + tlog, SEPARATOR + tlog]


SEPARATOR = b"\n--TLOG--\n"


def fuzz_review(data: bytes) -> None:
    """read_flight on any .jsonl (and .tlog beside it): a FlightLog or a ReviewError."""
    jsonl, _, tlog = data.partition(SEPARATOR)
    d = _TMP / "review"
    d.mkdir(exist_ok=True)
    (d / "run.jsonl").write_bytes(jsonl)
    tpath = d / "run.tlog"
    if tlog:
        tpath.write_bytes(tlog)
    elif tpath.exists():
        tpath.unlink()
    try:
        flight = read_flight(d / "run.jsonl", with_sim=False)
    except ReviewError:
        return
    assert len(flight.ticks.t_s) == len(flight.ticks.state)
    assert all(isinstance(w, str) for w in flight.warnings)


TARGETS: dict[str, Callable[[bytes], None]] = {
    "mavlink": fuzz_mavlink,
    "mavlink_signed": fuzz_mavlink_signed,
    "config": fuzz_config,
    "review": fuzz_review,
    # the RC receiver decoders go here (see the module docstring)
}

SEEDS: dict[str, Callable[[], list[bytes]]] = {
    "mavlink": lambda: (
        [b"\x00" + s for s in mavlink_seeds()] + [b"\x80" + b"".join(mavlink_seeds())]
    ),
    "mavlink_signed": lambda: (
        [b"\x40" + s for s in mavlink_seeds()] + [b"\xbf" + b"".join(mavlink_seeds())]
    ),
    "config": config_seeds,
    "review": review_seeds,
}
