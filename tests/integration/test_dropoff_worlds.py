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

import pytest

from wcnav_core.config import Params
from wcnav_core.perception.pipeline import PerceptionSettings
from wcnav_core.sim.dropoff_worlds import REACHABLE_FAMILIES, dropoff_world
from wcnav_core.sim.loop import simulate
from wcnav_core.sim.result import SimResult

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
