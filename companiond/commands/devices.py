"""``companiond devices``: what the daemon could use on this machine, and what the config wants."""

from __future__ import annotations

import argparse
import contextlib
import glob
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

HELP = "list RealSense cameras, serial ports and input devices, and what the config asks for"

REPO_ROOT = Path(__file__).resolve().parents[2]
SYSTEM_CONFIG = Path("/etc/companiond/companiond.yaml")
# USB 2 carries about 35 MB/s in practice, shared by every camera on the bus: a depth mode that
# needs more than a third of it cannot run beside a second camera (640x480 Z16 at 30 Hz = 18 MB/s)
USB2_MODE_LIMIT_BYTES_S = 12e6


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of devices."""
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="companiond YAML whose needs to check (default /etc/companiond/companiond.yaml, "
        "else the shipped config/companiond.yaml)",
    )
    p.add_argument("--json", action="store_true", help="print everything as one JSON object")


@dataclass
class Report:
    """Everything ``devices`` found (also its ``--json`` output)."""

    realsense: list[dict[str, Any]] = field(default_factory=list)
    realsense_note: str = ""
    serial_ports: list[dict[str, str]] = field(default_factory=list)
    input_devices: list[dict[str, str]] = field(default_factory=list)
    input_note: str = ""
    config: str = ""
    wants: list[dict[str, Any]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def default_config() -> Path:
    """/etc/companiond/companiond.yaml when it exists, else the shipped config/companiond.yaml."""
    return SYSTEM_CONFIG if SYSTEM_CONFIG.exists() else REPO_ROOT / "config" / "companiond.yaml"


def probe_realsense(provider: Any = None) -> tuple[list[dict[str, Any]], str]:
    """The connected RealSense devices with their Z16 depth modes, or a note why none can be."""
    try:
        import pyrealsense2 as rs

        from companiond.adapters.realsense import ContextDeviceProvider, depth_profiles, describe
    except ImportError as exc:
        return [], f"pyrealsense2 not installed ({exc}): pip install 'companiond[realsense]'"
    try:
        prov = provider or ContextDeviceProvider()
        devs = prov.devices()
    except RuntimeError as exc:
        return [], f"librealsense cannot list devices: {exc}"
    out = []
    for dev in devs:
        d = describe(dev)
        modes: list[dict[str, Any]] = []
        try:
            sensor = dev.first_depth_sensor()
            for p in depth_profiles(sensor):
                intr = p.get_intrinsics()
                modes.append(
                    {
                        "width": p.width(),
                        "height": p.height(),
                        "fps": p.fps(),
                        "fx": round(float(intr.fx), 3),
                        "fy": round(float(intr.fy), 3),
                        "cx": round(float(intr.ppx), 3),
                        "cy": round(float(intr.ppy), 3),
                    }
                )
            units = float(sensor.get_option(rs.option.depth_units))
        except RuntimeError:
            units = None
        out.append(
            {
                "serial": d.serial,
                "model": d.name,
                "firmware": d.firmware,
                "usb_type": d.usb_type,
                "product_line": d.product_line,
                "port": d.physical_port,
                "depth_units_m": units,
                "depth_modes": modes,
            }
        )
    version = getattr(rs, "__version__", "")
    return out, f"pyrealsense2 {version}".strip()


def probe_serial_ports() -> list[dict[str, str]]:
    """Serial ports that exist: /dev/serial/by-id links, ttyUSB*, ttyACM*, ttyS*."""
    ports = []
    for link in sorted(glob.glob("/dev/serial/by-id/*")):
        ports.append({"path": link, "target": os.path.realpath(link), "kind": "usb (by-id)"})
    for pattern, kind in (
        ("/dev/ttyUSB*", "usb serial"),
        ("/dev/ttyACM*", "usb cdc-acm"),
        ("/dev/ttyS*", "on-board uart"),
        ("/dev/ttyAMA*", "on-board uart"),
        ("/dev/ttyTHS*", "on-board uart"),
    ):
        for path in sorted(glob.glob(pattern), key=_natural):
            ports.append({"path": path, "target": path, "kind": kind})
    return ports


def _natural(path: str) -> tuple[str, int]:
    head = path.rstrip("0123456789")
    tail = path[len(head) :]
    return head, int(tail) if tail else -1


def probe_input_devices() -> tuple[list[dict[str, str]], str]:
    """Input devices (evdev when installed, else the names under /sys/class/input)."""
    evdev: Any = None
    with contextlib.suppress(ImportError):
        import evdev
    out = []
    if evdev is not None:
        for path in sorted(evdev.list_devices(), key=_natural):
            try:
                dev = evdev.InputDevice(path)
                out.append({"path": path, "name": dev.name, "phys": dev.phys or ""})
                dev.close()
            except OSError as exc:
                out.append({"path": path, "name": f"(cannot open: {exc.strerror})", "phys": ""})
        return out, "evdev"
    for sysdir in sorted(glob.glob("/sys/class/input/event*"), key=_natural):
        name = ""
        with contextlib.suppress(OSError):
            name = Path(sysdir, "device", "name").read_text(encoding="utf-8").strip()
        out.append({"path": "/dev/input/" + os.path.basename(sysdir), "name": name, "phys": ""})
    return out, "names from /sys (evdev not installed)"


def _device_paths(obj: Any, key: str = "") -> list[tuple[str, str]]:
    """Every config value naming a /dev path (``/dev/ttyACM0,921600`` -> ``/dev/ttyACM0``)."""
    found: list[tuple[str, str]] = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            found += _device_paths(v, f"{key}.{k}" if key else str(k))
    elif isinstance(obj, list | tuple):
        for i, v in enumerate(obj):
            found += _device_paths(v, f"{key}[{i}]")
    elif isinstance(obj, str | Path):
        text = str(obj)
        if text.startswith("/dev/"):
            found.append((key, text.split(",")[0]))
    return found


def _mode_bytes_s(width: int, height: int, fps: float) -> float:
    return width * height * 2.0 * fps


def check_config(report: Report, cfg: Any) -> None:
    """Fill ``report.wants`` (found / missing) and the warnings for a loaded config."""
    src = cfg.service.camera_source
    cams = cfg.perception.cameras
    m = src.realsense.filters.decimation
    by_serial = {d["serial"]: d for d in report.realsense}
    uses_realsense = src.kind == "realsense"
    usb2_count = sum(1 for d in report.realsense if str(d["usb_type"]).startswith("2"))
    for i, cam in enumerate(cams):
        want: dict[str, Any] = {
            "what": f"camera {cam.name}",
            "key": f"perception.cameras[{i}].serial",
            "value": cam.serial or "any",
            "needed": uses_realsense,
        }
        dev = by_serial.get(cam.serial) if cam.serial else None
        if cam.serial is None and len(report.realsense) == 1 and len(cams) == 1:
            dev = report.realsense[0]
        want["found"] = dev is not None
        if dev is not None:
            want["device"] = f"{dev['model']} {dev['serial']} USB {dev['usb_type']}"
            w, h, fps = cam.width * m, cam.height * m, src.rate_hz
            mode = next(
                (
                    x
                    for x in dev["depth_modes"]
                    if (x["width"], x["height"], float(x["fps"])) == (w, h, float(fps))
                ),
                None,
            )
            if mode is None:
                report.warnings.append(
                    f"camera {cam.name} ({dev['serial']}, USB {dev['usb_type']}) offers no "
                    f"{w}x{h} Z16 depth at {fps:g} Hz: set perception.cameras[{i}].width/height "
                    "and service.camera_source.rate_hz to a mode it lists"
                )
            else:
                want["device_intrinsics"] = {k: mode[k] for k in ("fx", "fy", "cx", "cy")}
                if m == 1:
                    tol = src.realsense.intrinsics_tolerance_px
                    off = [
                        k for k in ("fx", "fy", "cx", "cy") if abs(getattr(cam, k) - mode[k]) > tol
                    ]
                    if off:
                        report.warnings.append(
                            f"camera {cam.name}: perception.cameras[{i}]."
                            + "/".join(off)
                            + " differ from the device's "
                            + ", ".join(f"{k} {mode[k]}" for k in off)
                            + f" at {w}x{h}: the daemon will refuse this camera"
                        )
            usb2 = str(dev["usb_type"]).startswith("2")
            heavy = _mode_bytes_s(w, h, fps) > USB2_MODE_LIMIT_BYTES_S or usb2_count > 1
            if usb2 and len(cams) > 1 and heavy:
                report.warnings.append(
                    f"camera {cam.name} ({dev['model']} {dev['serial']}) is on USB "
                    f"{dev['usb_type']}: {w}x{h} depth at {fps:g} Hz "
                    f"({_mode_bytes_s(w, h, fps) / 1e6:.0f} MB/s) cannot stream alongside a "
                    "second camera; use a USB 3 port and cable"
                )
        report.wants.append(want)
    for key, path in _device_paths(cfg.model_dump(mode="json")):
        report.wants.append(
            {
                "what": "device",
                "key": key,
                "value": path,
                "needed": True,
                "found": os.path.exists(path),
            }
        )
    conn = cfg.mavlink.connection
    if not str(conn).startswith("/dev/"):
        report.wants.append(
            {
                "what": "MAVLink link",
                "key": "mavlink.connection",
                "value": conn,
                "needed": True,
                "found": None,  # a network endpoint: nothing to find here
            }
        )


def gather(config: Path | None, provider: Any = None) -> Report:
    """Probe the machine and check ``config`` (None: the default one, if any)."""
    from companiond.config import load_config

    report = Report()
    report.realsense, report.realsense_note = probe_realsense(provider)
    report.serial_ports = probe_serial_ports()
    report.input_devices, report.input_note = probe_input_devices()
    path = config or default_config()
    if config is None and not path.exists():
        report.config = f"{path} (not found: nothing checked)"
        return report
    cfg = load_config(path)  # a broken config is reported by cli.main (exit 2)
    report.config = str(path)
    check_config(report, cfg)
    return report


def format_report(r: Report) -> list[str]:
    """The report as terminal lines."""
    lines = [f"RealSense cameras ({r.realsense_note}):"]
    if not r.realsense:
        lines.append("  none found")
    for d in r.realsense:
        modes = sorted({(m["width"], m["height"]) for m in d["depth_modes"]}, reverse=True)
        lines.append(
            f"  {d['serial']:14} {d['model']}  firmware {d['firmware'] or '?'}  "
            f"USB {d['usb_type'] or '?'}"
        )
        lines.append("      depth modes: " + (", ".join(f"{w}x{h}" for w, h in modes) or "none"))
    lines.append("Serial ports:")
    if not r.serial_ports:
        lines.append("  none found")
    for p in r.serial_ports:
        target = f" -> {p['target']}" if p["target"] != p["path"] else ""
        lines.append(f"  {p['path']}{target}  ({p['kind']})")
    lines.append(f"Input devices ({r.input_note}):")
    if not r.input_devices:
        lines.append("  none found")
    for d in r.input_devices:
        lines.append(f"  {d['path']:22} {d['name']}")
    lines.append(f"Config {r.config} asks for:")
    if not r.wants:
        lines.append("  nothing to check")
    for w in r.wants:
        if w["found"] is None:
            mark = "(network)"
        elif w["found"]:
            mark = "found" + (f": {w['device']}" if w.get("device") else "")
        else:
            mark = "MISSING" if w["needed"] else "missing (not used: another camera source)"
        lines.append(f"  {w['what']:14} {w['key']} = {w['value']}: {mark}")
        if w.get("device_intrinsics"):
            di = w["device_intrinsics"]
            lines.append(
                "      the device at this resolution: "
                + ", ".join(f"{k} {di[k]}" for k in ("fx", "fy", "cx", "cy"))
            )
    for warning in r.warnings:
        lines.append(f"warning: {warning}")
    return lines


def main(args: argparse.Namespace) -> int:
    """Probe and print; 0 even when nothing is found."""
    from companiond.adapters import console

    report = gather(args.config)
    if args.json:
        console.out(json.dumps(report.__dict__, indent=1, default=str))
        return 0
    for line in format_report(report):
        console.out(line)
    return 0
