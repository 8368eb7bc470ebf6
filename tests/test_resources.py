"""Shipped data found through the package, names resolved, paths kept, missing extras named."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from companiond import cli, resources
from companiond.errors import CompaniondError, UsageError

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("folder", ["config", "sitl_fixtures"])
def test_package_data_is_the_checkouts_folders(folder: str) -> None:
    """companiond/_data/<folder> holds exactly the files of the top-level <folder>, byte for byte
    (one copy in git: the package reads the same files)."""
    top = sorted(p.relative_to(ROOT / folder) for p in (ROOT / folder).rglob("*") if p.is_file())
    data = resources.data_path(folder)
    shipped = sorted(p.relative_to(data) for p in data.rglob("*") if p.is_file())
    assert shipped == top and top
    for rel in top:
        assert (data / rel).read_bytes() == (ROOT / folder / rel).read_bytes()


def test_named_folders_and_configs() -> None:
    """The helpers name the shipped scenarios, scenes, logs and both example configs."""
    assert "paper-sim" in resources.shipped_names(resources.scenarios_dir(), ".yaml")
    assert "pole-crossarm-wires" in resources.shipped_names(resources.scenes_dir(), ".yaml")
    assert resources.shipped_names(resources.logs_dir(), ".tlog") == [
        "sample-breach",
        "sample-truncated",
    ]
    for name in ("companiond.yaml", "sitl.yaml"):
        assert resources.config_path(name).is_file()


def test_a_bare_name_resolves_a_path_is_kept(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``paper-sim`` names the shipped file; an existing file of that name in the current folder,
    anything with a suffix or a directory part is the user's path, taken as it is."""
    monkeypatch.chdir(tmp_path)
    folder = resources.scenarios_dir()
    assert resources.resolve("paper-sim", folder, ".yaml") == folder / "paper-sim.yaml"
    assert resources.resolve("nope", folder, ".yaml") == folder / "nope.yaml"  # caller reports
    for given in ("paper-sim.yaml", "sub/paper-sim", "./paper-sim", "/abs/paper-sim"):
        assert resources.resolve(given, folder, ".yaml") == Path(given)
    (tmp_path / "paper-sim").write_text("mine", encoding="utf-8")
    assert resources.resolve("paper-sim", folder, ".yaml") == Path("paper-sim")


def test_is_shipped(tmp_path: Path) -> None:
    """Files of the package data are shipped (never written next to); others are not."""
    assert resources.is_shipped(resources.logs_dir() / "sample-breach.jsonl")
    assert not resources.is_shipped(tmp_path / "sample-breach.jsonl")


def test_data_outside_the_filesystem_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A package kept in a zip archive (relative scene paths cannot work) is a clear error."""
    archive = tmp_path / "pkg.zip"
    with zipfile.ZipFile(archive, "w") as z:
        z.writestr("companiond/_data/__init__.py", "")
    monkeypatch.setattr(
        resources.resources, "files", lambda _pkg: zipfile.Path(archive, "companiond/_data/")
    )
    with pytest.raises(CompaniondError, match="not on the filesystem"):
        resources.data_path("config")


def test_require_extra_names_the_extra() -> None:
    """A missing module is one UsageError line naming the pip extra; installed ones pass."""
    resources.require_extra("tools", "x", ("json", "yaml"))
    with pytest.raises(UsageError) as err:
        resources.require_extra("tools", "the thing", ("json", "no_such_module_xyz"))
    (line,) = err.value.report_lines()
    assert line.startswith("the thing needs no_such_module_xyz, not installed")
    assert line.endswith("pip install 'companiond[tools]'")


def _without(monkeypatch: pytest.MonkeyPatch, *names: str) -> None:
    """Make ``names`` look uninstalled to require_extra."""
    real = resources.importlib.util.find_spec
    monkeypatch.setattr(
        resources.importlib.util,
        "find_spec",
        lambda name, *a: None if name in names else real(name, *a),
    )


def test_coverage_without_the_tools_extra_is_one_clear_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """On a flight install (no shapely/matplotlib) coverage exits 2 with one line naming
    companiond[tools], before writing anything."""
    _without(monkeypatch, "shapely", "matplotlib")
    rc = cli.main(["coverage", "--out", str(tmp_path / "cov")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "shapely, matplotlib" in err[0] and "pip install 'companiond[tools]'" in err[0]
    assert not (tmp_path / "cov").exists()


def test_review_without_matplotlib_needs_no_plots(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Without matplotlib review's plots ask for companiond[tools]; --no-plots still reviews."""
    _without(monkeypatch, "matplotlib")
    assert cli.main(["review", "sample-breach"]) == 2
    err = capsys.readouterr().err
    assert "--no-plots" in err and "companiond[tools]" in err
    assert cli.main(["review", "sample-breach", "--no-plots"]) == 0
    assert "sample-breach.jsonl" in capsys.readouterr().out


def test_review_of_a_missing_log_says_so_before_a_missing_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Without matplotlib a log that is not there is reported as missing, not as an extra."""
    _without(monkeypatch, "matplotlib")
    assert cli.main(["review", str(tmp_path / "nope.jsonl")]) == 2
    err = capsys.readouterr().err
    assert "no such file" in err and "companiond[tools]" not in err
