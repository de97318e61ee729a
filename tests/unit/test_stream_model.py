"""A camera's own stream description (``StreamModel``) and how it becomes the run's sensor model."""

from __future__ import annotations

import math

import pytest

from wcnav_core.config import Params
from wcnav_core.sensors import SensorError, StreamModel, SyntheticSource, sensor_from_stream
from wcnav_core.types import Intrinsics

GOOD = {"width": 848, "height": 480, "fx": 421.0, "fy": 421.0, "cx": 424.0, "cy": 240.0}


def test_a_drivers_message_becomes_a_model_only_when_whole_and_sane():
    m = StreamModel.from_message(GOOD)
    assert m == StreamModel(Intrinsics(848, 480, 421.0, 421.0, 424.0, 240.0), None)
    assert StreamModel.from_message({**GOOD, "min_range_m": 0.3, "max_range_m": 6.0}).depth_range_m == (0.3, 6.0)
    # a range that is no range is left out; the intrinsics still count
    assert StreamModel.from_message({**GOOD, "min_range_m": 6.0, "max_range_m": 0.3}).depth_range_m is None
    for bad in (None, "848x480", {**GOOD, "fx": math.nan}, {**GOOD, "fy": -1.0}, {**GOOD, "width": 0},
                {k: v for k, v in GOOD.items() if k != "cy"}, {**GOOD, "cx": "left"}):
        assert StreamModel.from_message(bad) is None, bad


def test_the_stream_replaces_the_models_intrinsics_and_nothing_else():
    s = Params().with_sections({"sensor": {"model": "realsense_d435", "mount_z": 1.1}}).sensor
    out = sensor_from_stream(s, StreamModel(Intrinsics(640, 480, 380.0, 381.0, 318.0, 241.0)))
    assert (out.width_px, out.height_px, out.fx, out.fy, out.cx, out.cy) == (640, 480, 380.0, 381.0, 318.0, 241.0)
    assert (out.model, out.mount_z, out.min_range, out.max_range, out.noise_k) == (
        s.model, 1.1, s.min_range, s.max_range, s.noise_k)
    ranged = sensor_from_stream(s, StreamModel(Intrinsics(640, 480, 380.0, 381.0, 318.0, 241.0), (0.3, 6.0)))
    assert (ranged.min_range, ranged.max_range) == (0.3, 6.0)
    with pytest.raises(SensorError, match="cannot take"):
        sensor_from_stream(s, StreamModel(Intrinsics(640, 480, 380.0, 381.0, 318.0, 241.0), (0.3, 25.0)))


def test_a_source_without_its_own_stream_keeps_the_configured_model():
    from wcnav_core.live import adopt_stream_model

    src = SyntheticSource(lambda seq, t: None, Intrinsics(640, 480, 380.0, 380.0, 319.5, 239.5))
    assert src.stream_model is None
    params = Params()
    assert adopt_stream_model(params, src) == (params, "")
