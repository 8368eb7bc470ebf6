"""The path panel draws the T-zone's wire box from above when the flight protected it."""

from __future__ import annotations

import pytest

pytest.importorskip("matplotlib")

from companiond.tools.review import plots

SCENE = {"crossarm": {"half_length_m": 1.5, "yaw_deg": 0.0}}
POLE = {"north_m": 0.0, "east_m": 0.0, "source": "sim truth"}


def _start(law: str, enabled: bool) -> dict[str, object]:
    return {"control": {"law": law, "tzone": {"enabled": enabled, "box_half_width_m": 2.2}}}


def test_wire_box_band_along_the_wires() -> None:
    """Barrier with the T-zone on: two lines d_z either side of the pole across the wires (the
    crossarm runs north, so the lines run east at north +-2.2 m) and one legend entry; paper,
    the T-zone off or no crossarm: nothing."""
    from matplotlib.figure import Figure

    ax = Figure().add_subplot()
    handles = plots._draw_wire_box(ax, SCENE, POLE, _start("barrier", True))
    assert len(handles) == 1 and "2.2" in handles[0].get_label()
    assert len(ax.lines) == 2
    for line, north in zip(ax.lines, (-2.2, 2.2), strict=True):
        (x1, y1), (x2, y2) = line._xy1, line._xy2  # type: ignore[attr-defined]
        assert y1 == pytest.approx(north) and y2 == pytest.approx(north) and x1 != x2
    for scene, start in (
        (SCENE, _start("paper", True)),
        (SCENE, _start("barrier", False)),
        ({}, _start("barrier", True)),
        (SCENE, None),
    ):
        assert plots._draw_wire_box(Figure().add_subplot(), scene, POLE, start) == []
