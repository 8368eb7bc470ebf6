"""A scriptable fake autopilot: a MAVLink peer on loopback for tests, benchmarks and SITL.

:class:`FakeAutopilot` owns a :class:`~companiond.adapters.mavlink.MavlinkEndpoint` (by default
``udpin:127.0.0.1:0``, an ephemeral port: point the daemon at ``udpout:127.0.0.1:<peer.port>``) and
behaves like an ArduPilot port seen by a second client:

- HEARTBEAT at ``heartbeat_hz`` (1 Hz) from ``state`` (custom_mode, base_mode, system_status);
- RC_CHANNELS, ATTITUDE, LOCAL_POSITION_NED only once asked for with MAV_CMD_SET_MESSAGE_INTERVAL
  (answered with COMMAND_ACK), unless ``default_rates_hz`` starts them unasked;
- every received message is recorded (:attr:`received`), and awaitable with :meth:`wait_for`.

Scripting: mutate :attr:`state` (an :class:`AutopilotState`), toggle :attr:`heartbeat_enabled` and
:attr:`streams_enabled`, mute single streams (:attr:`muted`), send one message now with the
``send_*`` methods, or raw bytes with :meth:`send_raw`. A simulator reuses it by updating
``state`` from its vehicle model, reading setpoints through :attr:`on_message` (called for every
received message) and supplying ``time_boot_s`` (its simulated clock; time_boot_ms follows it).

``speedup`` makes it a sped-up SITL autopilot on its own: its clock (time_boot_ms) runs ``speedup``
times wall time from ``boot_s``, and HEARTBEAT and the streams go out at their rates in autopilot
seconds (``heartbeat_hz`` and the SET_MESSAGE_INTERVAL rates are multiplied by ``speedup`` on the
wall clock), so 60 s of autopilot time pass in 60 / ``speedup`` wall seconds.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companiond.adapters.mavlink.endpoint import MavlinkEndpoint
from companiond.adapters.waits import wait_event

MSG_ID = {
    "RC_CHANNELS": mavlink2.MAVLINK_MSG_ID_RC_CHANNELS,
    "ATTITUDE": mavlink2.MAVLINK_MSG_ID_ATTITUDE,
    "LOCAL_POSITION_NED": mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
}
COPTER_GUIDED = mavlink2.COPTER_MODE_GUIDED
COPTER_LOITER = mavlink2.COPTER_MODE_LOITER


def _default_channels() -> list[int]:
    return [1500, 1500, 1500, 1500, 1000, 1000, 1000, 1000] + [0] * 10


@dataclass
class AutopilotState:
    """What the fake autopilot reports; mutate freely between (or during) awaits."""

    custom_mode: int = COPTER_LOITER
    base_mode: int = (
        mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    )
    system_status: int = mavlink2.MAV_STATE_ACTIVE
    chancount: int = 8
    channels_us: list[int] = field(default_factory=_default_channels)  # 18 entries, us
    rssi: int = 255
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    rollspeed_rad_s: float = 0.0
    pitchspeed_rad_s: float = 0.0
    yawspeed_rad_s: float = 0.0
    north_m: float = 0.0
    east_m: float = 0.0
    down_m: float = -5.0
    vn_m_s: float = 0.0
    ve_m_s: float = 0.0
    vd_m_s: float = 0.0

    def set_channel(self, channel: int, pwm_us: int) -> None:
        """Set a 1-based RC channel."""
        self.channels_us[channel - 1] = pwm_us


@dataclass(frozen=True)
class Received:
    """One message the fake autopilot received, with its arrival time (``time.monotonic``)."""

    t_monotonic: float
    msg: Any


class FakeAutopilot:
    """A scriptable autopilot MAVLink peer (see the module docstring)."""

    def __init__(
        self,
        connection: str = "udpin:127.0.0.1:0",
        sysid: int = 1,
        compid: int = 1,
        autopilot_type: int = mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
        vehicle_type: int = mavlink2.MAV_TYPE_QUADROTOR,
        heartbeat_hz: float = 1.0,
        default_rates_hz: dict[str, float] | None = None,
        time_boot_s: Callable[[], float] | None = None,
        signing_key: bytes | None = None,
        record: bool = True,
        speedup: float = 1.0,
        boot_s: float = 0.0,
    ) -> None:
        if not (math.isfinite(speedup) and speedup > 0.0):
            raise ValueError(f"FakeAutopilot: speedup must be a positive number, got {speedup}")
        self.state = AutopilotState()
        self.endpoint = MavlinkEndpoint(connection, sysid, compid, on_message=self._on_message)
        if signing_key is not None:
            self.endpoint.setup_signing(signing_key, link_id=1)
        self.autopilot_type = autopilot_type
        self.vehicle_type = vehicle_type
        self.heartbeat_hz = heartbeat_hz
        self.rates_hz: dict[str, float] = dict(default_rates_hz or {})
        self.heartbeat_enabled = True
        self.streams_enabled = True
        self.muted: set[str] = set()  # stream names not sent (e.g. {"RC_CHANNELS"}: RC lost)
        self.ignore_interval_requests = 0  # drop this many SET_MESSAGE_INTERVAL requests first
        self.record = record
        self.received: list[Received] = []
        self.interval_requests: list[tuple[int, float]] = []  # (msg id, interval us)
        self.on_message: Callable[[Any], None] | None = None
        self.speedup = float(speedup)
        self._t0 = time.monotonic()
        self._time_boot_s = time_boot_s or (
            lambda: boot_s + self.speedup * (time.monotonic() - self._t0)
        )
        self._task: asyncio.Task[None] | None = None
        self._wake = asyncio.Event()
        self._next_due: dict[str, float] = {}

    # -- lifecycle ------------------------------------------------------------------------------
    async def start(self) -> None:
        """Open the endpoint and start the periodic streams."""
        await self.endpoint.start()
        self._task = asyncio.create_task(self._stream_loop(), name="fake-autopilot")

    async def close(self) -> None:
        """Stop streaming and close the endpoint."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None
        await self.endpoint.close()

    async def __aenter__(self) -> FakeAutopilot:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    @property
    def port(self) -> int:
        """The bound local port (after :meth:`start`)."""
        addr = self.endpoint.local_address
        if addr is None:
            raise RuntimeError("FakeAutopilot.port: not started or not a network link")
        return addr[1]

    @property
    def connection_for_daemon(self) -> str:
        """The connection string the daemon should use to reach this peer."""
        return f"udpout:127.0.0.1:{self.port}"

    def time_boot_s(self) -> float:
        """The autopilot's time since boot, s (its simulated clock when sped up)."""
        return float(self._time_boot_s())

    def time_boot_ms(self) -> int:
        """The autopilot's time since boot, ms (from ``time_boot_s``)."""
        return int(self._time_boot_s() * 1000.0) & 0xFFFFFFFF

    # -- receive --------------------------------------------------------------------------------
    def _on_message(self, msg: Any) -> None:
        if self.record:
            self.received.append(Received(time.monotonic(), msg))
        if (
            msg.get_type() == "COMMAND_LONG"
            and msg.command == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
        ):
            if self.ignore_interval_requests > 0:
                self.ignore_interval_requests -= 1
                return
            self._set_interval(int(msg.param1), float(msg.param2))
            self.endpoint.send(
                mavlink2.MAVLink_command_ack_message(
                    command=msg.command,
                    result=mavlink2.MAV_RESULT_ACCEPTED,
                    target_system=msg.get_srcSystem(),
                    target_component=msg.get_srcComponent(),
                )
            )
        if self.on_message is not None:
            self.on_message(msg)

    def _set_interval(self, msg_id: int, interval_us: float) -> None:
        self.interval_requests.append((msg_id, interval_us))
        for name, mid in MSG_ID.items():
            if mid == msg_id:
                if interval_us < 0:
                    self.rates_hz.pop(name, None)
                elif interval_us == 0:
                    self.rates_hz[name] = 4.0  # "default rate"
                else:
                    self.rates_hz[name] = 1.0e6 / interval_us
                self._next_due.pop(name, None)
                self._wake.set()

    def messages(self, msg_type: str) -> list[Received]:
        """Everything received of one type, in order."""
        return [r for r in self.received if r.msg.get_type() == msg_type]

    async def wait_for(
        self, msg_type: str, predicate: Callable[[Any], bool] | None = None, timeout: float = 5.0
    ) -> Any:
        """The next message of ``msg_type`` (received after this call) matching ``predicate``."""

        def match(m: Any) -> bool:
            return m.get_type() == msg_type and (predicate is None or bool(predicate(m)))

        return await self.endpoint.wait_for(match, timeout)

    async def wait_until(
        self, condition: Callable[[], bool], timeout: float = 5.0, poll_s: float = 0.005
    ) -> None:
        """Wait until ``condition()`` holds (checked after every received message and on a poll)."""

        async def _wait() -> None:
            while not condition():
                with contextlib.suppress(asyncio.TimeoutError):
                    await self.endpoint.wait_for(lambda _m: True, poll_s)

        await asyncio.wait_for(_wait(), timeout)

    # -- send -----------------------------------------------------------------------------------
    def send_heartbeat(self) -> None:
        """One HEARTBEAT from ``state``."""
        s = self.state
        self.endpoint.send(
            mavlink2.MAVLink_heartbeat_message(
                type=self.vehicle_type,
                autopilot=self.autopilot_type,
                base_mode=s.base_mode,
                custom_mode=s.custom_mode,
                system_status=s.system_status,
                mavlink_version=3,
            )
        )

    def send_rc_channels(self) -> None:
        """One RC_CHANNELS from ``state``."""
        self.endpoint.send(self._rc_channels())

    def send_attitude(self) -> None:
        """One ATTITUDE from ``state``."""
        s = self.state
        self.endpoint.send(
            mavlink2.MAVLink_attitude_message(
                time_boot_ms=self.time_boot_ms(),
                roll=s.roll_rad,
                pitch=s.pitch_rad,
                yaw=s.yaw_rad,
                rollspeed=s.rollspeed_rad_s,
                pitchspeed=s.pitchspeed_rad_s,
                yawspeed=s.yawspeed_rad_s,
            )
        )

    def send_local_position(self) -> None:
        """One LOCAL_POSITION_NED from ``state``."""
        s = self.state
        self.endpoint.send(
            mavlink2.MAVLink_local_position_ned_message(
                time_boot_ms=self.time_boot_ms(),
                x=s.north_m,
                y=s.east_m,
                z=s.down_m,
                vx=s.vn_m_s,
                vy=s.ve_m_s,
                vz=s.vd_m_s,
            )
        )

    def send_statustext(self, text: str, severity: int = mavlink2.MAV_SEVERITY_CRITICAL) -> None:
        """One STATUSTEXT (e.g. ArduPilot's "Radio Failsafe")."""
        self.endpoint.send(
            mavlink2.MAVLink_statustext_message(severity=severity, text=text.encode()[:50])
        )

    def send_raw(self, data: bytes) -> None:
        """Bytes as they are: garbage, truncated or corrupted packets."""
        self.endpoint.send_raw(data)

    def encode_rc_channels(self) -> bytes:
        """RC_CHANNELS from ``state`` packed (not sent), e.g. to corrupt it before send_raw."""
        return bytes(self._rc_channels().pack(self.endpoint.mav))

    def _rc_channels(self) -> Any:
        s = self.state
        ch = (list(s.channels_us) + [0] * 18)[:18]
        fields = {f"chan{i + 1}_raw": v for i, v in enumerate(ch)}
        return mavlink2.MAVLink_rc_channels_message(
            time_boot_ms=self.time_boot_ms(), chancount=s.chancount, rssi=s.rssi, **fields
        )

    def _send_stream(self, name: str) -> None:
        if name == "HEARTBEAT":
            self.send_heartbeat()
        elif name == "RC_CHANNELS":
            self.send_rc_channels()
        elif name == "ATTITUDE":
            self.send_attitude()
        elif name == "LOCAL_POSITION_NED":
            self.send_local_position()

    async def _stream_loop(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            now = loop.time()
            rates = {name: hz * self.speedup for name, hz in self.rates_hz.items()}
            rates["HEARTBEAT"] = self.heartbeat_hz * self.speedup
            earliest = now + 1.0
            for name, hz in rates.items():
                if hz <= 0.0:
                    continue
                due = self._next_due.setdefault(name, now)
                if due <= now:
                    enabled = (
                        self.heartbeat_enabled if name == "HEARTBEAT" else self.streams_enabled
                    )
                    if enabled and name not in self.muted:
                        self._send_stream(name)
                    due += 1.0 / hz
                    if due <= now:
                        due = now + 1.0 / hz
                    self._next_due[name] = due
                earliest = min(earliest, due)
            self._wake.clear()
            await wait_event(self._wake, max(0.0, earliest - loop.time()))
