"""sd_notify without extra dependencies: READY=1, WATCHDOG=1, STOPPING=1, STATUS= over a datagram.

systemd passes ``NOTIFY_SOCKET`` (a path, or ``@name`` for the abstract namespace) to a
``Type=notify`` service and ``WATCHDOG_USEC`` (and ``WATCHDOG_PID``) when ``WatchdogSec=`` is set.
Without ``NOTIFY_SOCKET`` every call is a no-op returning False, so the daemon runs the same under
systemd, in a terminal and in tests.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping


class SdNotifier:
    """Send sd_notify messages to ``NOTIFY_SOCKET`` (see the module docstring)."""

    def __init__(self, env: Mapping[str, str] | None = None) -> None:
        env = os.environ if env is None else env
        path = env.get("NOTIFY_SOCKET", "")
        self.address: str | bytes | None = None
        if path:
            self.address = ("\0" + path[1:]) if path.startswith("@") else path
        self.errors = 0
        self.sent = 0
        usec = env.get("WATCHDOG_USEC", "")
        pid = env.get("WATCHDOG_PID", "")
        self.watchdog_usec: int | None = None
        if usec.isdigit() and int(usec) > 0 and (not pid or pid == str(os.getpid())):
            self.watchdog_usec = int(usec)
        self._sock: socket.socket | None = None

    @property
    def enabled(self) -> bool:
        """True when started by systemd with a notify socket."""
        return self.address is not None

    @property
    def watchdog_interval_s(self) -> float | None:
        """How often to send WATCHDOG=1 (half the watchdog timeout), None when not requested."""
        return None if self.watchdog_usec is None else self.watchdog_usec / 2.0e6

    def notify(self, message: str) -> bool:
        """Send one notification (``KEY=VALUE`` lines); False when disabled or on error."""
        if self.address is None:
            return False
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
                self._sock.setblocking(False)
            self._sock.sendto(message.encode("utf-8"), self.address)
        except OSError:
            self.errors += 1
            return False
        self.sent += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        """READY=1 (start-up finished)."""
        return self.notify("READY=1" + (f"\nSTATUS={status}" if status else ""))

    def watchdog(self) -> bool:
        """WATCHDOG=1 (the control loop is alive)."""
        return self.notify("WATCHDOG=1")

    def stopping(self) -> bool:
        """STOPPING=1 (clean shutdown begun)."""
        return self.notify("STOPPING=1")

    def status(self, text: str) -> bool:
        """STATUS=<text> shown by ``systemctl status``."""
        return self.notify(f"STATUS={text}")

    def close(self) -> None:
        """Close the socket."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None
