"""companiond devices: cameras, ports and inputs listed; the config's needs marked found/missing."""

from __future__ import annotations

from pathlib import Path

import pytest

from companiond.adapters.rs_software import DepthStreamSpec
from companiond.cli import main as cli_main
from companiond.commands.devices import format_report, gather
from companiond.testing.realsense import SoftwareCamera, SoftwareCameraRig

CONFIG = """
control: {protection_radius_m: 2.0}
mavlink: {connection: "/dev/ttyNOPE0,921600"}
perception:
  cameras:
    - {name: up, serial: "111", width: 640, height: 480, fx: 383.0, fy: 383.0, cx: 319.5,
       cy: 239.5}
    - {name: down, serial: "222", width: 64, height: 48, fx: 55.0, fy: 50.0, cx: 31.5, cy: 23.5}
service: {camera_source: {kind: realsense}}
"""


def test_found_missing_intrinsics_and_usb2_warnings(tmp_path: Path) -> None:
    """A camera found on USB 2 beside a second, one missing, a serial port missing: all said."""
    cfg = tmp_path / "c.yaml"
    cfg.write_text(CONFIG)
    big = DepthStreamSpec("Stereo Module", 640, 480, 30, 383.0, 383.0, 319.5, 239.5)
    spec = DepthStreamSpec("Stereo Module", 64, 48, 30, 50.0, 50.0, 31.5, 23.5)
    rig = SoftwareCameraRig()
    rig.add(SoftwareCamera("111", big, usb_type="2.1"))  # a D435 on USB 2, 640x480 at 30 Hz
    rig.add(SoftwareCamera("999", spec))
    r = gather(cfg, provider=rig)
    assert sorted(d["serial"] for d in r.realsense) == ["111", "999"]
    wants = {w["key"]: w for w in r.wants}
    assert wants["perception.cameras[0].serial"]["found"] is True
    assert wants["perception.cameras[1].serial"]["found"] is False
    assert wants["mavlink.connection"]["value"] == "/dev/ttyNOPE0"
    assert wants["mavlink.connection"]["found"] is False
    text = "\n".join(format_report(r))
    assert "perception.cameras[1].serial = 222: MISSING" in text
    assert "the device at this resolution: fx 383.0" in text
    assert any("USB 2.1" in w and "alongside a second camera" in w for w in r.warnings)


def test_intrinsics_disagreement_is_a_warning(tmp_path: Path) -> None:
    """Config intrinsics off the device's: a warning naming the key and the device's value."""
    cfg = tmp_path / "c.yaml"
    cfg.write_text(CONFIG)
    spec = DepthStreamSpec("Stereo Module", 64, 48, 30, 50.0, 50.0, 31.5, 23.5)
    rig = SoftwareCameraRig()
    rig.add(SoftwareCamera("222", spec))
    r = gather(cfg, provider=rig)
    assert any("perception.cameras[1].fx differ" in w and "fx 50.0" in w for w in r.warnings)


def test_cli_exits_0_with_nothing_found(capsys: pytest.CaptureFixture[str]) -> None:
    """On this machine (no cameras): exit 0 and a clear 'none found'."""
    root = Path(__file__).resolve().parents[2]
    assert cli_main(["devices", "--config", str(root / "config" / "companiond.yaml")]) == 0
    out = capsys.readouterr().out
    assert "RealSense cameras" in out and "none found" in out
    assert "perception.cameras[0].serial" in out and "MISSING" in out
    assert cli_main(["devices", "--json"]) == 0
