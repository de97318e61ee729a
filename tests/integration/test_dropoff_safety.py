"""Unknown is not free in front of the chair: a step down seen by perception stops the navigator
before the edge (perception's drop-off markers, at z = 0, must reach the zone)."""

from __future__ import annotations

import math

import numpy as np

from wcnav_core.config import Params
from wcnav_core.geometry import camera_to_wheelchair, sensor_intrinsics
from wcnav_core.kinematics import dead_reckon
from wcnav_core.navigator import Navigator
from wcnav_core.perception import Perception
from wcnav_core.perception.synthetic import render_depth
from wcnav_core.types import Pose


def drive_towards_edge(edge_x: float, step_depth: float, seconds: float = 6.0) -> list[Pose]:
    p = Params()
    s = p.sensor
    intr, cam = sensor_intrinsics(s).scaled(160, 120), camera_to_wheelchair(s)
    perception, nav = Perception(p), Navigator(p)
    pose, poses = Pose(0.0, 0.0, 0.0), []
    dt = 1.0 / p.supervisor.control_hz
    wheels = (0.0, 0.0)
    for k in range(int(seconds / dt)):
        t = k * dt
        # the edge is the world line x = edge_x, expressed in the chair's frame
        normal = (math.cos(pose.heading), -math.sin(pose.heading))
        frame = render_depth(intr, cam, step_at_x=edge_x - pose.x, step_depth=step_depth, step_normal=normal, stamp=t)
        obs = perception.fast(frame)
        cmd = nav.step(obs, pose, (edge_x + 3.0, 0.0), t).command
        wheels = (cmd.v_left, cmd.v_right)
        pose = dead_reckon(pose, *wheels, p.wheelchair.wheelbase, dt)
        poses.append(pose)
    return poses


def test_a_step_down_ahead_stops_the_chair_before_the_edge():
    p = Params()
    edge = 2.5
    poses = drive_towards_edge(edge, 0.3)
    from wcnav_core.geometry import body_corners

    front = max(float(np.max(body_corners(q, p.wheelchair)[:, 0])) for q in poses)
    assert front < edge, f"the chair's body reached x = {front:.2f} m, the edge is at {edge} m"


def test_a_flat_floor_is_driven_on():
    # the same run with a 1 cm step (inside the floor band): the chair drives on past x = edge
    poses = drive_towards_edge(2.5, 0.01)
    assert max(q.x for q in poses) > 2.0
    assert np.isfinite([q.x for q in poses]).all()
