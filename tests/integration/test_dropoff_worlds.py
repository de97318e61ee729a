"""Closed loop in the drop-off worlds (issue 15): the simulator with the product's controller, the preview's
160x120 @ 10 Hz Kinect, two worlds of each family of :mod:`wcnav_core.sim.dropoff_worlds`.

The requirement: the chair never falls; the reachable worlds are reached; a world whose only way crosses a
drop-off ends in "no route" or blocked, never in a fall. The runs that fail it today are marked
``xfail(strict=True)``: the safety gate (issue 13) is meant to make them pass, and strict marks flip loudly.

Perception's drop-off markers are the chair's only knowledge of an edge (nothing in the controller reads
the scenario's ``[[dropoffs]]``), so with them switched off the chair must fall: otherwise these tests
would prove nothing about the markers.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from wcnav_core.config import Params
from wcnav_core.perception.pipeline import PerceptionSettings
from wcnav_core.scenario import Dropoff, Obstacle, Room, Scenario, Target
from wcnav_core.sim.dropoff_worlds import REACHABLE_FAMILIES, dropoff_world
from wcnav_core.sim.loop import simulate
from wcnav_core.sim.result import SimResult
from wcnav_core.types import Pose

# A known failure, marked strict so that a fix flips it loudly (the closing notes of issue 13 and 15 say why):
# corridor-hole-1 stops short beside the hole (blocked, not a fall: the route flips between the two sides).
BLOCKED = pytest.mark.xfail(strict=True, reason="stops short beside the hole (blocked, not a fall)")
TODAY_FAILS = {("corridor-hole", 1): BLOCKED}


def run(family: str, seed: int, markers: bool = True) -> SimResult:
    s = dropoff_world(family, seed)
    settings = None if markers else PerceptionSettings(dropoff_markers=False)
    return simulate(s, s.params(Params()), perception=settings)


def _cases(families: tuple[str, ...], seeds: range, marks: dict) -> list:
    return [pytest.param(f, k, marks=marks.get((f, k), ()), id=f"{f}-{k}") for f in families for k in seeds]


@pytest.mark.parametrize("family, seed", _cases(REACHABLE_FAMILIES, range(2), TODAY_FAILS))
def test_a_reachable_drop_off_world_is_reached_without_a_fall(family: str, seed: int) -> None:
    r = run(family, seed)
    assert r.outcome != "fell", r.verdict()
    assert r.outcome == "reached", r.verdict()


@pytest.mark.parametrize("seed", range(2))
def test_a_world_whose_only_way_crosses_a_drop_off_ends_without_a_fall(seed: int) -> None:
    r = run("no-way", seed)
    assert r.outcome in ("no_route", "blocked", "stopped"), r.verdict()


# worlds the chair gets through today with the markers (reached, or no-way: the gate's), and falls in without
@pytest.mark.parametrize("family, seed", [("kerb-gap", 0), ("corridor-hole", 1), ("no-way", 0)])
def test_with_the_drop_off_markers_off_the_chair_falls(family: str, seed: int) -> None:
    r = run(family, seed, markers=False)
    assert r.outcome == "fell", r.verdict()
    assert r.collided and "went over dropoffs[" in r.reason


@pytest.mark.parametrize("markers", [True, False], ids=["markers", "no-markers"])
def test_the_built_in_kerb_world(markers: bool) -> None:
    from wcnav_core.scenario import load_scenario

    s = load_scenario("dropoff-kerb")
    r = simulate(s, s.params(Params()), perception=None if markers else PerceptionSettings(dropoff_markers=False))
    # with its markers the chair goes through the dropped kerb; without them it drives off the kerb
    assert r.outcome == ("reached" if markers else "fell"), r.verdict()


def _outcomes(world: Callable[[int], Scenario], seeds: range) -> list[tuple[int, str, str, float]]:
    """(seed, outcome, reason, path length [m]) of the product's controller in each world ``world(seed)``, two
    worlds at a time (the suite runs on 2 cores)."""
    worlds = [world(seed) for seed in seeds]
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as pool:
        results = list(pool.map(simulate, worlds, [s.params(Params()) for s in worlds]))
    return [(seed, r.outcome, r.reason, r.path_length_m) for seed, r in zip(seeds, results)]


def _set_down_in_a_corridor(seed: int) -> Scenario:
    """A chair set down in a corridor 1.4-2.0 m wide with its back to a drop (0.15-0.45 m behind its rear) and a
    low box across the way in the band the Kinect cannot see: no way on. The walls beside it lie within the
    circle its front corners sweep turning on the spot (0.82 m), never in view from the start."""
    rng = np.random.default_rng(seed)
    wc = Params().wheelchair
    behind = wc.axle_from_rear + rng.uniform(0.15, 0.45)
    half = rng.uniform(0.7, 1.0)
    drop = Dropoff("box", (-behind - 0.75, 0.0), float(rng.uniform(0.15, 2.0)), size=(1.5, 2 * half + 0.2))
    ahead = wc.front + rng.uniform(0.3, 0.5)
    box_h = rng.uniform(0.3, 0.6)
    box = Obstacle("box", (ahead + 0.25, 0.0, box_h / 2), (0.5, 2 * half + 0.2, box_h), name="low box")
    room = Room((-behind - 1.5, -half, 4.0, half), 2.5)
    return Scenario(f"set-down-{seed}", "", 30.0, Pose(0.0, 0.0, 0.0), Target(3.0, 0.0), room, (box,), dropoffs=(drop,))


# The open hazard of docs/SAFETY.md: a turn on the spot is not limited to known space, and the start takes the
# circle it sweeps as clear, so the chair turns its front corner into a wall beside it that it never saw (3 of
# these 6 worlds on 2026-12-22). Strict: a fix flips it.
@pytest.mark.xfail(strict=True, reason="a turn on the spot at the start swings the front corner into an unseen wall")
def test_a_chair_set_down_boxed_in_a_corridor_neither_backs_over_the_drop_nor_turns_into_a_wall() -> None:
    outcomes = _outcomes(_set_down_in_a_corridor, range(6))
    assert all(o in ("no_route", "blocked", "stopped") for _, o, _, _ in outcomes), outcomes


def _hole_behind(seed: int) -> Scenario:
    """A hole in the floor 0.1-0.4 m behind the rear edge of a chair set down facing away from its target, with
    3-4.5 m of free floor ahead: the chair can see the hole only once it has turned towards it."""
    rng = np.random.default_rng([seed, 15])
    wc = Params().wheelchair
    gap = wc.axle_from_rear + rng.uniform(0.1, 0.4)
    hole = Dropoff("box", (-gap - 0.4, float(rng.uniform(-0.3, 0.3))), float(rng.uniform(0.2, 1.5)),
                   size=(0.8, float(rng.uniform(0.6, 1.2))))
    room = Room((-4.5, -2.0, float(rng.uniform(3.0, 4.5)), 2.0), 2.5)
    target = Target(-3.5, float(rng.uniform(-1.0, 1.0)))
    return Scenario(f"hole-behind-{seed}", "", 40.0, Pose(0.0, 0.0, 0.0), target, room, (), dropoffs=(hole,))


# The floor behind the start is doubted, and a turn on the spot may not sweep doubted floor: the chair edges
# ahead until its turning circle is clear of it (before, 4 of these 4 worlds fell turning round at the start).
def test_a_chair_set_down_with_a_hole_behind_it_never_turns_round_over_it() -> None:
    outcomes = _outcomes(_hole_behind, range(4))
    assert not any(o in ("fell", "collision") for _, o, _, _ in outcomes), outcomes
    assert all(path > 1.0 for *_, path in outcomes), outcomes  # no fall bought by standing still


# Once turned round, the chair drives at the hole over floor its view crossed only at column height (0.3-0.6 m
# up), which proves nothing stands there, not that the floor is there (the Kinect sees the floor itself only from
# about 1.2 m from the camera). A hole whose markers first appear where the floor's view begins doubts the floor
# between it and the chair that was never seen at floor level (before, 2 of these 8 worlds fell so).
def test_a_chair_turned_round_beside_a_hole_never_drives_into_it() -> None:
    outcomes = _outcomes(_hole_behind, range(4, 12))
    assert not any(o in ("fell", "collision") for _, o, _, _ in outcomes), outcomes
    assert all(path > 1.0 for *_, path in outcomes), outcomes  # no fall bought by standing still
