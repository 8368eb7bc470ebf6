"""The root config object: one frozen, typed value passed to everything that needs settings."""

from __future__ import annotations

from pydantic import model_validator

from companiond.config.base import Section
from companiond.config.control import ControlConfig, RcConfig
from companiond.config.link import MavlinkConfig
from companiond.config.perception import PerceptionConfig
from companiond.config.service import ServiceConfig


class Config(Section):
    """companiond's whole configuration (config/companiond.yaml documents every key)."""

    control: ControlConfig
    rc: RcConfig = RcConfig()
    perception: PerceptionConfig = PerceptionConfig()
    mavlink: MavlinkConfig
    service: ServiceConfig = ServiceConfig()

    @model_validator(mode="after")
    def _horizon_within_cameras(self) -> Config:
        # the State-1 guard assumes a pole inside the horizon is seen; a horizon beyond every
        # camera's depth range would let State 1 approach faster than it can stop for a pole
        # that appears at the cameras' real range
        guard = self.control.no_detection
        if self.control.law == "barrier" and guard.enabled:
            reach = max(c.max_range_m for c in self.perception.cameras)
            if guard.sensor_horizon_m > reach:
                raise ValueError(
                    f"control.no_detection.sensor_horizon_m: {guard.sensor_horizon_m} m is beyond "
                    f"the cameras' range (largest perception.cameras max_range_m {reach} m)"
                )
        return self
