"""Shared builders for the daemon tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from companiond.config import Config, config_from_dict
from companiond.config.overrides import set_dotted


def make_config(tmp_path: Path | None = None, **overrides: Any) -> Config:
    """A valid config for tests: r_z 3 m, a loopback link, logs under tmp_path.

    The barrier's State-1 guard is off here, so the service tests see the stick they send pass
    through State 1; ``control__no_detection__enabled=True`` turns it back on (the guard itself
    is tested in tests/core/test_flight.py and through the Controller in test_controller.py).
    """
    d: dict[str, Any] = {
        "control": {"protection_radius_m": 3.0, "no_detection": {"enabled": False}},
        "mavlink": {"connection": "udpin:127.0.0.1:0", "clock": "wall"},
        "service": {
            "camera_source": {"kind": "synthetic"},
            "log": {"directory": str(tmp_path or "/tmp"), "tlog": True},
            "systemd_notify": False,
        },
    }
    for key, value in overrides.items():
        set_dotted(d, key.replace("__", "."), value)
    return config_from_dict(d)
