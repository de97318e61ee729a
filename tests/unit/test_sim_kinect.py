"""The simulated Kinect: floor depth for the mount, agreement with the world's raycast, noise σ(z), seeding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wcnav_core.config import SensorParams
from wcnav_core.geometry import camera_to_wheelchair, pixel_rays
from wcnav_core.scenario import Obstacle, Room, Scenario, Target, load_scenario
from wcnav_core.sim.kinect import SimulatedKinect, depth_sigma
from wcnav_core.sim.world import World
from wcnav_core.types import Pose

QUIET = SensorParams(noise=False)


def world_of(*obstacles: Obstacle, room: Room | None = None) -> World:
    return World(Scenario("t", "", 60.0, Pose(-10.0, -10.0, 0.0), Target(10.0, 10.0), room, tuple(obstacles)))


def floor_depth(sensor: SensorParams, intr) -> np.ndarray:
    """Analytic depth of the floor z = 0 for each pixel: the mount height over the ray's fall."""
    rays = pixel_rays(intr) @ camera_to_wheelchair(sensor)[:3, :3].T
    with np.errstate(divide="ignore"):
        return np.where(rays[..., 2] < 0, sensor.mount_z / -rays[..., 2], np.inf)


def test_flat_floor_gives_the_mounts_depth() -> None:
    k = SimulatedKinect(world_of(), QUIET, 640, 480)
    f = k.render(Pose(1.0, -2.0, 0.7), 0.0)
    assert f.depth.shape == (480, 640) and f.depth.dtype == np.float32
    # the optical axis, pitched 15 deg down from 0.9 m, meets the floor at 0.9 / sin(15 deg)
    intr = f.intrinsics
    assert (intr.fx, intr.fy, intr.cx, intr.cy) == (594.21, 591.04, 339.5, 242.7)
    expected = floor_depth(QUIET, intr)
    expected = np.where((expected >= 0.5) & (expected <= 4.0), expected, np.nan)
    np.testing.assert_allclose(f.depth, expected, rtol=1e-5, equal_nan=True)
    # the principal point's row (242.7 lies between rows 242 and 243)
    row = f.depth[242:244, 300:380]
    assert np.nanmean(row) == pytest.approx(0.9 / math.sin(math.radians(15)), rel=2e-3)
    # above the horizon nothing is hit: the top rows are empty; the bottom rows see the floor
    assert np.isnan(f.depth[:100]).all()
    assert np.isfinite(f.depth[-1]).all()


def test_floor_depth_at_a_low_resolution_and_another_mount() -> None:
    sensor = SensorParams(noise=False, mount_z=1.2, pitch_deg=25.0)
    k = SimulatedKinect(world_of(), sensor, 160, 120)
    f = k.render(Pose(0.0, 0.0, 0.0), 0.0)
    assert f.depth.shape == (120, 160)
    assert f.intrinsics.fx == pytest.approx(594.21 / 4)
    expected = floor_depth(sensor, f.intrinsics)
    expected = np.where((expected >= 0.5) & (expected <= 4.0), expected, np.nan)
    np.testing.assert_allclose(f.depth, expected, rtol=1e-5, equal_nan=True)


def test_wall_ahead_at_the_optical_axis() -> None:
    # facing +x, the camera at x = 0.25; the east wall's inner face 2 m ahead of the camera
    room = Room((-3.0, -3.0, 2.25, 3.0), 2.5)
    k = SimulatedKinect(world_of(room=room), QUIET, 640, 480)
    f = k.render(Pose(0.0, 0.0, 0.0), 0.0)
    rays = pixel_rays(f.intrinsics) @ camera_to_wheelchair(QUIET)[:3, :3].T
    # the rays of the middle row that reach the wall before the floor: depth = 2 / ray_x
    v = 200
    wall = 2.0 / rays[v, :, 0]
    floor = floor_depth(QUIET, f.intrinsics)[v]
    np.testing.assert_allclose(f.depth[v], np.minimum(wall, floor), rtol=1e-5)


_SCENE = Scenario(
    "s",
    "",
    60.0,
    Pose(0.0, 0.0, 0.0),
    Target(3.0, 0.0),
    Room((-1.0, -2.0, 4.0, 2.0), 2.0),
    (
        Obstacle("box", (2.0, 0.4, 0.4), (0.4, 0.5, 0.8), yaw_deg=20),
        Obstacle("cylinder", (1.8, -0.5, 0.6), radius=0.15, height=1.2),
        Obstacle("sphere", (2.8, 0.0, 0.3), radius=0.3),
        Obstacle("box", (1.5, 0.0, 1.3), (0.6, 0.6, 0.1)),
        Obstacle("box", (0.8, 0.9, 0.2), (0.3, 0.3, 0.4), velocity=(0.0, -0.2, 0.0)),
    ),
)


@pytest.mark.parametrize("size", [(160, 120), (320, 240)])
def test_render_matches_the_worlds_raycast(size: tuple[int, int]) -> None:
    """The frustum culling and per-resolution ray cache change nothing: every pixel equals World.raycast."""
    w = World(_SCENE)
    k = SimulatedKinect(w, QUIET, *size)
    pose, t = Pose(0.1, 0.05, 0.15), 1.5
    f = k.render(pose, t)
    origin, rot = k.camera_pose(pose)
    dirs = (pixel_rays(f.intrinsics) @ rot.T).reshape(-1, 3)
    ref = w.raycast(origin, dirs, t).reshape(f.depth.shape)
    ref = np.where((ref >= 0.5) & (ref <= 4.0), ref, np.nan)
    np.testing.assert_allclose(f.depth, ref, rtol=1e-4, atol=1e-5, equal_nan=True)
    assert np.sum(np.isfinite(f.depth) & (f.depth < 2.5)) > 100  # the obstacles are in view


def test_noise_follows_sigma_of_depth() -> None:
    sensor = SensorParams(noise=True)
    k = SimulatedKinect(world_of(), sensor, 640, 480, np.random.default_rng(1))
    truth = floor_depth(sensor, k.intrinsics)
    frames = [k.render(Pose(0.0, 0.0, 0.0), 0.1 * i).depth for i in range(4)]
    noisy = np.stack(frames)
    ok = np.isfinite(noisy) & (truth[None] > 0.6) & (truth[None] < 3.9)
    z = np.broadcast_to(truth, noisy.shape)[ok]
    r = (noisy[ok] - z) / depth_sigma(z)
    assert r.size > 300_000
    assert abs(float(r.mean())) < 0.01
    assert float(r.std()) == pytest.approx(1.0, abs=0.01)
    # and per depth band: the error grows with depth as σ(z) does (≈ 2.6 mm at 1.2 m, ≈ 19 mm at 3.5 m)
    for lo, hi in ((1.0, 1.4), (3.3, 3.7)):
        band = (z >= lo) & (z < hi)
        err = (noisy[ok] - z)[band]
        assert float(err.std()) == pytest.approx(float(np.sqrt(np.mean(depth_sigma(z[band]) ** 2))), rel=0.03)
    # the flat floor has no depth edges: nothing is dropped inside the valid band
    assert np.isfinite(noisy[:, (truth > 0.6) & (truth < 3.9)]).all()


def test_same_seed_same_frames_other_seed_other_frames() -> None:
    def frames(seed: int) -> list[np.ndarray]:
        k = SimulatedKinect(World(_SCENE), SensorParams(), 160, 120, np.random.default_rng(seed))
        return [k.render(Pose(0.0, 0.0, 0.1 * i), 0.1 * i).depth for i in range(3)]

    a, b, c = frames(4), frames(4), frames(5)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0], equal_nan=True)


def test_edge_dropouts_are_on_the_background_side_of_outlines() -> None:
    post = Obstacle("box", (2.0, 0.0, 0.6), (0.3, 0.3, 1.2))
    room = Room((-1.0, -2.0, 3.5, 2.0), 2.5)
    quiet = SimulatedKinect(world_of(post, room=room), QUIET, 320, 240).render(Pose(0, 0, 0), 0.0).depth
    k = SimulatedKinect(world_of(post, room=room), SensorParams(), 320, 240, np.random.default_rng(2), edge_dropout=1.0)
    noisy = k.render(Pose(0, 0, 0), 0.0).depth
    dropped = np.isnan(noisy) & (quiet > 0.6) & (quiet < 3.9)  # not merely pushed out of range by noise
    assert dropped.sum() > 50
    # every dropped pixel is on the far side of a jump: some 4-neighbour is nearer by over 0.03 1/m in
    # inverse depth (1.95 m behind 1.75 m, say)
    q = np.where(np.isfinite(quiet), quiet, 99.0)
    rows, cols = np.nonzero(dropped)
    for i, j in zip(rows, cols):
        near = [
            q[a, b]
            for a, b in ((i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1))
            if 0 <= a < q.shape[0] and 0 <= b < q.shape[1]
        ]
        assert 1.0 / min(near) - 1.0 / q[i, j] > 0.03
    # the post itself (the pixels it changes from the empty room's view) keeps every pixel
    empty = SimulatedKinect(world_of(room=room), QUIET, 320, 240).render(Pose(0, 0, 0), 0.0).depth
    post_px = np.isfinite(quiet) & ~np.isclose(quiet, empty, rtol=1e-4)
    assert post_px.sum() > 500 and np.isfinite(noisy[post_px]).all()
    # with dropouts off, only noise: the same pixels are valid as without noise
    k0 = SimulatedKinect(
        world_of(post, room=room), SensorParams(), 320, 240, np.random.default_rng(2), edge_dropout=0.0
    )
    off = k0.render(Pose(0, 0, 0), 0.0).depth
    inner = np.isfinite(quiet) & (quiet > 0.55) & (quiet < 3.95)
    assert np.isfinite(off[inner]).all()


def test_valid_range_and_moving_obstacles() -> None:
    near_box = Obstacle("box", (0.6, 0.0, 0.5), (0.1, 2.0, 1.0))  # 0.3 m ahead of the camera
    f = SimulatedKinect(world_of(near_box), QUIET, 160, 120).render(Pose(0, 0, 0), 0.0)
    assert np.isnan(f.depth).all()  # too near everywhere: no return below 0.5 m
    person = Obstacle("cylinder", (2.5, 3.0, 0.85), radius=0.25, height=1.7, velocity=(0.0, -1.0, 0.0))
    k = SimulatedKinect(world_of(person), QUIET, 160, 120)
    before = k.render(Pose(0, 0, 0), 0.0)
    after = k.render(Pose(0, 0, 0), 3.0)
    assert np.nanmin(after.depth[:60]) < 2.5 < np.nanmin(np.where(np.isnan(before.depth[:60]), 9, before.depth[:60]))
    assert (before.seq, after.seq, after.stamp) == (0, 1, 3.0)


def test_paper_scenes_render() -> None:
    for name in ("paper-real-static", "paper-suspended"):
        s = load_scenario(name)
        k = SimulatedKinect(World(s), s.params().sensor, 160, 120, np.random.default_rng(0))
        f = k.render(s.start, 0.0)
        assert 0.3 < np.isfinite(f.depth).mean() < 1.0
        assert np.nanmin(f.depth) >= 0.5 and np.nanmax(f.depth) <= 4.0


def test_bad_size_is_refused() -> None:
    with pytest.raises(ValueError, match="at least 2x2"):
        SimulatedKinect(world_of(), QUIET, 1, 1)


def test_the_noise_draws_are_standard_normal() -> None:
    """The Box-Muller draws behind the depth noise: mean 0, sd 1, normal by a KS test (seeded), finite,
    and the same for the same seed."""
    from scipy import stats

    from wcnav_core.sim.kinect import standard_normal_f32

    x = standard_normal_f32(np.random.default_rng(1), (301, 333))
    assert x.shape == (301, 333) and x.dtype == np.float32 and np.isfinite(x).all()
    assert abs(float(x.mean())) < 0.01 and abs(float(x.std()) - 1.0) < 0.01
    assert stats.kstest(x.ravel(), "norm").pvalue > 0.01
    assert abs(float(np.mean(np.abs(x) > 2.0)) - 2 * stats.norm.sf(2.0)) < 0.002  # the tails too
    assert np.array_equal(x, standard_normal_f32(np.random.default_rng(1), (301, 333)))


@pytest.mark.parametrize("model", ["realsense_d435", "realsense_d455"])
def test_a_realsense_model_renders_its_view_and_its_noise(model: str) -> None:
    from wcnav_core.config import Params

    sensor = Params().with_value("sensor.model", model).sensor
    k = SimulatedKinect(world_of(), sensor, 848, 480, np.random.default_rng(2))
    assert (k.intrinsics.width, k.intrinsics.height, k.intrinsics.fx) == (848, 480, 430.0)
    truth = floor_depth(sensor, k.intrinsics)
    noisy = np.stack([k.render(Pose(0.0, 0.0, 0.0), 0.1 * i).depth for i in range(3)])
    ok = np.isfinite(noisy) & (truth[None] > sensor.min_range + 0.1) & (truth[None] < sensor.max_range - 0.2)
    z = np.broadcast_to(truth, noisy.shape)[ok]
    # the D4xx's error grows with the square of distance from zero (stereo: z² subpixel / (f baseline))
    r = (noisy[ok] - z) / (sensor.noise_k * z * z)
    assert r.size > 100_000
    assert abs(float(r.mean())) < 0.02 and float(r.std()) == pytest.approx(1.0, abs=0.02)
    assert not np.allclose(sensor.depth_sigma(z), depth_sigma(z))  # not the Kinect's
    # its wider view: the floor fills the image's corners out to the camera's range
    assert float(np.nanmax(noisy)) <= sensor.max_range
