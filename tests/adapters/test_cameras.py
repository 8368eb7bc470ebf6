"""Camera sources: synthetic pacing and stamping, replay recordings, bad recordings."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companiond.adapters.cameras import (
    CameraSource,
    ReplayCameraSource,
    SyntheticCameraSource,
    write_recording,
)
from companiond.core.types import DepthFrame
from companiond.testing import FakeClock


def run(coro: Any) -> Any:
    return asyncio.run(asyncio.wait_for(coro, 30.0))


async def take(src: CameraSource, n: int) -> list[DepthFrame]:
    out = []
    async for f in src.frames():
        out.append(f)
        if len(out) >= n:
            break
    return out


def test_synthetic_frames_for_every_camera_stamped_on_clock() -> None:
    """Each frame set has one frame per camera, same capture time = clock() - latency."""
    clock = FakeClock(10.0)
    img = np.ones((8, 8), dtype=np.uint16)
    src = SyntheticCameraSource(2, lambda k: [img, img * 2], clock, rate_hz=200.0, latency_s=0.5)

    async def body() -> list[DepthFrame]:
        await src.start()
        frames = await take(src, 4)
        await src.close()
        return frames

    frames = run(body())
    assert [f.camera for f in frames] == [0, 1, 0, 1]
    assert all(f.time_s == pytest.approx(9.5) for f in frames)
    assert frames[0].frame_number == frames[1].frame_number == 0 and frames[2].frame_number == 1
    assert isinstance(src, CameraSource)


def test_synthetic_render_error_is_skipped() -> None:
    """A render that raises skips that frame set (counted) and the source carries on."""
    calls = {"n": 0}
    img = np.zeros((4, 4), dtype=np.uint16)

    def render(k: int) -> list[Any]:
        calls["n"] += 1
        if calls["n"] == 1:
            raise RuntimeError("bad frame")
        return [img]

    src = SyntheticCameraSource(1, render, FakeClock(), rate_hz=500.0)
    frames = run(take(src, 2))
    assert len(frames) == 2 and src.errors == 1


def test_replay_round_trip(tmp_path: Path) -> None:
    """A recording replays its frames in order with their camera index and frame number."""
    path = tmp_path / "rec.npz"
    rec = [
        DepthFrame(i % 2, 0.001 * i, np.full((4, 6), i, dtype=np.uint16), i // 2) for i in range(6)
    ]
    write_recording(path, rec)
    with pytest.raises(FileExistsError):
        write_recording(path, rec)
    src = ReplayCameraSource(path, 2, FakeClock(5.0))

    async def body() -> list[DepthFrame]:
        await src.start()
        return await take(src, 100)

    out = run(body())
    assert [f.camera for f in out] == [f.camera for f in rec]
    assert [int(f.depth[0, 0]) for f in out] == list(range(6))
    assert all(f.time_s == 5.0 for f in out)


def test_replay_bad_recording_is_a_clear_error(tmp_path: Path) -> None:
    """A missing file, a non-recording or a camera index beyond the rig raise ValueError."""
    with pytest.raises(ValueError, match="cannot read"):
        run(ReplayCameraSource(tmp_path / "missing.npz", 2, FakeClock()).start())
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="cannot read"):
        run(ReplayCameraSource(junk, 2, FakeClock()).start())
    rec = tmp_path / "cam5.npz"
    write_recording(rec, [DepthFrame(5, 0.0, np.zeros((2, 2), dtype=np.uint16))])
    with pytest.raises(ValueError, match="camera index"):
        run(ReplayCameraSource(rec, 2, FakeClock()).start())
