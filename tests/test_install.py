"""The wheel is a working tool: built, installed into a fresh venv, run from an empty folder.

pip installs the wheel with ``--no-deps`` into a new venv whose site-packages also sees this venv's
(one ``.pth`` line, so the dependencies need not be fetched again), so what is checked is the
wheel's own contents: its modules, its package data and its entry point. Nothing is fetched
(``--no-index``, ``--no-build-isolation``) and everything is made in one temporary folder that is
removed at the end.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import venv
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

import companiond

ROOT = Path(__file__).resolve().parents[1]
# What the build reads: the rest of the checkout (docs, tests, .venv) must not matter.
BUILD_INPUTS = ("pyproject.toml", "README.md", "companiond", "config", "sitl_fixtures")
DATA_FOLDERS = ("config", "sitl_fixtures")  # shipped as companiond/_data/<folder>/...
TIMEOUT_S = 600.0

pytestmark = pytest.mark.slow


@dataclass(frozen=True)
class Installed:
    """The built wheel and the fresh venv it is installed in."""

    wheel: Path
    venv: Path
    site: Path  # the fresh venv's site-packages
    work: Path  # an empty folder to run commands from
    env: dict[str, str]

    def run(self, *args: str) -> subprocess.CompletedProcess[str]:
        """``companiond ARGS`` of the fresh venv, run in the empty folder."""
        return _run([str(self.venv / "bin" / "companiond"), *args], cwd=self.work, env=self.env)


def _run(
    cmd: list[str], cwd: Path, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(
        cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=TIMEOUT_S, check=False
    )
    assert proc.returncode == 0, f"{cmd} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}"
    return proc


def _prime_numba_cache(site: Path) -> None:
    """Copy this checkout's numba cache beside the installed modules, stamped alike.

    numba keys its cache on the source file's mtime and size, and compiling every kernel again
    takes tens of seconds; the modules are the same bytes, so the kernels load instead. A kernel
    without a cache here is compiled as on a user's first run.
    """
    src_pkg = Path(companiond.__file__).resolve().parent
    dst_pkg = site / "companiond"
    for cached in src_pkg.glob("**/__pycache__/*.nb[ic]"):
        src_py = cached.parent.parent / (cached.name.split(".")[0] + ".py")
        dst_py = dst_pkg / src_py.relative_to(src_pkg)
        if not (src_py.is_file() and dst_py.is_file()):
            continue
        if src_py.read_bytes() != dst_py.read_bytes():
            continue
        dst_cache = dst_py.parent / "__pycache__"
        dst_cache.mkdir(exist_ok=True)
        shutil.copy2(cached, dst_cache / cached.name)
        st = src_py.stat()
        os.utime(dst_py, ns=(st.st_atime_ns, st.st_mtime_ns))


@pytest.fixture(scope="module")
def installed() -> Iterator[Installed]:
    """Build the wheel from a copy of the build inputs, install it into a fresh venv."""
    with tempfile.TemporaryDirectory(prefix="companiond-install-") as tmp:
        base = Path(tmp)
        src = base / "src"
        src.mkdir()
        ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
        for name in BUILD_INPUTS:
            p = ROOT / name
            if p.is_dir():
                shutil.copytree(p, src / name, symlinks=True, ignore=ignore)
            else:
                shutil.copy2(p, src / name)
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
        env["PYTHONNOUSERSITE"] = "1"
        env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
        pip = [sys.executable, "-m", "pip"]
        offline = ["-q", "--no-deps", "--no-index", "--no-cache-dir"]
        dist = base / "dist"
        _run(
            [*pip, "wheel", *offline, "--no-build-isolation", "-w", str(dist), str(src)], base, env
        )
        (wheel,) = dist.glob("companiond-*.whl")
        target = base / "venv"
        venv.EnvBuilder(with_pip=False).create(target)
        python = str(target / "bin" / "python")
        where = "import sysconfig; print(sysconfig.get_path('purelib'))"
        site = Path(_run([python, "-c", where], base, env).stdout.strip())
        # a path line, not "import site": this venv's .pth files (the editable install's among
        # them) are not run, so companiond comes from the wheel alone
        dev = dict.fromkeys(sysconfig.get_path(k) for k in ("purelib", "platlib"))
        (site / "dev-deps.pth").write_text("".join(f"{p}\n" for p in dev), encoding="utf-8")
        _run([*pip, "--python", python, "install", *offline, str(wheel)], base, env)
        _prime_numba_cache(site)
        work = base / "work"
        work.mkdir()
        yield Installed(wheel, target, site, work, env)


def test_wheel_contents(installed: Installed) -> None:
    """Every file under config/ and sitl_fixtures/ is in the wheel as companiond/_data/..., and the
    wheel's version is ``companiond.__version__``."""
    with zipfile.ZipFile(installed.wheel) as z:
        names = set(z.namelist())
    for folder in DATA_FOLDERS:
        for p in (ROOT / folder).rglob("*"):
            if p.is_file():
                rel = p.relative_to(ROOT).as_posix()
                assert f"companiond/_data/{rel}" in names, f"{rel} is not in the wheel"
    assert installed.wheel.name.startswith(f"companiond-{companiond.__version__}-")


def test_installed_package_is_the_wheels(installed: Installed) -> None:
    """From an empty folder the fresh venv imports companiond from its own site-packages, reads
    its data there, and reports one version (metadata and ``__version__`` agree)."""
    code = (
        "import importlib.metadata as m, companiond, companiond.resources as r; "
        "print(companiond.__file__); print(r.data_path()); "
        "print(m.version('companiond'), companiond.__version__)"
    )
    out = _run(
        [str(installed.venv / "bin" / "python"), "-c", code], cwd=installed.work, env=installed.env
    ).stdout.split("\n")
    assert Path(out[0]).is_relative_to(installed.site)
    assert Path(out[1]) == installed.site / "companiond" / "_data"
    assert out[2] == f"{companiond.__version__} {companiond.__version__}"
    assert installed.run("--version").stdout.strip() == f"companiond {companiond.__version__}"


def test_sitl_flies_the_default_scenario_from_an_empty_folder(installed: Installed) -> None:
    """``companiond sitl`` (the default scenario, sped up) flies from an empty folder: exit 0, the
    summary of paper-sim with detections, and the logs under ./logs."""
    out = installed.run("sitl", "--speedup", "10", "--json").stdout
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["scenario"] == "paper-sim"
    assert summary["duration_s"] > 60.0
    assert summary["detections"] > 0  # frames were rendered from the shipped scene and detected
    assert "MAN" in summary["time_in_state_s"]
    for key in ("daemon_log", "sim_log"):
        log = installed.work / summary[key]
        assert log.is_file() and log.is_relative_to(installed.work / "logs")


def test_coverage_runs_the_shipped_rig_from_an_empty_folder(installed: Installed) -> None:
    """``companiond coverage`` (a coarse grid) analyses the paper rigs and the shipped
    config/companiond.yaml rig from an empty folder and writes its report there."""
    proc = installed.run(
        "coverage", "--step-rq", "1", "--step-dh", "1", "--pitch", "0", "--out", "cov", "--json"
    )
    rigs = [r["rig"] for r in json.loads(proc.stdout)["rigs"]]
    assert rigs == ["paper-single", "paper-dual", "config-companiond"]
    assert (installed.work / "cov" / "coverage.html").is_file()
