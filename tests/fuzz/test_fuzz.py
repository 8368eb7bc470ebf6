"""A short fuzz run of every target (Hypothesis, a fixed budget); ``make fuzz`` runs them long."""

from __future__ import annotations

from collections.abc import Callable

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.fuzz.targets import SEEDS, TARGETS

EXAMPLES = 150  # per target; the long runs (make fuzz) are coverage-guided


@st.composite
def mutated(draw: st.DrawFn, seeds: list[bytes]) -> bytes:
    """A seed with a few random edits: byte flips, insertions, deletions, a cut, a splice."""
    data = bytearray(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(0, 8))):
        op = draw(st.sampled_from(["flip", "set", "insert", "delete", "cut", "splice"]))
        i = draw(st.integers(0, max(0, len(data))))
        if op == "flip" and data:
            j = min(i, len(data) - 1)
            data[j] ^= 1 << draw(st.integers(0, 7))
        elif op == "set" and data:
            data[min(i, len(data) - 1)] = draw(st.integers(0, 255))
        elif op == "insert":
            data[i:i] = draw(st.binary(max_size=16))
        elif op == "delete":
            del data[i : i + draw(st.integers(1, 16))]
        elif op == "cut":
            del data[i:]
        elif op == "splice":
            other = draw(st.sampled_from(seeds))
            k = draw(st.integers(0, len(other)))
            data[i:i] = other[k : k + draw(st.integers(1, 64))]
    return bytes(data)


def _inputs(name: str) -> st.SearchStrategy[bytes]:
    seeds = SEEDS[name]()
    return st.one_of(st.binary(max_size=1024), mutated(seeds), st.sampled_from(seeds))


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_fuzz_target_short_run(name: str) -> None:
    """The target holds its invariants on random and mutated inputs (a fixed, modest budget)."""
    target: Callable[[bytes], None] = TARGETS[name]

    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(_inputs(name))
    def run(data: bytes) -> None:
        target(data)

    run()


@pytest.mark.parametrize("name", sorted(TARGETS))
def test_every_target_has_seeds_that_run(name: str) -> None:
    """Each target runs cleanly on its own seeds (the starting corpus of the long runs)."""
    for seed in SEEDS[name]():
        TARGETS[name](seed)
