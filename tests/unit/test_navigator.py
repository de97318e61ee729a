"""Navigator closed loop in a synthetic world of points (no simulator): around a pole and a box to the
goal with clearance, passing under what is above the zone, faults and stops."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wcnav_core.bench.controllers import Box, Cylinder, sensor_points
from wcnav_core.config import Params
from wcnav_core.kinematics import integrate_arc
from wcnav_core.memory import box_distance, world_to_body
from wcnav_core.navigator import Navigator
from wcnav_core.types import Mode, Observation, Pose


def _surface(solids):
    out = []
    for s in solids:
        if isinstance(s, Cylinder):
            a = np.linspace(0, 2 * np.pi, 90, endpoint=False)
            out.append(np.stack([s.x + s.radius * np.cos(a), s.y + s.radius * np.sin(a), np.full(90, s.z_lo + 0.01)], 1))
        else:
            xs, ys = np.linspace(s.lo[0], s.hi[0], 40), np.linspace(s.lo[1], s.hi[1], 40)
            gx, gy = np.meshgrid(xs, ys)
            out.append(np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, s.lo[2] + 0.01)], 1))
    return np.concatenate(out)


def _drive(solids, start, target, params=None, duration=60.0, hfov=57.0):
    p = params or Params()
    nav = Navigator(p)
    pose, t, dt = start, 0.0, 0.05
    surface = _surface(solids)
    low = surface[surface[:, 2] < p.wheelchair.height]
    clearance, modes = math.inf, set()
    while t < duration:
        pts = sensor_points(solids, pose, hfov_deg=hfov, n_h=64, n_v=48)
        cmd = nav.step(Observation(points=pts, stamp=t), pose, target, t).command
        assert cmd.is_finite()
        modes.add(cmd.mode)
        pose = integrate_arc(pose, cmd.v_left, cmd.v_right, p.wheelchair.wheelbase, dt)
        t += dt
        if len(low):
            clearance = min(clearance, float(box_distance(world_to_body(low, pose), p.wheelchair).min()))
        if math.hypot(target[0] - pose.x, target[1] - pose.y) < 0.15:
            return True, clearance, modes, nav
    return False, clearance, modes, nav


@pytest.mark.parametrize("solid", [Cylinder(2.2, 0.1, 0.15, 0.0, 1.2), Box((2.0, -0.3, 0.0), (2.5, 0.2, 0.8))])
def test_goes_around_an_obstacle_to_the_goal_with_clearance(solid):
    reached, clearance, modes, _ = _drive([solid], Pose(0.0, 0.0, 0.0), (4.5, 0.0))
    assert reached
    assert clearance > 0.15
    assert Mode.DVZ in modes


def test_passes_under_what_is_above_the_zone_and_avoids_what_reaches_into_it():
    high = Box((2.0, -0.5, 1.6), (2.5, 0.5, 2.0))  # underside above the 1.45 m zone top
    reached, _, modes, _ = _drive([high], Pose(0.0, 0.0, 0.0), (4.0, 0.0), duration=30)
    assert reached and modes == {Mode.FLC}
    # reaches down to 1.2 m (head height); an all-around sensor, since the default Kinect mount
    # (0.9 m, pitched 15 deg down) cannot see 1.2 m closer than ~3 m
    low = Box((2.0, -0.3, 1.2), (2.5, 0.3, 2.0))
    reached, clearance, modes, _ = _drive([low], Pose(0.0, 0.0, 0.0), (4.0, 0.0), duration=40, hfov=360.0)
    assert Mode.DVZ in modes
    assert clearance > 0.05


def test_no_target_stops_and_faults_latch_until_rearm():
    nav = Navigator(Params())
    obs = Observation.empty(0.0)
    assert nav.step(obs, Pose(0, 0, 0), None, 0.0).command.is_stop
    cmd = nav.step(obs, Pose(0, 0, 0), (3.0, 0.0), 0.05).command
    assert not cmd.is_stop
    nav.fault("link silent")
    for k in range(3):
        c = nav.step(obs, Pose(0, 0, 0), (3.0, 0.0), 0.1 + 0.05 * k).command
        assert c.is_stop and c.mode == Mode.STOP
    assert nav.last.fault == "link silent"
    nav.rearm()
    assert not nav.step(obs, Pose(0, 0, 0), (3.0, 0.0), 0.3).command.is_stop


def test_blind_frames_for_longer_than_the_timeout_latch_a_fault():
    p = Params()
    nav = Navigator(p)
    nav.step(Observation.empty(0.0), Pose(0, 0, 0), (3.0, 0.0), 0.0)
    t = 0.0
    while t < p.supervisor.sensor_timeout_s + 0.1:
        t += 0.05
        cmd = nav.step(Observation(points=np.zeros((0, 3)), stamp=t, blind=True), Pose(0, 0, 0), (3.0, 0.0), t).command
    assert cmd.is_stop and "sensor stale" in nav.last.fault
    # a good frame does not clear a latched fault
    assert nav.step(Observation.empty(t + 0.05), Pose(0, 0, 0), (3.0, 0.0), t + 0.05).command.is_stop


def test_non_finite_pose_stops_and_latches():
    nav = Navigator(Params())
    cmd = nav.step(Observation.empty(0.0), Pose(float("nan"), 0, 0), (3.0, 0.0), 0.0).command
    assert cmd.is_stop and nav.last.fault


def test_a_reused_observation_is_not_merged_again_at_the_new_pose():
    nav = Navigator(Params())
    pole = np.array([[2.0, 0.0, z] for z in np.linspace(0.1, 1.0, 10)])
    obs = Observation(points=pole, stamp=0.0)
    nav.step(obs, Pose(0.0, 0.0, 0.0), (5.0, 0.0), 0.0)
    n = len(nav.memory)
    # 50 ms later the chair has moved 0.3 m; the same frame (same stamp) comes again
    nav.step(obs, Pose(0.3, 0.0, 0.0), (5.0, 0.0), 0.05)
    assert len(nav.memory) == n
    seen = nav.memory.points_in_body_frame(Pose(0.3, 0.0, 0.0), 0.05)
    assert np.allclose(seen[:, 0], 1.7, atol=0.01)  # still where it was seen, 2.0 m in the world
    # a new frame (new stamp) with the same points is merged at the new pose
    nav.step(Observation(points=pole, stamp=0.1), Pose(0.3, 0.0, 0.0), (5.0, 0.0), 0.1)
    assert np.isclose(nav.memory.points_in_body_frame(Pose(0.3, 0.0, 0.0), 0.1)[:, 0].max(), 2.0, atol=0.01)


def test_staleness_counts_from_the_last_new_frame_not_from_the_last_call():
    p = Params()
    nav = Navigator(p)
    same = Observation(points=np.zeros((0, 3)), stamp=0.0)
    t = 0.0
    while t < p.supervisor.sensor_timeout_s - 0.06:  # the same frame again within the timeout: fine
        nav.step(same, Pose(0, 0, 0), (3.0, 0.0), t)
        t += 0.05
    assert not nav.last.fault
    while t < p.supervisor.sensor_timeout_s + 0.1:  # ... and beyond it: stale, although never blind
        cmd = nav.step(same, Pose(0, 0, 0), (3.0, 0.0), t).command
        t += 0.05
    assert cmd.is_stop and "sensor stale" in nav.last.fault
    fresh = Navigator(p)
    for k in range(20):  # a new frame every other step (10 Hz frames, 20 Hz steps) never goes stale
        fresh.step(Observation(points=np.zeros((0, 3)), stamp=0.1 * (k // 2)), Pose(0, 0, 0), (3.0, 0.0), 0.05 * k)
    assert not fresh.last.fault


JACKAL = Params().with_sections({"wheelchair": {"length": 0.508, "width": 0.43, "height": 0.5,
                                                "axle_from_rear": 0.254, "wheelbase": 0.376}})


def _pole(x: float, y: float, r: float = 0.075) -> np.ndarray:
    a = np.linspace(-np.pi / 2, np.pi / 2, 20)  # the half facing the chair
    zs = np.linspace(0.05, 0.45, 5)
    aa, zz = np.meshgrid(a, zs)
    return np.stack([x - r * np.cos(aa.ravel()), y + r * np.sin(aa.ravel()), zz.ravel()], 1)


def _blind_run(params: Params, seconds: float) -> tuple[Navigator, list]:
    """A valid frame with a pole 0.45 m ahead of the sensor (the chair at rest: no target yet), then only
    blind frames (new stamps), the target 3 m ahead."""
    nav = Navigator(params)
    pose = Pose(0.0, 0.0, 0.0)
    nav.step(Observation(points=_pole(params.sensor.mount_x + 0.45, 0.0), stamp=0.0), pose, None, 0.0)
    cmds, t = [], 0.0
    while t < seconds:
        t += 0.05
        obs = Observation(points=np.zeros((0, 3)), stamp=round(t, 2), blind=True)
        cmds.append(nav.step(obs, pose, (3.0, 0.0), t).command)
    return nav, cmds


def test_blind_frames_with_an_obstacle_just_ahead_are_too_near_not_stale_and_never_drive_on():
    nav, cmds = _blind_run(JACKAL, 1.0)  # 5 x the 0.2 s sensor timeout
    assert not nav.last.fault
    wb = JACKAL.wheelchair.wheelbase
    from wcnav_core.kinematics import wheels_to_body

    assert all(wheels_to_body(c.v_left, c.v_right, wb)[0] <= 1e-9 for c in cmds)  # no forward motion
    # with nothing remembered in front the same blind frames are a stale sensor (the existing rule)
    nav2 = Navigator(JACKAL)
    nav2.step(Observation.empty(0.0), Pose(0, 0, 0), (3.0, 0.0), 0.0)
    for k in range(1, 8):
        nav2.step(Observation(points=np.zeros((0, 3)), stamp=0.05 * k, blind=True), Pose(0, 0, 0), (3.0, 0.0), 0.05 * k)
    assert "sensor stale" in nav2.last.fault


def test_too_near_blind_frames_latch_a_stale_fault_after_the_blocked_timeout():
    p = JACKAL.with_sections({"supervisor": {"blocked_timeout_s": 1.0}})
    nav, cmds = _blind_run(p, 1.5)
    assert cmds[-1].is_stop and "sensor stale" in nav.last.fault


def test_guard_points_guard_their_own_step_only():
    p = Params()
    nav = Navigator(p)
    pose = Pose(0.0, 0.0, 0.0)
    nav.step(Observation.empty(0.0), pose, (3.0, 0.0), 0.0)
    # a map's wall 5 cm ahead of the bumper, which the memory does not hold: no forward motion
    ys = np.linspace(-0.6, 0.6, 25)
    wall = np.stack([np.full(25, p.wheelchair.front + 0.05), ys, np.full(25, 0.5)], 1)
    from wcnav_core.kinematics import wheels_to_body

    c = nav.step(Observation.empty(0.05), pose, (3.0, 0.0), 0.05, guard_points=wall).command
    assert wheels_to_body(c.v_left, c.v_right, p.wheelchair.wheelbase)[0] <= 1e-9
    c = nav.step(Observation.empty(0.1), pose, (3.0, 0.0), 0.1).command  # not given again: gone
    assert wheels_to_body(c.v_left, c.v_right, p.wheelchair.wheelbase)[0] > 0.0


def test_free_distances_from_a_larger_reach_histogram_equal_a_direct_run() -> None:
    from wcnav_core.navigator import free_distances, polar_histogram

    wc = Params().wheelchair
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(-4, 4, (60, 2)), rng.uniform(0.1, 1.2, 60)])
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) > 1.2]  # none inside the turning circle: not every run is 0
    dirs = np.linspace(-math.pi, math.pi, 73)
    hist = polar_histogram(pts, 5.0)
    for reach in (1.5, 2.5, 3.3):
        direct = free_distances(pts, dirs, wc, 0.1, reach)
        assert np.array_equal(direct, free_distances(pts, dirs, wc, 0.1, reach, histogram=hist))
        assert np.isfinite(direct).any() and np.isinf(direct).any()
