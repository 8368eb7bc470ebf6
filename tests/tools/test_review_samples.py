"""``companiond review`` against the committed sample logs and their expected summaries."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pytest

from companiond.cli import main
from companiond.tools.review.reader import read_flight
from companiond.tools.review.samples import write_samples
from companiond.tools.review.summary import rounded, summarize

LOGS = Path(__file__).resolve().parents[2] / "sitl_fixtures" / "logs"
SAMPLES = ("sample-breach", "sample-truncated", "sample-unknown")


def _close(got: Any, want: Any, path: str = "") -> None:
    """Recursive equality with floats compared to 1e-3 (absolute)."""
    if isinstance(want, float) and isinstance(got, int | float):
        assert got == pytest.approx(want, abs=1e-3), path
    elif isinstance(want, dict):
        assert isinstance(got, dict), path
        assert sorted(got) == sorted(want), path
        for k in want:
            _close(got[k], want[k], f"{path}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), path
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _close(g, w, f"{path}[{i}]")
    else:
        assert got == want, path


def test_samples_regenerate_byte_for_byte(tmp_path: Path) -> None:
    """The sample generator is deterministic and the committed samples are its current output."""
    write_samples(tmp_path)
    for p in sorted(LOGS.iterdir()):
        if p.name.startswith("sample-"):
            assert (tmp_path / p.name).read_bytes() == p.read_bytes(), (
                f"{p.name} is stale: run python -m companiond.tools.review.samples"
            )


@pytest.mark.parametrize("stem", SAMPLES)
def test_sample_summary_matches_expected(stem: str) -> None:
    """Reviewing each sample gives its committed expected summary."""
    want = json.loads((LOGS / f"{stem}.expected.json").read_text())
    got = rounded(summarize(read_flight(LOGS / f"{stem}.jsonl")))
    _close(json.loads(json.dumps(got)), want)


def test_breach_sample_figures_are_the_flight_that_was_scripted() -> None:
    """The clean sample: one breach (true range), one 1 s rc_stale failsafe, no contact."""
    s = summarize(read_flight(LOGS / "sample-breach.jsonl"))
    assert s["kind"] == "sitl" and s["clean_shutdown"] is True
    assert s["range"]["source"] == "sim truth"
    assert s["breaches"]["count"] == 1
    # the sim's own summary (sim_end) says the same, computed from the same definitions
    end = s["sim_summary"]
    assert end["breaches"]["count"] == s["breaches"]["count"]
    assert end["min_range_m"] == pytest.approx(s["range"]["min_range_m"], abs=1e-4)
    assert s["breaches"]["deepest_m"] == pytest.approx(2.0 - s["range"]["min_range_m"], abs=1e-9)
    assert s["contacts"]["count"] == 0
    fs = s["failsafes"]
    assert fs["activations"] == 1 and fs["in_inspect"] == 1
    assert fs["by_kind"]["rc_stale"]["active_s"] == pytest.approx(1.0, abs=1e-6)
    # the scripted 2 s dropout burst is the longest gap
    assert s["detection"]["longest_gap_s"] == pytest.approx(2.0, abs=0.05)
    assert s["duration_s"] == pytest.approx(34.0, abs=1e-6)
    assert sum(s["time_in_state_s"].values()) == pytest.approx(34.1, abs=1e-6)
    assert s["tlog"]["bad_packets"] == 0 and s["tlog"]["setpoints"] > 0
    assert s["warnings"] == []


def test_pole_reconstructed_from_detections_without_truth(tmp_path: Path) -> None:
    """Without SITL truth or a scene, the pole is placed from range/bearing/yaw/position."""
    lines = (LOGS / "sample-breach.jsonl").read_bytes().splitlines(keepends=True)
    first = json.loads(lines[0])
    del first["scene"]
    p = tmp_path / "real.jsonl"
    p.write_bytes(json.dumps(first).encode() + b"\n" + b"".join(lines[1:]))
    s = summarize(read_flight(p))
    pole = s["pole"]
    assert pole["source"] == "detections"
    # the sample's detections carry 3 cm range and 0.01 rad bearing noise: the median is close
    assert math.hypot(pole["north_m"], pole["east_m"]) < 0.05
    assert s["kind"] == "flight" and s["contacts"] is None


def test_review_writes_five_pngs_and_a_self_contained_page(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The CLI writes the four panels and the side view, summary.json and an HTML page that
    embeds them."""
    out = tmp_path / "rev"
    rc = main(["review", str(LOGS / "sample-breach.jsonl"), "--out", str(out)])
    text, err = capsys.readouterr()
    assert rc == 0 and err == ""
    for name in ("state", "control", "path", "range", "side"):
        data = (out / f"{name}.png").read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    page = (out / "report.html").read_text()
    assert page.count("src='data:image/png;base64,") == 5
    assert not re.search(r"(src|href)=['\"]?https?:", page)  # nothing fetched from elsewhere
    assert "Breaches" in page and "rc_stale" in page
    assert json.loads((out / "summary.json").read_text())["breaches"]["count"] == 1
    # the printed table names the key figures
    for label in ("duration", "min range", "breaches of r_z", "detection", "failsafes", "latency"):
        assert label in text
    assert str(out / "report.html") in text


def test_truncated_sample_report_lists_its_warnings(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The power-loss sample is reviewed with its warnings on stderr and in the HTML page."""
    out = tmp_path / "rev"
    rc = main(["review", str(LOGS / "sample-truncated.jsonl"), "--out", str(out)])
    _, err = capsys.readouterr()
    assert rc == 0
    page = (out / "report.html").read_text()
    for needle in ("cut off mid-line", "no run_end", "partial packet"):
        assert needle in err
        assert needle in page


def test_sitl_contacts_are_counted_and_listed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Contact records in the SITL truth appear in the summary and the page."""
    for suffix in (".jsonl", ".tlog"):
        (tmp_path / f"run{suffix}").write_bytes((LOGS / f"sample-breach{suffix}").read_bytes())
    sim = (LOGS / "sample-breach.sim.jsonl").read_text().splitlines()
    contacts = [
        {"event": "contact", "t": 12.5, "object": "pole", "depth_m": 0.04},
        {"event": "contact", "t": 13.0, "object": "crossarm", "depth_m": 0.11},
    ]
    sim[-1:-1] = [json.dumps(c) for c in contacts]
    (tmp_path / "run.sim.jsonl").write_text("\n".join(sim) + "\n")
    rc = main(["review", str(tmp_path / "run.jsonl"), "--out", str(tmp_path / "rev"), "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    c = json.loads(out)["contacts"]
    assert c["count"] == 2 and c["by_object"] == {"crossarm": 1, "pole": 1}
    assert c["deepest_m"] == pytest.approx(0.11, abs=1e-9) and c["first_t_s"] == 12.5
    assert "<h2>Contacts</h2>" in (tmp_path / "rev" / "report.html").read_text()
