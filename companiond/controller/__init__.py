"""The daemon's decisions, sans-I/O: :class:`Controller` takes typed events, returns typed outputs.

Pure like :mod:`companiond.core` (no I/O, no asyncio, no clock reads); the service, the lockstep
simulator and the tests drive the same object (docs/architecture.md).
"""

from companiond.controller.controller import Controller, Decision
from companiond.controller.events import (
    Attitude,
    AutopilotHeartbeat,
    AutopilotText,
    CameraFrame,
    Detection,
    Event,
    LocalPosition,
    Notice,
    RcInput,
    Tick,
)
from companiond.controller.outputs import (
    CompanionHeartbeat,
    LogRecord,
    NamedValue,
    ObstacleDistance,
    Output,
    Setpoint,
    StatusText,
    StreamRequest,
)

__all__ = [
    "Attitude",
    "AutopilotHeartbeat",
    "AutopilotText",
    "CameraFrame",
    "CompanionHeartbeat",
    "Controller",
    "Decision",
    "Detection",
    "Event",
    "LocalPosition",
    "LogRecord",
    "NamedValue",
    "Notice",
    "ObstacleDistance",
    "Output",
    "RcInput",
    "Setpoint",
    "StatusText",
    "StreamRequest",
    "Tick",
]
