"""The package layering (house rule 1), checked on the source with ``ast``, never by importing it.

Rules, each a test below:

1. ``companiond/core`` and ``companiond/config`` import nothing from ``companiond.adapters``,
   ``companiond.service``, ``companiond.sim``, ``companiond.tools``, ``companiond.commands`` or
   ``companiond.testing``, at any scope (module level, inside functions, under
   ``if TYPE_CHECKING:``, or through ``importlib.import_module("...")`` / ``__import__("...")``
   with a literal name).
2. ``companiond/core`` and ``companiond/config`` are pure: they do not import ``asyncio``,
   ``socket``, ``selectors``, ``ssl``, ``subprocess`` or ``threading``, and do not reference a
   clock: ``time.time``, ``time.monotonic``, ``time.perf_counter``, ``time.process_time`` (and
   their ``_ns`` forms), ``time.clock_gettime``, ``time.sleep``, ``datetime.now``,
   ``datetime.utcnow``, ``datetime.today``, ``date.today``. Aliases are followed (``import time
   as t; t.monotonic()``, ``from datetime import datetime as D; D.now()``), importing such a
   function by name (``from time import monotonic``) is itself a violation, and a bare reference
   (``clock=time.monotonic``) counts as much as a call: time is passed in.
3. ``companiond/adapters`` does not import ``companiond.service``, ``companiond.commands`` or
   ``companiond.tools`` (any scope).
4. ``companiond/service`` does not import ``companiond.commands`` or ``companiond.tools`` (any
   scope). It may import ``companiond.sim`` only lazily, i.e. inside a function body (the
   camera-source factory that builds the scene-rendering source), never at module or class level;
   an ``if TYPE_CHECKING:`` import at module level is module level and is not allowed either.

Relative imports are resolved against the importing module. The checker itself is tested on
synthetic sources so that a rule that can never fire would fail here.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "companiond"

UPPER_LAYERS = (
    "companiond.adapters",
    "companiond.service",
    "companiond.sim",
    "companiond.tools",
    "companiond.commands",
    "companiond.testing",
)
IMPURE_MODULES = ("asyncio", "socket", "selectors", "ssl", "subprocess", "threading")
_TIME_FNS = (
    "time",
    "time_ns",
    "monotonic",
    "monotonic_ns",
    "perf_counter",
    "perf_counter_ns",
    "process_time",
    "process_time_ns",
    "clock_gettime",
    "clock_gettime_ns",
    "sleep",
)
CLOCK_READS = frozenset(
    [f"time.{f}" for f in _TIME_FNS]
    + [f"datetime.datetime.{f}" for f in ("now", "utcnow", "today")]
    + ["datetime.date.today"]
)


@dataclass(frozen=True)
class ImportRef:
    """One imported dotted name, where it is, and whether it sits inside a function body."""

    path: Path
    lineno: int
    target: str  # fully qualified, e.g. "companiond.sim.scene.Scene" or "asyncio"
    in_function: bool
    source: str  # the statement as written, for the report

    def __str__(self) -> str:
        scope = "function" if self.in_function else "module"
        return f"{self.path.relative_to(ROOT)}:{self.lineno}: {self.source} ({scope} level)"


def module_name(path: Path) -> tuple[str, bool]:
    """The dotted module name of a file under ROOT and whether it is a package ``__init__``."""
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    is_pkg = parts[-1] == "__init__"
    if is_pkg:
        parts.pop()
    return ".".join(parts), is_pkg


def _resolve_relative(mod: str, is_pkg: bool, level: int, name: str | None) -> str:
    """``from ..x import y`` inside ``mod``: the absolute module the statement names."""
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join([*base, name] if name else base)


class _ImportCollector(ast.NodeVisitor):
    """Collects every import (statements and literal dynamic imports) with its scope."""

    def __init__(self, path: Path, mod: str, is_pkg: bool) -> None:
        self.path, self.mod, self.is_pkg = path, mod, is_pkg
        self.depth = 0  # function nesting
        self.refs: list[ImportRef] = []

    def _add(self, node: ast.AST, target: str) -> None:
        src = ast.unparse(node).splitlines()[0]
        lineno = getattr(node, "lineno", 0)
        self.refs.append(ImportRef(self.path, lineno, target, self.depth > 0, src))

    def _function(self, node: ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda) -> None:
        self.depth += 1
        self.generic_visit(node)
        self.depth -= 1

    visit_FunctionDef = _function
    visit_AsyncFunctionDef = _function
    visit_Lambda = _function

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self._add(node, alias.name)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level:
            base = _resolve_relative(self.mod, self.is_pkg, node.level, node.module)
        else:
            base = node.module or ""
        for alias in node.names:
            # "from companiond import sim" names companiond.sim; "from x.y import Z" -> x.y.Z
            self._add(node, f"{base}.{alias.name}" if alias.name != "*" else base)

    def visit_Call(self, node: ast.Call) -> None:
        func = node.func
        name = (
            func.attr
            if isinstance(func, ast.Attribute)
            else func.id
            if isinstance(func, ast.Name)
            else ""
        )
        if (
            name in ("import_module", "__import__")
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            self._add(node, node.args[0].value)
        self.generic_visit(node)


def collect_imports(source: str, path: Path, mod: str, is_pkg: bool = False) -> list[ImportRef]:
    """Every import in ``source`` (the module ``mod`` at ``path``)."""
    coll = _ImportCollector(path, mod, is_pkg)
    coll.visit(ast.parse(source, filename=str(path)))
    return coll.refs


def _matches(target: str, prefixes: tuple[str, ...]) -> bool:
    return any(target == p or target.startswith(p + ".") for p in prefixes)


def _dotted(node: ast.expr) -> list[str] | None:
    """``a.b.c`` as ["a", "b", "c"]; None for anything that is not a plain name chain."""
    parts: list[str] = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    parts.append(node.id)
    return parts[::-1]


def clock_reads(source: str, path: Path) -> list[str]:
    """Clock references in ``source`` as ``file:line: name`` strings (aliases followed)."""
    tree = ast.parse(source, filename=str(path))
    rel = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    aliases: dict[str, str] = {}  # local name -> fully qualified module/class it is bound to
    found: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.asname:
                    aliases[a.asname] = a.name
                else:
                    top = a.name.split(".")[0]
                    aliases[top] = top
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for a in node.names:
                full = f"{node.module}.{a.name}"
                aliases[a.asname or a.name] = full
                if full in CLOCK_READS:
                    found.append(f"{rel}:{node.lineno}: {ast.unparse(node)}")
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute):
            continue
        parts = _dotted(node)
        if not parts or parts[0] not in aliases:
            continue
        full = ".".join([aliases[parts[0]], *parts[1:]])
        if full in CLOCK_READS:
            found.append(f"{rel}:{node.lineno}: {ast.unparse(node)}")
    return sorted(set(found))


def package_files(*subpackages: str) -> list[Path]:
    """The ``.py`` files under ``companiond/<sub>`` (sorted), excluding caches."""
    files: list[Path] = []
    for sub in subpackages:
        files.extend(p for p in (PKG / sub).rglob("*.py") if "__pycache__" not in p.parts)
    return sorted(files)


def imports_of(*subpackages: str) -> Iterator[ImportRef]:
    """Every import of every module under the given subpackages."""
    for path in package_files(*subpackages):
        mod, is_pkg = module_name(path)
        yield from collect_imports(path.read_text(encoding="utf-8"), path, mod, is_pkg)


def _report(refs: list[ImportRef]) -> str:
    return "\n".join(dict.fromkeys(str(r) for r in refs))  # one line per statement


# -- the rules on the real tree --------------------------------------------------------------------


def test_tree_is_found() -> None:
    """The walker sees the layers' modules (an empty glob would make every rule pass vacuously)."""
    for sub, must in (
        ("core", "core/flight.py"),
        ("config", "config/schema.py"),
        ("adapters", "adapters/cameras.py"),
        ("service", "service/controller.py"),
    ):
        assert PKG / must in package_files(sub)
    assert len(package_files("core", "config")) >= 10


@pytest.mark.parametrize("sub", ["core", "config"])
def test_pure_layers_import_no_upper_layer(sub: str) -> None:
    """core and config import nothing from adapters/service/sim/tools/commands/testing."""
    bad = [r for r in imports_of(sub) if _matches(r.target, UPPER_LAYERS)]
    assert not bad, "upward imports:\n" + _report(bad)


@pytest.mark.parametrize("sub", ["core", "config"])
def test_pure_layers_import_no_io_modules(sub: str) -> None:
    """core and config import no asyncio, socket or other I/O and concurrency modules."""
    bad = [r for r in imports_of(sub) if _matches(r.target, IMPURE_MODULES)]
    assert not bad, "I/O imports in a pure layer:\n" + _report(bad)


@pytest.mark.parametrize("sub", ["core", "config"])
def test_pure_layers_read_no_clock(sub: str) -> None:
    """core and config never reference time.time/monotonic/..., datetime.now or date.today."""
    bad: list[str] = []
    for path in package_files(sub):
        bad.extend(clock_reads(path.read_text(encoding="utf-8"), path))
    assert not bad, "clock reads in a pure layer:\n" + "\n".join(bad)


def test_adapters_do_not_import_service_commands_tools() -> None:
    """adapters import nothing from service, commands or tools, at any scope."""
    forbidden = ("companiond.service", "companiond.commands", "companiond.tools")
    bad = [r for r in imports_of("adapters") if _matches(r.target, forbidden)]
    assert not bad, "adapters import upward:\n" + _report(bad)


def test_service_does_not_import_commands_tools() -> None:
    """service imports nothing from commands or tools, at any scope."""
    forbidden = ("companiond.commands", "companiond.tools")
    bad = [r for r in imports_of("service") if _matches(r.target, forbidden)]
    assert not bad, "service imports upward:\n" + _report(bad)


def test_service_imports_sim_only_lazily() -> None:
    """service imports companiond.sim only inside a function (the camera-source factory)."""
    bad = [
        r
        for r in imports_of("service")
        if _matches(r.target, ("companiond.sim",)) and not r.in_function
    ]
    assert not bad, "module-level sim imports in service:\n" + _report(bad)


# -- the checker can fail ------------------------------------------------------------------------

_FAKE = ROOT / "companiond" / "service" / "fake.py"


def test_checker_flags_module_level_and_allows_function_level_sim_import() -> None:
    """A module-level sim import is flagged at module level; one inside a def is function level."""
    src = (
        "from typing import TYPE_CHECKING\n"
        "from companiond.sim.scene import Scene\n"
        "if TYPE_CHECKING:\n"
        "    from companiond import sim\n"
        "def make_source():\n"
        "    from companiond.sim import render\n"
        "    return render\n"
    )
    refs = [
        r
        for r in collect_imports(src, _FAKE, "companiond.service.fake")
        if _matches(r.target, ("companiond.sim",))
    ]
    assert [(r.lineno, r.in_function) for r in refs] == [(2, False), (4, False), (6, True)]


def test_checker_resolves_relative_and_dynamic_imports() -> None:
    """Relative imports resolve against the module; literal import_module/__import__ count."""
    src = (
        "import importlib\n"
        "from ..service import controller\n"
        "from . import laws\n"
        "from .. import tools\n"
        "def f():\n"
        "    return importlib.import_module('companiond.testing.kinematic'), __import__('socket')\n"
    )
    refs = collect_imports(src, _FAKE, "companiond.core.control.x")
    targets = [r.target for r in refs]
    assert targets == [
        "importlib",
        "companiond.core.service.controller",
        "companiond.core.control.laws",
        "companiond.core.tools",
        "companiond.testing.kinematic",
        "socket",
    ]
    # from the core package itself one level up is companiond
    refs2 = collect_imports("from ..service import x\n", _FAKE, "companiond.core", is_pkg=True)
    assert [r.target for r in refs2] == ["companiond.service.x"]
    assert _matches("companiond.service.x", UPPER_LAYERS)
    assert not _matches("companiond.services_extra", ("companiond.service",))


def test_checker_flags_clock_reads_through_aliases() -> None:
    """time.monotonic, aliased modules/classes and by-name imports are flagged; others are not."""
    src = (
        "import time\n"
        "import time as _t\n"
        "import datetime as dt\n"
        "from datetime import datetime as D, timedelta\n"
        "from time import perf_counter\n"
        "a = time.monotonic()\n"
        "b = _t.time\n"
        "c = dt.datetime.now()\n"
        "d = D.utcnow()\n"
        "e = dt.date.today()\n"
        "f = timedelta(seconds=1)\n"
        "g = time.strftime\n"
    )
    found = clock_reads(src, _FAKE)
    lines = sorted(int(s.split(":")[1]) for s in found)
    assert lines == [5, 6, 7, 8, 9, 10]
