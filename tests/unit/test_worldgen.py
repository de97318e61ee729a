"""Random worlds (deterministic, start/target clear, passable, varied) and the reusable grid planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wcnav_core.config import Params
from wcnav_core.geometry import circumscribed_radius
from wcnav_core.scenario import Obstacle, Room, Scenario, Target, load_scenario, loads_scenario, scenario_to_toml
from wcnav_core.sim.collision import body_solid_distances, point_solid_distances
from wcnav_core.sim.world import World
from wcnav_core.sim.worldgen import (
    PASSABLE_MARGIN_M,
    grid_shortest_path,
    inflate,
    is_passable,
    occupancy_grid,
    random_world,
    route,
    shortest_path_length,
)
from wcnav_core.types import Pose

SEEDS = range(40)
WC = Params().wheelchair


@pytest.fixture(scope="module")
def worlds() -> dict[int, Scenario]:
    return {seed: random_world(seed) for seed in SEEDS}


def test_same_seed_same_world_other_seed_other_world(worlds: dict[int, Scenario]) -> None:
    for seed in (0, 7, 23):
        assert random_world(seed) == worlds[seed]
    assert len({scenario_to_toml(w) for w in worlds.values()}) == len(worlds)


def test_worlds_are_valid_scenario_files(worlds: dict[int, Scenario]) -> None:
    for seed, w in worlds.items():
        assert w.name == f"random-{seed}" and w.room is not None
        assert loads_scenario(scenario_to_toml(w), source=w.source) == w
        assert math.dist((w.start.x, w.start.y), (w.target.x, w.target.y)) > 4.0


def test_start_and_target_clear_of_every_obstacle_at_every_time(worlds: dict[int, Scenario]) -> None:
    swing = circumscribed_radius(WC)
    for w in worlds.values():
        world = World(w)
        # the chair can turn on the spot at the start and at the target: nothing within its swing
        for xy in ((w.start.x, w.start.y), (w.target.x, w.target.y)):
            d = point_solid_distances(xy, w.solids(0.0, walls=False), 10.0)  # any height: clear of every one
            assert d.min() > swing, w.name
        # moving ones never come onto the start or the target
        for t in np.linspace(0.0, w.duration_s, 181):
            solids = world.solids_at(float(t))
            assert body_solid_distances(w.start, solids, WC).min() > 0.05
            assert point_solid_distances((w.target.x, w.target.y), solids, WC.height).min() > swing


def test_every_world_is_passable_along_a_route_that_is_really_clear(worlds: dict[int, Scenario]) -> None:
    need = WC.width / 2 + PASSABLE_MARGIN_M
    for w in worlds.values():
        length, pts = route(w, margin=PASSABLE_MARGIN_M)
        assert math.isfinite(length), w.name
        straight = math.dist((w.start.x, w.start.y), (w.target.x, w.target.y))
        assert straight - 1e-6 <= length < 2.5 * straight
        static = tuple(o for o in w.obstacles if not o.is_moving) + w.room.walls()
        for p in pts[1:-1]:
            assert point_solid_distances(p, static, WC.height).min() >= need - 1e-9


def test_the_worlds_hold_every_kind(worlds: dict[int, Scenario]) -> None:
    obstacles = [o for w in worlds.values() for o in w.obstacles]
    kinds = {o.kind for o in obstacles}
    assert kinds == {"box", "cylinder", "sphere"}
    low = [o for o in obstacles if o.kind == "box" and 0.2 < o.z_min < WC.height]
    high = [o for o in obstacles if o.z_min >= WC.height]
    people = [o for o in obstacles if o.is_moving]
    assert len(low) >= 5 and len(high) >= 5 and len(people) >= 5
    # the ones to go round hang no higher than the Kinect, which sees little above its own height nearby
    hanging = [o for o in obstacles if o.name == "low suspended box"]
    assert hanging and all(0.3 <= o.z_min <= Params().sensor.mount_z for o in hanging)
    assert all(o.kind == "cylinder" and o.radius == 0.25 and o.height == 1.7 and o.waypoints for o in people)
    # most worlds have something on or near the start-target line
    near_line = 0
    for w in worlds.values():
        a, b = np.array([w.start.x, w.start.y]), np.array([w.target.x, w.target.y])
        for o in w.obstacles:
            c = np.array(o.center[:2])
            f = np.clip(np.dot(c - a, b - a) / np.dot(b - a, b - a), 0, 1)
            if np.linalg.norm(a + f * (b - a) - c) < o.footprint_radius + WC.width / 2 and o.z_min < WC.height:
                near_line += 1
                break
    assert near_line >= 0.7 * len(worlds)


def test_worlds_follow_the_body_they_are_made_for() -> None:
    small = Params().with_sections({"wheelchair": {"height": 1.0}})
    w = random_world(3, small)
    assert "1.00 m high" in w.description
    for o in w.obstacles:
        if o.name == "high suspended box":
            assert o.z_min >= 1.15


# --------------------------------------------------------------------------- the grid planner


def test_grid_straight_and_detour_lengths() -> None:
    free = np.ones((80, 80), dtype=bool)
    length, cells = grid_shortest_path(free, (10, 10), (10, 70), 0.05)
    assert length == pytest.approx(3.0) and cells[0] == (10, 10) and cells[-1] == (10, 70)
    length, _ = grid_shortest_path(free, (10, 10), (50, 70), 0.05)  # a slope of 2:3, off the 16 directions
    assert math.hypot(2.0, 3.0) <= length < 1.03 * math.hypot(2.0, 3.0)
    # a wall with one gap: the route goes through the gap
    free[:, 40] = False
    free[60:64, 40] = True
    length, cells = grid_shortest_path(free, (10, 10), (10, 70), 0.05)
    assert any(c == (i, 40) for c in cells for i in range(60, 64))
    assert length > 2 * 0.05 * 50
    free[60:64, 40] = False
    assert grid_shortest_path(free, (10, 10), (10, 70), 0.05) == (math.inf, [])


def test_diagonal_moves_do_not_cut_corners() -> None:
    free = np.ones((3, 3), dtype=bool)
    free[0, 1] = free[1, 0] = False  # two blocked cells meeting at a corner
    free[1, 2] = free[2, 1] = False
    assert grid_shortest_path(free, (0, 0), (2, 2), 1.0)[0] == math.inf


def test_occupancy_grid_footprints_and_heights() -> None:
    bounds = (0.0, 0.0, 4.0, 4.0)
    solids = (
        Obstacle("box", (1.0, 1.0, 0.5), (1.0, 0.5, 1.0)),
        Obstacle("cylinder", (3.0, 3.0, 0.5), radius=0.5, height=1.0),
        Obstacle("box", (3.0, 1.0, 2.0), (1.0, 1.0, 0.2)),  # above 1.4 m: no mark
        Obstacle("sphere", (1.0, 3.0, 1.6), radius=0.4),  # only its cap reaches below 1.4 m
    )
    g = occupancy_grid(solids, bounds, 0.05, 1.4)
    assert g.shape == (80, 80)
    # every cell a footprint touches: the box's 20 x 10 cells plus a ring of one cell
    box_cells = g[:40, :40].sum()
    assert box_cells == 22 * 12
    disc = math.pi * (0.5 + 0.05 * math.sqrt(0.5)) ** 2
    assert g[40:, 40:].sum() * 0.0025 == pytest.approx(disc, rel=0.05)
    cap = math.pi * ((0.4**2 - 0.2**2) ** 0.5 + 0.05 * math.sqrt(0.5)) ** 2  # the sphere's cap below 1.4 m
    assert g[40:, :40].sum() * 0.0025 == pytest.approx(cap, rel=0.06)
    assert not g[:40, 40:].any()  # the high box
    assert g[20, 20] and not g[20, 40]
    # a 4 cm leg between cell centres is still marked
    leg = occupancy_grid((Obstacle("box", (2.0, 2.0, 0.3), (0.04, 0.04, 0.6)),), bounds, 0.05, 1.4)
    assert leg.sum() == 4
    # inflating by 0.3 m marks exactly the cells whose centre is within 0.3 m of a marked centre
    base = occupancy_grid(solids[:1], bounds, 0.05, 1.4)
    inflated = inflate(base, 0.3, 0.05, border_occupied=False)
    marked = np.argwhere(base) * 0.05
    every = np.argwhere(np.ones_like(base)) * 0.05
    near = (np.linalg.norm(every[:, None] - marked[None], axis=2) <= 0.3 + 1e-9).any(axis=1)
    np.testing.assert_array_equal(inflated.ravel(), near)
    assert inflated.sum() * 0.0025 == pytest.approx(0.66 + 2 * 0.3 * 1.7 + math.pi * 0.09, rel=0.04)
    # the border counts as a wall when asked
    walls = inflate(np.zeros((80, 80), dtype=bool), 0.3, 0.05)
    assert walls[0].all() and walls[:, -1].all() and not walls[40, 40]


def _corridor(z0: float) -> Scenario:
    """A room split by a slab across it; the chair may only get past by going under it."""
    slab = Obstacle("box", (0.0, 0.0, z0 + 0.15), (0.4, 6.0, 0.3))
    return Scenario("c", "", 60.0, Pose(-2.0, 0.0, 0.0), Target(2.0, 0.0), Room((-3.0, -3.0, 3.0, 3.0)), (slab,))


def test_passable_under_a_high_box_not_under_a_low_one() -> None:
    assert is_passable(_corridor(1.6))
    assert shortest_path_length(_corridor(1.6)) == pytest.approx(4.0, abs=0.06)
    assert not is_passable(_corridor(1.0))
    assert shortest_path_length(_corridor(1.0)) == math.inf
    short = Params().with_sections({"wheelchair": {"height": 0.9}})
    assert is_passable(_corridor(1.0), short)


def test_shortest_path_on_the_paper_scenarios() -> None:
    for name in ("paper-static", "paper-real-static", "paper-suspended", "paper-suspended-sim"):
        s = load_scenario(name)
        straight = math.dist((s.start.x, s.start.y), (s.target.x, s.target.y))
        length = shortest_path_length(s)
        assert straight * 1.01 < length < straight * 1.4, name  # each has something on the line
        assert is_passable(s, margin=PASSABLE_MARGIN_M), name
