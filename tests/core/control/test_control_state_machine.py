"""The inspect-mode state machine: transitions and State-4 hysteresis."""

from __future__ import annotations

from companiond.config.control import ControlConfig
from companiond.core.control import next_state
from companiond.core.types import InspectState as S

C = ControlConfig(protection_radius_m=2.0, state_hysteresis_m=0.1)


def test_manual_goes_to_s1_only() -> None:
    """From Manual, enabling Inspect always lands in State 1, whatever the geometry."""
    for rng, threat in [(None, False), (5.0, False), (5.0, True), (1.0, True)]:
        assert next_state(C, S.MANUAL, True, rng, threat) is S.S1_NO_DETECTION
    assert next_state(C, S.MANUAL, False, 1.0, True) is S.MANUAL


def test_any_state_to_manual() -> None:
    """Disabling Inspect returns to Manual from every state."""
    for s in S:
        assert next_state(C, s, False, 1.0, True) is S.MANUAL


def test_states_by_detection_and_geometry() -> None:
    """S1 no pole, S2 pole no threat, S3 threat outside, S4 inside."""
    for s in (S.S1_NO_DETECTION, S.S2_DETECTED, S.S3_THREAT, S.S4_INSIDE):
        assert next_state(C, s, True, None, False) is S.S1_NO_DETECTION
        assert next_state(C, s, True, 3.0, False) is S.S2_DETECTED
        assert next_state(C, s, True, 3.0, True) is S.S3_THREAT
        assert next_state(C, s, True, 2.0, False) is S.S4_INSIDE


def test_s4_entry_immediate_exit_with_hysteresis() -> None:
    """S4 is entered at r_q <= r_z without delay and left only beyond r_z + hysteresis."""
    assert next_state(C, S.S3_THREAT, True, 2.0, True) is S.S4_INSIDE
    assert next_state(C, S.S3_THREAT, True, 2.05, True) is S.S3_THREAT
    assert next_state(C, S.S4_INSIDE, True, 2.05, True) is S.S4_INSIDE
    assert next_state(C, S.S4_INSIDE, True, 2.1, False) is S.S4_INSIDE
    assert next_state(C, S.S4_INSIDE, True, 2.11, True) is S.S3_THREAT
