"""Recordings in librealsense's .db3: bit-exact round trip, what playback sees, replay, recorder."""

from __future__ import annotations

import asyncio
import json
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pyrealsense2 as rs
import pytest

from companiond.adapters.cameras import CameraSource
from companiond.adapters.recording import (
    FlightRecorder,
    RecordedCamera,
    RecordingCameraSource,
    RecordingError,
    RecordingWriter,
    camera_to_camera,
    iter_recording,
    read_recording_info,
    sidecar_path,
)
from companiond.config.perception import CameraConfig
from companiond.core.types import DepthFrame, VehicleState
from companiond.testing import FakeClock
from companiond.tools.record import frame_digest, verify_digests

W, H = 48, 32
FIXTURES = Path(__file__).resolve().parents[2] / "sitl_fixtures" / "recordings"


def cams() -> list[RecordedCamera]:
    up = CameraConfig(
        name="up",
        serial="111122223333",
        width=W,
        height=H,
        fx=40.0,
        fy=41.0,
        cx=23.5,
        cy=15.5,
        mount_pitch_deg=30.0,
        position_body_m=(0.1, 0.0, -0.05),
    )
    down = up.model_copy(
        update={
            "name": "down",
            "serial": "444455556666",
            "mount_pitch_deg": -30.0,
            "position_body_m": (0.1, 0.0, 0.05),
        }
    )
    return [RecordedCamera.from_config(0, up), RecordedCamera.from_config(1, down)]


def frames(n: int, seed: int = 0) -> list[DepthFrame]:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        for c in range(2):
            d = rng.integers(0, 65535, (H, W), dtype=np.uint16)  # every bit pattern
            d[:, :2] = 0
            out.append(DepthFrame(c, 10.0 + k / 30.0, d, k))
    return out


def write(path: Path, fs: list[DepthFrame], poses: int = 0) -> None:
    with RecordingWriter(path, cams(), source="test", rate_hz=30.0) as w:
        for k, f in enumerate(fs):
            w.add(f)
            if f.camera == 0 and k // 2 < poses:
                st = VehicleState(f.time_s, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0, 0.01, -0.02, 0.5)
                w.add_pose(st, 3.0, 0.1)


def test_round_trip_is_bit_exact_with_times_and_frame_numbers(tmp_path: Path) -> None:
    """Every frame comes back once, in order, identical bytes, same camera/number/time."""
    p = tmp_path / "r.db3"
    sent = frames(25)
    write(p, sent)
    got = list(iter_recording(p))
    assert len(got) == len(sent)
    by_key = {(f.camera, f.frame_number): f for f in got}
    assert len(by_key) == len(sent)  # de-duplicated
    for s in sent:
        g = by_key[(s.camera, s.frame_number)]
        assert np.array_equal(g.depth, s.depth) and g.depth.dtype == np.uint16
        assert g.time_s == pytest.approx(s.time_s, abs=1e-6)


def test_playback_shows_serials_intrinsics_units_and_extrinsic(tmp_path: Path) -> None:
    """pyrealsense2 playback alone sees each camera's serial, intrinsics, units, extrinsic."""
    p = tmp_path / "r.db3"
    write(p, frames(3))
    dev = rs.context().load_device(str(p))
    names, intr = [], []
    profiles = []
    for s in dev.query_sensors():
        for prof in s.get_stream_profiles():
            names.append(s.get_info(rs.camera_info.name))
            intr.append(prof.as_video_stream_profile().get_intrinsics())
            profiles.append(prof)
            assert s.get_option(rs.option.depth_units) == pytest.approx(0.001)
    assert names == ["up depth, serial 111122223333", "down depth, serial 444455556666"]
    assert (intr[0].width, intr[0].height, intr[0].fx, intr[0].ppy) == (W, H, 40.0, 15.5)
    assert dev.get_info(rs.camera_info.serial_number) == "111122223333+444455556666"
    ext = profiles[1].get_extrinsics_to(profiles[0])
    want = camera_to_camera(cams()[1], cams()[0])
    assert np.allclose(ext.rotation, want.rotation, atol=1e-6)
    assert np.allclose(ext.translation, want.translation, atol=1e-6)
    # optical y is body down: the down camera sits 0.1 m below the up one; rotated 60 deg
    assert np.linalg.norm(ext.translation) == pytest.approx(0.1, abs=1e-6)


def test_info_reads_sidecar_mounts_and_poses(tmp_path: Path) -> None:
    """read_recording_info: cameras with mounts from the sidecar, poses with the truth."""
    p = tmp_path / "r.db3"
    write(p, frames(4), poses=4)
    info = read_recording_info(p)
    assert info.has_sidecar and info.source == "test"
    assert [c.serial for c in info.cameras] == ["111122223333", "444455556666"]
    assert info.cameras[1].mount_pitch_deg == -30.0
    assert info.cameras[1].position_body_m == (0.1, 0.0, 0.05)
    assert len(info.poses) == 4 and info.poses[0].truth_range_m == 3.0
    pose = info.pose_at(10.0 + 1 / 30)
    assert pose is not None and pose.state.roll_rad == pytest.approx(0.01)
    assert info.pose_at(99.0) is None


def test_info_without_sidecar_falls_back_to_the_db3(tmp_path: Path) -> None:
    """Without the sidecar the serials and intrinsics still come from the .db3 itself."""
    p = tmp_path / "r.db3"
    write(p, frames(2))
    sidecar_path(p).unlink()
    info = read_recording_info(p)
    assert not info.has_sidecar
    assert [(c.name, c.serial, c.fx) for c in info.cameras] == [
        ("up", "111122223333", 40.0),
        ("down", "444455556666", 40.0),
    ]


def test_writer_never_overwrites_and_wants_db3(tmp_path: Path) -> None:
    """An existing recording or a non-.db3 name is refused with the file named."""
    p = tmp_path / "r.db3"
    write(p, frames(1))
    with pytest.raises(RecordingError, match="never overwritten"):
        RecordingWriter(p, cams(), source="test")
    with pytest.raises(RecordingError, match=r"\.db3"):
        RecordingWriter(tmp_path / "r.bag", cams(), source="test")
    with pytest.raises(RecordingError, match="no such recording"):
        read_recording_info(tmp_path / "none.db3")
    bad = tmp_path / "bad.db3"
    bad.write_bytes(b"not sqlite at all" * 10)
    with pytest.raises(RecordingError, match=r"bad\.db3"):
        read_recording_info(bad)


def test_torn_sidecar_last_line_is_skipped(tmp_path: Path) -> None:
    """A power cut mid-line leaves a readable recording (the torn pose line is dropped)."""
    p = tmp_path / "r.db3"
    write(p, frames(3), poses=3)
    side = sidecar_path(p)
    side.write_text(side.read_text() + '{"kind": "pose", "time_s": 1', encoding="utf-8")
    assert len(read_recording_info(p).poses) == 3


def run(coro: Any) -> Any:
    return asyncio.run(asyncio.wait_for(coro, 60.0))


def test_replay_source_restamps_on_the_clock_and_checks_the_config(tmp_path: Path) -> None:
    """The replay source yields the recorded frames stamped clock(); a config mismatch names the
    key."""
    p = tmp_path / "r.db3"
    sent = frames(5)
    write(p, sent)
    clock = FakeClock(500.0)

    async def body() -> list[DepthFrame]:
        src = RecordingCameraSource(p, clock, [c for c in _configs()], speed=None)
        assert isinstance(src, CameraSource)
        await src.start()
        out = [f async for f in src.frames()]
        await src.close()
        return out

    got = run(body())
    assert [(f.camera, f.frame_number) for f in got] == [(f.camera, f.frame_number) for f in sent]
    assert all(f.time_s == 500.0 for f in got)
    assert all(np.array_equal(a.depth, b.depth) for a, b in zip(got, sent, strict=True))

    async def wrong() -> None:
        bad = [c.model_copy(update={"fx": 50.0}) for c in _configs()]
        await RecordingCameraSource(p, clock, bad).start()

    with pytest.raises(RecordingError, match=r"perception\.cameras\[0\]\.fx: 50 px"):
        run(wrong())


def test_replay_source_paces_at_the_recorded_rate(tmp_path: Path) -> None:
    """With speed 1 the frames are spread over the recorded duration of loop time."""
    p = tmp_path / "r.db3"
    write(p, frames(7))  # 6 periods of 1/30 s = 0.2 s

    async def body() -> float:
        src = RecordingCameraSource(p, None, speed=1.0)
        await src.start()
        loop = asyncio.get_running_loop()
        times = [loop.time() async for _ in src.frames()]
        return times[-1] - times[0]

    assert run(body()) >= 0.2 - 0.01  # never faster than recorded (slower under load is fine)


def _configs() -> list[CameraConfig]:
    return [CameraConfig.model_validate(c.camera_config()) for c in cams()]


def test_flight_recorder_keeps_every_nth_frame_and_finishes_the_file(tmp_path: Path) -> None:
    """frame_divisor 3: frames 0, 3, 6, ... of each camera are recorded; events say so."""
    p = tmp_path / "flight.db3"
    events: list[tuple[str, dict[str, Any]]] = []
    rec = FlightRecorder(
        p,
        cams(),
        disk_budget_bytes=1 << 30,
        frame_divisor=3,
        on_event=lambda n, f: events.append((n, f)),
        queue_frames=64,  # no drops here: this test is about the divisor
    )
    for f in frames(30):
        rec.add(f)
    rec.add_pose(VehicleState(10.5, 0, 0, -3, 0, 0, 0, 0, 0, 0))
    rec.close()
    got = list(iter_recording(p))
    assert sorted({f.frame_number for f in got}) == list(range(0, 30, 3))
    assert len(got) == 20 and rec.recorded == 20 and rec.dropped == 0
    assert [n for n, _ in events] == ["recording_started", "recording_stopped"]
    assert events[1][1]["reason"] == "closed" and events[1][1]["frames"] == rec.recorded
    assert len(read_recording_info(p).poses) == 1


def test_flight_recorder_stops_before_the_disk_budget(tmp_path: Path) -> None:
    """A budget of a few frames stops the recording there; the file stays readable."""
    p = tmp_path / "flight.db3"
    events: list[tuple[str, dict[str, Any]]] = []
    frame_bytes = W * H * 2 + 4096
    budget = 64 * 1024 + 5 * frame_bytes + 100
    rec = FlightRecorder(
        p,
        cams(),
        disk_budget_bytes=budget,
        on_event=lambda n, f: events.append((n, f)),
        queue_frames=64,
    )
    for f in frames(20):
        rec.add(f)
    rec.close()
    assert rec.recorded == 5 and not rec.active
    assert events[-1][0] == "recording_stopped" and events[-1][1]["reason"] == "disk budget"
    assert len(list(iter_recording(p))) == 5
    rec.add(frames(1)[0])  # after the stop: ignored, never raises


def test_flight_recorder_add_never_blocks_a_full_queue_drops(tmp_path: Path) -> None:
    """With the recorder's thread held up, add() returns at once and counts the drops."""
    p = tmp_path / "flight.db3"
    gate = threading.Event()
    rec = FlightRecorder(p, cams(), disk_budget_bytes=1 << 30, queue_frames=2)
    original = rec._queue.get

    def held_get(*a: Any, **kw: Any) -> Any:
        gate.wait(10.0)
        return original(*a, **kw)

    rec._queue.get = held_get  # type: ignore[method-assign]
    for f in frames(10):
        rec.add(f)  # 20 frames into a 2-slot queue while the thread waits
    assert rec.dropped >= 17
    gate.set()
    rec.close()
    assert rec.recorded + rec.dropped == 20


@pytest.mark.parametrize("name", ["scene-pass-160x120.db3", "synthetic-160x120.db3"])
def test_fixture_recordings_round_trip_bit_exact(name: str) -> None:
    """The shipped recordings read back frame for frame identical to what was rendered (the
    SHA-256 of every frame is in the sidecar)."""
    p = FIXTURES / name
    got = list(iter_recording(p))
    ok, total = verify_digests(p, got)
    assert total > 0 and ok == total == len(got)
    info = read_recording_info(p)
    assert [c.serial for c in info.cameras] == ["sim000000001", "sim000000002"]
    assert all((c.width, c.height) == (160, 120) for c in info.cameras)
    head = json.loads(sidecar_path(p).read_text().splitlines()[0])
    assert head["kind"] == "companiond-recording"


def test_frame_digest_is_of_the_bytes() -> None:
    """Two images differing in one pixel have different digests; equal ones the same."""
    a = np.zeros((4, 4), np.uint16)
    b = a.copy()
    b[3, 3] = 1
    assert frame_digest(a) == frame_digest(a.copy()) != frame_digest(b)
