"""Connection strings as pymavlink and MAVProxy users write them (parsed in the config layer).

The parser lives in :mod:`companiond.config.connection` so that the config loader can refuse a bad
or unsafe ``mavlink.connection`` at load time; the link layer uses the same function.
"""

from companiond.config.connection import (
    DEFAULT_BAUD,
    ConnectionSpec,
    LinkKind,
    is_loopback_host,
    parse_connection,
)

__all__ = ["DEFAULT_BAUD", "ConnectionSpec", "LinkKind", "is_loopback_host", "parse_connection"]
