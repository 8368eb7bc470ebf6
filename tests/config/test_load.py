"""The config loader: shipped files validate; every kind of broken file is rejected by key."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from companiond.cli import main as cli_main
from companiond.config import Config, ConfigError, config_from_dict, load_config

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = [ROOT / "config" / "companiond.yaml", ROOT / "config" / "sitl.yaml"]


def _minimal() -> dict:
    return {"control": {"protection_radius_m": 2.0}, "mavlink": {"connection": "udpin:0.0.0.0:1"}}


def _errors(data: dict) -> list[str]:
    with pytest.raises(ConfigError) as info:
        config_from_dict(data, source="x.yaml")
    return info.value.errors


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_configs_validate(path: Path) -> None:
    """Both shipped config files load into a Config."""
    cfg = load_config(path)
    assert isinstance(cfg, Config)
    assert cfg.perception.cameras[0].mount_pitch_deg == 30.0


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_configs_list_every_key(path: Path) -> None:
    """The shipped files spell out every key, so the defaults are documented where users look."""

    def keys(model: object, prefix: str = "") -> set[str]:
        out = set()
        for name, field in type(model).model_fields.items():  # type: ignore[attr-defined]
            value = getattr(model, name)
            path_ = f"{prefix}{name}"
            if hasattr(type(value), "model_fields"):
                out |= keys(value, path_ + ".")
            else:
                out.add(path_)
            del field
        return out

    def present(data: object, prefix: str = "") -> set[str]:
        out = set()
        if isinstance(data, dict):
            for k, v in data.items():
                if isinstance(v, dict):
                    out |= present(v, f"{prefix}{k}.")
                out.add(f"{prefix}{k}")
        return out

    cfg = load_config(path)
    data = yaml.safe_load(path.read_text())
    missing = keys(cfg) - present(data)
    assert not missing, f"keys not written out in {path.name}: {sorted(missing)}"


def test_minimal_config_takes_defaults() -> None:
    """Only the required keys are needed; the defaults are the paper's rig and the barrier law."""
    cfg = config_from_dict(_minimal())
    assert cfg.control.law == "barrier"
    assert len(cfg.perception.cameras) == 2
    assert cfg.mavlink.own_component == 191


def test_config_is_frozen() -> None:
    """The config object cannot be changed after loading."""
    cfg = config_from_dict(_minimal())
    with pytest.raises(Exception, match="frozen"):
        cfg.control.protection_radius_m = 1.0  # type: ignore[misc]


def test_unknown_key_is_named() -> None:
    """An unknown key is an error naming its full path."""
    data = _minimal()
    data["control"]["protection_radius"] = 2.0
    errs = _errors(data)
    assert any(e.startswith("control.protection_radius: unknown key") for e in errs), errs


def test_out_of_range_names_key_and_range() -> None:
    """An out-of-range value names the key path and the allowed range."""
    data = _minimal()
    data["control"]["protection_radius_m"] = 0.1
    errs = _errors(data)
    assert any("control.protection_radius_m" in e and "[0.3, 50]" in e for e in errs), errs


def test_nested_range_reports_open_bound() -> None:
    """Exclusive bounds are shown as open intervals."""
    data = _minimal()
    data["control"]["yaw"] = {"rate_max_deg_s": 0.0}
    errs = _errors(data)
    assert any("control.yaw.rate_max_deg_s" in e and "(0, 180]" in e for e in errs), errs


def test_wrong_type_is_rejected_not_coerced() -> None:
    """A string where a number belongs is an error, not silently converted."""
    data = _minimal()
    data["control"]["protection_radius_m"] = "2"
    errs = _errors(data)
    assert any(e.startswith("control.protection_radius_m:") for e in errs), errs


def test_missing_required_key() -> None:
    """A missing required key is reported by path."""
    errs = _errors({"control": {"protection_radius_m": 2.0}})
    assert any(e.startswith("mavlink: required key is missing") for e in errs), errs


def test_bad_law_and_channel() -> None:
    """An unknown law and an RC channel beyond 18 are both reported in one pass."""
    data = _minimal()
    data["control"]["law"] = "magic"
    data["rc"] = {"roll": {"channel": 19}}
    errs = _errors(data)
    assert any(e.startswith("control.law:") for e in errs)
    assert any(e.startswith("rc.roll.channel:") and "[1, 18]" in e for e in errs)


def test_pwm_calibration_must_be_ordered() -> None:
    """PWM min < trim < max per channel."""
    data = _minimal()
    data["rc"] = {"yaw": {"channel": 4, "pwm_min": 1600, "pwm_trim": 1500}}
    errs = _errors(data)
    assert any(e.startswith("rc.yaw:") and "pwm_min < pwm_trim < pwm_max" in e for e in errs), errs


def test_top_level_not_mapping() -> None:
    """A YAML list at the top level is a clear error."""
    with pytest.raises(ConfigError, match="mapping"):
        config_from_dict([1, 2], source="x.yaml")  # type: ignore[arg-type]


def test_file_errors(tmp_path: Path) -> None:
    """Missing, empty and unparsable files each give a ConfigError naming the file."""
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.yaml")
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(ConfigError, match="empty"):
        load_config(empty)
    broken = tmp_path / "broken.yaml"
    broken.write_text("control: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML") as info:
        load_config(broken)
    assert str(broken) in str(info.value)


def test_check_config_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """check-config prints ok and exits 0, or prints each error and exits 2."""
    assert cli_main(["check-config", str(SHIPPED[0])]) == 0
    assert capsys.readouterr().out.strip() == "ok"
    bad = tmp_path / "bad.yaml"
    bad.write_text("control: {protection_radius_m: 99}\nmavlink: {connection: x}\n")
    assert cli_main(["check-config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "control.protection_radius_m" in err
    assert "mavlink.connection" in err
    assert str(bad) in err
