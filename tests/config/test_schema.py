"""Cross-field checks: configs that would switch protection off are refused, naming the key."""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from companiond.config import ConfigError, config_from_dict

ROOT = Path(__file__).resolve().parents[2]
FLIGHT = yaml.safe_load((ROOT / "config" / "companiond.yaml").read_text())

Mutation = Callable[[dict[str, Any]], None]


def _set(path: str, value: Any) -> Mutation:
    def mutate(d: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node: Any = d
        for p in parents:
            node = node[int(p)] if isinstance(node, list) else node[p]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value

    return mutate


def _all(*mutations: Mutation) -> Mutation:
    def mutate(d: dict[str, Any]) -> None:
        for m in mutations:
            m(d)

    return mutate


def _errors(mutate: Mutation) -> list[str]:
    data = copy.deepcopy(FLIGHT)
    mutate(data)
    with pytest.raises(ConfigError) as info:
        config_from_dict(data, source="x.yaml")
    return info.value.errors


# (id, mutation, the key the error must start with, a phrase it must contain)
REFUSED: list[tuple[str, Mutation, str, str]] = [
    # no NaN or inf anywhere
    (
        "nan-camera-position",
        _set("perception.cameras.0.position_body_m", [math.nan, 0.0, 0.0]),
        "perception.cameras.0.position_body_m.0",
        "finite",
    ),
    ("inf-fx", _set("perception.cameras.0.fx", math.inf), "perception.cameras.0.fx", "finite"),
    ("inf-cx", _set("perception.cameras.1.cx", math.inf), "perception.cameras.1.cx", "finite"),
    (
        "nan-protection-radius",
        _set("control.protection_radius_m", math.nan),
        "control.protection_radius_m",
        "finite",
    ),
    ("nan-yaw-gain", _set("control.yaw.kp", math.nan), "control.yaw.kp", "finite"),
    (
        "-inf-mount",
        _set("perception.cameras.0.mount_pitch_deg", -math.inf),
        "perception.cameras.0.mount_pitch_deg",
        "finite",
    ),
    (
        "nan-detector",
        _set("perception.detector.voxel_m", math.nan),
        "perception.detector.voxel_m",
        "finite",
    ),
    ("nan-rate", _set("mavlink.setpoint_rate_hz", math.nan), "mavlink.setpoint_rate_hz", "finite"),
    ("nan-deadband", _set("rc.stick_deadband", math.nan), "rc.stick_deadband", "finite"),
    (
        "inf-horizon",
        _set("control.no_detection.sensor_horizon_m", math.inf),
        "control.no_detection.sensor_horizon_m",
        "finite",
    ),
    # every min/max pair ordered
    (
        "min-range-above-max",
        _set("perception.cameras.0.min_range_m", 5.0),
        "perception.cameras.0.min_range_m",
        "not below max_range_m",
    ),
    (
        "min-range-equals-max",
        _set("perception.cameras.1.min_range_m", 4.0),
        "perception.cameras.1.min_range_m",
        "not below max_range_m",
    ),
    (
        "min-radius-above-max",
        _set("perception.detector.min_radius_m", 0.6),
        "perception.detector.min_radius_m",
        "not below max_radius_m",
    ),
    (
        "pushout-min-above-max",
        _all(_set("control.pushout_min_m_s", 0.5), _set("control.pushout_max_m_s", 0.2)),
        "control.pushout_min_m_s",
        "exceeds pushout_max_m_s",
    ),
    ("pwm-min-above-trim", _set("rc.roll.pwm_min", 1600), "rc.roll", "pwm_min < pwm_trim"),
    ("pwm-trim-above-max", _set("rc.yaw.pwm_trim", 2100), "rc.yaw", "pwm_min < pwm_trim"),
    (
        "cx-outside-image",
        _set("perception.cameras.0.cx", 700.0),
        "perception.cameras.0.cx",
        "outside the image",
    ),
    (
        "cy-outside-image",
        _set("perception.cameras.0.cy", 480.0),
        "perception.cameras.0.cy",
        "outside the image",
    ),
    # sticks and the inspect switch
    (
        "roll-and-pitch-one-channel",
        _set("rc.pitch.channel", 1),
        "rc.pitch.channel",
        "already roll's channel",
    ),
    ("yaw-on-throttle", _set("rc.yaw.channel", 3), "rc.yaw.channel", "already throttle's"),
    (
        "switch-on-throttle",
        _set("rc.inspect_switch.channel", 3),
        "rc.inspect_switch.channel",
        "throttle stick's channel",
    ),
    (
        "switch-on-roll",
        _set("rc.inspect_switch.channel", 1),
        "rc.inspect_switch.channel",
        "roll stick's channel",
    ),
    # offboard modes
    (
        "stabilize-and-loiter",
        _set("mavlink.offboard_modes", [0, 4, 5]),
        "mavlink.offboard_modes",
        "[0, 5] not a mode in which ardupilot follows velocity setpoints",
    ),
    (
        "guided-nogps",
        _set("mavlink.offboard_modes", [20]),
        "mavlink.offboard_modes",
        "[20] not a mode",
    ),
    ("auto", _set("mavlink.offboard_modes", [3]), "mavlink.offboard_modes", "allowed: 4 (GUIDED)"),
    (
        "px4-with-copter-guided",
        _set("mavlink.autopilot", "px4"),
        "mavlink.offboard_modes",
        "allowed: 393216 (OFFBOARD)",
    ),
    (
        "ardupilot-with-px4-offboard",
        _set("mavlink.offboard_modes", [393216]),
        "mavlink.offboard_modes",
        "ardupilot follows",
    ),
    (
        "px4-position-mode",
        _all(_set("mavlink.autopilot", "px4"), _set("mavlink.offboard_modes", [3 << 16])),
        "mavlink.offboard_modes",
        "px4 follows",
    ),
    # the State-1 guard's horizon within the cameras' range
    (
        "horizon-beyond-cameras",
        _set("control.no_detection.sensor_horizon_m", 50.0),
        "control.no_detection.sensor_horizon_m",
        "beyond the cameras' range",
    ),
    (
        "horizon-beyond-short-cameras",
        _all(
            _set("perception.cameras.0.max_range_m", 3.0),
            _set("perception.cameras.1.max_range_m", 3.0),
        ),
        "control.no_detection.sensor_horizon_m",
        "max_range_m 3.0 m",
    ),
    # component ids
    (
        "own-compid-is-autopilots",
        _set("mavlink.own_component", 1),
        "mavlink.own_component",
        "equals target_component",
    ),
    # a listening network address without signing
    (
        "udpin-any-address",
        _set("mavlink.connection", "udpin:0.0.0.0:14550"),
        "mavlink.connection",
        "listens on the network without signing",
    ),
    (
        "udpin-lan-address",
        _set("mavlink.connection", "udpin:192.168.1.5:14550"),
        "mavlink.connection",
        "mavlink.trusted_network",
    ),
    (
        "udp-alias",
        _set("mavlink.connection", "udp:0.0.0.0:14550"),
        "mavlink.connection",
        "without signing",
    ),
    (
        "tcpin-any-address",
        _set("mavlink.connection", "tcpin:0.0.0.0:5760"),
        "mavlink.connection",
        "without signing",
    ),
    (
        "udpin-v6-any",
        _set("mavlink.connection", "udpin:[::]:14550"),
        "mavlink.connection",
        "without signing",
    ),
    (
        "connection-does-not-parse",
        _set("mavlink.connection", "bogus:1:2"),
        "mavlink.connection",
        "unknown form",
    ),
    (
        "connection-bad-baud",
        _set("mavlink.connection", "/dev/ttyS1,12"),
        "mavlink.connection",
        "baud",
    ),
    # new keys are range-checked too
    (
        "max-streams-zero",
        _set("mavlink.signing.max_streams", 0),
        "mavlink.signing.max_streams",
        "[1, 65536]",
    ),
    (
        "log-budget-zero",
        _set("service.log.max_total_mb", 0),
        "service.log.max_total_mb",
        "greater than or equal to 1",
    ),
    (
        "truth-detector-without-scene",
        _set("service.camera_source.truth_detector", True),
        "service.camera_source.truth_detector",
        "true needs kind: scene",
    ),
    (
        "trusted-network-string",
        _set("mavlink.trusted_network", "yes"),
        "mavlink.trusted_network",
        "boolean",
    ),
]


@pytest.mark.parametrize(
    ("mutate", "key", "phrase"), [r[1:] for r in REFUSED], ids=[r[0] for r in REFUSED]
)
def test_refused_naming_the_key(mutate: Mutation, key: str, phrase: str) -> None:
    """Each config that would weaken protection is an error that starts with its key."""
    errs = _errors(mutate)
    assert any(e.startswith(f"{key}:") and phrase in e for e in errs), errs


ACCEPTED: list[tuple[str, Mutation]] = [
    ("flight-config", lambda d: None),
    (
        "px4-offboard",
        _all(_set("mavlink.autopilot", "px4"), _set("mavlink.offboard_modes", [393216])),
    ),
    ("udpin-loopback", _set("mavlink.connection", "udpin:127.0.0.1:14550")),
    ("udpin-v6-loopback", _set("mavlink.connection", "udpin:[::1]:14550")),
    ("tcpin-localhost", _set("mavlink.connection", "tcpin:localhost:5760")),
    ("udpout-network", _set("mavlink.connection", "udpout:192.168.1.2:14550")),
    ("tcp-client-network", _set("mavlink.connection", "tcp:192.168.1.2:5760")),
    (
        "udpin-network-trusted",
        _all(
            _set("mavlink.connection", "udpin:0.0.0.0:14550"), _set("mavlink.trusted_network", True)
        ),
    ),
    (
        "udpin-network-signed",
        _all(
            _set("mavlink.connection", "udpin:0.0.0.0:14550"),
            _set("mavlink.signing.key_file", "/etc/companiond/key"),
        ),
    ),
    ("no-inspect-switch", _set("rc.inspect_switch", None)),
    (
        "horizon-off-when-guard-off",
        _all(
            _set("control.no_detection.sensor_horizon_m", 50.0),
            _set("control.no_detection.enabled", False),
        ),
    ),
    ("no-log-budget", _set("service.log.max_total_mb", None)),
    ("unpinned", _set("mavlink.pin_peer", False)),
]


@pytest.mark.parametrize("mutate", [a[1] for a in ACCEPTED], ids=[a[0] for a in ACCEPTED])
def test_accepted(mutate: Mutation) -> None:
    """Sound configs near the refused ones still load (the checks do not over-reach)."""
    data = copy.deepcopy(FLIGHT)
    mutate(data)
    config_from_dict(data, source="x.yaml")
