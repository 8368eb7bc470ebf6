"""RealSense source on software devices: frames, timestamps, removal, retries, config checks."""

from __future__ import annotations

import asyncio
import gc
import threading
import time
from collections.abc import AsyncIterator, Callable, Iterator
from typing import Any

import numpy as np
import pyrealsense2 as rs
import pytest

from companiond.adapters.cameras import CameraSource
from companiond.adapters.realsense import (
    CameraEvent,
    CameraState,
    RealSenseCameraSource,
    TimestampMapper,
    make_source,
)
from companiond.adapters.rs_software import DepthStreamSpec
from companiond.config.perception import CameraConfig
from companiond.config.service import RealSenseConfig, RealSenseFilterConfig
from companiond.core.types import DepthFrame
from companiond.testing import FakeClock
from companiond.testing.realsense import SoftwareCamera, SoftwareCameraRig

W, H = 64, 48


_OPEN: list[RealSenseCameraSource] = []


@pytest.fixture(autouse=True)
def _free_librealsense_objects() -> Iterator[None]:
    """Close every source a test opened, also when it failed (a camera thread left running
    calls into Python while the interpreter exits, and librealsense then aborts the process),
    and free its software devices now, not in a later test's forked child (where librealsense's
    threads do not exist and its destructors abort)."""
    yield
    while _OPEN:
        src = _OPEN.pop()
        asyncio.run(src.close())
    gc.collect()


SPEC = DepthStreamSpec("Stereo Module", W, H, 30, 50.0, 50.0, 31.5, 23.5)
HOST_MS = 1_000_000.0
TIMEOUT_S = 60.0  # generous: the software cameras run threads, and CI machines are busy


def cam_cfg(name: str, serial: str | None, **kw: Any) -> CameraConfig:
    base: dict[str, Any] = dict(width=W, height=H, fx=50.0, fy=50.0, cx=31.5, cy=23.5)
    base.update(kw)
    return CameraConfig(name=name, serial=serial, **base)


def settings(**kw: Any) -> RealSenseConfig:
    # no stall within a test unless it is the subject (a loaded machine may pause a test for s;
    # 30 s, the most the config takes, was once exceeded with two suites and a campaign beside)
    base: dict[str, Any] = dict(retry_interval_s=0.05, stall_timeout_s=30.0)
    base.update(kw)
    return RealSenseConfig(**base)


def depth(k: int) -> np.ndarray:
    rng = np.random.default_rng(k)
    d = rng.integers(300, 4000, (H, W)).astype(np.uint16)
    d[:, :3] = 0  # invalid band as a real D4xx shows
    return d


class Harness:
    """A source on a software rig; events collected on the loop."""

    def __init__(
        self,
        rig: SoftwareCameraRig,
        cams: list[CameraConfig],
        st: RealSenseConfig | None = None,
        clock: Callable[[], float] | None = None,
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        self.events: asyncio.Queue[CameraEvent] = asyncio.Queue()
        self.seen: list[CameraEvent] = []
        self._passed: list[CameraEvent] = []  # seen while waiting for another, not yet taken
        self.src = RealSenseCameraSource(
            cams,
            st or settings(),
            30.0,
            clock or FakeClock(100.0),
            provider=rig,
            on_event=self.events.put_nowait,
            host_time_ms=lambda: HOST_MS,
            monotonic=monotonic,
        )
        _OPEN.append(self.src)
        self._frames: AsyncIterator[DepthFrame] | None = None

    async def event(self, name: str, camera: int | None = None) -> CameraEvent:
        """The first event ``name`` (of ``camera``) not yet taken. The cameras' threads report
        in any order, so events passed over while waiting for another are kept for later calls
        (waiting for camera 0's ``camera_opened`` must not swallow camera 1's)."""

        def wanted(ev: CameraEvent) -> bool:
            return ev.event == name and (camera is None or ev.camera == camera)

        for i, ev in enumerate(self._passed):
            if wanted(ev):
                return self._passed.pop(i)
        while True:
            ev = await asyncio.wait_for(self.events.get(), TIMEOUT_S)
            self.seen.append(ev)
            if wanted(ev):
                return ev
            self._passed.append(ev)

    async def streamed(self, index: int, cam: SoftwareCamera, k: int) -> DepthFrame:
        """Push ``depth(k)`` every 0.1 s, as a streaming camera would, until a frame of camera
        ``index`` comes out (a software sensor just started may not take the first frame on a
        loaded machine); the other cameras' frames pushed before are passed over."""
        stop = asyncio.Event()

        async def stream() -> None:
            while not stop.is_set():
                cam.push(depth(k), HOST_MS)
                await asyncio.sleep(0.1)

        pusher = asyncio.create_task(stream())
        try:
            while True:
                f = await self.frame()
                if f.camera == index:
                    return f
        finally:
            stop.set()
            await pusher

    async def frame(self) -> DepthFrame:
        if self._frames is None:
            self._frames = self.src.frames()
        return await asyncio.wait_for(anext(self._frames), TIMEOUT_S)


def run(coro: Any) -> Any:
    return asyncio.run(asyncio.wait_for(coro, 180.0))


def two_camera_rig() -> tuple[SoftwareCameraRig, SoftwareCamera, SoftwareCamera]:
    rig = SoftwareCameraRig()
    up = rig.add(SoftwareCamera("111", SPEC))
    down = rig.add(SoftwareCamera("222", SPEC))
    return rig, up, down


CAMS = [cam_cfg("up", "111"), cam_cfg("down", "222")]


def test_frames_in_depthframes_out_with_global_timestamps_mapped() -> None:
    """Pushed frames come out bit-exact per camera, stamped service time minus their host age."""
    rig, up, down = two_camera_rig()

    async def body() -> list[DepthFrame]:
        h = Harness(rig, CAMS, monotonic=lambda: 0.0)
        assert isinstance(h.src, CameraSource)
        await h.src.start()
        start = await h.event("realsense_start")
        assert start.wanted == ("111", "222") and start.found == ("111", "222")
        await h.event("camera_opened", 0)
        await h.event("camera_opened", 1)
        up.push(depth(0), HOST_MS - 40.0)
        first = await h.frame()
        down.push(depth(1), HOST_MS - 25.0)
        second = await h.frame()
        up.push(depth(2), HOST_MS - 5.0)
        third = await h.frame()
        await h.src.close()
        assert [e.event for e in h.src.events].count("camera_streaming") == 2
        return [first, second, third]

    first, second, third = run(body())
    assert (first.camera, second.camera, third.camera) == (0, 1, 0)
    assert np.array_equal(first.depth, depth(0)) and first.depth.dtype == np.uint16
    assert np.array_equal(second.depth, depth(1))
    assert (first.frame_number, second.frame_number, third.frame_number) == (0, 0, 1)
    # service clock 100 s at delivery, hand-over delay 0 (monotonic frozen): 100 - age
    assert first.time_s == pytest.approx(100.0 - 0.040, abs=1e-9)
    assert second.time_s == pytest.approx(100.0 - 0.025, abs=1e-9)
    assert third.time_s == pytest.approx(100.0 - 0.005, abs=1e-9)


def test_hardware_clock_offset_is_the_least_delayed_arrival() -> None:
    """Hardware-clock stamps get service - device offset = its minimum over the window."""
    m = TimestampMapper()
    # device clock 5.000 s at service 100.030 (30 ms late), then 5.033 at 100.043 (10 ms late)
    assert m.service_time(5000.0, None, 100.030) == pytest.approx(100.030)
    assert m.service_time(5033.0, None, 100.043) == pytest.approx(100.043)
    # a later, slower arrival keeps the 10 ms offset: capture = 5.066 + (100.043 - 5.033)
    assert m.service_time(5066.0, None, 100.120) == pytest.approx(100.076)
    # a device clock that jumps back (reopened camera) starts a new estimate
    assert m.service_time(10.0, None, 200.0) == pytest.approx(200.0)
    # host-domain age outside [-0.05, 2] s (the host clock stepped) falls back to the estimate
    assert m.service_time(43.0, 1e6, 200.033) == pytest.approx(200.033)
    assert m.service_time(76.0, 0.02, 200.1) == pytest.approx(200.08)


def test_hardware_clock_frames_through_the_source() -> None:
    """Frames in the hardware-clock domain are placed on the service clock by the offset."""
    rig = SoftwareCameraRig()
    cam = rig.add(SoftwareCamera("111", SPEC))
    clock = FakeClock(50.0)

    async def body() -> list[float]:
        h = Harness(rig, [cam_cfg("only", "111")], clock=clock, monotonic=lambda: 0.0)
        await h.src.start()
        await h.event("camera_opened", 0)
        out = []
        for k, (dev_ms, late_s) in enumerate([(1000.0, 0.02), (1033.0, 0.01), (1066.0, 0.05)]):
            clock.set(50.0 + (dev_ms - 1000.0) / 1000.0 + late_s)
            cam.push(depth(k), dev_ms, rs.timestamp_domain.hardware_clock)
            out.append((await h.frame()).time_s)
        await h.src.close()
        return out

    times = run(body())
    assert times[0] == pytest.approx(50.02)
    # from the second frame on, the least delay seen (10 ms) sets the offset
    assert times[1] == pytest.approx(50.043)
    assert times[2] == pytest.approx(50.076)


def test_unplugged_camera_reported_sends_nothing_and_reopens_when_back() -> None:
    """Unplug: camera_removed, no frames from it, the other camera goes on; replug: it streams."""
    rig, up, down = two_camera_rig()

    async def body() -> None:
        h = Harness(rig, CAMS)
        await h.src.start()
        await h.event("camera_opened", 0)
        await h.event("camera_opened", 1)
        assert (await h.streamed(0, up, 0)).camera == 0
        rig.unplug("111")
        removed = await h.event("camera_removed", 0)
        assert "unplugged" in removed.message and removed.severity == "error"
        assert "unplugged" in removed.statustext and len(removed.statustext) <= 50
        assert h.src.health()[0].state is CameraState.REMOVED
        up.push(depth(1), HOST_MS)  # the software sensor was stopped: nothing comes out
        f = await h.streamed(1, down, 2)
        assert f.camera == 1 and np.array_equal(f.depth, depth(2))
        rig.plug("111")
        await h.event("camera_opened", 0)
        back = await h.streamed(0, up, 3)
        # depth(3), not depth(1): the frame pushed while unplugged never arrived
        assert back.camera == 0 and np.array_equal(back.depth, depth(3))
        health = h.src.health()
        assert health[0].state is CameraState.STREAMING
        assert health[0].reopens == 1, [(e.event, e.camera, e.message) for e in h.seen]
        await h.src.close()
        assert all(x.state is CameraState.CLOSED for x in h.src.health())

    run(body())


def test_wrong_serial_at_start_keeps_running_reports_wanted_found_and_retries() -> None:
    """A rig with other serials: start() returns, says wanted/found, and finds it once there."""
    rig = SoftwareCameraRig()
    rig.add(SoftwareCamera("999", SPEC))

    async def body() -> None:
        h = Harness(rig, CAMS)
        await h.src.start()  # must not raise
        start = await h.event("realsense_start")
        assert start.wanted == ("111", "222") and start.found == ("999",)
        assert "wants up=111, down=222; found 999" in start.message
        missing = await h.event("camera_missing", 0)
        assert "wants serial 111, found 999" in missing.message
        assert h.src.health()[0].state is CameraState.MISSING
        q0 = rig.queries
        # the right camera appears without a device-change notification: the retry finds it
        rig.add(SoftwareCamera("111", SPEC), present=False)
        rig.plug_silently("111")
        await h.event("camera_opened", 0)
        assert rig.queries > q0
        assert h.src.health()[1].state is CameraState.MISSING
        await h.src.close()

    run(body())


def test_config_disagreeing_with_device_intrinsics_names_the_key_and_sends_nothing() -> None:
    """fx in the config off by more than the tolerance: camera_mismatch naming the key."""
    rig = SoftwareCameraRig()
    cam = rig.add(SoftwareCamera("111", SPEC))

    async def body() -> None:
        h = Harness(rig, [cam_cfg("up", "111", fx=55.0)])
        await h.src.start()
        await h.event("camera_opened", 0)
        cam.push(depth(0), HOST_MS)
        ev = await h.event("camera_mismatch", 0)
        assert "perception.cameras[0].fx: 55 px in the config" in ev.message
        assert "reports 50.000 px" in ev.message
        assert "intrinsics_tolerance_px" in ev.message
        health = h.src.health()[0]
        assert health.state is CameraState.ERROR and health.frames == 0
        await h.src.close()

    run(body())


def test_resolution_the_camera_does_not_offer_names_the_keys() -> None:
    """A depth mode the camera lacks is reported with the keys and what it offers."""
    rig = SoftwareCameraRig()
    rig.add(SoftwareCamera("111", SPEC))

    async def body() -> None:
        h = Harness(rig, [cam_cfg("up", "111", width=128, height=96)])
        await h.src.start()
        ev = await h.event("camera_mismatch", 0)
        assert "perception.cameras[0].width/height, service.camera_source.rate_hz" in ev.message
        assert "offered: 64x48@30" in ev.message
        await h.src.close()

    run(body())


def test_silent_camera_is_reported_stalled_and_reopened() -> None:
    """A present camera that sends nothing for stall_timeout_s is reopened (not left dead)."""
    rig = SoftwareCameraRig()
    cam = rig.add(SoftwareCamera("111", SPEC))

    async def body() -> None:
        h = Harness(rig, [cam_cfg("up", "111")], st=settings(stall_timeout_s=0.2))
        await h.src.start()
        await h.event("camera_opened", 0)
        stalled = await h.event("camera_stalled", 0)
        assert "reopening" in stalled.message
        await h.event("camera_opened", 0)
        # frames from now on (a thread, so a slow loop cannot make the camera stall again first)
        stop = threading.Event()

        def feed() -> None:
            while not stop.wait(0.02):
                cam.push(depth(0), HOST_MS)

        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        try:
            assert (await h.frame()).camera == 0
        finally:
            stop.set()
            feeder.join(5.0)
        assert h.src.health()[0].reopens >= 1
        await h.src.close()

    run(body())


def test_device_settings_applied() -> None:
    """Visual preset, emitter and global time from the config reach the device's options."""
    rig = SoftwareCameraRig()
    cam = rig.add(SoftwareCamera("111", SPEC))

    async def body() -> None:
        st = settings(visual_preset="high_accuracy", emitter_enabled=False, global_time=False)
        h = Harness(rig, [cam_cfg("up", "111")], st=st)
        await h.src.start()
        await h.event("camera_opened", 0)
        assert cam.sensor.get_option(rs.option.visual_preset) == float(
            rs.rs400_visual_preset.high_accuracy
        )
        assert cam.sensor.get_option(rs.option.emitter_enabled) == 0.0
        assert cam.sensor.get_option(rs.option.global_time_enabled) == 0.0
        await h.src.close()

    run(body())


def test_decimation_and_smoothing_filters_run_and_config_describes_their_output() -> None:
    """Decimation 2 on a 128x96 stream gives 64x48 frames with halved intrinsics; holes filled."""
    spec = DepthStreamSpec("Stereo Module", 2 * W, 2 * H, 30, 100.0, 100.0, 63.5, 47.5)
    rig = SoftwareCameraRig()
    cam = rig.add(SoftwareCamera("111", spec))
    filters = RealSenseFilterConfig.model_validate(
        {
            "decimation": 2,
            "spatial": {"enabled": True},
            "temporal": {"enabled": True},
            "hole_filling": "farest_from_around",
        }
    )

    async def body() -> DepthFrame:
        # librealsense's decimation: fx / 2, ppx / 2
        cfg = cam_cfg("up", "111", fx=50.0, fy=50.0, cx=31.75, cy=23.75)
        h = Harness(rig, [cfg], st=settings(filters=filters))
        await h.src.start()
        await h.event("camera_opened", 0)
        big = np.full((2 * H, 2 * W), 2000, np.uint16)
        big[40:44, 60:64] = 0  # a hole
        cam.push(big, HOST_MS)
        f = await h.frame()
        await h.src.close()
        return f

    f = run(body())
    assert f.depth.shape == (H, W)
    assert np.all(f.depth[18:24, 28:34] > 0)  # hole filled
    assert abs(int(np.median(f.depth)) - 2000) <= 20  # smoothing keeps a flat wall flat


def test_two_cameras_need_serials_and_distinct_ones() -> None:
    """Serial-less cameras in a two-camera rig, or a serial used twice, are config errors."""
    clock = FakeClock()
    with pytest.raises(ValueError, match=r"perception\.cameras\[0\]\.serial: required"):
        RealSenseCameraSource([cam_cfg("a", None), cam_cfg("b", "2")], settings(), 30.0, clock)
    with pytest.raises(ValueError, match="same serial"):
        RealSenseCameraSource([cam_cfg("a", "1"), cam_cfg("b", "1")], settings(), 30.0, clock)


def test_one_camera_without_serial_takes_the_camera_found() -> None:
    """A one-camera rig with serial null streams whichever camera is there."""
    rig = SoftwareCameraRig()
    cam = rig.add(SoftwareCamera("555", SPEC))

    async def body() -> None:
        h = Harness(rig, [cam_cfg("only", None)])
        await h.src.start()
        start = await h.event("realsense_start")
        assert start.wanted == ("any",)
        await h.event("camera_opened", 0)
        cam.push(depth(0), HOST_MS)
        assert (await h.frame()).camera == 0
        assert h.src.health()[0].device is not None
        assert h.src.health()[0].device.serial == "555"  # type: ignore[union-attr]
        await h.src.close()

    run(body())


def test_make_source_from_config_and_statustext_length() -> None:
    """make_source reads the rig and settings from the config; every statustext fits 50 chars."""
    from companiond.config import config_from_dict

    c = config_from_dict(
        {
            "control": {"protection_radius_m": 2.0},
            "mavlink": {"connection": "udpin:127.0.0.1:14550"},
            "perception": {"cameras": [{"name": "up", "serial": "123456789012"}]},
            "service": {
                "camera_source": {"kind": "realsense", "realsense": {"retry_interval_s": 1}}
            },
        }
    )
    src = make_source(c, FakeClock())
    assert src.wanted == ("123456789012",) and src.settings.retry_interval_s == 1.0
    for name in (
        "realsense_start",
        "camera_missing",
        "camera_opened",
        "camera_streaming",
        "camera_removed",
        "camera_stalled",
        "camera_error",
        "camera_mismatch",
    ):
        ev = CameraEvent(name, 0, "x" * 32, "1" * 32, "info", "", ("1" * 32,) * 4)
        assert 0 < len(ev.statustext) <= 50
