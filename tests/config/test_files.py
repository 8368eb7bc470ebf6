"""Files a config refers to: check-config and run refuse a missing or unsafe key or scene."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from companiond.cli import main as cli_main
from companiond.config import ConfigError, load_flight_config

ROOT = Path(__file__).resolve().parents[2]
KEY = bytes(range(1, 33))


def _config(tmp_path: Path, **mavlink_signing: Any) -> dict[str, Any]:
    data = yaml.safe_load((ROOT / "config" / "companiond.yaml").read_text())
    data["mavlink"]["signing"].update(mavlink_signing)
    return data


def _errors(tmp_path: Path, data: dict[str, Any]) -> list[str]:
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as info:
        load_flight_config(path)
    return info.value.errors


def _key(tmp_path: Path, data: bytes, mode: int) -> Path:
    path = tmp_path / "signing.key"
    path.write_bytes(data)
    path.chmod(mode)
    return path


@pytest.mark.parametrize(
    ("data", "mode", "phrase"),
    [
        (KEY, 0o666, "mode 0666 lets group or others read or write"),
        (KEY, 0o644, "lets group or others read"),
        (bytes(32), 0o600, "all 32 bytes are zero"),
        (KEY + b"x", 0o600, "need 32 raw bytes or 64 hex characters, got 33 bytes"),
    ],
    ids=["world-writable", "world-readable", "all-zero", "wrong-size"],
)
def test_unsafe_key_file_refused(tmp_path: Path, data: bytes, mode: int, phrase: str) -> None:
    """A world-writable/readable, all-zero or wrong-size key is refused under its key name."""
    key = _key(tmp_path, data, mode)
    (err,) = _errors(tmp_path, _config(tmp_path, key_file=str(key)))
    assert err.startswith("mavlink.signing.key_file: signing key ") and phrase in err
    assert str(key) in err


def test_missing_key_file_refused(tmp_path: Path) -> None:
    """A key file that does not exist is refused by check-config (not only at run time)."""
    (err,) = _errors(tmp_path, _config(tmp_path, key_file=str(tmp_path / "nope.key")))
    assert err.startswith("mavlink.signing.key_file:") and "No such file" in err


def test_good_key_file_accepted(tmp_path: Path) -> None:
    """A 0600 key of 32 random-looking bytes passes."""
    key = _key(tmp_path, KEY, 0o600)
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(_config(tmp_path, key_file=str(key))))
    assert load_flight_config(path).mavlink.signing.key_file == key


@pytest.mark.parametrize("kind", ["scene", "replay"])
def test_missing_scene_or_recording_refused(tmp_path: Path, kind: str) -> None:
    """A scene or replay source whose file is missing (or not given) is refused."""
    data = _config(tmp_path)
    data["service"]["camera_source"]["kind"] = kind
    data["service"]["camera_source"]["path"] = str(tmp_path / "missing.file")
    (err,) = _errors(tmp_path, data)
    assert err.startswith("service.camera_source.path:") and "No such file" in err
    data["service"]["camera_source"]["path"] = None
    (err,) = _errors(tmp_path, data)
    assert err.startswith("service.camera_source.path:") and f"the {kind} source needs" in err


def test_scene_that_is_a_directory_refused(tmp_path: Path) -> None:
    """A directory where the scene file belongs is refused."""
    data = _config(tmp_path)
    data["service"]["camera_source"]["kind"] = "scene"
    data["service"]["camera_source"]["path"] = str(tmp_path)
    (err,) = _errors(tmp_path, data)
    assert "not a regular file" in err


def test_check_config_reports_key_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """check-config prints the key-file problem with the file name, exit 2."""
    key = _key(tmp_path, KEY, 0o644)
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(_config(tmp_path, key_file=str(key))))
    assert cli_main(["check-config", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: mavlink.signing.key_file: signing key {key}: mode 0644" in err


def test_unsupported_serial_baud_refused(tmp_path: Path) -> None:
    """A baud the serial driver cannot set is refused at load (the link could never open); the
    device itself need not exist yet (the link waits for it)."""
    data = _config(tmp_path)
    data["mavlink"]["connection"] = "/dev/ttyNOPE9,250000"
    (err,) = _errors(tmp_path, data)
    assert err.startswith("mavlink.connection: baud 250000 is not a rate")
    data["mavlink"]["connection"] = "/dev/ttyNOPE9,921600"
    path = tmp_path / "ok.yaml"
    path.write_text(yaml.safe_dump(data))
    assert load_flight_config(path).mavlink.connection == "/dev/ttyNOPE9,921600"


def test_a_shipped_scene_name_resolves_through_the_given_resolver(tmp_path: Path) -> None:
    """The scene source's path may be a shipped scene's name (config/sitl.yaml's ``paper-sim``):
    with the package's resolver it is found; without one it is a path, missing, named."""
    from companiond import resources

    cfg = tmp_path / "c.yaml"
    cfg.write_text(resources.config_path("sitl.yaml").read_text(encoding="utf-8"), encoding="utf-8")
    assert (
        str(load_flight_config(cfg, resources.scene_path).service.camera_source.path) == "paper-sim"
    )
    with pytest.raises(ConfigError, match=r"service\.camera_source\.path: scene file"):
        load_flight_config(cfg)
