"""bench perception --filters: every librealsense filter variant runs on the same frames."""

from __future__ import annotations

from pathlib import Path

from companiond.config import load_config
from companiond.tools.bench_filters import filter_benchmark, format_filters, variants

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "sitl_fixtures" / "recordings" / "scene-pass-160x120.db3"
CONFIG = ROOT / "sitl_fixtures" / "recordings" / "fixtures.yaml"


def test_filters_on_a_recording_report_time_and_detection() -> None:
    """Each variant reports a filter time and a detection rate; no filter detects every pair."""
    cfg = load_config(CONFIG)
    r = filter_benchmark(cfg.perception, recording=FIXTURE)
    assert set(r["variants"]) == {name for name, _ in variants(None)}
    none = r["variants"]["none"]
    assert none["pairs"] == 30 and none["detection_rate"] == 1.0
    dec = r["variants"]["decimation 2"]
    assert dec["filter_median_ms"] >= 0.0 and dec["pairs"] == 30
    assert "decimation 2" in format_filters(r)


def test_configured_chain_is_added_when_one_is_on() -> None:
    """A config with a filter on adds its chain as a variant; all off adds nothing."""
    from companiond.config.service import RealSenseFilterConfig

    assert "configured chain" not in dict(variants(RealSenseFilterConfig()))
    on = RealSenseFilterConfig.model_validate({"decimation": 2, "temporal": {"enabled": True}})
    assert dict(variants(on))["configured chain"] == on
