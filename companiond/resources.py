"""Where the shipped data is: SITL scenarios and scenes, sample logs and the example configs.

They ship inside the package, in :mod:`companiond._data`, and are found with
:mod:`importlib.resources`, so every command works from any folder, installed from a wheel as from
a source checkout (where ``companiond/_data/sitl_fixtures`` and ``companiond/_data/config`` are
symlinks to the top-level ``sitl_fixtures/`` and ``config/``). The rule for every argument that
may name shipped data: an existing path, or anything with a directory part or a suffix, is the
user's path and is taken as it is; a bare name (``paper-sim``) names a shipped file.

Also here: :func:`require_extra`, the one check that the optional dependencies a command needs
(``pip install 'companiond[tools]'``) are installed.
"""

from __future__ import annotations

import importlib.util
from importlib import resources
from pathlib import Path

from companiond.errors import CompaniondError, UsageError

DATA_PACKAGE = "companiond._data"


def data_path(*parts: str) -> Path:
    """The filesystem path of a shipped file or folder (``data_path("config", "sitl.yaml")``).

    Scenario files name their scene by a relative path (``../scenes/paper-sim.yaml``), so the data
    must be real files: an install that keeps the package in a zip archive is refused by name.
    """
    root = resources.files(DATA_PACKAGE)
    if not isinstance(root, Path):
        raise CompaniondError(
            f"companiond's data ({DATA_PACKAGE}) is not on the filesystem ({root!r}): "
            "install companiond from a wheel with pip, not as a zip archive"
        )
    return root.joinpath(*parts)


def scenarios_dir() -> Path:
    """The shipped SITL scenarios (``<name>.yaml``, docs/sitl.md)."""
    return data_path("sitl_fixtures", "scenarios")


def scenes_dir() -> Path:
    """The shipped scene files (``<name>.yaml``)."""
    return data_path("sitl_fixtures", "scenes")


def logs_dir() -> Path:
    """The shipped sample logs of the review tool (``<name>.jsonl`` with ``.tlog`` beside)."""
    return data_path("sitl_fixtures", "logs")


def config_path(name: str) -> Path:
    """A shipped example config: ``companiond.yaml`` (flight) or ``sitl.yaml`` (the SITL base)."""
    return data_path("config", name)


def resolve(name_or_path: str | Path, folder: Path, suffix: str) -> Path:
    """``paper-sim`` -> ``folder/paper-sim<suffix>``; a path (existing, or with a directory part or
    a suffix) is returned as it is. The result may not exist: the caller says what is available."""
    p = Path(name_or_path)
    if p.exists() or p.suffix or "/" in str(name_or_path):
        return p
    return folder / f"{p.name}{suffix}"


def scene_path(name_or_path: str | Path) -> Path:
    """A scene file: a shipped scene's name (``paper-sim``) in :func:`scenes_dir`, or the path."""
    return resolve(name_or_path, scenes_dir(), ".yaml")


def shipped_names(folder: Path, suffix: str) -> list[str]:
    """The bare names of the shipped files in ``folder`` that end with ``suffix``, sorted."""
    return sorted(p.name[: -len(suffix)] for p in folder.glob(f"*{suffix}") if p.is_file())


def is_shipped(path: Path) -> bool:
    """True when ``path`` lies inside the package data (never write next to it), also where the
    data folders are symlinks (a source checkout)."""
    root = data_path()
    roots = [root, *(p for p in root.iterdir() if p.is_dir())]
    target = path.resolve()
    return any(target.is_relative_to(r.resolve()) for r in roots)


def require_extra(extra: str, what: str, modules: tuple[str, ...]) -> None:
    """Raise a one-line :class:`UsageError` naming the extra to install when a module is missing.

    The flight install (``pip install companiond``) leaves out what only the analysis tools need;
    ``what`` names the work that needs ``modules`` (``"the coverage analysis"``).
    """
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        them = "them" if len(missing) > 1 else "it"
        raise UsageError(
            f"{what} needs {', '.join(missing)}, not installed (a flight install leaves {them} "
            f"out): pip install 'companiond[{extra}]'"
        )
