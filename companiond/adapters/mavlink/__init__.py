"""The MAVLink link: connection strings, asyncio transports, the codec endpoint, .tlog writer."""

from companiond.adapters.mavlink.connection import ConnectionSpec, parse_connection
from companiond.adapters.mavlink.endpoint import LinkStats, MavlinkEndpoint, load_signing_key
from companiond.adapters.mavlink.tlog import TlogWriter
from companiond.adapters.mavlink.transport import ByteLink, make_link

__all__ = [
    "ByteLink",
    "ConnectionSpec",
    "LinkStats",
    "MavlinkEndpoint",
    "TlogWriter",
    "load_signing_key",
    "make_link",
    "parse_connection",
]
