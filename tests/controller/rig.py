"""A test bench for the Controller: feeds it like a healthy autopilot link, in 20 ms batches."""

from __future__ import annotations

from dataclasses import dataclass

from companiond.config import Config
from companiond.controller import (
    Attitude,
    AutopilotHeartbeat,
    AutopilotText,
    CameraFrame,
    Controller,
    Decision,
    Detection,
    LocalPosition,
    LogRecord,
    ObstacleDistance,
    Output,
    RcInput,
    Setpoint,
    StatusText,
    Tick,
)
from companiond.core.types import PoleObservation
from tests.service.conftest import make_config

GUIDED, LOITER = 4, 5
CENTRE = [1500, 1500, 1500, 1500, 1000, 1000, 2000, 1000]  # ch7 (inspect switch) on
DT = 0.02  # 50 Hz control


@dataclass(frozen=True)
class Batch:
    """Everything one 20 ms batch of inputs and its tick produced, and the tick's decision."""

    outputs: tuple[Output, ...]
    decision: Decision

    @property
    def setpoint(self) -> Setpoint | None:
        """The newest setpoint sent in this batch."""
        sps = [o for o in self.outputs if isinstance(o, Setpoint)]
        return sps[-1] if sps else None

    @property
    def record(self) -> dict[str, object]:
        """The tick record of the batch's last step."""
        ticks = [o for o in self.outputs if isinstance(o, LogRecord) and o.event == "tick"]
        return ticks[-1].as_dict()

    @property
    def mode(self) -> str:
        return self.decision.mode


def setpoints(batches: list[Batch]) -> list[tuple[float, float, float, float]]:
    """Every setpoint sent, in order, as (vn, ve, vd, yaw_rate)."""
    return [o.values for b in batches for o in b.outputs if isinstance(o, Setpoint)]


def all_setpoints(batches: list[Batch]) -> list[Setpoint]:
    return [o for b in batches for o in b.outputs if isinstance(o, Setpoint)]


def records(batches: list[Batch], name: str) -> list[dict[str, object]]:
    """Every log record called ``name``, as the log line's object."""
    return [
        o.as_dict()
        for b in batches
        for o in b.outputs
        if isinstance(o, LogRecord) and o.event == name
    ]


def texts(batches: list[Batch]) -> list[str]:
    return [o.text for b in batches for o in b.outputs if isinstance(o, StatusText)]


def obstacle(batches: list[Batch]) -> ObstacleDistance:
    """The newest OBSTACLE_DISTANCE."""
    return [o for b in batches for o in b.outputs if isinstance(o, ObstacleDistance)][-1]


class Rig:
    """Feeds a Controller like a healthy autopilot link; each ``run`` advances time in ticks."""

    def __init__(self, cfg: Config | None = None) -> None:
        self.cfg = cfg or make_config()
        self.c = Controller(self.cfg)
        self.t = 0.0
        self.mode = GUIDED
        self.critical = False
        self.channels = list(CENTRE)
        self.chancount = 8
        self.rc = True
        self.hb = True
        self.att = True
        self.cams = True
        self.yaw = 0.0
        self.obs: PoleObservation | None = None  # re-sent at every camera frame when set
        self.batches: list[Batch] = []
        self._extra: list[Output] = []

    def send(self, event: object) -> tuple[Output, ...]:
        """One event now; its outputs count towards the next batch."""
        outs = self.c.handle(event)  # type: ignore[arg-type]
        self._extra.extend(outs)
        return outs

    def run(self, seconds: float) -> list[Batch]:
        """Advance by ``seconds`` with inputs at 50 Hz and a tick after each input batch."""
        batches = []
        for _ in range(round(seconds / DT)):
            self.t = round(self.t + DT, 9)
            t = self.t
            outs: list[Output] = list(self._extra)
            self._extra = []
            h = self.c.handle
            if self.hb:
                outs += h(AutopilotHeartbeat(t, self.mode, armed=True, critical=self.critical))
            if self.rc:
                outs += h(RcInput(t, self.chancount, tuple(self.channels), 255))
            if self.att:
                outs += h(Attitude(t, 0.0, 0.0, self.yaw, 0.0))
                outs += h(LocalPosition(t, 0.0, 0.0, -5.0, 0.0, 0.0, 0.0))
            if self.cams:
                outs += h(CameraFrame(t, 0, t))
                outs += h(CameraFrame(t, 1, t))
                if self.obs is not None:
                    o = self.obs
                    obs = PoleObservation(t, True, o.range_m, o.bearing_rad, None, 500, 0.9)
                    outs += h(Detection(t, obs, t - 0.005))
            outs += h(Tick(t))
            assert self.c.last_decision is not None
            batches.append(Batch(tuple(outs), self.c.last_decision))
        self.batches.extend(batches)
        return batches

    def text(self, text: str) -> None:
        """The autopilot says ``text`` (STATUSTEXT) now."""
        self.send(AutopilotText(self.t, 2, text))
