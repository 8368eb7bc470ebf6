"""The inspect-mode state machine (paper Section V, Fig. "Flight mode transition architecture")."""

from __future__ import annotations

from companiond.config.control import ControlConfig
from companiond.core.types import InspectState


def next_state(
    cfg: ControlConfig,
    current: InspectState,
    inspect_enabled: bool,
    range_m: float | None,
    threat: bool,
) -> InspectState:
    """The state after ``current`` given the pole range (None = no pole) and the cone verdict.

    Manual -> State 1 only; Inspect -> Manual from any state when ``inspect_enabled`` drops;
    States 1-4 by detection and geometry. State 4 is entered as soon as r_q <= r_z (never
    delayed) and left only once r_q > r_z + ``state_hysteresis_m``, so S3/S4 do not chatter;
    holding State 4 longer is the conservative side for both laws. ``threat`` is the cone
    verdict of the request against the pole outside the zone.
    """
    if not inspect_enabled:
        return InspectState.MANUAL
    if current is InspectState.MANUAL:
        return InspectState.S1_NO_DETECTION
    if range_m is None:
        return InspectState.S1_NO_DETECTION
    r_z = cfg.protection_radius_m
    if range_m <= r_z:
        return InspectState.S4_INSIDE
    if current is InspectState.S4_INSIDE and range_m <= r_z + cfg.state_hysteresis_m:
        return InspectState.S4_INSIDE
    return InspectState.S3_THREAT if threat else InspectState.S2_DETECTED
