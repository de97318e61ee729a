"""The pure geometry behind the map and the 3D view (no Qt needed)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wcnav_app.scene import (
    Ellipsoid,
    body_corners,
    decimate,
    ellipsoid_mesh,
    frustum_lines,
    height_colors,
    mount_coverage,
    path_segments_by_mode,
)
from wcnav_core.config import Params
from wcnav_core.geometry import camera_rotation


def test_body_corners_follow_the_axle_and_heading() -> None:
    p = Params()
    c = body_corners(p, 1.0, 2.0, math.pi / 2)  # facing +y
    w = p.wheelchair
    assert c[:, 1].max() == pytest.approx(2.0 + w.front)
    assert c[:, 1].min() == pytest.approx(2.0 - w.axle_from_rear)
    assert c[:, 0].max() - c[:, 0].min() == pytest.approx(w.width)


def test_path_is_split_by_mode_with_breaks() -> None:
    xs = np.arange(6.0)
    ys = np.zeros(6)
    segs = path_segments_by_mode(xs, ys, ["FLC", "FLC", "DVZ", "FLC", "STOP", "STOP"])
    fx, _ = segs["FLC"]
    # FLC covers 0->1->2 and 3->4, separated by one NaN break
    assert np.isnan(fx).sum() == 1
    assert list(fx[~np.isnan(fx)]) == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert list(segs["DVZ"][0]) == [2.0, 3.0]
    assert list(segs["STOP"][0]) == [4.0, 5.0]


def test_height_colours_run_from_blue_to_red() -> None:
    c = height_colors(np.array([0.0, 2.0]))
    assert c[0, 2] > 0.9 and c[0, 0] < 0.1  # floor: blue
    assert c[1, 0] > 0.9 and c[1, 2] < 0.1  # top: red
    assert c.dtype == np.float32


def test_decimate_caps_the_cloud() -> None:
    pts = np.random.default_rng(0).normal(size=(95_000, 3))
    out = decimate(pts, 30_000)
    assert out.shape[0] <= 30_000
    assert out.shape[0] > 20_000
    assert decimate(pts[:10], 30_000).shape[0] == 10


def test_mount_coverage_of_the_default_mount() -> None:
    p = Params()
    cov = mount_coverage(p)
    # lower edge: 15° pitch + half the vertical field of view atan(240 / 591.04)
    low = math.radians(15.0) + math.atan2(240, 591.04)
    assert cov.floor_near == pytest.approx(0.25 + 0.9 / math.tan(low), rel=1e-6)
    assert cov.blind_range == pytest.approx(0.5)
    # the upper edge looks up by about 7°: at 4 m it sees higher than the mount
    assert cov.height_at_max > 0.9


def test_frustum_near_plane_is_the_blind_range() -> None:
    p = Params()
    lines = frustum_lines(p, 0.0, 0.0, 0.0)
    cam = np.array([p.sensor.mount_x, 0.0, p.sensor.mount_z])
    axis = camera_rotation(p.sensor.pitch_deg, p.sensor.yaw_deg) @ np.array([0.0, 0.0, 1.0])
    near = lines[0::6]  # each of the 4 edges starts with its near-plane corner
    far = lines[2::6]
    assert near.shape == (4, 3)
    assert (near - cam) @ axis == pytest.approx(np.full(4, p.sensor.min_range))
    assert np.all(lines[:, 2] >= -1e-6)  # everything is clipped at the floor
    # the lower far corners hit the floor (the 4 m plane lies below it), the upper ones do not
    assert np.sum(np.isclose(far[:, 2], 0.0, atol=1e-6)) == 2


def test_ellipsoid_mesh_has_the_semi_axes() -> None:
    v, f = ellipsoid_mesh(Ellipsoid((1.0, 2.0, 0.5), (0.9, 0.6, 0.6), 0.0))
    assert v[:, 0].max() == pytest.approx(1.9, abs=0.01)
    assert v[:, 2].max() == pytest.approx(1.1, abs=1e-6)
    assert f.max() < len(v)


def test_the_drawn_zone_is_the_controllers_zone() -> None:
    from wcnav_app.scene import dvz_zone
    from wcnav_core.dvz import zone_geometry

    p = Params()
    g = zone_geometry(p)
    slow, top = dvz_zone(p, 0.0, 0.0, 0.0, 0.0)
    fast, _ = dvz_zone(p, 0.0, 0.0, 0.0, 1.0)
    assert slow.semi_axes[0] == pytest.approx(g.c_xmin)
    assert fast.semi_axes[0] == pytest.approx(g.lambda_cx + g.c_xmin)  # c_x = lambda V² + c_xmin
    assert fast.semi_axes[1] == pytest.approx(g.ratio_y * fast.semi_axes[0])
    assert top == pytest.approx(g.zone_height)
    # heading pi/2 turns the centre onto +y
    turned, _ = dvz_zone(p, 0.0, 0.0, math.pi / 2, 0.0)
    assert turned.center[0] == pytest.approx(0.0, abs=1e-9)
    assert turned.center[1] == pytest.approx(slow.center[0])
