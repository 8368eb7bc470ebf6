"""The package layering, checked on the source with ``ast``, never by importing it.

Each package of ``companiond`` may import only the packages below it (any scope: module level,
inside functions, under ``if TYPE_CHECKING:``, or through ``importlib.import_module("...")`` /
``__import__("...")`` with a literal name). :data:`ALLOWED` is the table, one row per package;
docs/architecture.md draws it:

    cli         -> commands and everything below
    commands    -> tools, service, sim, testing, adapters, controller, core, config, errors
    tools       -> service, sim, testing, adapters, controller, core, config, errors
    service     -> adapters, controller, core, config, errors
    sim         -> testing, adapters, controller, core, config, errors
    testing     -> adapters, controller, core, config, errors
    adapters    -> controller, core, config, errors
    controller  -> core, config, errors
    core        -> config, errors
    config      -> errors
    errors      -> nothing
    resources   -> errors (the shipped data; every layer above controller may read it)

The pure layers (``core``, ``config``, ``controller``) also import no I/O or concurrency module
(``asyncio``, ``socket``, ``selectors``, ``ssl``, ``subprocess``, ``threading``) and reference no
clock (``time.time``, ``time.monotonic``, ``time.perf_counter``, ..., ``datetime.now``,
``date.today``; aliases followed, a by-name import counts, a bare reference counts as a call):
time is passed in. MAVLink is encoded and decoded only in ``adapters/mavlink``: nowhere else calls
a pymavlink ``*_send``/``*_encode`` method or writes a SET_POSITION_TARGET type mask as a literal.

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

_BASE = ("errors", "config")
_IO = ("resources", *_BASE)  # the shipped data (a filesystem read): not for the pure layers
ALLOWED: dict[str, tuple[str, ...]] = {
    "_data": (),
    "errors": (),
    "resources": ("errors",),
    "config": ("errors",),
    "core": _BASE,
    "controller": ("core", *_BASE),
    "adapters": ("controller", "core", *_IO),
    "testing": ("adapters", "controller", "core", *_IO),
    "sim": ("testing", "adapters", "controller", "core", *_IO),
    "service": ("adapters", "controller", "core", *_IO),
    "tools": ("service", "sim", "testing", "adapters", "controller", "core", *_IO),
    "commands": ("tools", "service", "sim", "testing", "adapters", "controller", "core", *_IO),
    "cli": ("commands", "tools", "service", "sim", "testing", "adapters", "controller", "core",
            *_IO),
}  # fmt: skip
PURE = ("core", "config", "controller")
_ROOT_MODULES = {
    "__init__": "cli",
    "__main__": "cli",
    "cli": "cli",
    "errors": "errors",
    "resources": "resources",
}


def package_of(path: Path) -> str:
    """The row of :data:`ALLOWED` a file belongs to (its first folder, or its root module)."""
    rel = path.relative_to(PKG)
    if len(rel.parts) == 1:
        return _ROOT_MODULES[rel.stem]
    return rel.parts[0]


def every_module() -> list[Path]:
    """Every ``.py`` file of the package."""
    return sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def layer_violations(path: Path, refs: list[ImportRef]) -> list[ImportRef]:
    """Imports of ``companiond`` packages that the file's row does not allow."""
    own = package_of(path)
    allowed = {own, *ALLOWED[own]}
    bad = []
    for r in refs:
        parts = r.target.split(".")
        if parts[0] != "companiond" or len(parts) == 1:
            continue
        target = parts[1]
        if target in ("__version__",):
            continue  # the version lives in the package root
        if target not in allowed:
            bad.append(r)
    return bad


def test_tree_is_found() -> None:
    """The walker sees every package of the table (an empty glob would pass vacuously)."""
    found = {package_of(p) for p in every_module()}
    assert found == set(ALLOWED), f"packages without a row, or rows without a package: {found}"
    assert len(package_files("core", "config")) >= 10


def test_every_package_imports_only_what_is_below_it() -> None:
    """Every module of every package imports only the packages its row of ALLOWED names."""
    bad: list[ImportRef] = []
    for path in every_module():
        mod, is_pkg = module_name(path)
        refs = collect_imports(path.read_text(encoding="utf-8"), path, mod, is_pkg)
        bad.extend(layer_violations(path, refs))
    assert not bad, "imports against the layering:\n" + _report(bad)


@pytest.mark.parametrize("sub", PURE)
def test_pure_layers_import_no_io_modules(sub: str) -> None:
    """core, config and controller import no asyncio, socket or other I/O/concurrency modules."""
    bad = [r for r in imports_of(sub) if _matches(r.target, IMPURE_MODULES)]
    assert not bad, "I/O imports in a pure layer:\n" + _report(bad)


@pytest.mark.parametrize("sub", PURE)
def test_pure_layers_read_no_clock(sub: str) -> None:
    """core, config and controller never reference time.time/monotonic/..., datetime.now."""
    bad: list[str] = []
    for path in package_files(sub):
        bad.extend(clock_reads(path.read_text(encoding="utf-8"), path))
    assert not bad, "clock reads in a pure layer:\n" + "\n".join(bad)


_MAVLINK_HOME = PKG / "adapters" / "mavlink"
# SET_POSITION_TARGET_LOCAL_NED type masks people copy by hand (velocity + yaw rate and friends)
_MASK_LITERALS = {0x05C7, 0x0DC7, 0x0DF8, 0x09F8, 0x0FF8, 0x0BC7}


def mavlink_by_hand(source: str, path: Path) -> list[str]:
    """Hand-made MAVLink in ``source``: a pymavlink ``*_send``/``*_encode`` call, or a literal
    SET_POSITION_TARGET type mask written in hexadecimal."""
    tree = ast.parse(source, filename=str(path))
    rel = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            name = node.func.attr
            base = node.func.value
            on_mav = (isinstance(base, ast.Attribute) and base.attr == "mav") or (
                isinstance(base, ast.Name) and base.id in ("mav", "mavlink2", "mavutil")
            )
            if on_mav and (name.endswith("_send") or name.endswith("_encode")):
                found.append(f"{rel}:{node.lineno}: {ast.unparse(node.func)}")
        if (
            isinstance(node, ast.Constant)
            and type(node.value) is int
            and node.value in _MASK_LITERALS
        ):
            seg = ast.get_source_segment(source, node) or ""
            if seg.lower().startswith("0x"):
                found.append(f"{rel}:{node.lineno}: {seg}")
    return found


def test_mavlink_is_encoded_only_in_the_mavlink_adapter() -> None:
    """Outside adapters/mavlink no module encodes MAVLink by hand (``mav.x_send(...)``,
    ``mav.x_encode(...)``) or writes a type mask as a literal: the codec and pymavlink do."""
    bad: list[str] = []
    for path in every_module():
        if path.is_relative_to(_MAVLINK_HOME):
            continue
        bad.extend(mavlink_by_hand(path.read_text(encoding="utf-8"), path))
    assert not bad, "MAVLink by hand outside adapters/mavlink:\n" + "\n".join(bad)


# -- the checker can fail ------------------------------------------------------------------------

_FAKE = ROOT / "companiond" / "service" / "fake.py"


def test_checker_sees_every_scope_of_an_import() -> None:
    """Module-level, TYPE_CHECKING and function-level imports are all collected, with their scope,
    and each is a violation where the table forbids it."""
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
    assert len(layer_violations(_FAKE, refs)) == 3  # service may not import sim at any scope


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
    assert not _matches("companiond.services_extra", ("companiond.service",))
    core_file = PKG / "core" / "x.py"
    assert [r.target for r in layer_violations(core_file, refs2)] == ["companiond.service.x"]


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


def test_checker_flags_mavlink_by_hand() -> None:
    """``mav.heartbeat_send``, ``self.endpoint.mav.x_send`` and a hex type mask are flagged; a
    decimal 1479 elsewhere (a count, not a mask) and a codec call are not."""
    src = (
        "def f(self, mav, codec):\n"
        "    mav.heartbeat_send(18, 8, 0, 0, 4)\n"
        "    self.endpoint.mav.statustext_send(4, b'x')\n"
        "    mask = 0x05C7\n"
        "    n = 1479\n"
        "    codec.message(1, 2)\n"
    )
    found = mavlink_by_hand(src, _FAKE)
    assert [int(x.split(":")[1]) for x in found] == [2, 3, 4]
