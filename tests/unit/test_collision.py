"""The body box against the world: analytic clearances, passing under, and no tunnelling through a 4 cm leg."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wcnav_core.config import WheelchairParams
from wcnav_core.geometry import body_corners, circumscribed_radius, inscribed_radius
from wcnav_core.scenario import Obstacle, Room, Scenario, Target
from wcnav_core.sim.collision import (
    body_solid_distances,
    clearance,
    collides,
    swept_collision,
    swept_collision_and_clearance,
)
from wcnav_core.sim.world import World
from wcnav_core.types import Pose

WC = WheelchairParams()  # 1.10 x 0.65 x 1.40 m, axle 0.35 m from the rear: front 0.75 m ahead of the axle


def world_of(*obstacles: Obstacle, room: Room | None = None) -> World:
    return World(Scenario("t", "", 60.0, Pose(-10.0, -10.0, 0.0), Target(10.0, 10.0), room, tuple(obstacles)))


def box(x: float, y: float, sx: float, sy: float, z0: float = 0.0, sz: float = 1.0, yaw: float = 0.0) -> Obstacle:
    return Obstacle("box", (x, y, z0 + sz / 2), (sx, sy, sz), yaw_deg=yaw)


def cyl(x: float, y: float, r: float, h: float = 1.0) -> Obstacle:
    return Obstacle("cylinder", (x, y, h / 2), radius=r, height=h)


def test_body_corners() -> None:
    c = body_corners(Pose(1.0, 2.0, 0.0), WC)
    np.testing.assert_allclose(c, [[1.75, 2.325], [0.65, 2.325], [0.65, 1.675], [1.75, 1.675]])
    c90 = body_corners(Pose(0.0, 0.0, math.pi / 2), WC)
    np.testing.assert_allclose(c90[0], [-0.325, 0.75], atol=1e-12)
    assert inscribed_radius(WC) == pytest.approx(0.325)
    assert circumscribed_radius(WC) == pytest.approx(math.hypot(0.75, 0.325))


@pytest.mark.parametrize(
    ("obstacle", "pose", "expected"),
    [
        (box(1.3, 0.0, 0.2, 0.2), Pose(0, 0, 0), 0.45),  # ahead: near face at x = 1.2, front at 0.75
        (box(-0.8, 0.0, 0.2, 0.2), Pose(0, 0, 0), 0.35),  # behind: rear at -0.35
        (cyl(0.2, 0.8, 0.1), Pose(0, 0, 0), 0.375),  # beside: side at y = 0.325
        (cyl(1.05, 0.725, 0.1), Pose(0, 0, 0), 0.4),  # off the front-left corner: hypot(0.3, 0.4) - 0.1
        (cyl(0.0, 1.3, 0.1), Pose(0, 0, math.pi / 2), 0.45),  # heading +y: the front is at y = 0.75
        (box(1.25, 0.0, 0.5, 0.5, yaw=45), Pose(0, 0, 0), 1.25 - math.sqrt(0.125) - 0.75),  # a corner points at it
        (box(0.0, 0.0, 0.5, 0.5, yaw=10), Pose(0, 0, 0), 0.0),  # overlapping
        (Obstacle("sphere", (1.05, 0.0, 1.5), radius=0.2), Pose(0, 0, 0), math.hypot(0.3, 0.1) - 0.2),
        (Obstacle("sphere", (0.2, 0.0, 1.5), radius=0.2), Pose(0, 0, 0), 0.0),  # dips into the body's top
    ],
)
def test_analytic_clearances(obstacle: Obstacle, pose: Pose, expected: float) -> None:
    w = world_of(obstacle)
    assert clearance(pose, w, 0.0, WC) == pytest.approx(expected, abs=1e-9)
    assert collides(pose, w, 0.0, WC) == (expected == 0.0)


def test_rect_rect_distance_matches_dense_sampling() -> None:
    """The exact box-to-box distance agrees with a brute-force distance between sampled outlines."""
    rng = np.random.default_rng(11)
    for _ in range(60):
        o = box(*rng.uniform(-1.5, 1.5, 2), *rng.uniform(0.05, 0.8, 2), yaw=float(rng.uniform(0, 180)))
        pose = Pose(0.0, 0.0, float(rng.uniform(-math.pi, math.pi)))
        d = float(body_solid_distances(pose, (o,), WC)[0])
        a = _outline(body_corners(pose, WC))
        yaw = math.radians(o.yaw_deg)
        h = np.array(o.size[:2]) / 2
        local = np.array([[h[0], h[1]], [-h[0], h[1]], [-h[0], -h[1]], [h[0], -h[1]]])
        rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
        b = _outline(local @ rot.T + np.array(o.center[:2]))
        brute = float(np.min(np.linalg.norm(a[:, None] - b[None], axis=2)))
        if d == 0.0:
            assert brute < 0.01 or _inside_poly(b[0], body_corners(pose, WC)) or _inside_poly(a[0], b[::50])
        else:
            assert brute == pytest.approx(d, abs=0.004)


def _outline(corners: np.ndarray, n: int = 400) -> np.ndarray:
    pts = []
    for i in range(4):
        p, q = corners[i], corners[(i + 1) % 4]
        f = np.linspace(0.0, 1.0, n // 4, endpoint=False)[:, None]
        pts.append(p + f * (q - p))
    return np.vstack(pts)


def _inside_poly(p: np.ndarray, poly: np.ndarray) -> bool:
    signs = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        signs.append(np.sign((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])))
    return all(s >= 0 for s in signs) or all(s <= 0 for s in signs)


def test_an_obstacle_entirely_above_the_body_is_neither_collision_nor_clearance() -> None:
    over = box(0.0, 0.0, 1.0, 1.0, z0=1.5, sz=0.3)  # underside 1.5 m, body top 1.4 m
    w = world_of(over)
    assert not collides(Pose(0, 0, 0), w, 0.0, WC)
    assert clearance(Pose(0, 0, 0), w, 0.0, WC) == math.inf
    # with a wall in the world, the clearance is the wall's, not the table top's
    w2 = world_of(over, room=Room((-3.0, -3.0, 3.0, 3.0)))
    assert clearance(Pose(0, 0, 0), w2, 0.0, WC) == pytest.approx(3.0 - 0.75)
    # a taller user: the same table top is now in the way
    tall = WheelchairParams(height=1.6)
    assert collides(Pose(0, 0, 0), w, 0.0, tall)
    assert clearance(Pose(0, 0, 0), w, 0.0, tall) == 0.0


def test_clearance_to_a_suspended_box_beside_the_body_is_3d() -> None:
    # a box hanging from 1.0 to 1.3 m, 0.2 m to the side of the body: it is at body height, so 0.2 m
    w = world_of(box(0.0, 0.625, 0.4, 0.2, z0=1.0, sz=0.3))
    assert clearance(Pose(0, 0, 0), w, 0.0, WC) == pytest.approx(0.2)


def test_walls_collide_and_count_for_clearance() -> None:
    w = world_of(room=Room((-2.0, -2.0, 2.0, 2.0)))
    assert clearance(Pose(0.0, 0.0, 0.0), w, 0.0, WC) == pytest.approx(1.25)
    assert clearance(Pose(0.0, 1.5, 0.0), w, 0.0, WC) == pytest.approx(0.175)
    assert collides(Pose(1.3, 0.0, 0.0), w, 0.0, WC)
    assert not collides(Pose(1.2, 0.0, 0.0), w, 0.0, WC)


def test_drive_under_a_high_suspended_box_but_not_a_low_one() -> None:
    a, b = Pose(-2.0, 0.0, 0.0), Pose(2.0, 0.0, 0.0)
    high = world_of(box(0.0, 0.0, 0.6, 1.5, z0=1.5, sz=0.3))
    assert swept_collision(a, b, high, 0.0, 4.0, WC) is None
    low = world_of(box(0.0, 0.0, 0.6, 1.5, z0=1.2, sz=0.3))
    t = swept_collision(a, b, low, 0.0, 4.0, WC)
    # first contact when the front (0.75 ahead of the axle) reaches x = -0.3: axle at -1.05, t = 0.95 s
    assert t == pytest.approx(0.95, abs=0.005)


def test_no_tunnelling_through_a_4cm_table_leg() -> None:
    """A 2.5 m jump in one 50 ms tick (50 m/s) with both ends clear still hits the thin leg."""
    w = world_of(box(0.0, 0.2, 0.04, 0.04, sz=0.73))
    a, b = Pose(-1.0, 0.0, 0.0), Pose(1.5, 0.0, 0.0)
    assert not collides(a, w, 0.0, WC) and not collides(b, w, 0.05, WC)
    t = swept_collision(a, b, w, 0.0, 0.05, WC)
    assert t is not None
    # the front reaches the leg's face at x = -0.02 when the axle is at -0.77
    assert t == pytest.approx((1.0 - 0.77) / 2.5 * 0.05, abs=0.05 / 250)
    # and the same leg just outside the body's width is missed
    w_out = world_of(box(0.0, 0.36, 0.04, 0.04, sz=0.73))
    assert swept_collision(a, b, w_out, 0.0, 0.05, WC) is None


def test_turning_on_the_spot_swings_a_corner_into_a_leg() -> None:
    # a leg only the front-left corner's arc reaches, half way through a 1 rad turn
    corner_angle = math.atan2(0.325, 0.75)
    r, ang = 0.80, corner_angle + 0.5
    leg = box(r * math.cos(ang), r * math.sin(ang), 0.04, 0.04, sz=0.73)
    w = world_of(leg)
    a, b = Pose(0.0, 0.0, 0.0), Pose(0.0, 0.0, 1.0)
    assert not collides(a, w, 0.0, WC) and not collides(b, w, 1.0, WC)
    t = swept_collision(a, b, w, 0.0, 1.0, WC)
    assert t is not None and 0.2 < t < 0.5


def test_a_walking_person_runs_into_the_stopped_chair() -> None:
    person = Obstacle("cylinder", (3.0, 0.0, 0.85), radius=0.25, height=1.7, velocity=(-1.0, 0.0, 0.0))
    w = world_of(person)
    pose = Pose(0.0, 0.0, 0.0)
    t = swept_collision(pose, pose, w, 0.0, 5.0, WC)
    # the person's edge (x = 2.75 - t) meets the front at 0.75: t = 2.0 s
    assert t == pytest.approx(2.0, abs=0.01)
    assert collides(pose, w, 2.1, WC) and not collides(pose, w, 1.9, WC)
    assert clearance(pose, w, 1.0, WC) == pytest.approx(1.0)


def test_swept_check_with_the_start_already_in_contact() -> None:
    w = world_of(box(0.0, 0.0, 0.2, 0.2))
    assert swept_collision(Pose(0, 0, 0), Pose(1, 0, 0), w, 3.0, 4.0, WC) == 3.0


def test_empty_world() -> None:
    w = world_of()
    assert clearance(Pose(0, 0, 0), w, 0.0, WC) == math.inf
    assert not collides(Pose(0, 0, 0), w, 0.0, WC)
    assert swept_collision(Pose(0, 0, 0), Pose(1, 0, 0), w, 0.0, 1.0, WC) is None


def test_collides_agrees_with_clearance_on_random_poses() -> None:
    w = world_of(
        box(0.5, 0.5, 0.4, 0.6, yaw=30),
        cyl(-0.6, 0.4, 0.3),
        Obstacle("sphere", (0.3, -0.8, 0.3), radius=0.3),
        box(-0.5, -0.6, 0.5, 0.5, z0=0.6, sz=0.3),
        room=Room((-2.0, -2.0, 2.0, 2.0)),
    )
    rng = np.random.default_rng(5)
    for _ in range(300):
        p = Pose(*rng.uniform(-1.8, 1.8, 2), float(rng.uniform(-math.pi, math.pi)))
        c = clearance(p, w, 0.0, WC)
        assert collides(p, w, 0.0, WC) == (c == 0.0)
        d = body_solid_distances(p, w.scenario.solids(0.0), WC)
        assert c == pytest.approx(float(d.min()))


def test_the_one_pass_sweep_agrees_with_the_sweep_and_the_clearance() -> None:
    person = Obstacle("cylinder", (1.5, 0.0, 0.85), radius=0.25, height=1.7, velocity=(-0.4, 0.0, 0.0))
    w = world_of(
        box(0.5, 1.5, 0.4, 0.6, yaw=30),
        cyl(-1.2, 0.4, 0.3),
        Obstacle("sphere", (0.3, -1.4, 0.3), radius=0.3),
        box(-0.5, -1.2, 0.5, 0.5, z0=0.6, sz=0.3),
        person,
        room=Room((-3.0, -3.0, 3.0, 3.0)),
    )
    rng = np.random.default_rng(11)
    hits = 0
    for _ in range(300):
        a = Pose(*rng.uniform(-2.5, 2.5, 2), float(rng.uniform(-math.pi, math.pi)))
        b = Pose(a.x + rng.normal(0, 0.1), a.y + rng.normal(0, 0.1), a.heading + rng.normal(0, 0.2))
        t = float(rng.uniform(0.0, 4.0))
        hit, clear = swept_collision_and_clearance(a, b, w, t, t + 0.1, WC)
        assert hit == swept_collision(a, b, w, t, t + 0.1, WC)
        if hit is None:
            assert clear == pytest.approx(clearance(b, w, t + 0.1, WC), abs=1e-12)
        else:
            hits += 1
            assert clear == 0.0
    assert 10 < hits < 290  # both branches were exercised
