"""The real asyncio service against the fake autopilot on loopback (ephemeral ports)."""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from companiond.adapters.clock import ServiceClock
from companiond.adapters.rc import make_rc_source
from companiond.config import Config
from companiond.service.daemon import Daemon
from companiond.testing import FakeAutopilot
from companiond.testing.detectors import FailingDetector, FixedDetector, blank_source
from tests.service.conftest import make_config

GUIDED = 4
TIMEOUT = 10.0


def run(coro: Awaitable[Any]) -> Any:
    return asyncio.run(asyncio.wait_for(coro, 60.0))  # type: ignore[arg-type]


@asynccontextmanager
async def service(
    tmp_path: Path,
    detector: Any = None,
    peer_kwargs: dict[str, Any] | None = None,
    signing_key: bytes | None = None,
    **cfg_overrides: Any,
) -> AsyncIterator[tuple[Daemon, FakeAutopilot]]:
    """A started FakeAutopilot (GUIDED, switch on, 10 Hz heartbeat) and a started Daemon."""
    peer = FakeAutopilot(heartbeat_hz=10.0, signing_key=signing_key, **(peer_kwargs or {}))
    peer.state.custom_mode = GUIDED
    peer.state.set_channel(7, 2000)
    await peer.start()
    overrides: dict[str, Any] = {"mavlink__connection": peer.connection_for_daemon}
    if signing_key is not None:
        key_file = tmp_path / "key.bin"
        key_file.write_bytes(signing_key)
        key_file.chmod(0o600)  # a key others can read is refused
        overrides["mavlink__signing__key_file"] = str(key_file)
    overrides.update(cfg_overrides)
    cfg: Config = make_config(tmp_path, **overrides)
    clock = ServiceClock(cfg.mavlink.clock)
    det = detector if detector is not None else FixedDetector()
    source = blank_source(len(cfg.perception.cameras), clock)
    daemon = Daemon(
        cfg, detector=det, camera_source=source, clock=clock, rc_source_factory=make_rc_source
    )
    task = asyncio.create_task(daemon.run())
    try:
        await asyncio.wait_for(daemon.ready.wait(), TIMEOUT)
        yield daemon, peer
    finally:
        daemon.request_stop("test end")
        code = await asyncio.wait_for(task, TIMEOUT)
        await peer.close()
        assert code == 0


def sp(_peer: FakeAutopilot) -> str:
    return "SET_POSITION_TARGET_LOCAL_NED"


async def wait_condition(cond: Callable[[], bool], timeout: float = TIMEOUT) -> None:
    """Wait for a condition, yielding to the loop (event-driven peers update it)."""

    async def _w() -> None:
        while not cond():
            await asyncio.sleep(0.005)

    await asyncio.wait_for(_w(), timeout)


def test_companion_heartbeat_and_stream_requests(tmp_path: Path) -> None:
    """The daemon sends the companion HEARTBEAT and asks for the three streams."""

    async def body() -> None:
        async with service(tmp_path) as (_d, peer):
            hb = await peer.wait_for(
                "HEARTBEAT", lambda m: m.get_srcComponent() == 191, timeout=TIMEOUT
            )
            assert (hb.type, hb.autopilot, hb.base_mode) == (18, 8, 0)
            assert hb.get_srcSystem() == 1
            await wait_condition(lambda: len(peer.interval_requests) >= 3)
            ids = {mid for mid, _ in peer.interval_requests}
            assert {65, 30, 32} <= ids

    run(body())


def test_mode_switch_streams_setpoints(tmp_path: Path) -> None:
    """GUIDED + switch on: zero-stick setpoints stream in LOCAL_NED with type_mask 0x05C7."""

    async def body() -> None:
        async with service(tmp_path) as (_d, peer):
            for _ in range(10):
                m = await peer.wait_for(sp(peer), timeout=TIMEOUT)
                assert m.coordinate_frame == 1 and m.type_mask == 0x05C7
                assert (m.target_system, m.target_component) == (1, 1)
                assert (m.vx, m.vy, m.vz, m.yaw_rate) == (0.0, 0.0, 0.0, 0.0)
            peer.state.custom_mode = 5  # LOITER: Manual, silence
            await peer.wait_for(
                "STATUSTEXT", lambda m: m.text.startswith("INSPECT off"), timeout=TIMEOUT
            )
            n = len(peer.messages(sp(peer)))
            for _ in range(3):  # three more heartbeats of ours (~3 s): still no setpoint
                await peer.wait_for("HEARTBEAT", lambda m: m.get_srcComponent() == 191, TIMEOUT)
            assert len(peer.messages(sp(peer))) == n

    run(body())


def test_full_stick_at_pole_in_threat_cone_is_attenuated(tmp_path: Path) -> None:
    """A pole 4 m ahead (r_z 3) and full forward stick: the setpoint is attenuated, not full."""

    async def body() -> None:
        async with service(tmp_path, detector=FixedDetector(4.0, 0.0)) as (d, peer):
            peer.state.set_channel(2, 1000)  # full forward (pitch reversed)
            await peer.wait_for("STATUSTEXT", lambda m: m.text.startswith("INSPECT S3"), TIMEOUT)
            m = await peer.wait_for(sp(peer), timeout=TIMEOUT)
            vmax = d.cfg.control.max_horizontal_speed_m_s
            assert 0.0 <= m.vx < 0.99 * vmax
            assert math.hypot(m.vx, m.vy) < 0.99 * vmax

    run(body())


def test_rc_stale_gives_zero_setpoints_and_warning(tmp_path: Path) -> None:
    """RC_CHANNELS stop: setpoints go to zero velocity and a STATUSTEXT warning is sent."""

    async def body() -> None:
        async with service(tmp_path) as (_d, peer):
            peer.state.set_channel(2, 1000)
            await peer.wait_for(sp(peer), lambda m: m.vx > 1.5, TIMEOUT)
            peer.muted.add("RC_CHANNELS")
            await peer.wait_for("STATUSTEXT", lambda m: "RC stale" in m.text, TIMEOUT)
            for _ in range(5):
                m = await peer.wait_for(sp(peer), timeout=TIMEOUT)
                assert (m.vx, m.vy, m.vz) == (0.0, 0.0, 0.0)
            peer.muted.discard("RC_CHANNELS")
            await peer.wait_for(sp(peer), lambda m: m.vx > 1.5, TIMEOUT)

    run(body())


def test_rc_failsafe_statustext_holds(tmp_path: Path) -> None:
    """ArduPilot's "Radio Failsafe" STATUSTEXT turns full stick into zero setpoints."""

    async def body() -> None:
        async with service(tmp_path) as (_d, peer):
            peer.state.set_channel(2, 1000)
            await peer.wait_for(sp(peer), lambda m: m.vx > 1.5, TIMEOUT)
            peer.send_statustext("Radio Failsafe")
            await peer.wait_for("STATUSTEXT", lambda m: "RC failsafe" in m.text, TIMEOUT)
            m = await peer.wait_for(sp(peer), timeout=TIMEOUT)
            assert m.vx == 0.0
            peer.send_statustext("Radio Failsafe Cleared")
            await peer.wait_for(sp(peer), lambda m: m.vx > 1.5, TIMEOUT)

    run(body())


def test_heartbeat_loss_silences_and_resumes(tmp_path: Path) -> None:
    """No autopilot HEARTBEAT: streaming stops; when it returns, Inspect resumes in State 1."""

    async def body() -> None:
        async with service(tmp_path, mavlink__heartbeat_timeout_s=0.5) as (d, peer):
            await peer.wait_for(sp(peer), timeout=TIMEOUT)
            peer.heartbeat_enabled = False
            await wait_condition(lambda: "heartbeat_lost" in d.controller.active_failsafes)
            # a barrier: whatever was sent before our next HEARTBEAT has arrived with it
            await peer.wait_for("HEARTBEAT", lambda m: m.get_srcComponent() == 191, TIMEOUT)
            n = len(peer.messages(sp(peer)))
            for _ in range(2):  # two more of our 1 Hz heartbeats: no setpoint in between
                await peer.wait_for("HEARTBEAT", lambda m: m.get_srcComponent() == 191, TIMEOUT)
            assert len(peer.messages(sp(peer))) == n
            peer.heartbeat_enabled = True
            await peer.wait_for("STATUSTEXT", lambda m: m.text.startswith("INSPECT S1"), TIMEOUT)
            await peer.wait_for(sp(peer), timeout=TIMEOUT)

    run(body())


def test_garbage_bytes_counted_and_service_keeps_running(tmp_path: Path) -> None:
    """Garbage, truncated and bad-CRC packets are counted as bad; setpoints keep flowing."""

    async def body() -> None:
        async with service(tmp_path) as (d, peer):
            await peer.wait_for(sp(peer), timeout=TIMEOUT)
            good = peer.encode_rc_channels()
            bad_crc = good[:-2] + bytes([good[-2] ^ 0xFF, good[-1]])
            for blob in (b"\x00\xff garbage \x13\x37" * 20, good[: len(good) // 2], bad_crc):
                peer.send_raw(blob)
            await wait_condition(lambda: d.endpoint is not None and d.endpoint.stats.rx_bad >= 2)
            for _ in range(5):
                await peer.wait_for(sp(peer), timeout=TIMEOUT)

    run(body())


def test_perception_exception_contained(tmp_path: Path) -> None:
    """A detector that raises is logged and counted; setpoints keep flowing."""

    async def body() -> None:
        async with service(tmp_path, detector=FailingDetector()) as (d, peer):
            await wait_condition(lambda: d.errors.counts.get("perception", 0) >= 3)
            for _ in range(5):
                await peer.wait_for(sp(peer), timeout=TIMEOUT)

    run(body())
    lines = [json.loads(x) for x in next(tmp_path.glob("*.jsonl")).read_text().splitlines()]
    errs = [r for r in lines if r["event"] == "error"]
    assert errs and errs[0]["where"] == "perception" and "exploded" in errs[0]["error"]


def test_the_flight_detector_is_warmed_before_ready(tmp_path: Path) -> None:
    """The detector the daemon builds itself is run once on empty frames before ``ready`` (its
    kernels loaded): the ready record gives the warm-up's milliseconds; with an injected
    detector nothing is warmed and the field is null."""
    from companiond.service.daemon import warm_detector

    cfg = make_config(tmp_path)
    assert 0.0 < warm_detector(cfg) < 60.0  # (bounds: finite, a duration, no timing claim)

    async def body(detector: Any, folder: Path) -> None:
        peer = FakeAutopilot(heartbeat_hz=10.0)
        await peer.start()
        cfg = make_config(folder, mavlink__connection=peer.connection_for_daemon)
        clock = ServiceClock(cfg.mavlink.clock)
        source = blank_source(len(cfg.perception.cameras), clock)
        daemon = Daemon(cfg, detector=detector, camera_source=source, clock=clock)
        task = asyncio.create_task(daemon.run())
        try:
            await asyncio.wait_for(daemon.ready.wait(), TIMEOUT)
        finally:
            daemon.request_stop("test end")
            assert await asyncio.wait_for(task, TIMEOUT) == 0
            await peer.close()

    for detector, name in ((None, "built"), (FixedDetector(), "injected")):
        folder = tmp_path / name
        run(body(detector, folder))
        lines = [json.loads(x) for x in next(folder.glob("*.jsonl")).read_text().splitlines()]
        (ready,) = [r for r in lines if r["event"] == "ready"]
        if detector is None:
            assert isinstance(ready["perception_warm_ms"], float)
            assert ready["perception_warm_ms"] > 0.0
        else:
            assert ready["perception_warm_ms"] is None


def test_the_warm_up_runs_on_the_frames_given_and_a_failed_one_still_reaches_ready(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``warm_frames`` is called once before ``ready`` and its render (a pole, as ``companiond
    run`` passes) is detected; frames that cannot be made are a logged perception error, and
    ``ready`` follows with ``perception_warm_ms`` null."""
    from companiond.sim.render import warm_frames

    calls: list[str] = []

    async def body(folder: Path, fail: bool) -> None:
        peer = FakeAutopilot(heartbeat_hz=10.0)
        await peer.start()
        cfg = make_config(folder, mavlink__connection=peer.connection_for_daemon)

        def frames() -> Any:
            calls.append("fail" if fail else "render")
            if fail:
                raise RuntimeError("no renderer")
            return warm_frames(cfg.perception)

        clock = ServiceClock(cfg.mavlink.clock)
        source = blank_source(len(cfg.perception.cameras), clock)
        daemon = Daemon(cfg, camera_source=source, clock=clock, warm_frames=frames)
        task = asyncio.create_task(daemon.run())
        try:
            await asyncio.wait_for(daemon.ready.wait(), 60.0)  # a first render may compile
            assert calls[-1:] == ["fail" if fail else "render"]
        finally:
            daemon.request_stop("test end")
            assert await asyncio.wait_for(task, TIMEOUT) == 0
            await peer.close()

    for fail in (False, True):
        folder = tmp_path / ("fail" if fail else "render")
        run(body(folder, fail))
        lines = [json.loads(x) for x in next(folder.glob("*.jsonl")).read_text().splitlines()]
        (ready,) = [r for r in lines if r["event"] == "ready"]
        errors = [r for r in lines if r["event"] == "error" and r["where"] == "perception"]
        if fail:
            assert ready["perception_warm_ms"] is None
            assert len(errors) == 1 and "no renderer" in errors[0]["error"]
        else:
            assert isinstance(ready["perception_warm_ms"], float) and not errors
    assert calls == ["render", "fail"]
    capsys.readouterr()  # the failure's one stderr line (Containment) is expected here


def test_stale_camera_passed_as_none(tmp_path: Path) -> None:
    """A camera that stops delivering is handed to the detector as None and logged stale."""
    det = FixedDetector()

    async def body() -> None:
        async with service(tmp_path, detector=det) as (d, _peer):
            assert d._camera_source is not None
            d._camera_source.enabled[1] = False  # type: ignore[attr-defined]
            await wait_condition(lambda: "camera_stale:down" in d.controller.active_failsafes)
            k = len(det.calls)
            await wait_condition(lambda: len(det.calls) > k + 3)
            assert det.calls[-1] == (True, False)

    run(body())


def test_feedback_named_values_and_obstacle_distance(tmp_path: Path) -> None:
    """NAMED_VALUE_FLOAT range/bearing and OBSTACLE_DISTANCE (72 bins) reach the autopilot."""

    async def body() -> None:
        async with service(tmp_path, detector=FixedDetector(2.5, 0.0)) as (_d, peer):
            nv = await peer.wait_for(
                "NAMED_VALUE_FLOAT", lambda m: m.name == "pole_rng" and m.value > 0, TIMEOUT
            )
            assert nv.value == pytest.approx(2.5, abs=0.01)
            od = await peer.wait_for(
                "OBSTACLE_DISTANCE", lambda m: m.distances[0] < m.max_distance, TIMEOUT
            )
            assert len(od.distances) == 72 and od.increment_f == 5.0 and od.frame == 12
            assert od.distances[36] == od.max_distance + 1

    run(body())


def test_signing_signs_and_rejects_unsigned(tmp_path: Path) -> None:
    """With a key: our packets are signed, the signed peer is heard, unsigned input is refused."""
    key = bytes(range(32))

    async def body() -> None:
        async with service(tmp_path, signing_key=key) as (d, peer):
            m = await peer.wait_for(sp(peer), timeout=TIMEOUT)
            assert m.get_signed()
            peer.endpoint.mav.signing.sign_outgoing = False
            peer.send_heartbeat()
            await wait_condition(
                lambda: d.endpoint is not None and d.endpoint.stats.rx_rejected > 0
            )

    run(body())


def test_streams_rerequested_when_missing(tmp_path: Path) -> None:
    """If the autopilot ignores the first SET_MESSAGE_INTERVAL, the daemon asks again."""

    async def body3() -> None:
        peer = FakeAutopilot(heartbeat_hz=10.0)
        peer.ignore_interval_requests = 3
        await peer.start()
        cfg = make_config(tmp_path, mavlink__connection=peer.connection_for_daemon)
        clock = ServiceClock("wall")
        daemon = Daemon(cfg, detector=FixedDetector(), camera_source=blank_source(2, clock))
        task = asyncio.create_task(daemon.run())
        try:
            await asyncio.wait_for(daemon.ready.wait(), TIMEOUT)
            # the first round (one request per stream) is ignored; the second one is answered
            await wait_condition(lambda: "RC_CHANNELS" in peer.rates_hz)
            assert peer.ignore_interval_requests == 0
            await peer.wait_for("HEARTBEAT", lambda m: m.get_srcComponent() == 191, TIMEOUT)
        finally:
            daemon.request_stop()
            assert await asyncio.wait_for(task, TIMEOUT) == 0
            await peer.close()

    run(body3())


def test_logs_and_tlog_written(tmp_path: Path) -> None:
    """One JSON-lines log per run (run_start, ticks, run_end) and a pymavlink-readable tlog."""

    async def body() -> None:
        async with service(tmp_path) as (_d, peer):
            for _ in range(5):
                await peer.wait_for(sp(peer), timeout=TIMEOUT)

    run(body())
    logs = list(tmp_path.glob("companiond-*.jsonl"))
    assert len(logs) == 1
    lines = [json.loads(x) for x in logs[0].read_text().splitlines()]
    assert lines[0]["event"] == "run_start" and lines[-1]["event"] == "run_end"
    assert all({"event", "t", "wall", "level"} <= set(r) for r in lines)
    ticks = [r for r in lines if r["event"] == "tick"]
    assert ticks and any(r["mode"] == "inspect" for r in ticks)
    assert any(r["event"] == "mode_change" for r in lines)
    tlog = logs[0].with_suffix(".tlog")
    conn = mavutil.mavlink_connection(str(tlog))
    types = set()
    while (m := conn.recv_match()) is not None:
        types.add(m.get_type())
    conn.close()
    assert {"HEARTBEAT", "SET_POSITION_TARGET_LOCAL_NED", "RC_CHANNELS"} <= types

    run(body())  # a second run: a second file, the first is not overwritten
    assert len(list(tmp_path.glob("companiond-*.jsonl"))) == 2


def test_second_signal_forces_exit(tmp_path: Path) -> None:
    """The first signal asks for a clean stop; the second calls the force-exit hook."""
    forced: list[int] = []
    cfg = make_config(tmp_path)
    d = Daemon(cfg, detector=FixedDetector(), force_exit=forced.append)
    d._on_signal(15)
    assert d._stop.is_set() and not forced
    d._on_signal(15)
    assert forced == [128 + 15]


def _decoded(sysid: int, compid: int, build: Callable[[Any], Any]) -> Any:
    """A message as the daemon receives it (packed by a codec with this sysid/compid, parsed)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    enc = mavlink2.MAVLink(None, sysid, compid)
    dec = mavlink2.MAVLink(None, 0, 0)
    msgs = dec.parse_buffer(bytes(build(enc).pack(enc)))
    assert msgs
    return msgs[0]


def test_autopilot_clock_follows_a_sped_up_autopilot(tmp_path: Path) -> None:
    """Against a 5x sped-up autopilot the service clock runs 5x and the timeouts with it."""

    async def body() -> None:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        peer_kwargs = {"time_boot_s": lambda: 100.0 + 5.0 * (loop.time() - t0)}
        async with service(tmp_path, peer_kwargs=peer_kwargs, mavlink__clock="autopilot") as (
            d,
            peer,
        ):
            await peer.wait_for(sp(peer), timeout=TIMEOUT)
            await wait_condition(lambda: abs(d.clock.rate - 5.0) < 1.0)
            peer.heartbeat_enabled = False
            await wait_condition(lambda: "heartbeat_lost" in d.controller.active_failsafes)

    run(body())
    lines = [json.loads(x) for x in next(tmp_path.glob("*.jsonl")).read_text().splitlines()]
    ticks = [r for r in lines if r["event"] == "tick"]
    assert ticks[-1]["t"] > 100.0  # the service clock is the autopilot's time_boot_ms


def test_logging_exception_contained(tmp_path: Path) -> None:
    """A log writer that raises (disk full) is counted; setpoints keep flowing."""

    async def body() -> None:
        async with service(tmp_path) as (d, peer):
            await peer.wait_for(sp(peer), timeout=TIMEOUT)
            assert d.log is not None

            def broken(*_a: Any, **_k: Any) -> None:
                raise OSError(28, "No space left on device")

            d.log.write = broken  # type: ignore[method-assign]
            await wait_condition(lambda: d.errors.counts.get("logging", 0) >= 5)
            for _ in range(5):
                await peer.wait_for(sp(peer), timeout=TIMEOUT)

    run(body())


def test_a_receiver_on_the_companion_flies_and_its_failsafe_holds(tmp_path: Path) -> None:
    """rc.source crsf: the sticks come from the CRSF receiver, not the autopilot's RC_CHANNELS
    (the master transmitter, centred here); the receiver's own failsafe holds at once."""
    from companiond.testing.rc_encoders import PtyReceiver

    rx = PtyReceiver("crsf", link=tmp_path / "ttyRC")
    fwd = [1500, 1000, 1500, 1500, 1000, 1000, 2000, 1000]  # full forward, switch on
    state = {"channels": fwd}

    async def body() -> None:
        stop = asyncio.Event()
        sender = asyncio.create_task(rx.run(lambda: state["channels"], stop))
        try:
            async with service(
                tmp_path,
                rc__source="crsf",
                rc__device=rx.device,
                rc__yaw={"channel": 4},
                rc__inspect_switch={"channel": 7},
            ) as (d, peer):
                peer.state.set_channel(2, 1500)  # the master's sticks: centred
                vmax = d.cfg.control.max_horizontal_speed_m_s
                await peer.wait_for(sp(peer), lambda m: m.vx > 0.9 * vmax, timeout=TIMEOUT)
                state["channels"] = None  # type: ignore[assignment]  # the radio link is lost
                await peer.wait_for(
                    "STATUSTEXT", lambda m: "RC failsafe" in m.text, timeout=TIMEOUT
                )
                m = await peer.wait_for(sp(peer), timeout=TIMEOUT)
                assert (m.vx, m.vy) == (0.0, 0.0)
                assert "rc_failsafe" in d.controller.active_failsafes
        finally:
            stop.set()
            await sender
            rx.close()

    run(body())


def test_adapter_notices_reach_the_log_and_the_gcs(tmp_path: Path) -> None:
    """An adapter's notice (a camera unplugged) is logged under its event name and told to the
    GCS as STATUSTEXT; a debug notice is never sent (and logged only at log level debug)."""

    async def body() -> None:
        async with service(tmp_path) as (d, peer):
            d.notice("camera_removed", "warning", "CAM up unplugged", camera=0, name="up")
            m = await peer.wait_for("STATUSTEXT", lambda m: "unplugged" in m.text, TIMEOUT)
            assert m.severity == mavutil.mavlink.MAV_SEVERITY_WARNING
            d.notice("camera_opened", "debug", "CAM up opened", camera=0)
            for _ in range(3):
                await peer.wait_for(sp(peer), timeout=TIMEOUT)
            assert not [r for r in peer.messages("STATUSTEXT") if "opened" in r.msg.text]

    run(body())
    lines = [json.loads(x) for x in next(tmp_path.glob("*.jsonl")).read_text().splitlines()]
    removed = [r for r in lines if r["event"] == "camera_removed"]
    assert removed and removed[0]["level"] == "warning" and removed[0]["camera"] == 0
    assert not any(r["event"] == "camera_opened" for r in lines)  # service.log.level info


def test_flight_recording_writes_a_librealsense_recording(tmp_path: Path) -> None:
    """service.recording.enabled: the frames of the flight land in a .db3 beside the run log that
    pyrealsense2 playback reads back, with both cameras."""
    from companiond.adapters.recording import iter_recording, read_recording_info

    cams = [
        {"name": "up", "width": 64, "height": 48, "fx": 55.4, "fy": 56.5, "cx": 31.5, "cy": 23.5,
         "mount_pitch_deg": 30.0},
        {"name": "down", "width": 64, "height": 48, "fx": 55.4, "fy": 56.5, "cx": 31.5, "cy": 23.5,
         "mount_pitch_deg": -30.0},
    ]  # fmt: skip

    async def body() -> None:
        peer = FakeAutopilot(heartbeat_hz=10.0)
        await peer.start()
        cfg = make_config(
            tmp_path,
            mavlink__connection=peer.connection_for_daemon,
            perception__cameras=cams,
            service__recording={"enabled": True, "frame_divisor": 1},
        )
        clock = ServiceClock(cfg.mavlink.clock)
        src = blank_source(2, clock, shape=(48, 64))
        daemon = Daemon(cfg, detector=FixedDetector(), camera_source=src, clock=clock)
        task = asyncio.create_task(daemon.run())
        await asyncio.wait_for(daemon.ready.wait(), TIMEOUT)
        await wait_condition(lambda: daemon.metrics.frames_in >= 40)
        daemon.request_stop("test end")
        assert await asyncio.wait_for(task, TIMEOUT) == 0
        await peer.close()

    run(body())
    (rec,) = tmp_path.glob("*.db3")
    info = read_recording_info(rec)
    assert [c.name for c in info.cameras] == ["up", "down"]
    frames = list(iter_recording(rec))
    assert len(frames) >= 20 and {f.camera for f in frames} == {0, 1}
    assert frames[0].depth.shape == (48, 64)
