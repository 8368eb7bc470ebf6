"""Load and validate a YAML config file into :class:`~companiond.config.schema.Config`.

Reading is defensive, because a config can come from anywhere: only a regular file is opened
(a FIFO or ``/dev/zero`` is refused before it is read), at most :data:`MAX_CONFIG_BYTES`, strict
UTF-8; the YAML is parsed by a safe loader that refuses duplicate keys (naming the key and both
lines) and expands aliases to at most :data:`MAX_YAML_NODES` nodes, nested at most
:data:`MAX_YAML_DEPTH` deep (an alias bomb is refused in milliseconds). Every problem becomes one
line of a :class:`ConfigError` (exit 2).

:func:`load_flight_config` is what ``check-config`` and ``run`` both call: the file, the schema
and the files the config refers to (signing key, recording/scene), so the two can never disagree.
"""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from companiond.config.schema import Config
from companiond.errors import UsageError

MAX_CONFIG_BYTES = 1 << 20  # a full config is about 15 kB
MAX_YAML_NODES = 100_000  # after alias expansion (a full config has about 400)
MAX_YAML_DEPTH = 64

_KEY_PREFIX = re.compile(r"^([A-Za-z_][A-Za-z0-9_.]*): (.*)$", re.DOTALL)


class ConfigError(UsageError):
    """A config that cannot be used; ``errors`` holds one line per problem, each naming the key.

    Reported by ``cli.main`` as one line per problem, ``<file>: <key>: <problem>`` (exit 2).
    """

    names_its_subject = True

    def __init__(self, source: str, errors: Sequence[str]) -> None:
        self.source = source
        self.errors = list(errors)
        super().__init__(lines=[f"{source}: {e}" for e in self.errors])


def _field_range(model: type[BaseModel], loc: tuple[int | str, ...]) -> str | None:
    """The allowed range of the field at ``loc`` (e.g. "[0.3, 50.0]"), from its constraints."""
    current: Any = model
    info = None
    for part in loc:
        if isinstance(part, int):
            continue
        fields = getattr(current, "model_fields", None)
        if fields is None or part not in fields:
            return None
        info = fields[part]
        ann = info.annotation
        args = getattr(ann, "__args__", ()) or ()
        nested = [a for a in (ann, *args) if isinstance(a, type) and issubclass(a, BaseModel)]
        current = nested[0] if nested else None
    if info is None:
        return None
    lo = hi = None
    lo_open = hi_open = False
    for m in info.metadata:
        if getattr(m, "ge", None) is not None:
            lo = m.ge
        if getattr(m, "gt", None) is not None:
            lo, lo_open = m.gt, True
        if getattr(m, "le", None) is not None:
            hi = m.le
        if getattr(m, "lt", None) is not None:
            hi, hi_open = m.lt, True
    if lo is None and hi is None:
        return None
    left = ("(" if lo_open else "[") + ("-inf" if lo is None else f"{lo:g}")
    right = ("inf" if hi is None else f"{hi:g}") + (")" if hi_open else "]")
    return f"{left}, {right}"


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def format_validation_error(exc: ValidationError, model: type[BaseModel] = Config) -> list[str]:
    """One line per problem: ``<key path>: <problem>; allowed range [..] (got <value>)``."""
    lines = []
    errors = exc.errors(include_url=False)
    locs = [tuple(e["loc"]) for e in errors]
    for err in errors:
        loc = tuple(err["loc"])
        if err["type"] == "too_short" and any(o[: len(loc)] == loc and o != loc for o in locs):
            continue  # "at least 1 item after validation": the item's own error says why
        path = ".".join(str(p) for p in loc) or "(top level)"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif err["type"] == "missing":
            msg = "required key is missing"
        elif err["type"] == "value_error":
            msg = msg.removeprefix("Value error, ")
            if loc and (m := _KEY_PREFIX.match(msg)) is not None:
                # a cross-field check names the key it is about: "offboard_modes: ..."
                path, msg = f"{path}.{m.group(1)}", m.group(2)
            elif not loc and (m := _KEY_PREFIX.match(msg)) is not None:
                path, msg = m.group(1), m.group(2)
        rng = _field_range(model, loc)
        extra = f"; allowed range {rng}" if rng and err["type"] not in ("missing",) else ""
        inp = err.get("input")
        # a whole section as "got" says nothing: a cross-field message quotes its values
        quiet = err["type"] == "missing" or (err["type"] == "value_error" and isinstance(inp, dict))
        got = "" if quiet else f" (got {_short(inp)})"
        lines.append(f"{path}: {msg}{extra}{got}")
    return lines


def config_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> Config:
    """Validate a parsed mapping; raises :class:`ConfigError` listing every problem."""
    if not isinstance(data, Mapping):
        raise ConfigError(source, [f"top level must be a mapping, got {type(data).__name__}"])
    try:
        return Config.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(source, format_validation_error(exc)) from None
    except RecursionError:
        raise ConfigError(source, ["nested too deeply"]) from None


# -- reading the file ---------------------------------------------------------------------------


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def read_config_text(path: str | Path) -> str:
    """The text of a config file: a regular file, at most 1 MB, UTF-8; else :class:`ConfigError`."""
    p = Path(path)
    src = str(p)
    try:
        st = os.stat(p)  # before opening: opening a FIFO or a device can block or have effects
    except OSError as exc:
        raise ConfigError(src, [f"cannot read: {exc.strerror or exc}"]) from None
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(src, [f"cannot read: {_kind(st.st_mode)}, not a config file"])
    if st.st_size > MAX_CONFIG_BYTES:
        raise ConfigError(
            src, [f"{st.st_size} bytes is more than a config may hold ({MAX_CONFIG_BYTES} bytes)"]
        )
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except OSError as exc:
        raise ConfigError(src, [f"cannot read: {exc.strerror or exc}"]) from None
    try:
        st = os.fstat(fd)  # the path may have been swapped since the stat
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(src, [f"cannot read: {_kind(st.st_mode)}, not a config file"])
        chunks: list[bytes] = []
        size = 0
        while size <= MAX_CONFIG_BYTES:
            chunk = os.read(fd, 65536)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ConfigError(src, [f"cannot read: {exc.strerror or exc}"]) from None
    finally:
        os.close(fd)
    if size > MAX_CONFIG_BYTES:
        raise ConfigError(src, [f"more than a config may hold ({MAX_CONFIG_BYTES} bytes)"])
    data = b"".join(chunks)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ConfigError(
            src,
            [f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}, line {line})"],
        ) from None


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key that appears twice in one mapping and flow
    collections (``[`` / ``{``) nested deeper than :data:`MAX_YAML_DEPTH` (the scanner's
    look-ahead is quadratic in that depth: 100k brackets would take minutes)."""

    def fetch_flow_collection_start(self, TokenClass: Any) -> None:
        if self.flow_level >= MAX_YAML_DEPTH:
            raise yaml.scanner.ScannerError(
                None, None, f"nested deeper than {MAX_YAML_DEPTH} levels", self.get_mark()
            )
        super().fetch_flow_collection_start(TokenClass)

    def construct_mapping(self, node: yaml.Node, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, yaml.Mark] = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue  # "<<: *base": keys given here override the merged ones, by design
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:
                    continue  # unhashable: the base constructor reports it
                if first is not None:
                    raise yaml.constructor.ConstructorError(
                        f"while reading the mapping at line {node.start_mark.line + 1}",
                        node.start_mark,
                        f"duplicate key {key!r} (first at line {first.line + 1})",
                        key_node.start_mark,
                    )
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)  # type: ignore[arg-type]


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    return []


def _check_expansion(root: yaml.Node) -> str | None:
    """The problem when the node graph expands beyond the limits (aliases counted in full)."""
    sizes: dict[int, int] = {}
    open_: set[int] = set()
    stack: list[tuple[yaml.Node, int, bool]] = [(root, 1, False)]
    while stack:
        node, depth, closing = stack.pop()
        nid = id(node)
        if closing:
            open_.discard(nid)
            total = 1 + sum(sizes[id(c)] for c in _children(node))
            if total > MAX_YAML_NODES:
                return (
                    f"expands to more than {MAX_YAML_NODES} values (aliases counted in full): "
                    "an alias bomb?"
                )
            sizes[nid] = total
            continue
        if nid in sizes:
            continue
        if nid in open_:
            return f"a recursive alias at line {node.start_mark.line + 1}"
        if depth > MAX_YAML_DEPTH:
            return f"nested deeper than {MAX_YAML_DEPTH} levels at line {node.start_mark.line + 1}"
        open_.add(nid)
        stack.append((node, depth, True))
        for child in _children(node):
            cid = id(child)
            if cid in open_:
                return f"a recursive alias at line {child.start_mark.line + 1}"
            if cid not in sizes:
                stack.append((child, depth + 1, False))
    return None


def _yaml_problem(exc: yaml.YAMLError, text: str) -> str:
    """One line for a PyYAML error: the problem and where."""
    if isinstance(exc, yaml.reader.ReaderError):
        line = text.count("\n", 0, exc.position) + 1
        col = exc.position - (text.rfind("\n", 0, exc.position) + 1) + 1
        return (
            f"not valid YAML at line {line}, column {col}: character {exc.character!r} is not "
            "allowed in YAML"
        )
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = exc.problem or exc.context or "syntax error"
        return f"not valid YAML{where}: {problem}"
    text = " ".join(str(exc).split())
    return f"not valid YAML: {text}"


def parse_yaml(text: str, source: str) -> Any:
    """Parse one YAML document with the strict loader and its limits; :class:`ConfigError`."""
    try:
        loader = _StrictLoader(text)  # the reader checks every character here
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            problem = _check_expansion(node)
            if problem is not None:
                raise ConfigError(source, [f"not a usable config: {problem}"])
            return loader.construct_document(node)
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        raise ConfigError(source, [_yaml_problem(exc, text)]) from None
    except RecursionError:
        raise ConfigError(source, ["not a usable config: nested too deeply"]) from None


def load_config(path: str | Path) -> Config:
    """Read, parse and validate a YAML config file (the file and schema checks)."""
    source = str(Path(path))
    data = parse_yaml(read_config_text(path), source)
    if data is None:
        raise ConfigError(source, ["file is empty"])
    return config_from_dict(data, source=source)


def load_flight_config(
    path: str | Path, resolve_scene: Callable[[Path], Path] | None = None
) -> Config:
    """:func:`load_config` plus the files the config refers to: what ``check-config`` and
    ``run`` both validate, so that a config ``check-config`` passes is one ``run`` starts with
    (``resolve_scene``: :func:`~companiond.config.files.check_referenced_files`)."""
    from companiond.config.files import check_referenced_files

    cfg = load_config(path)
    errors = check_referenced_files(cfg, resolve_scene)
    if errors:
        raise ConfigError(str(Path(path)), errors)
    return cfg
