"""Parameter models: defaults, validation (one line naming the key), TOML round trip, --set."""

from __future__ import annotations

import math
from dataclasses import fields

import pytest

from wcnav_core.config import (
    SECTIONS,
    ConfigError,
    Params,
    apply_sets,
    dump_profile,
    field_info,
    load_profile,
    parse_set,
    save_profile,
)


def test_defaults_follow_the_design():
    p = Params()
    assert p.wheelchair.height == 1.40
    assert (p.wheelchair.length, p.wheelchair.width, p.wheelchair.axle_from_rear) == (1.10, 0.65, 0.35)
    assert p.wheelchair.wheelbase == 0.55 and p.wheelchair.max_wheel_speed == 1.0
    assert (p.sensor.mount_x, p.sensor.mount_z, p.sensor.pitch_deg) == (0.25, 0.9, 15.0)
    assert (p.sensor.fx, p.sensor.fy, p.sensor.cx, p.sensor.cy) == (594.21, 591.04, 339.5, 242.7)
    assert p.sensor.rate_hz == 30 and p.sensor.min_valid_fraction == 0.2
    assert p.supervisor.control_hz == 20 and p.supervisor.sensor_timeout_s == 0.2
    assert p.supervisor.link_timeout_s == 0.3 and p.dvz.memory_s == 4.0 and p.dvz.law == "robust"
    assert p.dvz.i_dvz_to_flc < p.dvz.i_flc_to_dvz


def test_every_field_documents_its_unit_and_meaning():
    for name, cls in SECTIONS.items():
        for f in fields(cls):
            info = field_info(name, f.name)
            assert info["doc"], f"{name}.{f.name} has no doc"
            assert "unit" in info


def test_profile_round_trip(tmp_path):
    p = apply_sets(Params(), ["wheelchair.width=0.7", "dvz.law=paper", "dvz.c_xmin=0.9", "sensor.noise=false"])
    path = tmp_path / "p.toml"
    save_profile(p, path)
    assert load_profile(path) == p
    assert dump_profile(load_profile(path)) == dump_profile(p)


def test_set_parses_toml_literals_and_bare_words():
    assert parse_set("dvz.law=paper") == ("dvz.law", "paper")
    assert parse_set("wheelchair.width=0.7") == ("wheelchair.width", 0.7)
    assert parse_set("sensor.noise=false") == ("sensor.noise", False)
    assert parse_set("flc.distance_peaks=[0, 1, 2, 3, 4]")[1] == [0, 1, 2, 3, 4]


@pytest.mark.parametrize(
    ("expr", "needle"),
    [
        ("wheelchair.width=-1", "wheelchair.width"),
        ("wheelchair.wheelbase=0", "wheelchair.wheelbase"),
        ("wheelchair.width=nan", "finite"),
        ("wheelchair.width=inf", "finite"),
        ("wheelchair.width=wide", "expected a number"),
        ("sensor.noise=3", "true or false"),
        ("sensor.width_px=1.5", "integer"),
        ("wheelchair.max_wheel_speed=2.0", "at most 1.8"),
        ("supervisor.sensor_timeout_s=0.6", "at most 0.5"),
        ("supervisor.link_timeout_s=1", "at most 0.5"),
        ("dvz.memory_s=0.5", "at least 1.0"),
        ("dvz.i_dvz_to_flc=1.0", "hysteresis"),
        ("dvz.law=fast", "one of robust, paper"),
        ("wheelchair.colour=red", "unknown key"),
        ("cockpit.x=1", "unknown section"),
        ("nodot=1", "section.key"),
        ("sensor.min_range=5", "less than sensor.max_range"),
    ],
)
def test_bad_values_are_refused_with_one_line_naming_the_key(expr, needle):
    with pytest.raises(ConfigError) as exc:
        apply_sets(Params(), [expr])
    msg = str(exc.value)
    assert needle in msg
    assert "\n" not in msg
    assert expr.split("=")[0].split(".")[0] in msg or needle in ("section.key",)


def test_profile_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("version = 1\n[wheelchair]\nwidth = 'x'\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: wheelchair\.width"):
        load_profile(bad)
    nover = tmp_path / "nover.toml"
    nover.write_text("[wheelchair]\nwidth = 0.7\n")
    with pytest.raises(ConfigError, match="version"):
        load_profile(nover)
    garbage = tmp_path / "garbage.toml"
    garbage.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match=r"garbage\.toml"):
        load_profile(garbage)
    with pytest.raises(ConfigError, match="no such file"):
        load_profile(tmp_path / "missing.toml")
    future = tmp_path / "future.toml"
    future.write_text("version = 2\n")
    with pytest.raises(ConfigError, match="unsupported version"):
        load_profile(future)


def test_failed_save_leaves_the_old_file(tmp_path):
    path = tmp_path / "p.toml"
    save_profile(Params(), path)
    before = path.read_text()
    with pytest.raises(ConfigError):
        save_profile(Params(), tmp_path / "no-such-dir" / "p.toml")
    assert path.read_text() == before


def test_params_are_immutable():
    p = Params()
    with pytest.raises(AttributeError):
        p.wheelchair.width = 1.0  # type: ignore[misc]
    assert math.isclose(p.wheelchair.front, 0.75)


def test_sensor_model_sets_the_cameras_figures_and_later_keys_override_them():
    from wcnav_core.config import SENSOR_MODELS, Params, apply_sets

    # the default camera's figures are the table's kinect_v1: one source for both
    kinect = SENSOR_MODELS["kinect_v1"]
    s = Params().sensor
    assert s.model == "kinect_v1"
    assert (s.width_px, s.height_px, s.fx, s.fy, s.cx, s.cy, s.min_range, s.max_range,
            s.noise_sigma0, s.noise_k, s.noise_z0) == tuple(vars(kinect).values())
    d435 = apply_sets(Params(), ["sensor.model=realsense_d435"]).sensor
    assert (d435.width_px, d435.height_px, d435.fx, d435.min_range, d435.max_range) == (848, 480, 430.0, 0.2, 3.0)
    assert d435.depth_sigma(2.0) == pytest.approx(4.0 * 0.08 / (430.0 * 0.050))  # 15 mm at 2 m
    assert d435.mount_z == s.mount_z  # the mount is the chair's, not the camera's
    d455 = apply_sets(Params(), ["sensor.mount_z=1.1", "sensor.model=realsense_d455", "sensor.max_range=5"]).sensor
    assert (d455.mount_z, d455.max_range, d455.min_range) == (1.1, 5.0, 0.35)
    assert d455.depth_sigma(4.0) < 0.02 * 4.0  # the datasheet's "< 2 % at 4 m"
    profile = Params().with_sections({"sensor": {"model": "realsense_d435", "fx": 425.0}}).sensor
    assert (profile.fx, profile.width_px) == (425.0, 848)
    back = apply_sets(Params(), ["sensor.model=realsense_d435", "sensor.model=kinect_v1"]).sensor
    assert back == Params().sensor
    with pytest.raises(ConfigError, match=r"sensor.model: must be one of kinect_v1, realsense_d435, realsense_d455"):
        apply_sets(Params(), ["sensor.model=kinect2"])
