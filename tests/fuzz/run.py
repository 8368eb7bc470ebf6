"""Long fuzz runs of :data:`tests.fuzz.targets.TARGETS` (``make fuzz``).

Coverage-guided with atheris (libFuzzer) when it is installed (``pip install -e '.[fuzz]'``, as
``make fuzz`` does), else Hypothesis with a large budget. Each target runs in its own process for
``--seconds``; a corpus per target lives under ``--corpus`` (seeded from :data:`SEEDS`) and grows
run after run. A crash leaves ``crash-*`` beside the corpus and a non-zero exit.

    python -m tests.fuzz.run                      # every target, 60 s each
    python -m tests.fuzz.run --seconds 600 config # one target, 10 minutes
    python -m tests.fuzz.run --engine hypothesis  # without atheris
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _have_atheris() -> bool:
    return importlib.util.find_spec("atheris") is not None


def _seed_corpus(name: str, corpus: Path) -> None:
    from tests.fuzz.targets import SEEDS

    corpus.mkdir(parents=True, exist_ok=True)
    for seed in SEEDS[name]():
        (corpus / f"seed-{hashlib.sha1(seed).hexdigest()[:16]}").write_bytes(seed)


def _child_atheris(name: str, seconds: int, corpus: Path, artifacts: Path) -> None:
    """Run one target under atheris in this process (never returns)."""
    import atheris

    with atheris.instrument_imports(include=["companiond", "pymavlink", "yaml", "tests.fuzz"]):
        from tests.fuzz.targets import TARGETS
    target = TARGETS[name]
    argv = [
        sys.argv[0],
        f"-max_total_time={seconds}",
        f"-artifact_prefix={artifacts}/{name}-",
        "-max_len=65536",
        "-print_final_stats=1",
        str(corpus),
    ]
    atheris.Setup(argv, target)
    atheris.Fuzz()


def _child_hypothesis(name: str, seconds: int) -> None:
    """Run one target under Hypothesis for about ``seconds`` and print the execution count."""
    from hypothesis import HealthCheck, given, settings

    from tests.fuzz.targets import TARGETS
    from tests.fuzz.test_fuzz import _inputs

    target = TARGETS[name]
    count = 0
    deadline = time.monotonic() + seconds

    @settings(
        max_examples=10_000_000,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(_inputs(name))
    def run(data: bytes) -> None:
        nonlocal count
        if time.monotonic() > deadline:
            return
        count += 1
        target(data)

    try:
        run()
    finally:
        print(f"Done {count} runs in {seconds} second(s)", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run the targets one after the other, each in a child process; print the executions."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("targets", nargs="*", help="targets to run (default: all of TARGETS)")
    p.add_argument("--seconds", type=int, default=60, help="run time per target (default 60)")
    p.add_argument("--engine", choices=["auto", "atheris", "hypothesis"], default="auto")
    p.add_argument("--corpus", type=Path, default=ROOT / ".venv" / "fuzz-corpus")
    p.add_argument("--child", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    engine = args.engine
    if engine == "auto":
        engine = "atheris" if _have_atheris() else "hypothesis"
    if args.child:
        corpus = args.corpus / args.child
        if engine == "atheris":
            _child_atheris(args.child, args.seconds, corpus, args.corpus)
        else:
            _child_hypothesis(args.child, args.seconds)
        return 0
    from tests.fuzz.targets import TARGETS  # not in the child: atheris must instrument it first

    names = args.targets or list(TARGETS)
    unknown = [n for n in names if n not in TARGETS]
    if unknown:
        p.error(f"unknown target(s) {unknown}; known: {', '.join(TARGETS)}")
    print(f"fuzzing with {engine}, {args.seconds} s per target", flush=True)
    results: list[tuple[str, str, int]] = []
    failed = False
    for name in names:
        _seed_corpus(name, args.corpus / name)
        cmd = [sys.executable, "-m", "tests.fuzz.run", "--child", name, "--engine", engine]
        cmd += ["--seconds", str(args.seconds), "--corpus", str(args.corpus)]
        r = subprocess.run(
            cmd,
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=False,
            env=dict(os.environ, PYTHONPATH=str(ROOT)),
        )
        m = re.search(r"Done (\d+) runs in", r.stderr)
        runs = m.group(1) if m else "?"
        cov = re.findall(r"cov: (\d+) ft: (\d+)", r.stderr)
        if cov:
            runs += f" executions, coverage {cov[-1][0]} edges / {cov[-1][1]} features"
        else:
            runs += " executions"
        status = "ok" if r.returncode == 0 else f"FAILED (exit {r.returncode})"
        failed |= r.returncode != 0
        results.append((name, status, int(m.group(1)) if m else -1))
        print(f"{name:16s} {status:20s} {runs}", flush=True)
        if r.returncode != 0:
            print(r.stderr[-4000:], file=sys.stderr)
    total = sum(n for _, _, n in results if n > 0)
    print(f"total {total} executions ({engine})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
