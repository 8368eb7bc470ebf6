"""The campaign's usability per pilot kind as a chart: one bar per law (and the ideal guard).

What the per-pilot lines of the campaign table print, drawn: ``intent_delivered`` on the left
axis, the stalled share of the deflected time on the right, for every pilot kind, the laws side
by side, with the usability target's lines (0.8 and 2 %) drawn across. The input is the
``by_pilot`` mapping of :func:`companiond.sim.stats.summarise` (law -> pilot -> figures), so a
flown campaign and ``--summarise FILE`` draw the same chart. Needs matplotlib (the tools extra).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

INTENT_TARGET = 0.8  # the usability target's intent delivered, per pilot kind
STALL_TARGET = 0.02  # and its stalled share of the deflected time


def _value(
    by_pilot: Mapping[str, Mapping[str, Mapping[str, Any]]], law: str, pilot: str, key: str
) -> float:
    v = by_pilot.get(law, {}).get(pilot, {}).get(key)
    return float("nan") if v is None else float(v)


def plot_by_pilot(
    by_pilot: Mapping[str, Mapping[str, Mapping[str, Any]]], title: str, out: Path
) -> Path:
    """Draw the chart into ``out`` (its suffix picks the format: .png, .svg, .pdf) and return it.

    A pilot kind a law did not fly (or a figure it has none of) leaves its bar out. Raises
    ValueError when there is nothing to draw (no law, or no pilot kind).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    laws = list(by_pilot)
    pilots = sorted({p for law in laws for p in by_pilot[law]})
    if not laws or not pilots:
        raise ValueError("no per-pilot figures to draw")
    x = np.arange(len(pilots))
    width = 0.8 / len(laws)
    fig, (ax_i, ax_s) = plt.subplots(2, 1, figsize=(max(6.0, 1.4 * len(pilots)), 6.5), sharex=True)
    for k, law in enumerate(laws):
        off = (k - 0.5 * (len(laws) - 1)) * width
        intent = [100.0 * _value(by_pilot, law, p, "intent_delivered") for p in pilots]
        stall = [100.0 * _value(by_pilot, law, p, "stalled_share") for p in pilots]
        bars = ax_i.bar(x + off, intent, width, label=law)
        ax_s.bar(x + off, stall, width, label=law, color=bars.patches[0].get_facecolor())
    ax_i.axhline(100.0 * INTENT_TARGET, color="k", lw=0.8, ls="--", label="target")
    ax_s.axhline(100.0 * STALL_TARGET, color="k", lw=0.8, ls="--", label="target")
    ax_i.set_ylabel("intent delivered (%)")
    ax_s.set_ylabel("stalled / stick deflected (%)")
    ax_i.set_title(title, fontsize=9)
    ax_i.legend(fontsize=8, ncol=len(laws) + 1)
    ax_s.set_xticks(x, pilots, rotation=20, ha="right")
    for ax in (ax_i, ax_s):
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
