"""The engines: the same rows on every engine and worker count, the per-worker resource hook, and
a worker killed mid-flight re-running its flight on Ray."""

from __future__ import annotations

import json
import os
import signal
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from companiond.errors import UsageError
from companiond.sim.engines import LocalEngine, RayEngine, make_engine
from companiond.sim.montecarlo import BASE_CONFIG, Job, fly_job


def _rows(engine: Any, jobs: list[Job]) -> list[dict[str, Any]]:
    out = []
    for job, row in engine.run(fly_job, jobs):
        assert not isinstance(row, BaseException), (job, row)
        out.append(row)
    return sorted(out, key=lambda r: (r["run"], r["law"]))


def _canon(rows: list[dict[str, Any]]) -> str:
    return json.dumps(rows, sort_keys=True)  # exact: floats as repr, NaN kept


JOBS = [
    Job(3, run, law, 3.0, str(BASE_CONFIG), None)
    for run in range(2)
    for law in ("barrier", "paper")
]


@pytest.mark.slow
def test_same_rows_on_every_engine_and_worker_count(ray_cluster: Any) -> None:
    """4 short lockstep flights give exactly the same rows in this process, on a 2-process pool
    and on 2 and 1 Ray actors (a row is a pure function of the job and the code)."""
    here = _rows(LocalEngine(1), JOBS)
    assert len(here) == 4
    assert _canon(_rows(LocalEngine(2), JOBS)) == _canon(here)
    with RayEngine(workers=2) as ray2:
        assert ray2.workers == 2
        assert _canon(_rows(ray2, JOBS)) == _canon(here)
    with RayEngine(workers=1) as ray1:
        assert _canon(_rows(ray1, JOBS[:2])) == _canon(here[:2])


# --- the per-worker resource hook and fault tolerance, on a cheap flight function -------------


@dataclass(frozen=True)
class ToyJob:
    """A stand-in flight: ``kill_marker`` set: the first worker to fly it dies (SIGKILL)."""

    run: int
    kill_marker: str | None = None


@dataclass
class ToyResource:
    """What a worker set-up returns (e.g. an ArduPilot SITL instance number)."""

    index: int
    pid: int
    closed_flag: str | None = None

    def close(self) -> None:
        if self.closed_flag is not None:
            Path(self.closed_flag, f"closed-{self.index}-{self.pid}").touch()


def toy_setup(index: int) -> ToyResource:
    """Per-worker set-up: remembers its index and process."""
    return ToyResource(index, os.getpid())


@dataclass(frozen=True)
class ToySetup:
    """A set-up with its own settings (a picklable callable): resources mark their close."""

    closed_dir: str

    def __call__(self, index: int) -> ToyResource:
        return ToyResource(index, os.getpid(), self.closed_dir)


def toy_flight(job: ToyJob, res: ToyResource | None) -> dict[str, Any]:
    """Returns the job's square and which worker flew it; dies once on a marked job."""
    if job.kill_marker is not None and not Path(job.kill_marker).exists():
        Path(job.kill_marker).touch()
        os.kill(os.getpid(), signal.SIGKILL)  # a worker lost mid-flight
    if job.run < 0:
        raise ValueError("a flight that fails")
    return {
        "run": job.run,
        "value": job.run * job.run,
        "worker": None if res is None else res.index,
        "pid": None if res is None else res.pid,
    }


def _register_by_value() -> None:
    import ray.cloudpickle

    # this test module is not importable in Ray's workers: ship its functions by value
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])


def test_local_workers_get_distinct_indices_and_resources() -> None:
    """On a 2-process pool every flight sees its worker's resource, indices are 0 and 1, one per
    process; a flight that raises comes back as its exception, the others complete."""
    jobs = [ToyJob(i) for i in range(12)] + [ToyJob(-1)]
    res = dict(LocalEngine(2).run(toy_flight, jobs, setup=toy_setup))
    assert isinstance(res[ToyJob(-1)], ValueError)
    rows = [r for j, r in res.items() if j.run >= 0]
    assert sorted(r["value"] for r in rows) == [i * i for i in range(12)]
    by_pid = {r["pid"]: r["worker"] for r in rows}
    assert set(by_pid.values()) <= {0, 1}
    assert len(set(by_pid.values())) == len(by_pid)  # one index per process


def test_one_local_worker_runs_here_with_index_0() -> None:
    """workers=1 flies in this process with resource index 0 and closes the resource after."""
    rows = [r for _, r in LocalEngine(1).run(toy_flight, [ToyJob(2)], setup=toy_setup)]
    assert rows == [{"run": 2, "value": 4, "worker": 0, "pid": os.getpid()}]


def test_ray_worker_killed_mid_flight_reruns_the_flight(ray_cluster: Any, tmp_path: Path) -> None:
    """A Ray actor SIGKILLed in the middle of a flight is restarted with its index (set-up runs
    again) and the flight re-runs: every job returns exactly once with its right value; a flight
    that raises is reported, not retried."""
    _register_by_value()
    marker = tmp_path / "killed-once"
    jobs = [ToyJob(i) for i in range(6)] + [ToyJob(6, str(marker)), ToyJob(-1)]
    jobs += [ToyJob(i) for i in range(7, 10)]
    with RayEngine(workers=2) as eng:
        got = list(eng.run(toy_flight, jobs, setup=ToySetup(str(tmp_path))))
    assert marker.exists()  # the kill happened
    assert len(got) == len(jobs)
    res = dict(got)
    assert isinstance(res[ToyJob(-1)], ValueError)
    rows = [r for j, r in res.items() if j.run >= 0]
    assert sorted(r["run"] for r in rows) == list(range(10))
    assert all(r["value"] == r["run"] ** 2 for r in rows)
    assert {r["worker"] for r in rows} <= {0, 1}
    killed = res[ToyJob(6, str(marker))]
    assert killed["value"] == 36 and isinstance(killed, dict)
    # the resource of each (restarted) worker was closed when the engine released it
    assert {p.name.split("-")[1] for p in tmp_path.glob("closed-*")} == {"0", "1"}


def test_make_engine_rejects_what_does_not_fit() -> None:
    """An unknown engine, --address without Ray and zero workers are usage errors."""
    with pytest.raises(UsageError):
        make_engine("spark")
    with pytest.raises(UsageError, match="--address"):
        make_engine("local", address="127.0.0.1:6379")
    with pytest.raises(UsageError):
        LocalEngine(0)
