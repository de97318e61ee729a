"""Obstacle tracking: association across frames and velocities, ego-motion compensated (issue 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wcnav_core.config import Params
from wcnav_core.geometry import camera_to_wheelchair, sensor_intrinsics
from wcnav_core.perception import Perception
from wcnav_core.perception.synthetic import Cylinder, render_depth
from wcnav_core.perception.tracking import Tracker, chair_to_world
from wcnav_core.types import Pose

RATE_HZ = 30.0


def world_to_chair(p: np.ndarray, pose: Pose) -> np.ndarray:
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    dx, dy = p[0] - pose.x, p[1] - pose.y
    return np.array([c * dx + s * dy, -s * dx + c * dy, p[2]])


def test_chair_to_world_rotates_then_translates() -> None:
    out = chair_to_world(np.array([[1.0, 0.0, 0.5]]), Pose(2.0, 3.0, math.pi / 2))
    np.testing.assert_allclose(out, [[2.0, 4.0, 0.5]], atol=1e-12)


def test_walking_person_velocity_within_0_2_m_s_after_one_second_with_a_turning_chair() -> None:
    rng = np.random.default_rng(3)
    tracker = Tracker()
    v_person = np.array([0.0, -1.0])  # crossing in front, 1 m/s
    tracks = ()
    for i in range(int(RATE_HZ) + 1):
        t = i / RATE_HZ
        # the chair drives forward at 0.4 m/s while turning at 0.3 rad/s: ego-motion to compensate
        pose = Pose(0.4 * t, 0.0, 0.3 * t)
        person_w = np.array([3.0, 1.5, 0.9]) + np.r_[v_person * t, 0.0]
        seen = world_to_chair(person_w, pose) + rng.normal(0.0, 0.03, 3)  # 3 cm centroid noise
        wall = world_to_chair(np.array([4.0, -2.0, 0.5]), pose) + rng.normal(0.0, 0.01, 3)
        tracks, per_cluster = tracker.update(np.array([seen, wall]), np.full((2, 3), 0.5), pose, t)
    assert len(tracks) == 2 and len({tr.track_id for tr in tracks}) == 2
    person = tracks[int(per_cluster[0])]
    # reported along the chair's axes: rotate back to the world to compare
    h = 0.3 * (i / RATE_HZ)
    vx = math.cos(h) * person.velocity[0] - math.sin(h) * person.velocity[1]
    vy = math.sin(h) * person.velocity[0] + math.cos(h) * person.velocity[1]
    assert math.hypot(vx - v_person[0], vy - v_person[1]) < 0.2
    wall_track = tracks[int(per_cluster[1])]
    assert math.hypot(*wall_track.velocity[:2]) < 0.1  # a static obstacle stays static while the chair turns
    assert person.age_s == pytest.approx(1.0, abs=1e-9)


def test_tracks_keep_their_ids_and_unseen_tracks_expire() -> None:
    tracker = Tracker()
    pose = Pose(0.0, 0.0, 0.0)
    a = np.array([[2.0, 0.0, 0.5]])
    t1, _ = tracker.update(a, np.ones((1, 3)), pose, 0.0)
    t2, _ = tracker.update(a + np.array([0.03, 0.0, 0.0]), np.ones((1, 3)), pose, 1 / RATE_HZ)
    assert t1[0].track_id == t2[0].track_id
    # unseen for longer than max_missing_s: a cluster at the same place starts a new track
    t3, _ = tracker.update(a, np.ones((1, 3)), pose, 2.0)
    assert t3[0].track_id != t1[0].track_id
    # a cluster far outside the gate is a new track, not a jump of the old one
    t4, _ = tracker.update(np.array([[2.0, 0.0, 0.5], [2.0, 3.0, 0.5]]), np.ones((2, 3)), pose, 2.0 + 1 / RATE_HZ)
    assert len({tr.track_id for tr in t4}) == 2


def test_moving_cylinder_rendered_at_30_hz_is_tracked_through_the_pipeline() -> None:
    """End to end: synthetic noisy depth frames of a person-sized cylinder walking at 1 m/s."""
    p = Params()
    s = p.sensor
    intr, cam = sensor_intrinsics(s), camera_to_wheelchair(s)
    rng = np.random.default_rng(4)
    perception = Perception(p)
    obs = None
    for i in range(int(RATE_HZ) + 1):
        t = i / RATE_HZ
        person = Cylinder(x=2.6, y=0.8 - 1.0 * t, radius=0.2, z0=0.0, z1=1.7)
        frame = render_depth(intr, cam, solids=(person,), noise_sigma=0.005, rng=rng, stamp=t)
        obs = perception.fast(frame, pose=Pose(0.0, 0.0, 0.0))
    assert obs is not None and len(obs.tracks) == 1
    tr = obs.tracks[0]
    assert math.hypot(tr.velocity[0] - 0.0, tr.velocity[1] - (-1.0)) < 0.2
    assert tr.centroid[1] == pytest.approx(-0.2, abs=0.15)
    # every obstacle point is labelled with that track
    assert obs.labels is not None and np.all(obs.labels[obs.points[:, 2] > 0.0] == 0)


def _whole_then_cut(rng: np.random.Generator, still: bool) -> tuple[np.ndarray, np.ndarray]:
    """A cluster seen whole for a second walking at a random 0.3-0.8 m/s (the chair standing at the origin), then
    cut by the side of the image for 1.2 s: standing still there, or walking on (its cut centroid moving on at
    half its speed or more, as the visible part of a walker does). Returns (the walk's velocity, the track's
    velocity at the end), world frame."""
    tracker = Tracker()
    pose = Pose(0.0, 0.0, 0.0)
    heading = rng.uniform(-math.pi, math.pi)
    v = rng.uniform(0.3, 0.8) * np.array([math.cos(heading), math.sin(heading), 0.0])
    p = np.array([2.5, rng.uniform(-1.0, 1.0), 0.9])
    tracks = ()
    for i in range(int(2.2 * RATE_HZ)):
        t = i / RATE_HZ
        cut = t >= 1.0
        if not (cut and still):
            p = p + (v if not cut else v * rng.uniform(0.5, 1.0)) / RATE_HZ
        seen = p + rng.normal(0.0, 0.01, 3)
        tracks, _ = tracker.update(seen[None, :], np.full((1, 3), 0.5), pose, t, cut=np.array([cut]))
    return v, np.asarray(tracks[0].velocity)


@pytest.mark.parametrize("seed", range(6))
def test_a_cut_cluster_that_stands_still_loses_the_speed_its_whole_frames_gave(seed: int) -> None:
    # A box beside a chair that had driven past it kept, cut by the view's edge, the speed its sliding whole
    # frames had given, for as long as the chair then stood: the gate saw it coming at the chair and allowed no turn.
    _, vel = _whole_then_cut(np.random.default_rng(seed), still=True)
    assert math.hypot(vel[0], vel[1]) < 0.05


@pytest.mark.parametrize("seed", range(6))
def test_a_cut_cluster_that_moves_on_keeps_a_velocity_from_its_whole_frames(seed: int) -> None:
    # the cut centroid's own motion is not the walker's: the whole frames' velocity stands (not dropped) while it
    # moves on
    v, vel = _whole_then_cut(np.random.default_rng(100 + seed), still=False)
    assert math.hypot(vel[0], vel[1]) > 0.5 * math.hypot(v[0], v[1])
    assert float(vel[:2] @ v[:2]) > 0.7 * math.hypot(vel[0], vel[1]) * math.hypot(v[0], v[1])
