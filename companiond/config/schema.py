"""The root config object: one frozen, typed value passed to everything that needs settings."""

from __future__ import annotations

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
