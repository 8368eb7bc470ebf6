"""Nothing on the ground stops the flight path, and nobody but the autopilot steers it: the real
daemon against the fake autopilot, with a full log disk, forged and junk packets, a serial
autopilot link that comes and goes, and a SIGHUP to ``companiond run``."""

from __future__ import annotations

import asyncio
import collections
import contextlib
import errno
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import yaml
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond.adapters.clock import ServiceClock
from companiond.adapters.logs import Opener, RawSink, open_exclusive
from companiond.config import load_flight_config
from companiond.service.daemon import Daemon
from companiond.sim.loopback import warm_kernels
from companiond.testing import FakeAutopilot
from companiond.testing.detectors import FixedDetector, blank_source
from tests.service.conftest import make_config

GUIDED = 4
TIMEOUT = 20.0
SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"
REPO = Path(__file__).resolve().parents[2]


def run(coro: Awaitable[Any], timeout: float = 120.0) -> Any:
    return asyncio.run(asyncio.wait_for(coro, timeout))  # type: ignore[arg-type]


async def wait_condition(cond: Callable[[], bool], timeout: float = TIMEOUT) -> None:
    """Wait for a condition, yielding to the loop (event-driven peers update it)."""

    async def _w() -> None:
        while not cond():
            await asyncio.sleep(0.005)

    await asyncio.wait_for(_w(), timeout)


def _records(path: Path) -> list[dict[str, Any]]:
    """The whole JSON lines of a run log (a disk that filled up may have cut the last one)."""
    data = path.read_bytes()
    return [json.loads(x) for x in data[: data.rfind(b"\n") + 1].decode().splitlines()]


@dataclass
class Setpoints:
    """Setpoints the fake autopilot received, stamped with its own (simulated) clock."""

    peer: FakeAutopilot
    times_s: list[float] = field(default_factory=list)

    def __call__(self, msg: Any) -> None:
        if msg.get_type() == SETPOINT:
            self.times_s.append(self.peer.time_boot_s())

    def between(self, t0: float, t1: float) -> int:
        return sum(1 for t in self.times_s if t0 <= t < t1)


@asynccontextmanager
async def daemon_against(
    connection: str,
    tmp_path: Path,
    *,
    speedup: float = 1.0,
    log_directory: Path | None = None,
    log_opener: Opener = open_exclusive,
    signing_key: bytes | None = None,
    stop: Callable[[Daemon], None] | None = None,
    **cfg_overrides: Any,
) -> AsyncIterator[Daemon]:
    """A started daemon (blank cameras, a fixed detector) on ``connection``; the autopilot clock
    when the autopilot is sped up. On exit it is stopped (``stop``, default ``request_stop``) and
    must exit 0, never having ended on its own."""
    overrides: dict[str, Any] = {
        "mavlink__connection": connection,
        "mavlink__clock": "autopilot" if speedup != 1.0 else "wall",
    }
    if signing_key is not None:
        key_file = tmp_path / "key.bin"
        key_file.write_bytes(signing_key)
        key_file.chmod(0o600)
        overrides["mavlink__signing__key_file"] = str(key_file)
    overrides.update(cfg_overrides)
    cfg = make_config(tmp_path, **overrides)
    clock = ServiceClock(cfg.mavlink.clock)
    # frames at 15 Hz of service time, so no camera goes stale on a sped-up clock
    source = blank_source(len(cfg.perception.cameras), clock, rate_hz=15.0 * speedup)
    daemon = Daemon(
        cfg,
        detector=FixedDetector(),
        camera_source=source,
        clock=clock,
        log_directory=log_directory,
        log_opener=log_opener,
    )
    task = asyncio.create_task(daemon.run())
    ready = asyncio.create_task(daemon.ready.wait())
    try:
        await asyncio.wait({task, ready}, timeout=TIMEOUT, return_when=asyncio.FIRST_COMPLETED)
        if task.done():
            pytest.fail(f"the daemon ended before it was ready: exit {task.result()}")
        assert ready.done(), "the daemon did not get ready"
        yield daemon
        assert not task.done(), f"the daemon ended on its own: {task.result()}"
    finally:
        ready.cancel()
        if not task.done():
            (stop or (lambda d: d.request_stop("test end")))(daemon)
        code = await asyncio.wait_for(task, TIMEOUT)
    assert code == 0


def _guided_peer(**kwargs: Any) -> FakeAutopilot:
    peer = FakeAutopilot(heartbeat_hz=10.0, **kwargs)
    peer.state.custom_mode = GUIDED
    peer.state.set_channel(7, 2000)  # the inspect switch on
    return peer


# -- a full log disk ------------------------------------------------------------------------------

# 60 s of autopilot time in 15 wall seconds. The rate is measured in service time; at 8x the
# daemon needed 8x real time of CPU, and with the other test process busy on 2 cores it fell to
# 16.7-17.4 Hz of 20 Hz (a loaded test machine, not the full disk).
SPEEDUP = 4.0
FULL_DISK_WINDOW_S = 60.0  # service seconds flown on the full disk
SETPOINT_RATE_TOLERANCE = 0.10  # the measured rate within 10 % of mavlink.setpoint_rate_hz


class TinyDisk:
    """An opener of real files on a disk with ``size_bytes`` of room in all: a write takes what
    still fits, then fails with ENOSPC, as a full filesystem does."""

    def __init__(self, size_bytes: int) -> None:
        self.room = size_bytes
        self.paths: list[Path] = []
        # Each log has its own writer thread and they share this room: the take-and-count must be
        # one step, as a filesystem's block allocation is, or two writers overdraw it.
        self.lock = threading.Lock()

    def open(self, path: Path) -> RawSink:
        sink = open_exclusive(path)
        self.paths.append(path)
        return TinyDisk._File(self, sink)

    class _File:
        def __init__(self, disk: TinyDisk, sink: RawSink) -> None:
            self.disk, self.sink = disk, sink

        def write(self, data: bytes | memoryview, /) -> int | None:
            with self.disk.lock:
                if self.disk.room <= 0:
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
                n = self.sink.write(data[: self.disk.room]) or 0
                self.disk.room -= n
                return n

        def close(self) -> None:
            self.sink.close()


@contextlib.contextmanager
def tiny_tmpfs(tmp_path: Path, size: str = "64k") -> Any:
    """A real tmpfs of ``size`` mounted under tmp_path (root only), unmounted afterwards."""
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("a real full filesystem needs root (mount -t tmpfs); the TinyDisk test runs")
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size},mode=0755", "tmpfs", str(mnt)],
        capture_output=True,
        check=False,
    )
    if r.returncode != 0:
        pytest.skip(f"mounting a tmpfs is not permitted here: {r.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False, capture_output=True)


def _sigterm(daemon: Daemon) -> None:
    """SIGTERM to this process, handled by the daemon's own handler (asyncio, main thread)."""
    handler = signal.getsignal(signal.SIGTERM)
    if handler in (signal.SIG_DFL, signal.SIG_IGN, None):
        daemon.request_stop("SIGTERM")  # not on the main thread: no handler to exercise
    else:
        os.kill(os.getpid(), signal.SIGTERM)


async def _fly_on_a_full_disk(
    tmp_path: Path, log_dir: Path, opener: Opener, disk_full: Callable[[], bool]
) -> tuple[Setpoints, float, float, Daemon]:
    """Fly on the sped-up autopilot clock until the log disk is full, then 60 s more; stop with
    SIGTERM (exit 0 checked). Returns the setpoints, the window and the daemon."""
    peer = _guided_peer(speedup=SPEEDUP, boot_s=100.0)
    sps = Setpoints(peer)
    peer.on_message = sps
    await peer.start()
    try:
        async with daemon_against(
            peer.connection_for_daemon,
            tmp_path,
            speedup=SPEEDUP,
            log_directory=log_dir,
            log_opener=opener,
            stop=_sigterm,
            # a stall of the (shared) test machine must not look like a lost autopilot
            mavlink__heartbeat_timeout_s=10.0,
        ) as d:
            await wait_condition(disk_full)
            t0 = peer.time_boot_s()
            t1 = t0 + FULL_DISK_WINDOW_S
            await wait_condition(
                lambda: peer.time_boot_s() >= t1, timeout=TIMEOUT + FULL_DISK_WINDOW_S / SPEEDUP
            )
    finally:
        await peer.close()
    return sps, t0, t1, d


def _check_full_disk_flight(
    sps: Setpoints, t0: float, t1: float, d: Daemon, peer_texts: list[str], stderr: str
) -> None:
    rate_hz = d.cfg.mavlink.setpoint_rate_hz
    got = sps.between(t0, t1) / (t1 - t0)
    assert abs(got - rate_hz) <= SETPOINT_RATE_TOLERANCE * rate_hz, (got, rate_hz)
    # said once per writer: to the GCS (STATUSTEXT) and on the console
    for what in ("log", "tlog"):
        assert sum(t == f"companiond: {what} write failed" for t in peer_texts) == 1, peer_texts
    degraded = [ln for ln in stderr.splitlines() if "logging degraded" in ln]
    assert len(degraded) == 2, degraded
    assert any("No space left on device" in ln for ln in degraded)
    assert d._stop_reason == "SIGTERM"
    assert d.log is not None and d.tlog is not None
    assert d.log.stats.degraded and d.tlog.stats.degraded  # the disk stayed full throughout
    assert d.log.stats.dropped_error > 0 and d.tlog.stats.dropped_error > 0


def test_full_log_disk_setpoints_keep_their_rate_tiny_disk(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """On a log disk with 64 kB of room (an injected opener), the logs fill up and degrade, and
    for 60 s of service time the setpoints keep flowing at the configured rate; each writer's
    failure is said once (STATUSTEXT and console); SIGTERM still exits 0."""
    disk = TinyDisk(64 * 1024)
    texts: list[str] = []

    async def body() -> None:
        sps, t0, t1, d = await _fly_on_a_full_disk(
            tmp_path, tmp_path / "logs", disk.open, lambda: disk.room <= 0
        )
        texts.extend(r.msg.text for r in sps.peer.messages("STATUSTEXT"))
        _check_full_disk_flight(sps, t0, t1, d, texts, capsys.readouterr().err)

    run(body())
    assert disk.room == 0 and len(disk.paths) == 2
    (log_path,) = (tmp_path / "logs").glob("companiond-*.jsonl")
    recs = _records(log_path)
    assert recs[0]["event"] == "run_start" and len(recs) > 10  # what fitted is whole lines


def test_full_log_disk_setpoints_keep_their_rate_real_tmpfs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The same on a real 64 kB tmpfs (root only; skipped where mount is not permitted)."""
    texts: list[str] = []

    async def body(mnt: Path) -> None:
        sps, t0, t1, d = await _fly_on_a_full_disk(
            tmp_path, mnt, open_exclusive, lambda: shutil.disk_usage(mnt).free == 0
        )
        texts.extend(r.msg.text for r in sps.peer.messages("STATUSTEXT"))
        _check_full_disk_flight(sps, t0, t1, d, texts, capsys.readouterr().err)
        (log_path,) = mnt.glob("companiond-*.jsonl")
        recs = _records(log_path)
        assert recs[0]["event"] == "run_start" and len(recs) > 10

    with tiny_tmpfs(tmp_path) as mnt:
        run(body(mnt))


# -- forged and junk packets with signing on ------------------------------------------------------

KEY = bytes(range(1, 33))
WRONG_KEY = bytes(range(101, 133))
AUTOPILOT_LINK_ID = 1  # FakeAutopilot signs on link 1
MAX_TIMESTAMP = 2**48 - 2  # the largest 48-bit signing timestamp (minus the one pack adds)
SIGNING_EPOCH_S = 1420070400  # MAVLink signing timestamps count from 2015-01-01


def _packet(
    msg: Any,
    sysid: int = 1,
    compid: int = 1,
    key: bytes | None = None,
    link_id: int = 0,
    timestamp: int | None = None,
) -> bytes:
    """``msg`` packed as (sysid, compid) would send it, signed with ``key`` when given."""
    mav = mavlink2.MAVLink(None, sysid, compid)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.link_id = link_id
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = timestamp if timestamp is not None else 1
    return bytes(msg.pack(mav))


def _heartbeat() -> Any:
    return mavlink2.MAVLink_heartbeat_message(
        type=mavlink2.MAV_TYPE_QUADROTOR,
        autopilot=mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode=mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        custom_mode=GUIDED,
        system_status=mavlink2.MAV_STATE_ACTIVE,
        mavlink_version=3,
    )


def _heartbeat_lost_records(log_dir: Path) -> list[dict[str, Any]]:
    (log_path,) = log_dir.glob("companiond-*.jsonl")
    recs = _records(log_path)
    assert recs[-1]["event"] == "run_end"
    return [r for r in recs if r["event"] == "failsafe" and r["kind"] == "heartbeat_lost"]


async def _our_heartbeats(peer: FakeAutopilot, n: int) -> None:
    """Wait for ``n`` more companion HEARTBEATs (1 Hz): the daemon's own clock as a barrier."""
    for _ in range(n):
        await peer.wait_for("HEARTBEAT", lambda m: m.get_srcComponent() == 191, TIMEOUT)


def test_forged_packets_do_not_lock_out_the_signed_autopilot(tmp_path: Path) -> None:
    """One wrong-key packet with the largest timestamp from the autopilot's own (link, sysid,
    compid), then 256 covering every link id: all refused, the signed autopilot keeps its link
    (no heartbeat_lost over 4 timeouts) and setpoints keep reaching it."""
    forged = [
        _packet(_heartbeat(), 1, 1, WRONG_KEY, AUTOPILOT_LINK_ID, MAX_TIMESTAMP),
        *(_packet(_heartbeat(), 1, 1, WRONG_KEY, link, MAX_TIMESTAMP) for link in range(256)),
    ]

    async def body() -> None:
        peer = _guided_peer(signing_key=KEY)
        await peer.start()
        try:
            async with daemon_against(
                peer.connection_for_daemon,
                tmp_path,
                signing_key=KEY,
                mavlink__heartbeat_timeout_s=0.5,
            ) as d:
                ep = d.endpoint
                assert ep is not None
                await peer.wait_for(SETPOINT, timeout=TIMEOUT)
                rejected0, rx0 = ep.stats.rx_rejected, ep.stats.rx_packets
                # from the autopilot's own address, 32 at a time (a socket buffer holds ~270)
                for k in range(0, len(forged), 32):
                    for pkt in forged[k : k + 32]:
                        peer.send_raw(pkt)
                    n = min(len(forged), k + 32)
                    await wait_condition(lambda n=n: ep.stats.rx_rejected >= rejected0 + n)
                n0 = len(peer.messages(SETPOINT))
                await _our_heartbeats(peer, 2)  # >= 1 s: two heartbeat timeouts at least
                assert "heartbeat_lost" not in d.controller.active_failsafes
                assert d.controller.mode == "inspect"
                assert ep.stats.rx_packets > rx0 + 10  # the genuine packets are still accepted
                assert len(peer.messages(SETPOINT)) > n0 + 10
        finally:
            await peer.close()

    run(body())
    assert _heartbeat_lost_records(tmp_path) == []


class Attacker:
    """A host on the network: its own UDP socket aimed at the daemon's port; it counts what the
    daemon sends back to it (a setpoint meant for the autopilot, if it were hijacked)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.target = ("127.0.0.1", port)
        self.sent = 0

    def send(self, data: bytes) -> None:
        with contextlib.suppress(BlockingIOError):
            self.sock.sendto(data, self.target)
            self.sent += 1

    def received(self) -> int:
        n = 0
        while True:
            try:
                self.sock.recv(4096)
            except BlockingIOError:
                return n
            n += 1

    def close(self) -> None:
        self.sock.close()


@pytest.mark.parametrize("pin", [True, False], ids=["pinned", "not-pinned"])
def test_junk_and_foreign_datagrams_never_take_the_setpoints(tmp_path: Path, pin: bool) -> None:
    """Signed daemon on udpin: 1-byte datagrams at ~500 Hz from another socket, unsigned and
    wrong-key packets with the autopilot's ids and correctly signed packets from a foreign sysid
    (before and while the autopilot flies, each from its own socket) never receive a single
    datagram back; every setpoint goes to the signed autopilot, which keeps its link."""

    async def body() -> None:
        async with daemon_against(
            "udpin:127.0.0.1:0",
            tmp_path,
            signing_key=KEY,
            mavlink__pin_peer=pin,
            mavlink__heartbeat_timeout_s=0.5,
        ) as d:
            ep = d.endpoint
            assert ep is not None and ep.local_address is not None
            port = ep.local_address[1]
            junk, unsigned, wrong, foreign = (Attacker(port) for _ in range(4))
            now_ts = int((time.time() - SIGNING_EPOCH_S) * 100_000)  # 10 us since 2015
            seq = iter(range(now_ts, now_ts + 10**9))

            def others() -> None:
                unsigned.send(_packet(_heartbeat(), 1, 1))
                wrong.send(_packet(_heartbeat(), 1, 1, WRONG_KEY, 0, MAX_TIMESTAMP))
                # a GCS that holds the key: authentic, but not the autopilot
                foreign.send(_packet(_heartbeat(), 255, 190, KEY, 2, next(seq)))

            async def flood(stop: asyncio.Event) -> None:
                """1-byte datagrams every 2 ms (~500 Hz), the others' packets every 20 ms (a
                traffic generator's pace, not a synchronisation)."""
                k = 0
                while not stop.is_set():
                    junk.send(b"\xfd")
                    if k % 10 == 0:
                        others()
                    k += 1
                    await asyncio.sleep(0.002)

            sent: list[int] = []
            d.on_setpoint.append(lambda _sp, _t, s: sent.append(s))
            for i in range(1, 11):  # before the autopilot has spoken at all
                junk.send(b"\xfd")
                others()
                # the foreign GCS's authentic packets are the only good ones so far
                await wait_condition(lambda i=i: ep.stats.rx_packets >= i)
            assert ep.stats.rx_rejected > 0 and ep.stats.rx_bad > 0
            peer = _guided_peer(connection=f"udpout:127.0.0.1:{port}", signing_key=KEY)
            await peer.start()
            stop = asyncio.Event()
            flooding = asyncio.create_task(flood(stop))
            try:
                await peer.wait_for(SETPOINT, timeout=TIMEOUT)
                n_sent0, n_recv0 = len(sent), len(peer.messages(SETPOINT))
                await wait_condition(lambda: len(peer.messages(SETPOINT)) >= n_recv0 + 60)
                stop.set()
                await flooding
                await _our_heartbeats(peer, 1)  # whatever was sent before it has arrived
                n_sent = len(sent) - n_sent0
                n_recv = len(peer.messages(SETPOINT)) - n_recv0
                assert n_recv >= n_sent - 1 and n_sent >= 60, (n_sent, n_recv)
                assert "heartbeat_lost" not in d.controller.active_failsafes
                hijacked = {a: a.received() for a in (junk, unsigned, wrong, foreign)}
                assert sum(hijacked.values()) == 0, hijacked
                assert junk.sent > 500
                if pin:  # once the autopilot is pinned the others are dropped unread
                    assert ep.link.rx_foreign > 500
                else:  # read, refused (junk, unsigned, wrong key) or not the autopilot's
                    assert ep.stats.rx_rejected > 50 and ep.stats.rx_not_peer > 20
            finally:
                stop.set()
                await flooding
                await peer.close()
                for a in (junk, unsigned, wrong, foreign):
                    a.close()

    run(body())
    assert _heartbeat_lost_records(tmp_path) == []


# -- a serial autopilot link that comes and goes --------------------------------------------------


class PtyAutopilotPort:
    """The autopilot's end of a serial link: a pty whose slave appears at ``link`` (a udev-style
    symlink, as /dev/serial/by-id/...) while plugged in, its master bridged to a FakeAutopilot on
    UDP loopback. :meth:`unplug` closes both ends and removes the link (a USB cable pulled)."""

    def __init__(self, link: Path, peer_port: int) -> None:
        self.link = link
        self.peer = ("127.0.0.1", peer_port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.master = self.slave = -1
        self.to_daemon_dropped = 0
        asyncio.get_running_loop().add_reader(self.sock.fileno(), self._from_autopilot)

    def plug(self) -> None:
        import tty

        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        tmp = self.link.with_name(self.link.name + ".new")
        tmp.symlink_to(os.ttyname(self.slave))
        tmp.replace(self.link)
        asyncio.get_running_loop().add_reader(self.master, self._from_daemon)

    def unplug(self) -> None:
        if self.master >= 0:
            asyncio.get_running_loop().remove_reader(self.master)
        for fd in (self.master, self.slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master = self.slave = -1
        with contextlib.suppress(FileNotFoundError):
            self.link.unlink()

    def close(self) -> None:
        self.unplug()
        asyncio.get_running_loop().remove_reader(self.sock.fileno())
        self.sock.close()

    def _from_daemon(self) -> None:
        try:
            data = os.read(self.master, 4096)
        except OSError:
            return
        with contextlib.suppress(BlockingIOError):
            self.sock.sendto(data, self.peer)

    def _from_autopilot(self) -> None:
        try:
            data = self.sock.recv(4096)
        except BlockingIOError:
            return
        if self.master < 0:
            self.to_daemon_dropped += 1  # unplugged: the bytes go nowhere
            return
        try:
            os.write(self.master, data)
        except OSError:
            self.to_daemon_dropped += 1


def _events(daemon: Daemon, names: tuple[str, ...]) -> list[str]:
    """The run log's events of these names so far (the log written out first)."""
    assert daemon.log is not None
    assert daemon.log.sync()
    return [r["event"] for r in _records(daemon.log.path) if r["event"] in names]


LINK_EVENTS = ("link_waiting", "link_up", "link_down")


def test_serial_autopilot_missing_at_start_is_waited_for(tmp_path: Path) -> None:
    """A serial autopilot link whose device is missing at start is waited for (link_waiting, the
    daemon runs on), and comes up when the device appears: setpoints flow."""
    link = tmp_path / "ttyAP"

    async def body() -> None:
        peer = _guided_peer()
        await peer.start()
        port = PtyAutopilotPort(link, peer.port)
        try:
            async with daemon_against(f"{link},921600", tmp_path) as d:
                ep = d.endpoint
                assert ep is not None and not ep.link.connected.is_set()
                assert _events(d, LINK_EVENTS) == ["link_waiting"]
                port.plug()  # the autopilot is powered up late
                await peer.wait_for(SETPOINT, timeout=TIMEOUT)
                assert _events(d, LINK_EVENTS) == ["link_waiting", "link_up"]
        finally:
            port.close()
            await peer.close()

    run(body())


def test_serial_autopilot_unplugged_is_reopened(tmp_path: Path) -> None:
    """A serial autopilot link whose device goes away (heartbeat_lost follows) is reopened when
    it comes back behind the same path: link_down, link_up, setpoints again; the daemon keeps
    running throughout and exits 0."""
    link = tmp_path / "ttyAP"

    async def body() -> None:
        peer = _guided_peer()
        await peer.start()
        port = PtyAutopilotPort(link, peer.port)
        port.plug()
        try:
            async with daemon_against(f"{link},921600", tmp_path) as d:
                ep = d.endpoint
                assert ep is not None
                await peer.wait_for(SETPOINT, timeout=TIMEOUT)
                port.unplug()
                await wait_condition(lambda: "heartbeat_lost" in d.controller.active_failsafes)
                port.plug()
                n = len(peer.messages(SETPOINT))
                await wait_condition(lambda: len(peer.messages(SETPOINT)) > n + 5)
                events = _events(d, LINK_EVENTS)
                assert events[:2] == ["link_up", "link_down"], events
                assert events[-1] == "link_up" and events.count("link_up") == 2, events
        finally:
            port.close()
            await peer.close()

    run(body())


# -- companiond run as a process: SIGHUP and the .tlog --------------------------------------------


def _flight_config(tmp_path: Path, connection: str) -> Path:
    """The shipped flight config with a loopback link, synthetic cameras, logs under tmp_path."""
    data = yaml.safe_load((REPO / "config" / "companiond.yaml").read_text())
    data["mavlink"]["connection"] = connection
    data["mavlink"]["clock"] = "wall"
    data["service"]["camera_source"]["kind"] = "synthetic"
    data["service"]["log"]["directory"] = str(tmp_path / "logs")
    data["service"]["systemd_notify"] = False
    # little telemetry: a file buffer alone would not reach the disk for seconds
    data["mavlink"]["streams"] = {k: 5.0 for k in data["mavlink"]["streams"]}
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _tlog_packets(data: bytes) -> tuple[list[bytes], int]:
    """Walk .tlog records (8-byte stamp, one MAVLink packet): the packets and the bytes taken
    by whole records (less than ``len(data)`` only when the last record is cut off)."""
    packets: list[bytes] = []
    pos = 0
    while pos + 8 + 3 <= len(data):
        head = data[pos + 8 :]
        if head[0] == mavlink2.PROTOCOL_MARKER_V2:
            size = 12 + head[1] + (13 if head[2] & mavlink2.MAVLINK_IFLAG_SIGNED else 0)
        elif head[0] == mavlink2.PROTOCOL_MARKER_V1:
            size = 8 + head[1]
        else:
            raise AssertionError(f"not a MAVLink packet at byte {pos + 8}: {head[:4].hex()}")
        if pos + 8 + size > len(data):
            break
        packets.append(head[:size])
        pos += 8 + size
    return packets, pos


TLOG_LAG_SETPOINTS = 10  # 0.5 s at 20 Hz: the 250 ms writer period with 250 ms to spare


def test_sighup_ends_companiond_run_cleanly_and_the_tlog_is_whole(tmp_path: Path) -> None:
    """``companiond run`` as a process: while it flies, every setpoint is in the .tlog on disk
    ten setpoint periods (0.5 s) later (written at least every 250 ms: a SIGKILL loses no more);
    SIGHUP exits 0 with ``run_end`` (reason SIGHUP) and the .tlog reads to its last byte, every
    record a whole packet, the last setpoint the autopilot got included."""

    async def body() -> tuple[int, bytes]:
        peer = _guided_peer()
        await peer.start()
        cfg = _flight_config(tmp_path, peer.connection_for_daemon)
        # the detector's kernels compiled (or loaded) here, so the child loads numba's cache
        warm_kernels(load_flight_config(cfg))
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "companiond", "run", "--config", str(cfg), cwd=REPO
        )
        try:
            await peer.wait_for(SETPOINT, timeout=90.0)
            (tlog,) = (tmp_path / "logs").glob("companiond-*.tlog")
            recent: collections.deque[bytes] = collections.deque(maxlen=TLOG_LAG_SETPOINTS + 1)
            late = checked = 0
            for _ in range(100):  # at each setpoint: the one 8 periods back is on disk
                m = await peer.wait_for(SETPOINT, timeout=TIMEOUT)
                recent.append(bytes(m.get_msgbuf()))
                if len(recent) == recent.maxlen:
                    checked += 1
                    late += recent[0] not in tlog.read_bytes()
            assert checked == 90 and late == 0, (
                f"{late} of {checked} setpoints 0.5 s old not on disk"
            )
            proc.send_signal(signal.SIGHUP)
            code = await asyncio.wait_for(proc.wait(), 30.0)
        finally:
            if proc.returncode is None:
                proc.kill()
                await proc.wait()
            await peer.close()
        return code, bytes(peer.messages(SETPOINT)[-1].msg.get_msgbuf())

    code, last_setpoint = run(body(), timeout=180.0)
    assert code == 0
    (log,) = (tmp_path / "logs").glob("companiond-*.jsonl")
    recs = _records(log)
    assert recs[-1]["event"] == "run_end" and recs[-1]["reason"] == "SIGHUP"
    data = log.with_suffix(".tlog").read_bytes()
    packets, used = _tlog_packets(data)
    assert used == len(data) and len(packets) > 100
    assert last_setpoint in packets
    parser = mavlink2.MAVLink(None, 0, 0)
    parser.robust_parsing = True
    msgs = [m for p in packets for m in parser.parse_buffer(p) or []]
    assert len(msgs) == len(packets) and not any(m.get_type() == "BAD_DATA" for m in msgs)
