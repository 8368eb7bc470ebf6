"""Connection strings as pymavlink and MAVProxy users write them, parsed into a plain value.

Accepted forms (``HOST`` may be a name, an IPv4 address or ``[v6]``; port 0 = ephemeral, for tests):

- ``udpin:HOST:PORT`` listen for datagrams, reply to the newest sender (pymavlink ``udpin``);
- ``udp:HOST:PORT`` same as ``udpin`` (pymavlink's default for ``udp:``);
- ``udpout:HOST:PORT`` send datagrams to HOST:PORT from an ephemeral local port;
- ``tcp:HOST:PORT`` connect as a TCP client, reconnecting when the link drops;
- ``tcpin:HOST:PORT`` listen for one TCP client at a time (the newest wins);
- ``/dev/ttyACM0`` or ``/dev/ttyACM0,921600`` (also ``serial:/dev/ttyACM0:921600``) a serial device,
  raw 8N1 at the given baud (default 115200).

Pure (no I/O, no name resolution): the config loader validates ``mavlink.connection`` with it.
"""

from __future__ import annotations

import ipaddress
import re
from dataclasses import dataclass
from typing import Literal

LinkKind = Literal["udpin", "udpout", "tcp", "tcpin", "serial"]

DEFAULT_BAUD = 115200

_HOST_PORT = re.compile(r"^(?:\[(?P<v6>[0-9A-Fa-f:.]+)\]|(?P<host>[^:\[\]]+)):(?P<port>\d{1,5})$")


@dataclass(frozen=True, slots=True)
class ConnectionSpec:
    """A parsed connection string: ``host``/``port`` (network) or ``device``/``baud`` (serial)."""

    kind: LinkKind
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_BAUD

    @property
    def listens(self) -> bool:
        """True for the forms that accept packets from whoever sends them (udpin, tcpin)."""
        return self.kind in ("udpin", "tcpin")

    @property
    def network(self) -> bool:
        """True for UDP/TCP links (False for a serial device)."""
        return self.kind != "serial"

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"{self.device},{self.baud}"
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.kind}:{host}:{self.port}"


def is_loopback_host(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (127.0.0.0/8, ::1); names are not resolved."""
    if host.lower() in ("localhost", "localhost.localdomain", "ip6-localhost"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _host_port(text: str, original: str) -> tuple[str, int]:
    m = _HOST_PORT.match(text)
    if m is None:
        raise ValueError(
            f"connection {original!r}: expected HOST:PORT after the prefix, got {text!r}"
        )
    port = int(m.group("port"))
    if port > 65535:
        raise ValueError(f"connection {original!r}: port {port} is outside 0-65535")
    return (m.group("v6") or m.group("host")), port


def _baud(text: str, original: str) -> int:
    if not text.isdigit() or not 50 <= int(text) <= 20_000_000:
        raise ValueError(
            f"connection {original!r}: baud must be an integer 50-20000000, got {text!r}"
        )
    return int(text)


def parse_connection(text: str) -> ConnectionSpec:
    """Parse a pymavlink/MAVProxy-style connection string; ``ValueError`` names the problem."""
    s = text.strip()
    if not s:
        raise ValueError("connection string is empty")
    for prefix, kind in (
        ("udpin:", "udpin"),
        ("udp:", "udpin"),
        ("udpout:", "udpout"),
        ("tcpin:", "tcpin"),
        ("tcp:", "tcp"),
    ):
        if s.startswith(prefix):
            host, port = _host_port(s[len(prefix) :], text)
            if kind in ("udpout", "tcp") and port == 0:
                raise ValueError(f"connection {text!r}: a remote port cannot be 0")
            return ConnectionSpec(kind=kind, host=host, port=port)  # type: ignore[arg-type]
    if s.startswith("serial:"):
        rest = s[len("serial:") :]
        device, sep, baud = rest.rpartition(":")
        if not sep:
            device, baud = rest, str(DEFAULT_BAUD)
        if not device:
            raise ValueError(f"connection {text!r}: serial device path is empty")
        return ConnectionSpec(kind="serial", device=device, baud=_baud(baud, text))
    if s.startswith("/") or s.upper().startswith("COM"):
        device, sep, baud = s.partition(",")
        return ConnectionSpec(
            kind="serial", device=device, baud=_baud(baud, text) if sep else DEFAULT_BAUD
        )
    raise ValueError(
        f"connection {text!r}: unknown form; use udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
        "tcpin:HOST:PORT or a serial device like /dev/ttyACM0,921600"
    )
