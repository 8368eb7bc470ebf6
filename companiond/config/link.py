"""``mavlink:`` section: the link to the autopilot and companion conventions."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field

from companiond.config.base import Section


class StreamRates(Section):
    """Message rates requested with MAV_CMD_SET_MESSAGE_INTERVAL (Hz; 0 = do not request)."""

    rc_channels_hz: float = Field(50.0, ge=0.0, le=400.0)
    attitude_hz: float = Field(50.0, ge=0.0, le=400.0)
    local_position_ned_hz: float = Field(50.0, ge=0.0, le=400.0)


class SigningConfig(Section):
    """MAVLink 2 signing. With a key file, outgoing messages are signed, unsigned input rejected."""

    key_file: Path | None = Field(None, strict=False)
    link_id: int = Field(0, ge=0, le=255)


class MavlinkConfig(Section):
    """The autopilot link (connection strings as pymavlink/MAVProxy: udpin:, udpout:, tcp:, dev)."""

    connection: str = Field(
        min_length=3, description="e.g. udpin:0.0.0.0:14550, tcp:HOST:PORT, /dev/ttyACM0,921600"
    )
    autopilot: Literal["ardupilot", "px4"] = "ardupilot"
    target_system: int = Field(1, ge=1, le=255, description="the vehicle's sysid")
    target_component: int = Field(1, ge=1, le=255, description="the autopilot's compid")
    own_component: int = Field(191, ge=1, le=255, description="MAV_COMP_ID_ONBOARD_COMPUTER")
    offboard_modes: tuple[int, ...] = Field(
        (4,),
        min_length=1,
        strict=False,
        description="custom_mode values that allow Inspect (Copter GUIDED = 4)",
    )
    setpoint_rate_hz: float = Field(
        20.0,
        ge=2.0,
        le=100.0,
        description="setpoint stream in Inspect; extra ones only on a change that matters",
    )
    heartbeat_timeout_s: float = Field(2.0, gt=0.0, le=30.0)
    clock: Literal["autopilot", "wall"] = Field(
        "autopilot", description="pace timeouts on time_boot_ms (works with sped-up SITL) or wall"
    )
    streams: StreamRates = StreamRates()
    signing: SigningConfig = SigningConfig()
    obstacle_distance: bool = Field(True, description="send OBSTACLE_DISTANCE for AC_Avoid")
    named_value_rate_hz: float = Field(5.0, ge=0.0, le=50.0)
