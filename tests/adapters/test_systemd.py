"""sd_notify over a unix datagram socket, and the no-op without NOTIFY_SOCKET."""

from __future__ import annotations

import os
import socket
from pathlib import Path

from companiond.adapters.systemd import SdNotifier


def test_disabled_without_notify_socket() -> None:
    """Without NOTIFY_SOCKET every call is a no-op returning False."""
    n = SdNotifier({})
    assert not n.enabled and not n.ready() and not n.watchdog() and n.watchdog_interval_s is None


def test_messages_reach_the_socket(tmp_path: Path) -> None:
    """READY=1, WATCHDOG=1, STATUS= and STOPPING=1 arrive as datagrams; watchdog interval = half."""
    path = tmp_path / "notify"
    srv = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    srv.bind(str(path))
    srv.settimeout(2.0)
    try:
        n = SdNotifier({"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "2000000"})
        assert n.watchdog_interval_s == 1.0
        assert n.ready("up") and n.watchdog() and n.status("inspect S2") and n.stopping()
        got = [srv.recv(4096).decode() for _ in range(4)]
        assert got == ["READY=1\nSTATUS=up", "WATCHDOG=1", "STATUS=inspect S2", "STOPPING=1"]
        n.close()
    finally:
        srv.close()


def test_abstract_socket_and_pid_mismatch() -> None:
    """'@name' maps to the abstract namespace; WATCHDOG_PID of another process disables it."""
    n = SdNotifier({"NOTIFY_SOCKET": "@x", "WATCHDOG_USEC": "1000", "WATCHDOG_PID": "1"})
    assert n.address == "\0x"
    assert n.watchdog_interval_s is None or os.getpid() == 1


def test_send_error_is_counted() -> None:
    """A socket path that does not exist: False and an error count, never an exception."""
    n = SdNotifier({"NOTIFY_SOCKET": "/nonexistent/notify"})
    assert not n.ready() and n.errors == 1
    n.close()
