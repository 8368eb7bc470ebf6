"""The review's figures: the T-zone's wire box from above, and the side view (height against
range) with the enforced T-zone against the scene's true crossarm and wires."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from companiond.cli import main
from companiond.config import load_config
from companiond.sim.lockstep import fly
from companiond.sim.scenario import load_scenario, scene_from_dict
from companiond.tools.review import plots
from companiond.tools.review.reader import FlightLog, read_flight
from companiond.tools.review.summary import pole_estimate, protection_radius_m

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


# -- the side view: height against range ---------------------------------------------------------

ROOT = Path(__file__).resolve().parents[2]
LOGS = ROOT / "sitl_fixtures" / "logs"
TRUE_ARM_UP_M = 6.0 - 0.15  # the scene's pole top less the crossarm's below_top_m


@pytest.fixture(scope="module")
def climb_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The first 13 s of tzone-climb-arm (in from 3 m to the standoff under the crossarm's end,
    then the climb, eased outward until the crossarm is seen) in lockstep with the simulator's
    ideal detector, under both laws: the barrier places the T-zone from the crossarm it sees;
    the paper law has none."""
    out: dict[str, Path] = {}
    scn = dataclasses.replace(load_scenario("tzone-climb-arm"), duration_s=13.0)
    for law in ("barrier", "paper"):
        cfg = scn.config(load_config(ROOT / "config" / "sitl.yaml"), law=law)
        _, log = fly(scn, cfg, seed=0, truth_detect=True)
        out[law], _ = log.write(tmp_path_factory.mktemp(law) / "climb")
    return out


def _side(flight: FlightLog) -> Any:
    pole = pole_estimate(flight)
    return plots.plot_side(flight, protection_radius_m(flight), pole, 0.7)


def _gids(fig: Any) -> dict[str, list[Any]]:
    (ax,) = fig.axes
    out: dict[str, list[Any]] = {}
    for artist in [*ax.patches, *ax.lines, *ax.collections]:
        if artist.get_gid():
            out.setdefault(artist.get_gid(), []).append(artist)
    return out


def _legend(fig: Any) -> str:
    return "\n".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())


def test_side_view_draws_the_enforced_t_band_where_it_was_placed(
    climb_logs: dict[str, Path],
) -> None:
    """Barrier: the band of the ticks' ``tzone`` (h_z / 2 = 2 m about the crossarm it saw, within
    0.1 m of the true height), beside the scene's crossarm (reach r_c 1.5 m), the wires (from
    range 1.35 m, 0.9 r_c) and the true wire box; the path's ranges are the flown 3 m in to
    the standoff (1.3 m) and out again."""
    flight = read_flight(climb_logs["barrier"])
    placed = plots.tzone_placements(flight)
    assert [p["case"] for p in placed] == ["crossarm"]
    assert -placed[0]["down_m"] == pytest.approx(TRUE_ARM_UP_M, abs=0.1)
    fig = _side(flight)
    g = _gids(fig)
    (band,) = g["tzone-enforced"]
    assert band.get_y() == pytest.approx(-placed[0]["down_m"] - placed[0]["half_height_m"])
    assert band.get_height() == pytest.approx(2.0 * placed[0]["half_height_m"])
    assert band.get_height() == pytest.approx(4.0, abs=0.01)
    assert "tzone-enforced-far" in g  # a box along the wires, not the swept disc
    (arm,) = g["crossarm"]
    assert arm.get_width() == pytest.approx(1.5) and arm.get_y() < TRUE_ARM_UP_M < (
        arm.get_y() + arm.get_height()
    )
    assert len(g["wire"]) == 2
    for w in g["wire"]:
        assert w.get_xdata()[0] == pytest.approx(1.35, abs=1e-6)
    assert "wire-box-true" in g and "pole" in g
    segs = g["path"][0].get_segments()
    ranges = [x for s in segs for x in s[:, 0]]
    assert min(ranges) == pytest.approx(1.3, abs=0.1) and max(ranges) == pytest.approx(
        3.0, abs=0.05
    )
    assert "T-zone enforced: wire box, crossarm seen" in _legend(fig)
    assert "no T-zone" not in fig.axes[0].get_title()


def test_side_view_without_a_t_zone_says_so(climb_logs: dict[str, Path]) -> None:
    """Paper law: no enforced band, the title says why; the scene's true T is still drawn."""
    flight = read_flight(climb_logs["paper"])
    assert plots.tzone_placements(flight) == []
    fig = _side(flight)
    g = _gids(fig)
    assert "tzone-enforced" not in g and "path" in g
    assert "crossarm" in g and "wire" in g and "wire-box-true" in g
    assert "paper law: no T-zone enforced" in fig.axes[0].get_title()


def test_review_writes_the_side_view(
    climb_logs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``companiond review`` writes side.png beside the other panels and embeds it in the page."""
    out = tmp_path / "rev"
    assert main(["review", str(climb_logs["barrier"]), "--out", str(out)]) == 0
    capsys.readouterr()
    assert (out / "side.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (out / "report.html").read_text()
    assert "Side view" in page and page.count("src='data:image/png;base64,") == 5


def test_real_flight_without_a_scene_draws_the_path_against_range(tmp_path: Path) -> None:
    """A flight log of a real vehicle (no scene, no SITL truth): the pole from the detections,
    the path against range, 'no T-zone in the log' in the title."""
    lines = (LOGS / "sample-breach.jsonl").read_text().splitlines()
    start = json.loads(lines[0])
    start.pop("scene", None)
    p = tmp_path / "real.jsonl"
    p.write_text("\n".join([json.dumps(start), *lines[1:]]) + "\n")
    flight = read_flight(p)
    assert flight.sim is None and pole_estimate(flight)["source"] == "detections"  # type: ignore[index]
    fig = _side(flight)
    g = _gids(fig)
    assert "path" in g and "crossarm" not in g and "tzone-enforced" not in g
    assert "no T-zone in the log" in fig.axes[0].get_title()


def _ticks_log(tmp_path: Path, pos: Any, tzone: Any = None) -> FlightLog:
    recs = [
        {"event": "run_start", "t": 0.0, "schema": 1, "protection_radius_m": 2.0},
        *(
            {
                "event": "tick",
                "t": 0.1 * i,
                "mode": "inspect",
                "state": 2,
                "range_m": 3.0,
                "bearing_rad": 0.0,
                "yaw_rad": 0.0,
                "detected": True,
                "pole_held": False,
                "pos_ned": pos(i),
                "tzone": tzone,
            }
            for i in range(20)
        ),
    ]
    p = tmp_path / "odd.jsonl"
    p.write_text("".join(json.dumps(r) + "\n" for r in recs))
    return read_flight(p)


def test_side_view_skipped_without_positions_or_heights(tmp_path: Path) -> None:
    """No positions, or positions whose heights are all null: no side view (None), no raise;
    some null heights: drawn from the others."""
    assert _side(_ticks_log(tmp_path, lambda i: None)) is None
    assert _side(_ticks_log(tmp_path, lambda i: [-3.0, 0.1 * i, None])) is None
    fig = _side(_ticks_log(tmp_path, lambda i: [-3.0, 0.1 * i, None if i % 2 else -2.0]))
    segs = _gids(fig)["path"][0].get_segments()
    assert len(segs) == 9 and all(s[0][1] == pytest.approx(2.0) for s in segs)


def test_bad_tzone_values_are_read_as_not_placed_with_a_warning(tmp_path: Path) -> None:
    """A ``tzone`` of the wrong shape or with NaN-like values: counted in one warning, no band,
    the figure still drawn; the swept slab (a null width): a band over every range."""
    bad = {"case": "crossarm", "down_m": "high", "half_height_m": -1.0, "half_width_m": 2.2}
    for tz in (bad, "box", {"case": 7}):
        flight = _ticks_log(tmp_path, lambda i: [-3.0, 0.0, -2.0], tz)
        assert any("tzone" in w for w in flight.warnings)
        assert plots.tzone_placements(flight) == []
        assert "tzone-enforced" not in _gids(_side(flight))
    slab = {"case": "swept", "down_m": -5.0, "half_height_m": 1.0, "half_width_m": None}
    fig = _side(_ticks_log(tmp_path, lambda i: [-3.0, 0.0, -2.0], slab))
    (band,) = _gids(fig)["tzone-enforced"]
    assert band.get_y() == pytest.approx(4.0) and band.get_height() == pytest.approx(2.0)
    assert band.get_width() == pytest.approx(band.axes.get_xlim()[1])
    assert "slab without end" in _legend(fig)


def test_range_is_to_a_tilted_pole_centreline_at_each_height() -> None:
    """A point on the centreline of a pole tilted 10 deg toward east, 4 m up, is at range 0;
    the vertical through the base would put it 4 tan(10 deg) away."""
    scn = scene_from_dict({"pole": {"tilt_deg": 10.0, "tilt_azimuth_deg": 90.0}})
    pole = {"north_m": 0.0, "east_m": 0.0, "source": "sim truth"}
    east = 4.0 * math.tan(math.radians(10.0))
    n, e, d = np.array([0.0]), np.array([east]), np.array([-4.0])
    assert plots._ranges(n, e, d, pole, scn)[0] == pytest.approx(0.0, abs=1e-9)
    vertical = dict(pole, source="detections")
    assert plots._ranges(n, e, d, vertical, scn)[0] == pytest.approx(east, abs=1e-9)


def test_corrupt_scene_is_not_drawn() -> None:
    """A logged scene with an absurd size (1e300 m crossarm) or a NaN is not used; a sane one
    is."""
    assert plots._scene_obj({"crossarm": {"half_length_m": 1e300}}) is None
    assert plots._scene_obj({"pole": {"height_m": math.nan}}) is None
    assert plots._scene_obj({"crossarm": {"half_length_m": 1.5}}) is not None
