"""Files a config refers to: the signing key, the camera recording or scene, the serial baud.

``check-config`` and ``run`` both check them through :func:`check_referenced_files` (called by
:func:`companiond.config.load.load_flight_config`), so a key that would be refused at start is
refused by ``check-config`` too. Relative paths are taken from the working directory, as the
daemon does (``WorkingDirectory=`` under systemd).
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path

from companiond.config.connection import parse_connection
from companiond.config.schema import Config

SIGNING_KEY_BYTES = 32
_MAX_KEY_FILE_BYTES = 4096  # 32 raw bytes or 64 hex characters and some whitespace


def read_signing_key(path: str | Path) -> bytes:
    """Read and check a MAVLink 2 signing key file; ``ValueError`` naming the file otherwise.

    Accepted: exactly 32 raw bytes, or 64 hex characters (surrounding whitespace ignored). Refused:
    any other size, a key of all zero bytes (pymavlink's "no key" value, guessable), and a file
    that group or others may read or write (mode bits 077, as ssh refuses a private key): the key
    is what keeps other hosts from steering the vehicle.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except OSError as exc:
        raise ValueError(f"signing key {p}: cannot read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"signing key {p}: not a regular file")
    if st.st_mode & 0o077:
        raise ValueError(
            f"signing key {p}: mode {stat.S_IMODE(st.st_mode):04o} lets group or others read or "
            f"write it; make it readable by its owner only (chmod 600 {p})"
        )
    if st.st_size > _MAX_KEY_FILE_BYTES:
        raise ValueError(
            f"signing key {p}: need 32 raw bytes or 64 hex characters, got {st.st_size} bytes"
        )
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
        try:
            data = os.read(fd, _MAX_KEY_FILE_BYTES + 1)
        finally:
            os.close(fd)
    except OSError as exc:
        raise ValueError(f"signing key {p}: cannot read: {exc.strerror or exc}") from None
    key: bytes | None = None
    if len(data) == SIGNING_KEY_BYTES:
        key = data
    else:
        text = data.decode("ascii", errors="replace").strip()
        if len(text) == 2 * SIGNING_KEY_BYTES:
            try:
                key = bytes.fromhex(text)
            except ValueError:
                key = None
    if key is None:
        raise ValueError(
            f"signing key {p}: need 32 raw bytes or 64 hex characters, got {len(data)} bytes"
        )
    if not any(key):
        raise ValueError(f"signing key {p}: all 32 bytes are zero, which is no secret")
    return key


def _readable_file(p: Path) -> str | None:
    """None when ``p`` is a regular file we can open, else the problem."""
    try:
        st = os.stat(p)
    except OSError as exc:
        return f"{p}: {exc.strerror or exc}"
    if not stat.S_ISREG(st.st_mode):
        return f"{p}: not a regular file"
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        return f"{p}: {exc.strerror or exc}"
    os.close(fd)
    return None


def _serial_bauds() -> set[int]:
    try:
        import termios
    except ImportError:  # not a POSIX system: nothing to check against
        return set()
    return {int(n[1:]) for n in dir(termios) if n.startswith("B") and n[1:].isdigit()}


def check_referenced_files(
    cfg: Config, resolve_scene: Callable[[Path], Path] | None = None
) -> list[str]:
    """Problems with the files ``cfg`` refers to, one line per problem naming its key.

    The serial device itself is not required to exist (the link waits for it), but its baud must
    be one this system's serial driver can set, or the link could never open. ``resolve_scene``
    turns the scene source's ``path`` into a file (a shipped scene's name, ``paper-sim``, is one
    the package data holds; the config layer does not read the package data itself).
    """
    errors: list[str] = []
    spec = parse_connection(cfg.mavlink.connection)
    bauds = _serial_bauds()
    if spec.kind == "serial" and bauds and spec.baud not in bauds:
        near = sorted(bauds, key=lambda b: abs(b - spec.baud))[:3]
        errors.append(
            f"mavlink.connection: baud {spec.baud} is not a rate this system's serial driver "
            f"can set (nearest: {', '.join(str(b) for b in sorted(near))})"
        )
    key_file = cfg.mavlink.signing.key_file
    if key_file is not None:
        try:
            read_signing_key(key_file)
        except ValueError as exc:
            errors.append(f"mavlink.signing.key_file: {exc}")
    src = cfg.service.camera_source
    if src.kind in ("replay", "scene"):
        what = "recording" if src.kind == "replay" else "scene file"
        if src.path is None:
            errors.append(f"service.camera_source.path: the {src.kind} source needs a {what}")
        elif (
            problem := _readable_file(
                resolve_scene(src.path)
                if src.kind == "scene" and resolve_scene is not None
                else Path(src.path)
            )
        ) is not None:
            errors.append(f"service.camera_source.path: {what} {problem}")
    return errors
