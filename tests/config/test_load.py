"""The config loader: shipped files validate; every kind of broken file is rejected by key."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest
import yaml

from companiond.cli import main as cli_main
from companiond.config import Config, ConfigError, config_from_dict, load_config
from companiond.config.load import MAX_CONFIG_BYTES

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = [ROOT / "config" / "companiond.yaml", ROOT / "config" / "sitl.yaml"]


def _minimal() -> dict:
    return {"control": {"protection_radius_m": 2.0}, "mavlink": {"connection": "udpin:127.0.0.1:1"}}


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


# -- the file and the YAML: input limits ---------------------------------------------------------

GOOD = SHIPPED[1].read_text()


def _write(tmp_path: Path, text: str | bytes, name: str = "c.yaml") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def _load_errors(path: Path) -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_config(path)
    return info.value.errors


def test_duplicate_top_level_key_names_key_and_lines(tmp_path: Path) -> None:
    """A second ``control:`` is an error naming the key and both lines, not a silent override."""
    path = _write(tmp_path, GOOD + "control:\n  protection_radius_m: 0.5\n")
    (err,) = _load_errors(path)
    n = GOOD.count("\n") + 1
    first = GOOD.splitlines().index("control:") + 1
    assert "duplicate key 'control'" in err and f"line {n}" in err and f"line {first}" in err


def test_duplicate_nested_key(tmp_path: Path) -> None:
    """A key twice inside one section is refused too."""
    path = _write(
        tmp_path,
        "control:\n  protection_radius_m: 2.0\n  protection_radius_m: 9.0\n"
        "mavlink: {connection: 'udpin:127.0.0.1:1'}\n",
    )
    (err,) = _load_errors(path)
    assert "duplicate key 'protection_radius_m'" in err and "line 3" in err


def test_merge_keys_may_be_overridden(tmp_path: Path) -> None:
    """``<<: *anchor`` with a key given again is YAML's override, not a duplicate."""
    text = (
        "x-cam: &cam {name: a, min_range_m: 0.2, max_range_m: 4.0}\n"
        "control: {protection_radius_m: 2.0}\n"
        "mavlink: {connection: 'udpin:127.0.0.1:1'}\n"
        "perception:\n  cameras:\n    - <<: *cam\n      name: b\n"
    )
    path = _write(tmp_path, text)
    errs = _load_errors(path)  # x-cam is an unknown key: the merge itself parsed fine
    assert errs == [
        "x-cam: unknown key (got {'name': 'a', 'min_range_m': 0.2, 'max_range_m': 4.0})"
    ]


def _alias_bomb(levels: int = 9) -> str:
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, levels):
        refs = ", ".join([f"*a{i - 1}"] * 9)
        lines.append(f"a{i}: &a{i} [{refs}]")
    lines.append(f"control: {{protection_radius_m: 2.0, yaw: *a{levels - 1}}}")
    lines.append("mavlink: {connection: 'udpin:127.0.0.1:1'}")
    return "\n".join(lines) + "\n"


def test_alias_bomb_refused(tmp_path: Path) -> None:
    """A billion-laughs file (9^9 values once expanded) is refused before it is expanded."""
    (err,) = _load_errors(_write(tmp_path, _alias_bomb()))
    assert "alias bomb" in err


def test_recursive_alias_refused(tmp_path: Path) -> None:
    """An anchor that contains itself is refused with its line."""
    (err,) = _load_errors(_write(tmp_path, "control: &c {yaw: *c}\n"))
    assert "recursive alias" in err or "not valid YAML" in err


def test_deep_nesting_refused(tmp_path: Path) -> None:
    """100k nested brackets give one line, not a RecursionError."""
    (err,) = _load_errors(_write(tmp_path, "control: " + "[" * 100_000 + "]" * 100_000 + "\n"))
    assert "nested" in err


def test_size_cap(tmp_path: Path) -> None:
    """A file over 1 MB is refused from its size, unread."""
    path = _write(tmp_path, GOOD + "#" * (MAX_CONFIG_BYTES + 1))
    (err,) = _load_errors(path)
    assert "more than a config may hold" in err


def test_binary_file_one_line(tmp_path: Path) -> None:
    """Bytes that are not UTF-8 give one line with the offset."""
    (err,) = _load_errors(_write(tmp_path, b"control:\n  \xff\xfe\x00\x81 junk\n"))
    assert err.startswith("not UTF-8 text (byte 0xff at offset 11, line 2)")


def test_control_characters_one_line(tmp_path: Path) -> None:
    """UTF-8 with control characters YAML refuses is one line naming the position."""
    (err,) = _load_errors(_write(tmp_path, "control: \x07\x01\n"))
    assert err.startswith("not valid YAML at line 1") and "\n" not in err


def test_fifo_refused_without_blocking(tmp_path: Path) -> None:
    """A FIFO is refused from its type; it is never opened for reading (which would hang)."""
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    (err,) = _load_errors(fifo)
    assert "a FIFO, not a config file" in err


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero here")
def test_dev_zero_refused() -> None:
    """/dev/zero is refused from its type (no endless read, no MemoryError)."""
    (err,) = _load_errors(Path("/dev/zero"))
    assert "a character device" in err


def test_directory_refused(tmp_path: Path) -> None:
    """A directory is one clear line."""
    (err,) = _load_errors(tmp_path)
    assert "a directory" in err


@pytest.mark.parametrize(
    "content",
    [b"\xff\xd8\xff\xe0 JFIF binary", _alias_bomb().encode(), b"control: [1, 2\n"],
    ids=["binary", "alias-bomb", "broken-yaml"],
)
@pytest.mark.parametrize("command", ["check-config", "run"])
def test_cli_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes, command: str
) -> None:
    """check-config and run both report a bad file in one line with exit 2 (no traceback, and
    run does not blame mavlink.connection)."""
    path = _write(tmp_path, content)
    argv = (
        ["check-config", str(path)] if command == "check-config" else ["run", "--config", str(path)]
    )
    assert cli_main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"{path}: ") and "mavlink.connection" not in err
    assert "Traceback" not in err


def test_run_and_check_config_agree(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The same broken config gives the same lines from check-config and from run."""
    data = yaml.safe_load(SHIPPED[0].read_text())
    data["mavlink"]["offboard_modes"] = [0, 4, 5]
    data["mavlink"]["signing"]["key_file"] = str(tmp_path / "missing.key")
    data["rc"]["inspect_switch"]["channel"] = 3
    path = _write(tmp_path, yaml.safe_dump(data))
    assert cli_main(["check-config", str(path)]) == 2
    a = capsys.readouterr().err
    assert cli_main(["run", "--config", str(path)]) == 2
    b = capsys.readouterr().err
    assert a == b and "mavlink.offboard_modes" in a and "rc.inspect_switch.channel" in a
