"""``mavlink:`` section: the link to the autopilot and companion conventions."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator

from companiond.config.base import Section
from companiond.config.connection import is_loopback_host, parse_connection

# custom_mode values in which the autopilot follows SET_POSITION_TARGET_LOCAL_NED velocities.
# ArduCopter: GUIDED (4) only. GUIDED_NOGPS (20) passes the "in guided mode" test but flies
# SET_ATTITUDE_TARGET only; AUTO (3) follows it only inside a NAV_GUIDED_ENABLE mission item;
# STABILIZE, ALT_HOLD, LOITER, ... ignore it. PX4: OFFBOARD, main mode 6 in bits 16-23 of
# custom_mode (6 << 16 = 393216; sub mode 0).
ARDUCOPTER_GUIDED = 4
PX4_OFFBOARD = 6 << 16
VELOCITY_MODES: dict[str, frozenset[int]] = {
    "ardupilot": frozenset({ARDUCOPTER_GUIDED}),
    "px4": frozenset({PX4_OFFBOARD}),
}
_MODE_NAMES = {ARDUCOPTER_GUIDED: "GUIDED", PX4_OFFBOARD: "OFFBOARD"}


class StreamRates(Section):
    """Message rates requested with MAV_CMD_SET_MESSAGE_INTERVAL (Hz; 0 = do not request)."""

    rc_channels_hz: float = Field(50.0, ge=0.0, le=400.0)
    attitude_hz: float = Field(50.0, ge=0.0, le=400.0)
    local_position_ned_hz: float = Field(50.0, ge=0.0, le=400.0)


class SigningConfig(Section):
    """MAVLink 2 signing. With a key file, outgoing messages are signed, unsigned input rejected.

    The key file must hold exactly 32 bytes (or 64 hex characters), not all zero, and be readable
    by its owner only (mode 0600 or 0400, as ssh demands of private keys); ``check-config`` and
    ``run`` refuse it otherwise.
    """

    key_file: Path | None = Field(None, strict=False)
    link_id: int = Field(0, ge=0, le=255)
    max_streams: int = Field(
        256,
        ge=1,
        le=65536,
        description="signed (link, sysid, compid) streams whose timestamps are remembered (LRU)",
    )


class MavlinkConfig(Section):
    """The autopilot link (connection strings as pymavlink/MAVProxy: udpin:, udpout:, tcp:, dev)."""

    connection: str = Field(
        min_length=3, description="e.g. /dev/ttyS1,921600, udpin:127.0.0.1:14550, tcp:HOST:PORT"
    )
    autopilot: Literal["ardupilot", "px4"] = "ardupilot"
    target_system: int = Field(1, ge=1, le=255, description="the vehicle's sysid")
    target_component: int = Field(1, ge=1, le=255, description="the autopilot's compid")
    own_component: int = Field(191, ge=1, le=255, description="MAV_COMP_ID_ONBOARD_COMPUTER")
    offboard_modes: tuple[int, ...] = Field(
        (ARDUCOPTER_GUIDED,),
        min_length=1,
        strict=False,
        description="custom_mode values that allow Inspect (Copter GUIDED = 4, PX4 OFFBOARD)",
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
    pin_peer: bool = Field(
        True,
        description="udpin: answer only the address the autopilot first spoke from (until restart)",
    )
    trusted_network: bool = Field(
        False,
        description="allow a listening network address (udpin/tcpin off loopback) without signing",
    )

    @field_validator("connection")
    @classmethod
    def _parses(cls, v: str) -> str:
        parse_connection(v)  # a ValueError names the problem
        return v

    @model_validator(mode="after")
    def _safe_link(self) -> MavlinkConfig:
        spec = parse_connection(self.connection)
        if (
            spec.listens
            and not is_loopback_host(spec.host)
            and self.signing.key_file is None
            and not self.trusted_network
        ):
            raise ValueError(
                f"connection: {self.connection!r} listens on the network without signing: any "
                "host there could steer the vehicle. Use the autopilot's serial port or a "
                "loopback address, set signing.key_file, or set mavlink.trusted_network: true "
                "if this network is closed"
            )
        return self

    @model_validator(mode="after")
    def _velocity_modes(self) -> MavlinkConfig:
        allowed = VELOCITY_MODES[self.autopilot]
        bad = [m for m in self.offboard_modes if m not in allowed]
        if bad:
            names = ", ".join(f"{m} ({_MODE_NAMES[m]})" for m in sorted(allowed))
            raise ValueError(
                f"offboard_modes: {bad} not a mode in which "
                f"{self.autopilot} follows velocity setpoints (Inspect would be on while they "
                f"are ignored); allowed: {names}"
            )
        return self

    @model_validator(mode="after")
    def _distinct_component(self) -> MavlinkConfig:
        if self.own_component == self.target_component:
            raise ValueError(
                f"own_component: {self.own_component} equals target_component: the companion "
                "would speak as the autopilot itself"
            )
        return self
