"""ArduPilot's SITL binary as a child process: found, started in a scratch folder, always stopped.

:class:`ArduPilotSitl` runs ``arducopter --model + --speedup N --defaults <copter.parm>,<ours>
-I k -w`` in a fresh temporary folder (ArduPilot writes eeprom.bin, logs/ and terrain/ into its
working directory), where ``copter.parm`` is ArduPilot's own default parameter file found beside
the binary and ``ours`` is :data:`PARM_FILE` (the modes, GUID_OPTIONS, SYSID_MYGCS, RC7, ... each
line commented), then any further parameter files the caller gives (a scenario's
``ardupilot_parm``), plus any extra ``NAME VALUE`` lines. ``-w`` wipes the stored
parameters, so every start begins from those files.

Instance ``k`` shifts every port by ``10 k``: SERIAL0 is TCP 5760 + 10 k (the ground station; the
binary waits for a client there before its simulation starts), SERIAL1 TCP 5762 + 10 k (the
daemon), SERIAL2 TCP 5763 + 10 k, and the simulated RC input UDP 5501 + 10 k.
:func:`find_free_instance` probes those ports, since other people may run ArduPilot on the same
machine at the same time; a start that still loses the race (the binary exits at once) moves on to
the next free instance.

Stopping is unconditional: the binary runs in its own process group, which :meth:`stop` signals
(SIGTERM, then SIGKILL), and the child asks the kernel for SIGTERM when its parent dies
(``PR_SET_PDEATHSIG``), so neither an exception, Ctrl-C nor a killed ``companiond`` leaves an
ArduPilot behind. The binary's own output is kept in the scratch folder's ``arducopter.out`` and
quoted when it fails.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType

from companiond import resources
from companiond.errors import CompaniondError, UsageError
from companiond.sim.loopback import _die_with_parent

ENV_BINARY = "ARDUPILOT_SITL"
# the one path outside the repository the project knows: ArduPilot's SITL build beside the
# project's folder (a source checkout's root, where this package lives in companiond/)
_CHECKOUT = Path(__file__).resolve().parents[2]
DEFAULT_BINARY = _CHECKOUT / ".." / "shared" / "ardupilot-sitl" / "arducopter"
PARM_FILE = resources.data_path("sitl_fixtures", "ardupilot", "companiond.parm")
DEFAULTS_NAME = "copter.parm"  # ArduPilot's default SITL parameters, shipped beside the binary

TCP_BASE_PORT = 5760  # SERIAL0; SERIAL1 = +2, SERIAL2 = +3
RC_IN_BASE_PORT = 5501  # UDP: the simulated RC receiver's input
PORT_STRIDE = 10  # -I k shifts every port by 10 k
MAX_INSTANCE = 99
START_ATTEMPTS = 4
STOP_TIMEOUT_S = 5.0


class ArduPilotError(CompaniondError):
    """ArduPilot's SITL did not start or misbehaved; the message quotes its output."""


def resolve_binary(explicit: str | os.PathLike[str] | None = None) -> Path:
    """The SITL binary: ``explicit`` (``--ardupilot-bin``), else ``$ARDUPILOT_SITL``, else
    ``../shared/ardupilot-sitl/arducopter`` relative to the project root. A missing or
    non-executable binary is a :class:`UsageError` that names the option to set."""
    if explicit is not None:
        path, origin = Path(explicit), f"--ardupilot-bin {explicit}"
    elif os.environ.get(ENV_BINARY):
        path, origin = Path(os.environ[ENV_BINARY]), f"${ENV_BINARY}={os.environ[ENV_BINARY]}"
    else:
        path, origin = DEFAULT_BINARY.resolve(), f"the default {DEFAULT_BINARY.resolve()}"
    if not path.is_file():
        raise UsageError(
            f"ArduPilot SITL binary not found ({origin}): build ArduCopter for SITL "
            f"(./waf configure --board sitl && ./waf copter) and pass --ardupilot-bin PATH "
            f"or set ${ENV_BINARY}"
        )
    if not os.access(path, os.X_OK):
        raise UsageError(f"ArduPilot SITL binary {path} ({origin}) is not executable")
    return path


def binary_available() -> Path | None:
    """The binary :func:`resolve_binary` would pick with no option, or None when there is none."""
    try:
        return resolve_binary(None)
    except UsageError:
        return None


def instance_ports(instance: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(TCP ports, UDP ports) instance ``k`` listens on."""
    off = PORT_STRIDE * instance
    tcp = (TCP_BASE_PORT + off, TCP_BASE_PORT + 2 + off, TCP_BASE_PORT + 3 + off)
    return tcp, (RC_IN_BASE_PORT + off,)


def _port_free(port: int, kind: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        # as ArduPilot binds: all interfaces, SO_REUSEADDR (a TIME_WAIT left by an earlier run is
        # no conflict, a listener is)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
    return True


def instance_free(instance: int) -> bool:
    """True when none of instance ``k``'s ports is in use on this machine."""
    tcp, udp = instance_ports(instance)
    return all(_port_free(p, socket.SOCK_STREAM) for p in tcp) and all(
        _port_free(p, socket.SOCK_DGRAM) for p in udp
    )


def find_free_instance(first: int = 0) -> int:
    """The lowest instance number >= ``first`` whose ports are all free."""
    for k in range(first, MAX_INSTANCE + 1):
        if instance_free(k):
            return k
    raise ArduPilotError(f"no free ArduPilot SITL instance in {first}..{MAX_INSTANCE}")


def format_parm(params: Mapping[str, float]) -> str:
    """``NAME VALUE`` lines of a parameter file (names as ArduPilot spells them)."""
    lines = []
    for name, value in params.items():
        if not name or not name.replace("_", "").isalnum() or len(name) > 16:
            raise ValueError(f"ArduPilot parameter name {name!r} is not valid")
        lines.append(f"{name} {float(value):.7g}")
    return "\n".join(lines) + "\n"


class ArduPilotSitl:
    """One ArduPilot SITL process (see the module docstring). Use as a context manager, or call
    :meth:`start` and :meth:`stop` (which is safe to call twice and after a failed start)."""

    def __init__(
        self,
        binary: Path,
        instance: int | None = None,
        speedup: float = 1.0,
        params: Mapping[str, float] | None = None,
        model: str = "+",
        defaults: Sequence[Path] | None = None,
        extra_defaults: Sequence[Path] = (),
    ) -> None:
        if not 0.1 <= speedup <= 1000.0:
            raise ValueError(f"ArduPilot --speedup must be in [0.1, 1000], got {speedup}")
        if instance is not None and not 0 <= instance <= MAX_INSTANCE:
            raise ValueError(f"ArduPilot instance must be in 0..{MAX_INSTANCE}, got {instance}")
        self.binary = binary
        self.requested_instance = instance
        self.instance: int | None = None
        self.speedup = speedup
        self.params = dict(params or {})
        self.model = model
        if defaults is None:
            own = binary.parent / DEFAULTS_NAME
            defaults = [own, PARM_FILE] if own.is_file() else [PARM_FILE]
        self.defaults = [*defaults, *extra_defaults]  # later files win
        self.workdir: Path | None = None
        self.proc: subprocess.Popen[bytes] | None = None
        self.started_monotonic: float | None = None

    # -- connections -----------------------------------------------------------------------------
    @property
    def gcs_connection(self) -> str:
        """SERIAL0, the ground station's port (this process)."""
        return f"tcp:127.0.0.1:{self._ports()[0]}"

    @property
    def daemon_connection(self) -> str:
        """SERIAL1, the daemon's own port."""
        return f"tcp:127.0.0.1:{self._ports()[1]}"

    def _ports(self) -> tuple[int, ...]:
        if self.instance is None:
            raise RuntimeError("ArduPilotSitl: not started")
        return instance_ports(self.instance)[0]

    # -- lifecycle -------------------------------------------------------------------------------
    def __enter__(self) -> ArduPilotSitl:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    def output_tail(self, chars: int = 1500) -> str:
        """The end of the binary's own output (for error messages)."""
        if self.workdir is None:
            return ""
        try:
            return (self.workdir / "arducopter.out").read_text(errors="replace")[-chars:]
        except OSError:
            return ""

    def start(self) -> None:
        """Start the binary on a free instance (the requested one, or the first free from 0).

        Call from a thread that lives as long as the process should (the main thread):
        PR_SET_PDEATHSIG fires when the *thread* that started the child ends."""
        if self.proc is not None:
            raise RuntimeError("ArduPilotSitl: already started")
        for d in self.defaults:
            if not Path(d).is_file():
                raise ArduPilotError(f"ArduPilot parameter file {d} not found")
        self.workdir = Path(tempfile.mkdtemp(prefix="companiond-ardupilot-"))
        files = [str(Path(d).resolve()) for d in self.defaults]
        if self.params:
            extra = self.workdir / "extra.parm"
            extra.write_text(format_parm(self.params), encoding="utf-8")
            files.append(str(extra))
        first = 0 if self.requested_instance is None else self.requested_instance
        last_err = ""
        for _ in range(START_ATTEMPTS):
            k = find_free_instance(first) if self.requested_instance is None else first
            cmd = [
                str(self.binary),
                "--model",
                self.model,
                "--speedup",
                f"{self.speedup:g}",
                "--defaults",
                ",".join(files),
                "-I",
                str(k),
                "-w",
            ]
            with open(self.workdir / "arducopter.out", "wb") as out:
                self.proc = subprocess.Popen(
                    cmd,
                    cwd=self.workdir,
                    stdin=subprocess.DEVNULL,
                    stdout=out,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,  # its own process group: stop() signals all of it
                    preexec_fn=_die_with_parent,
                )
            self.instance = k
            self.started_monotonic = time.monotonic()
            if self._listening(self._ports()[0]):
                return
            last_err = self.output_tail()
            self._kill()
            if self.requested_instance is not None:
                break
            first = k + 1  # another run took this instance between the probe and the start
        self.stop()
        raise ArduPilotError(f"ArduPilot SITL did not start: {' '.join(cmd)}\n{last_err}")

    def _listening(self, port: int, timeout_s: float = 15.0) -> bool:
        """Wait (wall clock: nothing else runs yet) until the binary listens on SERIAL0."""
        assert self.proc is not None
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                return False
            out = self.output_tail(4000)
            if f"SERIAL0 on TCP port {port}" in out or "Waiting for connection" in out:
                return True
            time.sleep(0.02)
        return False

    def cpu_s(self) -> float | None:
        """CPU seconds (user + system) the binary has used so far (Linux /proc), or None."""
        if self.proc is None:
            return None
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            return None
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def alive(self) -> bool:
        """True while the binary runs."""
        return self.proc is not None and self.proc.poll() is None

    def _kill(self) -> None:
        proc, self.proc = self.proc, None
        if proc is None:
            return
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()

    def stop(self, keep_workdir: bool = False) -> None:
        """Stop the process group and remove the scratch folder (unless ``keep_workdir``)."""
        self._kill()
        if self.workdir is not None and not keep_workdir:
            shutil.rmtree(self.workdir, ignore_errors=True)
            self.workdir = None
