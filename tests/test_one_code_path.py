"""Flight and simulation decide the same: one input sequence through the daemon's translation and
through the lockstep runner's gives the same messages sent and the same log records.

The daemon is driven through its own entry points (``_on_message`` for what its MAVLink endpoint
delivers, ``_on_event`` for its timer, camera and perception loops) with a scripted clock and an
endpoint that records what would go on the wire; the lockstep side is
:class:`companiond.sim.lockstep.LockstepLink`, as :func:`companiond.sim.lockstep.fly` uses it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond.adapters.clock import ServiceClock
from companiond.adapters.mavlink.codec import stamp_source
from companiond.controller import CameraFrame, Detection, Event, Tick
from companiond.core.types import PoleObservation
from companiond.service.daemon import Daemon
from companiond.sim.lockstep import LockstepLink
from tests.service.conftest import make_config

GUIDED, LOITER = 4, 5


class _Clock:
    """Monotonic seconds the test sets (the daemon's wall clock)."""

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class _Mav:
    seq = 0


class _RecordingEndpoint:
    """Stands where the daemon's MavlinkEndpoint is: records the messages it would send."""

    def __init__(self) -> None:
        self.mav = _Mav()
        self.sent: list[dict[str, Any]] = []

    def send(self, msg: Any) -> None:
        self.sent.append(msg.to_dict())


class _RecordingLog:
    def __init__(self) -> None:
        self.records: list[dict[str, Any]] = []

    def record(self, rec: dict[str, Any]) -> None:
        self.records.append({k: v for k, v in rec.items() if k != "loop_ms"})

    def write(self, *_a: Any, **_k: Any) -> None:
        pass


def _ap(msg: Any) -> Any:
    return stamp_source(msg, 1, 1)


def script() -> list[tuple[float, Any]]:
    """Ten seconds of a flight: LOITER, then GUIDED with the inspect switch on, sticks pushed at a
    pole seen 3.5 m ahead, a camera stall, an RC failsafe and its clearing, a heartbeat gap."""
    out: list[tuple[float, Any]] = []
    pole_r = 3.5
    for k in range(500):  # 50 Hz
        t = round(0.02 * k, 6)
        mode = LOITER if t < 1.0 else GUIDED
        if k % 50 == 0 and not 6.0 <= t < 8.5:
            out.append((t, _ap(mavlink2.MAVLink_heartbeat_message(2, 3, 129, mode, 4, 3))))
        pitch = 1500 if t < 2.0 else 1100 if t < 5.0 else 1480
        chans = [1500, pitch, 1500, 1500, 1000, 1000, 2000, 1000] + [0] * 10
        out.append((t, _ap(mavlink2.MAVLink_rc_channels_message(int(t * 1e3), 8, *chans, 255))))
        out.append((t, _ap(mavlink2.MAVLink_attitude_message(int(t * 1e3), 0, 0, 0.1, 0, 0, 0))))
        out.append(
            (t, _ap(mavlink2.MAVLink_local_position_ned_message(int(t * 1e3), 0, 0, -4, 0, 0, 0)))
        )
        if k % 3 == 0 and not 3.0 <= t < 3.6:  # cameras at ~17 Hz, stalled for 0.6 s
            out.append((t, CameraFrame(t, 0, t - 0.02)))
            out.append((t, CameraFrame(t, 1, t - 0.02)))
            obs = PoleObservation(t - 0.02, True, pole_r - 0.05 * (t > 2.0) * (t - 2.0), 0.02)
            out.append((t + 0.004, Detection(t + 0.004, obs, t - 0.02)))
        if k == 230:
            text = mavlink2.MAVLink_statustext_message(2, b"Radio Failsafe")
            out.append((t + 0.001, _ap(text)))
        if k == 260:
            text = mavlink2.MAVLink_statustext_message(6, b"Radio Failsafe Cleared")
            out.append((t + 0.001, _ap(text)))
        out.append((t + 0.01, Tick(t + 0.01)))
    out.sort(key=lambda x: x[0])
    return out


def through_daemon(tmp_path: Path, inputs: list[tuple[float, Any]]) -> tuple[list[Any], list[Any]]:
    cfg = make_config(tmp_path, mavlink__clock="wall")
    mono = _Clock()
    clock = ServiceClock("wall", monotonic=mono)
    d = Daemon(cfg, clock=clock)
    ep = _RecordingEndpoint()
    log = _RecordingLog()
    d.endpoint = ep  # type: ignore[assignment]
    d.log = log  # type: ignore[assignment]
    d.ready.set()
    for t, item in inputs:
        mono.t = t
        if isinstance(item, Event):
            d._on_event(item)
        else:
            d._on_message(item)
    return ep.sent, log.records


def through_lockstep(
    inputs: list[tuple[float, Any]], tmp_path: Path
) -> tuple[list[Any], list[Any]]:
    link = LockstepLink(make_config(tmp_path, mavlink__clock="wall"))
    sent: list[Any] = []
    recs: list[Any] = []
    for t, item in inputs:
        em = link.event(item) if isinstance(item, Event) else link.message(item, t)
        sent += [m.to_dict() for m in em.messages]
        recs += [r.as_dict() for r in em.records]
    return sent, recs


def test_daemon_and_lockstep_send_and_log_the_same(tmp_path: Path) -> None:
    """The same inputs, the same outputs: every message and every record, in order."""
    inputs = script()
    d_sent, d_recs = through_daemon(tmp_path, inputs)
    l_sent, l_recs = through_lockstep(inputs, tmp_path)
    assert len(d_sent) > 150 and len(d_recs) > 500  # the script exercised the controller
    kinds = {m["mavpackettype"] for m in d_sent}
    assert {"SET_POSITION_TARGET_LOCAL_NED", "STATUSTEXT", "HEARTBEAT", "COMMAND_LONG"} <= kinds
    events = {r["event"] for r in d_recs}
    assert {"tick", "detection", "mode_change", "state_change", "failsafe"} <= events
    assert d_sent == l_sent
    assert d_recs == l_recs


def test_the_comparison_can_fail(tmp_path: Path) -> None:
    """A lockstep side that translated one input differently is caught (the test is not vacuous)."""
    inputs = script()
    d_sent, _ = through_daemon(tmp_path, inputs)
    shifted = [(t, Tick(t + 0.5)) if isinstance(x, Tick) and math.isclose(t, 4.01) else (t, x)
               for t, x in inputs]  # fmt: skip
    l_sent, _ = through_lockstep(shifted, tmp_path)
    with pytest.raises(AssertionError):
        assert d_sent == l_sent
