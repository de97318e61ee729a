"""The perception benchmarks run and report in the speed suite's form (figures are printed by
``wcnav bench``, never asserted)."""

from __future__ import annotations

import pytest

from wcnav_core.bench import perception as bench

pytestmark = pytest.mark.skipif(not bench.data_dir().is_dir(), reason="shared/data/depth is not there")

KEYS = {"name", "unit", "median", "p90", "reference", "reference_median", "ratio"}


@pytest.mark.slow
def test_perception_benchmarks_report_every_field() -> None:
    for fn, name in ((bench.bench_perception_full, "perception_full_ms"), (bench.bench_frame_to_points, "frame_to_points_ms")):
        e = fn(repeat=1, reference_repeat=1)
        assert KEYS <= set(e) and e["name"] == name and e["unit"] == "ms"
        assert 0 < e["median"] <= e["p90"] and e["reference_median"] > 0 and e["ratio"] > 0


def test_the_speed_suite_finds_its_entry_point() -> None:
    assert bench.bench_perception_full_ms is bench.bench_perception_full
    assert len(bench.REAL_FRAMES) == 8 and all((bench.data_dir() / f).is_file() for f in bench.REAL_FRAMES)
