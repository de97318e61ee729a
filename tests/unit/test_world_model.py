"""The world model's walkers (issue 13): person-sized moving tracks are kept, coasted out of view, predicted."""

from __future__ import annotations

import numpy as np
import pytest

from wcnav_core.config import Params
from wcnav_core.types import Observation, Pose, Track
from wcnav_core.world_model import WorldModel, could_be_walker

PARAMS = Params()


def _obs(t: float, tracks: tuple[Track, ...]) -> Observation:
    pts = np.array([[tr.centroid[0], tr.centroid[1], 0.8] for tr in tracks]).reshape(-1, 3)
    return Observation(points=pts, stamp=t, tracks=tracks, labels=np.arange(len(tracks)))


def test_only_person_sized_tracks_can_be_walkers() -> None:
    person = Track(1, (2.0, 0.0, 0.8), (0.0, 0.5, 0.0), (0.5, 0.5, 1.7))
    wall = Track(2, (2.0, 0.0, 0.5), (0.0, 0.5, 0.0), (0.2, 3.0, 1.0))  # a long wall's sliding visible stretch
    assert could_be_walker(person) and not could_be_walker(wall)
    wm = WorldModel(PARAMS)
    for k in range(20):  # both "move" 0.05 m a frame for 2 s: only the person-sized one is a walker
        moved = tuple(Track(tr.track_id, (2.0, 0.05 * k, tr.centroid[2]), tr.velocity, tr.size) for tr in (person, wall))
        wm.update(_obs(0.1 * k, moved), Pose(0.0, 0.0, 0.0), 0.1 * k)
    assert len(wm.walkers(2.0)) == 1


def test_a_walker_that_left_the_view_is_coasted_then_forgotten() -> None:
    wm = WorldModel(PARAMS)
    pose = Pose(1.0, 1.0, np.pi / 2)  # facing +y: the chair's x axis is the world's y
    # 2 m ahead, walking to the chair's right at 0.5 m/s for 2 s (a walker once it has gone 0.75 m)
    for k in range(21):
        walker = Track(7, (2.0, -0.05 * k, 0.8), (0.0, -0.5, 0.0), (0.5, 0.5, 1.7))
        wm.update(_obs(0.1 * k, (walker,)), pose, 0.1 * k)
        assert bool(wm.walkers(0.1 * k)) == (0.05 * k >= 0.75)  # a still thing's jumping centroid goes nowhere
    wm.update(Observation(points=np.zeros((0, 3)), stamp=2.1), pose, 2.1)  # out of view now
    (x, y, vx, vy, radius), = wm.walkers(3.1)
    assert radius >= 0.25
    # world: last seen at (2, 3) at t = 2 s walking +x (the chair's right is the world's +x) at 0.5 m/s: 1.1 s on
    assert (x, y) == pytest.approx((2.0 + 0.55, 3.0), abs=1e-9) and (vx, vy) == pytest.approx((0.5, 0.0))
    (ring, vel), = wm.coasting_walkers(pose, 3.1)
    assert vel == pytest.approx((0.0, -0.5)) and np.allclose(ring.mean(axis=0), (2.0, -1.55), atol=1e-6)
    later = 2.0 + PARAMS.supervisor.track_coast_s + 0.5
    wm.update(Observation(points=np.zeros((0, 3)), stamp=later), pose, later)
    assert wm.walkers(later) == []


def test_a_chair_set_down_may_turn_round_only_once_it_has_moved_off_the_floor_behind_its_start() -> None:
    # The floor behind the rear edge at the start was never seen: a turn round sweeps the front corners (0.82 m
    # from the axle) over it. After 0.6 m straight on (its own trail, then the view's) the circle is clear of it.
    from wcnav_core.control.gate import GateScene, Proposal, SafetyGate

    def gate_turns(wm: WorldModel, pose: Pose) -> bool:
        gate = SafetyGate(PARAMS)
        scene = GateScene(np.zeros((0, 3)), lambda v, w, d: wm.floor_known_along(pose, v, w, d),
                          lambda v, w, d: wm.floor_doubted_along(pose, v, w, d))
        for _ in range(10):  # a turn held for half a second: the limiter ramps it up
            if gate.decide([Proposal(0.0, 0.8, "turn round")], scene, 0.05).is_stop:
                return False
        return True

    wm = WorldModel(PARAMS)
    start = Pose(0.0, 0.0, 0.0)
    wm.update(Observation.empty(0.0), start, 0.0)
    assert wm.floor_doubted_along(start, 0.0, 1.0, np.pi)  # a half turn on the spot
    assert wm.turn_doubted(start)
    assert not gate_turns(wm, start)  # refused (a stop), not merely slowed
    for k in range(1, 13):  # straight on, a frame every 5 cm
        wm.update(Observation.empty(0.1 * k), Pose(0.05 * k, 0.0, 0.0), 0.1 * k)
    moved = Pose(0.6, 0.0, 0.0)
    assert not wm.floor_doubted_along(moved, 0.0, 1.0, 2 * np.pi)
    assert not wm.turn_doubted(moved)
    assert gate_turns(wm, moved)


def _turn_beside_a_ball(seed: int, floor_checks: bool, motion: tuple[float, float] | None = None) -> float:
    """Drive (scripted) at a ball from the north-west, then round its west side to its south with the ball on the
    left, 8-12 cm off the body's side: the frames show its north-west face, never its south face. Then turn left on
    the spot for as long as the gate lets the turn through. Returns the least true clearance [m] between the body
    and the ball over the turn. ``floor_checks``: the gate asks the world model about the floor (as the navigator
    does) - False: obstacle points only. ``motion``: (V, w) proposed instead of the turn on the spot."""
    import math

    from wcnav_core.control.gate import GateScene, Proposal, SafetyGate, gate_points
    from wcnav_core.kinematics import integrate_arc
    from wcnav_core.memory import box_distance, world_to_body
    from wcnav_core.perception.pipeline import Perception
    from wcnav_core.scenario import Obstacle, Scenario, Target
    from wcnav_core.sim.kinect import SimulatedKinect
    from wcnav_core.sim.world import World

    rng = np.random.default_rng(seed)
    p = Params()
    wc = p.wheelchair
    r = float(rng.uniform(0.2, 0.4))
    bx, by = 3.0, 0.0
    world = World(Scenario("ball", "", 60.0, Pose(0.0, 0.0, 0.0), Target(9.0, 9.0), None,
                           (Obstacle("sphere", (bx, by, r), radius=r),)))
    kinect = SimulatedKinect(world, p.sensor, 160, 120, np.random.default_rng(seed))
    perception, wm, gate = Perception(p), WorldModel(p), SafetyGate(p)
    side = r + float(rng.uniform(0.08, 0.12)) + 0.5 * wc.width  # the axle's distance from the ball's centre
    t = 0.0

    def frame(pose: Pose) -> None:
        nonlocal t
        wm.update(perception.fast(kinect.render(pose, t), pose), pose, t)
        t += 0.1

    a0 = float(rng.uniform(math.radians(125.0), math.radians(145.0)))
    for k in range(10):  # at the ball from the north-west, 2.6 m to 1.7 m off
        d = 2.6 - 0.1 * k
        frame(Pose(bx + d * math.cos(a0), by + d * math.sin(a0), a0 - math.pi))
    for k in range(13):  # round its west side to its south, the ball on the left, the camera along the way
        a = math.radians(180.0 + 7.5 * k)
        frame(Pose(bx + side * math.cos(a), by + side * math.sin(a), a + 0.5 * math.pi))
    pose = Pose(bx + side * math.cos(math.radians(270.0)), by - side, 0.0)
    ring = np.column_stack([bx + r * np.cos(np.linspace(0, 2 * np.pi, 720)), by + r * np.sin(np.linspace(0, 2 * np.pi, 720)),
                            np.full(720, r)])
    dt = 1.0 / p.supervisor.control_hz
    worst = math.inf
    for k in range(80):  # up to 4 s of turning
        pts = gate_points(wm.points_in_body_frame(pose, t), wc)
        scene = GateScene(pts, lambda v, w, d, at=pose: wm.floor_known_along(at, v, w, d),
                          lambda v, w, d, at=pose: wm.floor_doubted_along(at, v, w, d)) if floor_checks else GateScene(pts)
        v, w = motion if motion is not None else (0.0, p.supervisor.turn_rate)
        decision = gate.decide([Proposal(v, w, "towards the ball")], scene, dt)
        if decision.is_stop:
            break
        pose = integrate_arc(pose, decision.v_left, decision.v_right, wc.wheelbase, dt)
        worst = min(worst, float(box_distance(world_to_body(ring, pose), wc).min()))
        if k % 2:
            frame(pose)
    return worst


def test_a_turn_on_the_spot_never_swings_the_body_into_the_side_of_a_ball_no_frame_showed() -> None:
    # The floor the sensor looked at but could not see (behind what it saw) is hidden until a frame shows it: a
    # turn on the spot may not sweep it. Without that, what the frames showed of the ball leaves the turn free
    # and the body swings into its south face (random world 28 under a faster ride: the side into a ball).
    seeds = range(8)
    alone = [_turn_beside_a_ball(s, floor_checks=False) for s in seeds]
    assert sum(c <= 0.0 for c in alone) >= 4, f"the points alone keep the body off the ball: {alone}"
    guarded = [_turn_beside_a_ball(s, floor_checks=True) for s in seeds]
    assert min(guarded) > 0.0, guarded


def test_a_crawl_turning_about_a_centre_under_the_body_is_held_like_a_turn_on_the_spot() -> None:
    # A 0.06 m/s arc of 0.1 m radius sweeps the side and the rear like a turn on the spot, but was above the crawl
    # the turn rule counted: held to known floor only, it swung into hidden floor (a door wall's far face in the
    # door suite, passed at 5 cm and never in view).
    guarded = [_turn_beside_a_ball(s, floor_checks=True, motion=(0.06, 0.6)) for s in range(8)]
    assert min(guarded) > 0.0, guarded


@pytest.mark.xfail(strict=True, reason="open: a forward arc is held to known floor, which takes hidden floor as seen")
def test_a_forward_arc_never_swings_the_body_into_the_side_of_a_ball_no_frame_showed() -> None:
    # The same ball; the chair arcs forward and left (0.3 m/s, 0.6 rad/s) instead of turning on the spot. Holding
    # arcs off hidden floor too keeps the body off the ball, but ends 6 of 100 random worlds blocked (2026-12-22).
    guarded = [_turn_beside_a_ball(s, floor_checks=True, motion=(0.3, 0.6)) for s in range(8)]
    assert min(guarded) > 0.0, guarded
