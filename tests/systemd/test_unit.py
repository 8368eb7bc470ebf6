"""The systemd unit: its hardening score, device and system call policy, restart settings, and
that the perception kernels still run under its system call filter."""

from __future__ import annotations

import ctypes.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "systemd" / "companiond.service"
TMPFILES = ROOT / "systemd" / "companiond.tmpfiles.conf"
SCORE_TARGET = 1.5


def _settings(path: Path) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith(("#", ";", "[")):
            continue
        key, _, value = line.partition("=")
        out.setdefault(key.strip(), []).append(value.strip())
    return out


def test_device_policy_closed_with_the_rigs_classes() -> None:
    """Only the serial, USB, video and input classes the rig uses are allowed."""
    s = _settings(UNIT)
    assert s["DevicePolicy"] == ["closed"]
    classes = {v.split()[0] for v in s["DeviceAllow"]}
    assert {"char-ttyS", "char-ttyACM", "char-ttyUSB"} <= classes
    assert {"char-usb_device", "char-video4linux", "char-input"} <= classes
    assert "PrivateDevices" not in s  # it would hide the serial port and the cameras


def test_system_call_filter_and_the_rest_of_the_hardening() -> None:
    """@system-service without @privileged and @resources, EPERM; IPC, mounts, network, OOM."""
    s = _settings(UNIT)
    assert s["SystemCallFilter"] == ["@system-service", "~@privileged @resources"]
    assert s["SystemCallErrorNumber"] == ["EPERM"]
    assert s["RemoveIPC"] == ["yes"] and s["PrivateMounts"] == ["yes"]
    assert s["IPAddressDeny"] == ["any"] and s["IPAddressAllow"] == ["localhost"]
    assert -1000 < int(s["OOMScoreAdjust"][0]) <= -500


def test_restart_settings_never_give_up_but_not_on_a_config_error() -> None:
    """Restarts are unlimited (the daemon waits for a missing device instead of exiting), spaced,
    and skipped for exit 2 (a config error a restart cannot fix)."""
    s = _settings(UNIT)
    assert s["StartLimitIntervalSec"] == ["0"]
    assert s["Restart"] == ["on-failure"] and float(s["RestartSec"][0]) >= 1.0
    assert s["RestartPreventExitStatus"] == ["2"]


def test_tmpfiles_never_ages_flight_logs() -> None:
    """The log folder's tmpfiles line has no age: flight logs are kept until removed on purpose."""
    lines = [ln.split() for ln in TMPFILES.read_text().splitlines() if ln.strip() and ln[0] != "#"]
    (entry,) = lines
    assert entry[:2] == ["d", "/var/log/companiond"]
    assert len(entry) < 6 or entry[5] == "-"


def _analyze() -> str:
    exe = shutil.which("systemd-analyze")
    if exe is None:
        pytest.skip("systemd-analyze is not installed here")
    return exe


def test_security_score_below_target() -> None:
    """`systemd-analyze security --offline=yes` rates the unit below 1.5."""
    exe = _analyze()
    r = subprocess.run(
        [exe, "security", "--offline=yes", str(UNIT)],
        capture_output=True,
        text=True,
        check=False,
        env=dict(os.environ, SYSTEMD_COLORS="0"),
    )
    m = re.search(r"Overall exposure level for \S+: ([0-9.]+)", r.stdout)
    if m is None:
        pytest.skip(f"this systemd-analyze cannot rate a unit file offline: {r.stderr.strip()}")
    assert float(m.group(1)) < SCORE_TARGET, r.stdout


def _syscall_groups(exe: str) -> dict[str, list[str]]:
    r = subprocess.run([exe, "syscall-filter"], capture_output=True, text=True, check=False)
    groups: dict[str, list[str]] = {}
    current: list[str] | None = None
    for line in r.stdout.splitlines():
        if line.startswith("@"):
            current = groups.setdefault(line.split()[0], [])
        elif line.startswith("    ") and current is not None:
            item = line.strip()
            if item and not item.startswith("#"):
                current.append(item)
        else:
            current = None
    return groups


def _expand(groups: dict[str, list[str]], name: str) -> set[str]:
    out: set[str] = set()
    for item in groups.get(name, []):
        out |= _expand(groups, item) if item.startswith("@") else {item}
    return out


def effective_allow_list(exe: str) -> list[str]:
    """The system calls the unit's filter allows (what systemd computes from its two lines)."""
    groups = _syscall_groups(exe)
    allowed = _expand(groups, "@system-service")
    denied = _expand(groups, "@privileged") | _expand(groups, "@resources")
    if not allowed or not denied:
        pytest.skip("systemd-analyze syscall-filter gave no groups")
    return sorted(allowed - denied)


@pytest.mark.slow
def test_detector_runs_under_the_units_syscall_filter() -> None:
    """numba's kernels and the detector (on a worker thread, as in the daemon) work under the
    unit's filter; setpriority, sched_setaffinity and chown fail with EPERM there."""
    exe = _analyze()
    if ctypes.util.find_library("seccomp") is None:
        pytest.skip("libseccomp is not installed here")
    allowed = effective_allow_list(exe)
    r = subprocess.run(
        [sys.executable, str(Path(__file__).with_name("seccomp_probe.py")), *allowed],
        capture_output=True,
        text=True,
        check=False,
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        timeout=600,
    )
    assert r.returncode == 0, r.stdout + r.stderr[-3000:]
    result = json.loads(r.stdout.strip().splitlines()[-1])
    assert result["detected"]
    assert result["probes"] == {
        "setpriority": "EPERM",
        "sched_setaffinity": "EPERM",
        "chown": "EPERM",
    }
