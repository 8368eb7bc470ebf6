"""Connection-string parsing (pymavlink/MAVProxy forms)."""

from __future__ import annotations

import pytest

from companiond.adapters.mavlink.connection import ConnectionSpec, parse_connection


@pytest.mark.parametrize(
    ("text", "spec"),
    [
        ("udpin:0.0.0.0:14550", ConnectionSpec("udpin", "0.0.0.0", 14550)),
        ("udp:127.0.0.1:14550", ConnectionSpec("udpin", "127.0.0.1", 14550)),
        ("udpout:192.168.1.2:14555", ConnectionSpec("udpout", "192.168.1.2", 14555)),
        ("tcp:localhost:5760", ConnectionSpec("tcp", "localhost", 5760)),
        ("tcpin:0.0.0.0:5762", ConnectionSpec("tcpin", "0.0.0.0", 5762)),
        ("udpin:[::1]:14550", ConnectionSpec("udpin", "::1", 14550)),
        ("udpin:127.0.0.1:0", ConnectionSpec("udpin", "127.0.0.1", 0)),
        ("/dev/ttyACM0", ConnectionSpec("serial", device="/dev/ttyACM0", baud=115200)),
        ("/dev/ttyAMA0,921600", ConnectionSpec("serial", device="/dev/ttyAMA0", baud=921600)),
        ("serial:/dev/ttyUSB0:57600", ConnectionSpec("serial", device="/dev/ttyUSB0", baud=57600)),
        ("  tcp:10.0.0.1:5760  ", ConnectionSpec("tcp", "10.0.0.1", 5760)),
    ],
)
def test_parse_valid(text: str, spec: ConnectionSpec) -> None:
    """Each accepted form parses to the expected kind, address and baud."""
    assert parse_connection(text) == spec


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("", "empty"),
        ("udpin:14550", "HOST:PORT"),
        ("udpin:host:port", "HOST:PORT"),
        ("udpin:0.0.0.0:70000", "outside"),
        ("udpout:127.0.0.1:0", "cannot be 0"),
        ("tcp:127.0.0.1:0", "cannot be 0"),
        ("/dev/ttyACM0,fast", "baud"),
        ("/dev/ttyACM0,10", "baud"),
        ("serial::57600", "empty"),
        ("ws://x", "unknown form"),
        ("bogus", "unknown form"),
    ],
)
def test_parse_invalid_names_the_problem(text: str, needle: str) -> None:
    """Malformed strings raise ValueError with a message that says what is wrong."""
    with pytest.raises(ValueError, match=needle):
        parse_connection(text)


def test_str_round_trip() -> None:
    """str(spec) is a connection string that parses back to the same spec."""
    for text in ("udpin:0.0.0.0:14550", "tcp:[::1]:5760", "/dev/ttyACM0,921600"):
        spec = parse_connection(text)
        assert parse_connection(str(spec)) == spec
