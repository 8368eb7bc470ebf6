"""Where a campaign's flights run: this machine's process pool (``local``) or Ray (``ray``).

An engine takes a *flight function* and an iterable of jobs and yields ``(job, row)`` as each flight
completes (in completion order; the row is the exception if the flight raised). A flight function
is a module-level callable ``flight(job, worker_resource) -> row``: a pure function of the job and
the code, so every engine and every worker count gives the same rows.

**The per-worker resource hook.** ``Engine.run(flight, jobs, setup=...)``: ``setup(worker_index)``
runs once in each worker before its first flight, with an index in ``range(engine.workers)`` unique
among the live workers (a worker that is restarted gets its index back), and returns the worker's
resource (e.g. one ArduPilot SITL instance started with instance number ``worker_index``, so its
ports do not clash with the other workers'); every flight of that worker receives it as its second
argument. If the resource has a ``close()`` method it is called when the worker retires (the pool
shuts down, or the Ray actor is released); a resource that owns child processes should also make
them die with the worker (Linux ``PR_SET_PDEATHSIG``), since a worker that is killed runs no
clean-up. ``setup`` and ``flight`` must be picklable (module-level functions or instances of
module-level classes). Without ``setup`` the resource is None.

Workers (and their resources) stay up across :meth:`Engine.run` calls with the same flight function
and set-up (a search flies one generation per call), until :meth:`Engine.close`.

- :class:`LocalEngine`: a :class:`concurrent.futures.ProcessPoolExecutor` of ``workers`` processes
  (in-process, one flight after another, for ``workers == 1``).
- :class:`RayEngine`: ``workers`` Ray actors (one CPU each), each holding its resource; at most
  ``in_flight_per_worker`` flights queued per actor (so a 30,000-flight campaign never holds 30,000
  tasks at once) and the next one sent as soon as one returns. A worker process lost mid-flight is
  restarted (``max_restarts``) and its queued flights re-run (``max_task_retries``); a flight that
  *raises* is not retried (it would raise again: it is a pure function). Without an address Ray
  starts a local cluster on this machine; with one (``ray://...`` or ``HOST:PORT`` of ``ray start
  --head``) it joins that cluster, whose nodes must have the same companiond installed.
"""

from __future__ import annotations

import abc
import contextlib
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, TypeVar

from companiond.errors import CompaniondError, UsageError

J = TypeVar("J")
Row = dict[str, Any]
FlightFn = Callable[[Any, Any], Row]
WorkerSetup = Callable[[int], Any]
Result = tuple[Any, Row | BaseException]

ENGINES = ("local", "ray")


def default_workers() -> int:
    """All cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


def _close_resource(resource: Any) -> None:
    close = getattr(resource, "close", None)
    if callable(close):
        close()


class Engine(abc.ABC):
    """Runs flights; see the module docstring for the contract."""

    name: str = "engine"
    workers: int = 1

    @abc.abstractmethod
    def run(
        self, flight: FlightFn, jobs: Iterable[J], setup: WorkerSetup | None = None
    ) -> Iterator[tuple[J, Row | BaseException]]:
        """Fly every job; yield ``(job, row or exception)`` as each completes."""

    def close(self) -> None:  # noqa: B027 - engines without a cluster have nothing to release
        """Release the engine's workers (and a cluster it started)."""

    def describe(self) -> str:
        """One line for the operator: engine and workers."""
        return f"{self.name}, {self.workers} worker(s)"

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --- local process pool ---------------------------------------------------------------------------

_LOCAL_RESOURCE: Any = None  # the pool worker's resource (set by _local_init in that process)


def _local_init(setup: WorkerSetup | None, indices: Any) -> None:
    global _LOCAL_RESOURCE
    index = int(indices.get())
    if setup is not None:
        from multiprocessing.util import Finalize

        _LOCAL_RESOURCE = setup(index)
        # run at the worker's orderly exit (multiprocessing runs its finalizers, not atexit)
        Finalize(None, _close_resource, args=(_LOCAL_RESOURCE,), exitpriority=10)


def _local_call(flight: FlightFn, job: Any) -> Row:
    return flight(job, _LOCAL_RESOURCE)


class LocalEngine(Engine):
    """This machine's cores: a process pool (or this process for one worker)."""

    name = "local"

    def __init__(self, workers: int | None = None, in_flight_per_worker: int = 2) -> None:
        self.workers = default_workers() if workers is None else workers
        if self.workers < 1:
            raise UsageError(f"workers must be >= 1, got {self.workers}")
        self.window = max(1, in_flight_per_worker) * self.workers
        self._pool: ProcessPoolExecutor | None = None
        self._pool_setup: WorkerSetup | None = None

    def _pool_for(self, setup: WorkerSetup | None) -> ProcessPoolExecutor:
        """The pool (kept across :meth:`run` calls with the same set-up: workers stay warm)."""
        if self._pool is not None and self._pool_setup is setup:
            return self._pool
        self.close()
        import multiprocessing as mp

        indices = mp.get_context().SimpleQueue()
        for i in range(self.workers):
            indices.put(i)
        self._pool = ProcessPoolExecutor(
            max_workers=self.workers, initializer=_local_init, initargs=(setup, indices)
        )
        self._pool_setup = setup
        return self._pool

    def run(
        self, flight: FlightFn, jobs: Iterable[J], setup: WorkerSetup | None = None
    ) -> Iterator[tuple[J, Row | BaseException]]:
        """Fly every job on the pool; results in completion order."""
        if self.workers == 1:
            yield from self._run_here(flight, jobs, setup)
            return
        pool = self._pool_for(setup)
        pending: dict[Future[Row], J] = {}
        it = iter(jobs)
        try:
            for job in it:
                pending[pool.submit(_local_call, flight, job)] = job
                if len(pending) >= self.window:
                    break
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    job = pending.pop(fut)
                    exc = fut.exception()
                    yield (job, exc if exc is not None else fut.result())
                    nxt = next(it, None)
                    if nxt is not None:
                        pending[pool.submit(_local_call, flight, nxt)] = nxt
        except BaseException:
            self.close()  # interrupted: do not leave flights running
            raise

    def close(self) -> None:
        """Shut the pool down (its workers' resources are closed as they exit)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
            self._pool_setup = None

    @staticmethod
    def _run_here(
        flight: FlightFn, jobs: Iterable[J], setup: WorkerSetup | None
    ) -> Iterator[tuple[J, Row | BaseException]]:
        resource = setup(0) if setup is not None else None
        try:
            for job in jobs:
                try:
                    row: Row | BaseException = flight(job, resource)
                except Exception as exc:  # reported as that flight's result, never dropped
                    row = exc
                yield (job, row)
        finally:
            if resource is not None:
                _close_resource(resource)


# --- Ray ------------------------------------------------------------------------------------------


class _FlightWorker:
    """The body of one Ray actor: its index, its resource, the flight function."""

    def __init__(self, index: int, flight: FlightFn, setup: WorkerSetup | None) -> None:
        self.index = index
        self.flight = flight
        self.resource = setup(index) if setup is not None else None

    def fly(self, job: Any) -> Row:
        return self.flight(job, self.resource)

    def pid(self) -> int:
        return os.getpid()

    def close(self) -> None:
        if self.resource is not None:
            _close_resource(self.resource)
            self.resource = None


class RayEngine(Engine):
    """Ray actors on a local or remote cluster (the ``ray`` extra: ``companiond[ray]``)."""

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        workers: int | None = None,
        in_flight_per_worker: int = 2,
        max_restarts: int = 3,
        max_task_retries: int = 3,
        init_kwargs: dict[str, Any] | None = None,
    ) -> None:
        try:
            import ray
        except ImportError:
            raise UsageError(
                "--engine ray needs Ray: pip install 'companiond[ray]' (make setup installs it)"
            ) from None
        if workers is not None and workers < 1:
            raise UsageError(f"workers must be >= 1, got {workers}")
        self._ray = ray
        self._started = False
        if not ray.is_initialized():
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True}
            if address is None and workers is not None:
                kw["num_cpus"] = workers
            kw.update(init_kwargs or {})
            try:
                ray.init(address=address, **kw)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                where = f"the Ray cluster at {address}" if address else "a local Ray cluster"
                raise CompaniondError(f"cannot start or join {where}: {exc}") from None
            self._started = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = max(1, cpus) if workers is None else workers
        self.address = address
        self.per_worker = max(1, in_flight_per_worker)
        self.actor_options = {
            "num_cpus": 1,
            "max_restarts": max_restarts,
            "max_task_retries": max_task_retries,
        }
        self.actors: list[Any] = []
        self._bound: tuple[Any, Any] | None = None

    def describe(self) -> str:
        """Engine, workers and where the cluster is."""
        where = self.address or "local cluster"
        return f"ray ({where}), {self.workers} worker(s)"

    def run(
        self, flight: FlightFn, jobs: Iterable[J], setup: WorkerSetup | None = None
    ) -> Iterator[tuple[J, Row | BaseException]]:
        """Fly every job on the actors; results in completion order."""
        ray = self._ray
        from ray.exceptions import RayActorError, RayTaskError

        if not (self.actors and self._bound == (flight, setup)):
            self._release()
            actor_cls = ray.remote(**self.actor_options)(_FlightWorker)
            self.actors = [actor_cls.remote(i, flight, setup) for i in range(self.workers)]
            self._bound = (flight, setup)
        pending: dict[Any, tuple[J, int]] = {}
        alive = set(range(self.workers))
        it = iter(jobs)

        def submit(worker: int) -> bool:
            job = next(it, None)
            if job is None:
                return False
            pending[self.actors[worker].fly.remote(job)] = (job, worker)
            return True

        try:
            for _ in range(self.per_worker):
                for w in range(self.workers):
                    submit(w)
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    job, worker = pending.pop(ref)
                    try:
                        row: Row | BaseException = ray.get(ref)
                    except RayTaskError as exc:  # the flight raised: its own error
                        row = exc.as_instanceof_cause()
                    except RayActorError as exc:  # the worker died beyond its restarts
                        alive.discard(worker)
                        row = exc
                    yield (job, row)
                    if worker in alive:
                        submit(worker)
                if not alive:
                    left = len(pending) + sum(1 for _ in it)
                    if left:
                        raise CompaniondError(
                            f"every Ray worker died with {left} flight(s) left: see the Ray logs"
                        )
        except BaseException:
            self._release()  # interrupted: cancel what is queued on the actors
            raise

    def worker_pids(self) -> list[int]:
        """The process id of each live actor (for a fault-injection check)."""
        return [int(p) for p in self._ray.get([a.pid.remote() for a in self.actors])]

    def _release(self) -> None:
        ray = self._ray
        for a in self.actors:
            with contextlib.suppress(Exception):
                ray.get(a.close.remote(), timeout=30)
            with contextlib.suppress(Exception):
                ray.kill(a, no_restart=True)
        self.actors = []
        self._bound = None

    def close(self) -> None:
        """Release the actors; shut down a local cluster this engine started."""
        self._release()
        if self._started:
            self._ray.shutdown()
            self._started = False


def make_engine(
    name: str, workers: int | None = None, address: str | None = None, **kw: Any
) -> Engine:
    """The engine ``name`` (``local`` or ``ray``); ``address`` is for Ray only."""
    if name == "local":
        if address is not None:
            raise UsageError("--address is for --engine ray")
        return LocalEngine(workers, **kw)
    if name == "ray":
        return RayEngine(address=address, workers=workers, **kw)
    raise UsageError(f"unknown engine {name!r}: {' or '.join(ENGINES)}")
