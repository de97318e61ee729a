"""The 3D world's raycast against analytic distances, and moving solids over time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wcnav_core.scenario import Obstacle, Room, Scenario, Target, loads_scenario
from wcnav_core.sim.world import World
from wcnav_core.types import Pose


def world_of(*obstacles: Obstacle, room: Room | None = None) -> World:
    return World(Scenario("t", "", 60.0, Pose(-10.0, -10.0, 0.0), Target(10.0, 10.0), room, tuple(obstacles)))


def unit(v: tuple[float, float, float]) -> np.ndarray:
    a = np.array(v, dtype=float)
    return a / np.linalg.norm(a)


def test_floor_is_a_hit() -> None:
    w = world_of()
    d = w.raycast(np.array([0.0, 0.0, 1.0]), np.array([unit((1, 0, -1)), (0, 0, -1.0), (1.0, 0, 0), (0, 0, 1.0)]))
    assert d[0] == pytest.approx(math.sqrt(2))
    assert d[1] == pytest.approx(1.0)
    assert np.isinf(d[2]) and np.isinf(d[3])


def test_axis_aligned_box_faces() -> None:
    w = world_of(Obstacle("box", (3.0, 0.0, 0.5), (1.0, 2.0, 1.0)))
    o = np.array([0.0, 0.0, 0.5])
    d = w.raycast(o, np.array([(1.0, 0, 0), (-1.0, 0, 0), unit((2.5, 0.9, 0.0)), (1.0, 0, 0.2)]))
    assert d[0] == pytest.approx(2.5)
    assert np.isinf(d[1])
    assert d[2] == pytest.approx(math.hypot(2.5, 0.9))  # hits the near face at y = 0.9
    # a rising ray, not unit length: the distance is in units of |d|; it enters the near face at
    # x = 2.5 where z = 0.5 + 0.2 * 2.5 = 1.0 (the top edge)
    assert d[3] == pytest.approx(2.5)


def test_yawed_box_distance_along_its_diagonal() -> None:
    # a 1 x 1 box turned 45 deg: its corner points at the ray, sqrt(2)/2 from the centre
    w = world_of(Obstacle("box", (3.0, 0.0, 0.5), (1.0, 1.0, 1.0), yaw_deg=45))
    d = w.raycast(np.array([0.0, 0.0, 0.5]), np.array([(1.0, 0.0, 0.0), (0.0, 1.0, 0.0)]))
    assert d[0] == pytest.approx(3.0 - math.sqrt(2) / 2)
    assert np.isinf(d[1])


def test_cylinder_side_and_caps() -> None:
    w = world_of(Obstacle("cylinder", (2.0, 0.0, 0.5), radius=0.5, height=1.0))
    side = w.raycast(np.array([0.0, 0.0, 0.5]), np.array([(1.0, 0.0, 0.0)]))
    assert side[0] == pytest.approx(1.5)
    # from above, straight down onto the top cap
    top = w.raycast(np.array([2.2, 0.1, 3.0]), np.array([(0.0, 0.0, -1.0)]))
    assert top[0] == pytest.approx(2.0)
    # oblique onto the top cap: from (0, 0, 2) towards (2, 0, 1)
    d = unit((2.0, 0.0, -1.0))
    obl = w.raycast(np.array([0.0, 0.0, 2.0]), d[None])
    assert obl[0] == pytest.approx(math.sqrt(5))
    # just over the top: misses the cylinder, hits the floor
    over = w.raycast(np.array([0.0, 0.0, 1.2]), np.array([(1.0, 0.0, -0.05)]))
    assert over[0] == pytest.approx(1.2 / 0.05)  # in units of |d|
    # tangent offset: a ray at y = 0.49 hits, y = 0.51 misses
    o = np.array([[0.0, 0.49, 0.5], [0.0, 0.51, 0.5]])
    d2 = w.raycast(o, np.array([(1.0, 0.0, 0.0), (1.0, 0.0, 0.0)]))
    assert d2[0] == pytest.approx(2.0 - math.sqrt(0.25 - 0.49**2))
    assert np.isinf(d2[1])


def test_sphere() -> None:
    w = world_of(Obstacle("sphere", (0.0, 3.0, 1.0), radius=0.5))
    d = w.raycast(np.array([0.0, 0.0, 1.0]), np.array([(0.0, 1.0, 0.0), unit((0.0, 3.0, 0.3))]))
    assert d[0] == pytest.approx(2.5)
    # analytic: |o + s u - c| = r
    u = unit((0.0, 3.0, 0.3))
    oc = np.array([0.0, -3.0, 0.0])
    b = float(oc @ u)
    s = -b - math.sqrt(b * b - (oc @ oc - 0.25))
    assert d[1] == pytest.approx(s)


def test_nearest_of_several_and_max_range() -> None:
    w = world_of(
        Obstacle("box", (3.0, 0.0, 0.5), (0.2, 0.2, 1.0)),
        Obstacle("cylinder", (2.0, 0.0, 0.5), radius=0.1, height=1.0),
    )
    o = np.array([0.0, 0.0, 0.5])
    assert w.raycast(o, np.array([(1.0, 0, 0)]))[0] == pytest.approx(1.9)
    assert np.isinf(w.raycast(o, np.array([(1.0, 0, 0)]), max_range=1.5)[0])


def test_origin_inside_a_solid_gives_zero() -> None:
    w = world_of(Obstacle("box", (0.0, 0.0, 0.5), (1.0, 1.0, 1.0)))
    assert w.raycast(np.array([0.0, 0.0, 0.5]), np.array([(1.0, 0.0, 0.0)]))[0] == 0.0


def test_room_walls_from_inside_and_outside() -> None:
    room = Room((-2.0, -1.0, 2.0, 1.0), 2.0)
    w = world_of(room=room)
    o = np.array([0.5, 0.0, 1.0])
    dirs = np.array([(1.0, 0, 0), (-1.0, 0, 0), (0, 1.0, 0), unit((1.0, 1.0, 0.0)), unit((1.0, 0.0, 1.0))])
    d = w.raycast(o, dirs)
    assert d[0] == pytest.approx(1.5)
    assert d[1] == pytest.approx(2.5)
    assert d[2] == pytest.approx(1.0)
    assert d[3] == pytest.approx(math.sqrt(2))  # the y wall comes first
    assert np.isinf(d[4])  # leaves over the 2 m wall (z = 2.5 at x = 2)
    # from outside, the walls are ordinary 0.1 m boxes: the outer face of the east wall is at x = 2.1
    out = w.raycast(np.array([5.0, 0.0, 1.0]), np.array([(-1.0, 0.0, 0.0)]))
    assert out[0] == pytest.approx(2.9)


def test_per_ray_origins_match_single_origin() -> None:
    w = World(loads_scenario(_SCENE))
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(200, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    o = np.array([0.1, -0.2, 0.8])
    a = w.raycast(o, dirs, t=1.0)
    b = w.raycast(np.broadcast_to(o, dirs.shape).copy(), dirs, t=1.0)
    np.testing.assert_allclose(a, b)


def test_random_rays_agree_with_brute_force_marching() -> None:
    """Every finite distance is on a surface: stepping back a little is free, the hit point is inside."""
    w = World(loads_scenario(_SCENE))
    rng = np.random.default_rng(7)
    dirs = rng.normal(size=(300, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    o = np.array([0.1, -0.2, 0.8])
    d = w.raycast(o, dirs, t=0.0)
    # the room has no ceiling: a ray that hits nothing leaves over the 2 m walls
    for k in np.nonzero(~np.isfinite(d))[0]:
        s_wall = min(
            abs((3.0 if dirs[k, 0] > 0 else -3.0) - o[0]) / max(abs(dirs[k, 0]), 1e-12),
            abs((2.0 if dirs[k, 1] > 0 else -2.0) - o[1]) / max(abs(dirs[k, 1]), 1e-12),
        )
        assert o[2] + s_wall * dirs[k, 2] > 2.0
    assert np.isfinite(d).sum() > 200
    solids = w.scenario.solids(0.0)
    for k in np.nonzero(np.isfinite(d))[0]:
        before = o + (d[k] - 1e-3) * dirs[k]
        at = o + (d[k] + 1e-6) * dirs[k]
        assert not any(_inside(s, before) for s in solids) and before[2] > 0.0
        assert at[2] <= 1e-5 or any(_inside(s, at, 1e-5) for s in solids)


def _inside(o: Obstacle, p: np.ndarray, tol: float = 0.0) -> bool:
    c = np.array(o.center)
    q = p - c
    if o.kind == "box":
        a = math.radians(o.yaw_deg)
        x = math.cos(a) * q[0] + math.sin(a) * q[1]
        y = -math.sin(a) * q[0] + math.cos(a) * q[1]
        h = o.half_extents
        return abs(x) <= h[0] + tol and abs(y) <= h[1] + tol and abs(q[2]) <= h[2] + tol
    if o.kind == "cylinder":
        return math.hypot(q[0], q[1]) <= o.radius + tol and abs(q[2]) <= o.height / 2 + tol
    return float(np.linalg.norm(q)) <= o.radius + tol


_SCENE = """
[start]
x = -2.5
y = 0.0
[target]
x = 2.5
y = 0.0
[room]
bounds = [-3.0, -2.0, 3.0, 2.0]
height = 2.0
[[obstacles]]
kind = "box"
center = [1.0, 1.0, 0.5]
size = [0.6, 0.4, 1.0]
yaw_deg = 25
[[obstacles]]
kind = "cylinder"
center = [-1.0, 1.0, 0.6]
radius = 0.3
height = 1.2
[[obstacles]]
kind = "sphere"
center = [1.0, -1.0, 0.6]
radius = 0.35
[[obstacles]]
kind = "box"
center = [0.0, 0.0, 1.6]
size = [1.0, 1.0, 0.2]
[[obstacles]]
kind = "cylinder"
center = [-1.5, -1.0, 0.85]
radius = 0.25
height = 1.7
waypoints = [[-1.5, -1.0], [1.5, -1.5]]
speed = 0.5
"""


def test_moving_solids_over_time() -> None:
    s = loads_scenario(_SCENE)
    w = World(s)
    assert w.has_moving and w.max_obstacle_speed == pytest.approx(0.5)
    times = np.array([0.0, 1.0, 20.0])
    c = w.centers_at(times)
    assert c.shape == (3, len(s.solids(0.0)), 3)
    for k, t in enumerate(times):
        assert c[k, 4] == pytest.approx(s.obstacles[4].center_at(float(t)))
        assert c[k, 0] == pytest.approx(s.obstacles[0].center)
    assert w.solids_at(1.0).center[4] == pytest.approx(s.obstacles[4].center_at(1.0))
    # the person blocks a ray only once it has walked in front of it: halfway along its path it is at
    # (0, -1.25), after hypot(3, 0.5) m / 0.5 m/s
    o = np.array([1.0, -1.3, 0.85])
    ray = np.array([(-1.0, 0.0, 0.0)])
    assert w.raycast(o, ray, t=0.0)[0] == pytest.approx(4.0)  # the west wall's inner face at x = -3
    t_mid = 0.5 * math.hypot(3.0, 0.5) / 0.5
    assert w.raycast(o, ray, t=t_mid)[0] == pytest.approx(1.0 - math.sqrt(0.25**2 - 0.05**2))
    # and it comes back: one full round trip later it is there again
    assert w.raycast(o, ray, t=t_mid + 2 * math.hypot(3.0, 0.5) / 0.5)[0] == pytest.approx(
        1.0 - math.sqrt(0.25**2 - 0.05**2)
    )


def test_bad_ray_shapes_are_refused() -> None:
    w = world_of()
    with pytest.raises(ValueError, match="dirs"):
        w.raycast(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="origins"):
        w.raycast(np.zeros((2, 3)), np.zeros((3, 3)))


def _walker_world(yields: bool) -> World:
    person = Obstacle(
        "cylinder",
        (3.0, 0.0, 0.85),
        radius=0.25,
        height=1.7,
        waypoints=((3.0, 0.0), (-3.0, 0.0)),
        speed=0.5,
        yields=yields,
        name="person",
    )
    return World(Scenario("w", "", 60.0, Pose(0.0, 2.0, 0.0), Target(5.0, 5.0), None, (person,)))


def test_a_yielding_walker_turns_back_instead_of_walking_into_the_chair() -> None:
    from wcnav_core.config import WheelchairParams
    from wcnav_core.sim.collision import clearance

    wc = WheelchairParams()
    chair = Pose(0.0, 0.0, math.pi / 2)  # standing across the walker's line
    blind, polite = _walker_world(False), _walker_world(True)
    ts = np.arange(0.0, 30.0, 0.05)
    for t in ts:
        polite.observe_chair(chair, float(t), wc)
    gaps_polite = [clearance(chair, polite, float(t), wc) for t in ts]
    gaps_blind = [clearance(chair, blind, float(t), wc) for t in ts]
    assert min(gaps_blind) == 0.0  # the blind walker walks through the chair
    assert min(gaps_polite) > 0.05  # the polite one stops short and walks back
    # it came close, then went back to its start and returned again: a shuttle between the chair and x = 3
    xs = np.array([polite.solids_at(float(t)).center[0, 0] for t in ts])
    assert xs.min() > 0.3 and xs.max() == pytest.approx(3.0, abs=0.05)
    assert np.sum(np.diff(np.sign(np.diff(xs))) != 0) >= 2
    # its past does not change with later observations, and without a chair it walks its path
    before = polite.centers_at(np.array([5.0]))[0, 0].copy()
    polite.observe_chair(Pose(10.0, 10.0, 0.0), 3.0, wc)  # an earlier time: ignored
    np.testing.assert_array_equal(polite.centers_at(np.array([5.0]))[0, 0], before)


def test_a_boxed_in_walker_waits() -> None:
    from wcnav_core.config import WheelchairParams

    wc = WheelchairParams()
    w = _walker_world(True)
    # a chair on top of the walker's start: both ways are blocked, so it stays put
    for t in np.arange(0.0, 3.0, 0.05):
        w.observe_chair(Pose(2.8, 0.0, 0.0), float(t), wc)
    assert w.solids_at(3.0).center[0, :2] == pytest.approx((3.0, 0.0))


def test_yielding_is_deterministic() -> None:
    from wcnav_core.config import WheelchairParams

    wc = WheelchairParams()
    runs = []
    for _ in range(2):
        w = _walker_world(True)
        for k, t in enumerate(np.arange(0.0, 20.0, 0.05)):
            w.observe_chair(Pose(0.2 * math.sin(0.1 * k), 0.0, math.pi / 2), float(t), wc)
        runs.append(w.centers_at(np.linspace(0.0, 20.0, 50)))
    np.testing.assert_array_equal(runs[0], runs[1])
