"""Process tuning for a soft real-time Python service: the GIL hand-over and the garbage collector.

The perception thread runs Python between its kernels; by default the event-loop thread may then
wait up to 5 ms for the GIL, which shows as setpoint jitter, so the daemon hands it over sooner.
A full cyclic GC over the ~80k objects of the imported libraries takes ~20 ms on the loop thread
(a late setpoint): the daemon collects once after start-up and exempts them from later GCs.
"""

from __future__ import annotations

import contextlib
import gc
import sys
from collections.abc import Iterator

GIL_SWITCH_INTERVAL_S = 0.0005


@contextlib.contextmanager
def fast_gil_handover() -> Iterator[None]:
    """Set the interpreter's thread switch interval to :data:`GIL_SWITCH_INTERVAL_S` meanwhile."""
    previous = sys.getswitchinterval()
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    try:
        yield
    finally:
        sys.setswitchinterval(previous)


@contextlib.contextmanager
def frozen_heap() -> Iterator[None]:
    """Collect once, then keep every object alive now out of later collections meanwhile."""
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
