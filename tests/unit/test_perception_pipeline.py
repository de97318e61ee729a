"""Perception on synthetic frames whose geometry is known exactly (issue 4)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wcnav_core.config import Params, SensorParams
from wcnav_core.geometry import camera_to_wheelchair, sensor_intrinsics
from wcnav_core.perception import Perception, zone_height
from wcnav_core.perception.pipeline import pool_min, voxel_indices
from wcnav_core.perception.synthetic import Box, render_depth
from wcnav_core.types import DepthFrame


def frame_for(params: Params, **kw) -> DepthFrame:
    s = params.sensor
    return render_depth(sensor_intrinsics(s), camera_to_wheelchair(s), **kw)


BOX = Box((2.0, -0.3, 0.0), (2.4, 0.3, 0.6))  # a box 2 m ahead of the axle, 0.6 m high


def test_flat_floor_gives_no_obstacle_points() -> None:
    p = Params()
    obs = Perception(p).fast(frame_for(p))
    assert not obs.blind
    assert obs.points.shape == (0, 3)


def test_box_points_lie_on_the_box_and_nothing_else() -> None:
    p = Params()
    obs = Perception(p).fast(frame_for(p, solids=(BOX,)))
    pts = obs.points
    assert len(pts) > 200
    tol = 0.03
    assert np.all(pts[:, 0] >= BOX.lo[0] - tol) and np.all(pts[:, 0] <= BOX.hi[0] + tol)
    assert np.all(np.abs(pts[:, 1]) <= BOX.hi[1] + tol)
    assert np.all(pts[:, 2] <= BOX.hi[2] + tol)
    # the floor cut keeps the box down to a few centimetres over the floor
    assert pts[:, 2].min() < 0.12


def test_zero_and_nan_both_mean_no_return() -> None:
    p = Params()
    f = frame_for(p, solids=(BOX,))
    zeros = dataclasses.replace(f, depth=np.nan_to_num(f.depth, nan=0.0))
    a, b = Perception(p).fast(f).points, Perception(p).fast(zeros).points
    np.testing.assert_array_equal(a, b)


def test_points_above_the_zone_top_are_cut() -> None:
    p = Params()
    top = zone_height(p)
    assert top == pytest.approx(p.wheelchair.height + 0.05)
    shelf = Box((2.0, -0.3, top + 0.1), (2.3, 0.3, top + 0.4))  # a suspended box above the zone
    low = Box((2.5, -0.3, 0.3), (2.8, 0.3, 0.6))
    obs = Perception(p).fast(frame_for(p, solids=(shelf, low)))
    assert len(obs.points) > 50  # the low box
    assert obs.points[:, 2].max() <= top
    # the paper's 1 m chair and zone: the shelf at 1.5-1.8 m no longer counts; a box at 1.2 m is cut
    p2 = p.with_value("wheelchair.height", 1.0).with_value("dvz.zone_height", 1.0)
    mid = Box((2.0, -0.3, 0.8), (2.3, 0.3, 1.2))
    obs2 = Perception(p2).fast(frame_for(p2, solids=(mid,)))
    assert len(obs2.points) > 20 and obs2.points[:, 2].max() <= 1.0


def test_the_chairs_own_body_is_removed() -> None:
    # a steep mount that sees the footrest: a box inside the body outline, in front of the axle
    p = Params().with_value("sensor.pitch_deg", 60.0)
    footrest = Box((0.55, -0.2, 0.05), (0.74, 0.2, 0.15))
    obs = Perception(p).fast(frame_for(p, solids=(footrest,)))
    wc = p.wheelchair
    inside = (obs.points[:, 0] <= wc.front + 0.02) & (np.abs(obs.points[:, 1]) <= wc.width / 2)
    assert not np.any(inside & (obs.points[:, 2] > 0.0))
    # the same box placed outside the body is seen
    outside = Box((1.0, -0.2, 0.05), (1.2, 0.2, 0.15))
    obs = Perception(p).fast(frame_for(p, solids=(outside,)))
    assert np.count_nonzero(obs.points[:, 2] > 0.04) > 20


def test_too_few_valid_pixels_is_blind() -> None:
    p = Params()
    f = frame_for(p)
    depth = f.depth.copy()
    depth[: int(0.9 * depth.shape[0])] = np.nan  # 10 % valid < min_valid_fraction 0.2
    obs = Perception(p).fast(dataclasses.replace(f, depth=depth))
    assert obs.blind and obs.valid_fraction < 0.2 and len(obs.points) == 0
    assert Perception(p).full(dataclasses.replace(f, depth=depth)).blind


def test_step_down_is_marked_where_the_floor_disappears() -> None:
    p = Params()
    edge = 2.0
    obs = Perception(p).fast(frame_for(p, step_at_x=edge, step_depth=0.3))
    markers = obs.points[obs.points[:, 2] == 0.0]
    assert len(markers) > 50
    # on the floor, beyond the edge, inside the watched range (2.5 m ahead)
    assert markers[:, 0].min() >= edge - 0.05
    assert markers[:, 0].max() <= 2.5 + 1e-6
    # and ahead of the chair, where it would drive
    assert np.any(np.abs(markers[:, 1]) < 0.2)


def test_a_small_step_within_the_floor_band_is_not_a_drop_off() -> None:
    p = Params()
    obs = Perception(p).fast(frame_for(p, step_at_x=2.0, step_depth=0.01))
    assert len(obs.points) == 0


def test_no_return_patch_on_the_floor_is_an_obstacle() -> None:
    # a black or glass patch: no depth where the floor should be
    p = Params()
    f = frame_for(p)
    depth = f.depth.copy()
    depth[400:440, 280:360] = np.nan
    obs = Perception(p).fast(dataclasses.replace(f, depth=depth))
    markers = obs.points[obs.points[:, 2] == 0.0]
    assert len(markers) > 10
    assert np.all(markers[:, 0] > p.wheelchair.front) and np.all(markers[:, 0] < 2.5)
    # speckle (isolated missing pixels) is not
    depth = f.depth.copy()
    depth[::37, ::41] = np.nan
    assert len(Perception(p).fast(dataclasses.replace(f, depth=depth)).points) == 0


def test_dead_sensor_border_is_not_a_drop_off() -> None:
    p = Params()
    f = frame_for(p)
    depth = f.depth.copy()
    depth[:, -16:] = np.nan  # the Kinect's dead band at the right edge
    assert len(Perception(p).fast(dataclasses.replace(f, depth=depth)).points) == 0


def test_full_path_finds_the_configured_floor_and_the_box() -> None:
    p = Params()
    r = Perception(p).full(frame_for(p, solids=(BOX,)))
    assert r.frame == "wheelchair"
    assert r.floor is not None
    assert r.floor.normal[2] == pytest.approx(1.0, abs=1e-3)
    assert r.floor.offset == pytest.approx(0.0, abs=0.01)
    assert r.camera_height_m == pytest.approx(0.9, abs=0.01)
    assert r.pitch_deg == pytest.approx(15.0, abs=0.5)
    assert r.warnings == ()
    assert len(r.obstacles) == 1
    ob = r.obstacles[0]
    assert ob.min[0] == pytest.approx(2.0, abs=0.05)
    assert ob.max[2] == pytest.approx(0.6, abs=0.05)
    assert abs(ob.centroid[1]) < 0.05
    data = r.to_json()
    assert set(data) >= {"frame", "valid_points", "floor", "obstacles", "timings_ms"}
    assert data["floor"]["camera_height_m"] == pytest.approx(0.9, abs=0.01)
    assert {"total", "cloud", "voxel", "floor", "clusters"} <= set(data["timings_ms"])


@pytest.mark.parametrize(
    ("true_key", "true_value", "what"),
    [("mount_z", 1.0, "below the camera"), ("pitch_deg", 20.0, "tilted")],
)
def test_a_mis_mounted_sensor_is_warned_about(true_key: str, true_value: float, what: str) -> None:
    configured = Params()
    actual = dataclasses.replace(configured.sensor, **{true_key: true_value})
    frame = render_depth(sensor_intrinsics(actual), camera_to_wheelchair(actual), solids=(BOX,))
    r = Perception(configured).full(frame)
    assert r.mount_check is not None
    assert any(what in w for w in r.warnings), r.warnings
    if true_key == "mount_z":
        assert r.mount_check.height_error_m == pytest.approx(0.1, abs=0.02)
        assert r.camera_height_m == pytest.approx(1.0, abs=0.02)
    else:
        assert r.mount_check.pitch_error_deg == pytest.approx(5.0, abs=0.5)
        assert r.pitch_deg == pytest.approx(20.0, abs=0.5)


def test_unknown_mount_is_estimated_from_the_floor() -> None:
    sensor = SensorParams(mount_z=1.1, pitch_deg=25.0)
    frame = render_depth(sensor_intrinsics(sensor), camera_to_wheelchair(sensor), solids=(BOX,))
    r = Perception(Params(), mount_known=False).full(frame)
    assert r.frame == "floor"
    assert r.camera_height_m == pytest.approx(1.1, abs=0.01)
    assert r.pitch_deg == pytest.approx(25.0, abs=0.3)
    assert r.roll_deg == pytest.approx(0.0, abs=0.3)
    # in the floor frame (origin below the camera) the box stands 2 - 0.25 m ahead, 0.6 m high
    assert len(r.obstacles) == 1
    assert r.obstacles[0].min[0] == pytest.approx(2.0 - sensor.mount_x, abs=0.05)
    assert r.obstacles[0].max[2] == pytest.approx(0.6, abs=0.05)
    # the fast path, mount unknown, calibrates itself the same way
    obs = Perception(Params(), mount_known=False).fast(frame)
    assert len(obs.points) > 100 and obs.points[:, 2].max() == pytest.approx(0.6, abs=0.05)


def test_no_floor_and_no_mount_reports_in_the_camera_frame() -> None:
    intr = sensor_intrinsics(SensorParams())
    depth = np.full((intr.height, intr.width), 2.0, dtype=np.float32)  # a wall facing the camera
    r = Perception(Params(), mount_known=False).full(DepthFrame(depth, 0.0, intr))
    assert r.frame == "camera" and r.floor is None
    assert r.to_json()["floor"] is None
    assert len(r.obstacles) == 1
    assert r.obstacles[0].centroid[2] == pytest.approx(2.0, abs=0.02)  # optical z forward


def test_pool_min_is_the_nearest_valid_return_of_each_block() -> None:
    rng = np.random.default_rng(1)
    d = rng.uniform(0.5, 4.0, (48, 64)).astype(np.float32)
    d[rng.random(d.shape) < 0.3] = np.nan
    d[rng.random(d.shape) < 0.1] = 0.0
    d[:4, :4] = np.nan  # a block with no return at all
    out = pool_min(d, 4)
    blocks = np.where(d > 0, d, np.inf).reshape(12, 4, 16, 4).min(axis=(1, 3))
    valid = np.isfinite(blocks)
    np.testing.assert_array_equal(out[valid], blocks[valid])
    assert not np.any(out[~valid] > 0)


def test_voxel_indices_keep_one_point_per_voxel() -> None:
    rng = np.random.default_rng(2)
    pts = rng.uniform(-1, 1, (5000, 3)).astype(np.float32)
    idx = voxel_indices(pts, 0.2)
    keys = np.floor((pts - pts.min(axis=0)) / np.float32(0.2)).astype(int)
    assert len(idx) == len(np.unique(keys, axis=0))
    assert len(np.unique(keys[idx], axis=0)) == len(idx)


def test_binary_open_matches_scipy() -> None:
    from scipy import ndimage

    from wcnav_core.perception.pipeline import binary_open

    rng = np.random.default_rng(5)
    for n in (3, 5):
        m = rng.random((60, 80)) > 0.3
        np.testing.assert_array_equal(binary_open(m, n), ndimage.binary_opening(m, structure=np.ones((n, n), bool)))


def test_people_one_behind_the_other_are_two_obstacles_and_a_box_is_one() -> None:
    from wcnav_core.perception.synthetic import Cylinder

    p = Params()
    near = Cylinder(2.0, 0.0, 0.2, 0.0, 1.3)
    far = Cylinder(2.45, 0.3, 0.2, 0.0, 1.3)  # overlaps the near one in the image, 14 cm behind it
    r = Perception(p).full(frame_for(p, solids=(near, far)))
    people = [c for c in r.obstacles if c.size[2] > 1.0]
    assert len(people) == 2
    a, b = sorted(people, key=lambda c: c.centroid[0])
    assert abs(a.centroid[1]) < 0.1 and b.centroid[1] > 0.2  # the far one is partly hidden: seen left of 0.3
    # a box seen at a grazing angle on its top is still one obstacle (front and top faces touch)
    r = Perception(p).full(frame_for(p, solids=(Box((2.0, -0.3, 0.0), (3.0, 0.3, 0.7)),)))
    assert len(r.obstacles) == 1


@pytest.mark.parametrize(("width", "height"), [(160, 120), (320, 240)])
def test_smaller_frames_are_pooled_less_and_give_the_same_box(width: int, height: int) -> None:
    p = Params()
    s = p.sensor
    frame = render_depth(sensor_intrinsics(s).scaled(width, height), camera_to_wheelchair(s), solids=(BOX,))
    obs = Perception(p).fast(frame)
    assert len(obs.points) > 300  # the preview's 160x120 frame is pooled to 80x60, not 40x30
    assert obs.points[:, 0].min() == pytest.approx(2.0, abs=0.03)
    r = Perception(p).full(frame)
    assert len(r.obstacles) == 1 and r.camera_height_m == pytest.approx(0.9, abs=0.01)
