"""Run the daemon's pole detector under the unit's system call filter (a seccomp probe).

systemd builds the filter of ``companiond.service`` from ``SystemCallFilter=@system-service`` minus
``~@privileged @resources``, with ``SystemCallErrorNumber=EPERM``. This script builds the same
filter with libseccomp (the library systemd uses), installs it on itself, then does what the
daemon's perception does: imports numpy and numba, compiles or loads the kernels, and detects a
rendered pole from a worker thread. Prints one JSON line; exit 0 when the detection worked.

Usage: python seccomp_probe.py SYSCALL [SYSCALL ...]   (the allowed system call names)
"""

from __future__ import annotations

import ctypes
import errno
import json
import sys


def install_filter(allowed: list[str]) -> int:
    """Install an allow-list filter: every other system call fails with EPERM."""
    lib = ctypes.CDLL("libseccomp.so.2", use_errno=True)
    lib.seccomp_init.restype = ctypes.c_void_p
    lib.seccomp_init.argtypes = [ctypes.c_uint32]
    lib.seccomp_syscall_resolve_name.argtypes = [ctypes.c_char_p]
    lib.seccomp_rule_add.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int, ctypes.c_uint]
    lib.seccomp_load.argtypes = [ctypes.c_void_p]
    act_allow = 0x7FFF0000
    act_errno = 0x00050000 | errno.EPERM
    ctx = lib.seccomp_init(act_errno)
    if not ctx:
        raise OSError("seccomp_init failed")
    n = 0
    for name in allowed:
        nr = lib.seccomp_syscall_resolve_name(name.encode())
        if nr < 0:
            continue  # not a system call on this architecture
        if lib.seccomp_rule_add(ctx, act_allow, nr, 0) == 0:
            n += 1
    rc = lib.seccomp_load(ctx)
    if rc != 0:
        raise OSError(-rc, "seccomp_load failed")
    return n


def main() -> int:
    allowed = sys.argv[1:]
    n = install_filter(allowed)
    import os

    denied = {}
    for what, call in (
        ("setpriority", lambda: os.setpriority(os.PRIO_PROCESS, 0, 0)),
        ("sched_setaffinity", lambda: os.sched_setaffinity(0, os.sched_getaffinity(0))),
        ("chown", lambda: os.chown("/", 0, 0)),
    ):
        try:
            call()
            denied[what] = "allowed"
        except PermissionError:
            denied[what] = "EPERM"
        except OSError as exc:
            denied[what] = errno.errorcode.get(exc.errno or 0, str(exc))
    from concurrent.futures import ThreadPoolExecutor

    import numpy as np

    from companiond.config.perception import PerceptionConfig
    from companiond.core.perception.detector import Detector
    from companiond.sim.render import DepthNoise, DepthRenderer, render_rig
    from companiond.sim.scene import Pole, Scene

    cfg = PerceptionConfig()
    renderers = [DepthRenderer(c) for c in cfg.cameras]
    scene = Scene(pole=Pole(radius_m=0.25, height_m=8.0))
    frames = render_rig(
        scene,
        cfg,
        -2.0,
        0.0,
        -3.0,
        0.0,
        0.0,
        0.0,
        5.0,
        np.random.default_rng(1),
        DepthNoise(),
        renderers,
    )
    det = Detector(cfg)
    with ThreadPoolExecutor(max_workers=1) as pool:  # as the daemon runs it
        obs = pool.submit(det.detect, frames).result()
    print(
        json.dumps(
            {
                "rules": n,
                "detected": bool(obs.detected),
                "range_m": round(float(obs.range_m), 3),
                "probes": denied,
            }
        )
    )
    return 0 if obs.detected and abs(obs.range_m - 2.0) < 0.05 else 1


if __name__ == "__main__":
    sys.exit(main())
