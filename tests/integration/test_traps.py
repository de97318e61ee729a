"""Trap worlds for the route planner (issue 9), in closed loop with the simulated Kinect.

Each world is a local-minimum shape of DVZ.md §6; with the planning navigator, by sensing alone (no floor
plan), the chair reaches the target without touching anything, or, for the walled-in target, stops and
says "no route to the target".
"""

from __future__ import annotations

from pathlib import Path

import pytest

from wcnav_core.config import Params
from wcnav_core.planner import NO_ROUTE_REASON, PlanningNavigator
from wcnav_core.scenario import load_scenario
from wcnav_core.sim.loop import simulate
from wcnav_core.sim.result import SimResult

TRAPS = Path(__file__).parent / "traps"
REACHABLE = ["u_wall", "wall_gap", "door_rooms", "dead_end", "tables_shelf"]


def run_trap(name: str, *, planner: bool = True) -> SimResult:
    scenario = load_scenario(TRAPS / f"{name}.toml")
    factory = PlanningNavigator if planner else None
    return simulate(scenario, scenario.params(Params()), seed=0, controller_factory=factory)


@pytest.mark.parametrize("name", REACHABLE)
def test_trap_is_reached_without_collision_by_sensing_alone(name: str) -> None:
    result = run_trap(name)
    print(result.verdict())
    assert result.outcome == "reached", result.verdict()
    assert not result.collided
    assert result.min_clearance_m >= 0.0
    assert len(result.route) >= 2  # the plan it was following when it arrived ends on the target
    scenario = load_scenario(TRAPS / f"{name}.toml")
    assert result.route[-1] == pytest.approx((scenario.target.x, scenario.target.y))


def test_walled_in_target_gives_no_route_and_the_chair_stops() -> None:
    result = run_trap("walled_in")
    print(result.verdict())
    assert result.outcome == "no_route", result.verdict()
    assert result.reason == NO_ROUTE_REASON
    assert not result.collided
    assert result.time_s < load_scenario(TRAPS / "walled_in.toml").duration_s
    last = result.samples[-1]
    assert last.v_left == 0.0 and last.v_right == 0.0


def test_shelf_cells_stay_free_in_the_map() -> None:
    """The passage under the shelf is the only way through the row of tables: the map must hold it free
    while the table tops (below the zone top) are occupied."""
    from wcnav_core.planner import FREE, OCCUPIED
    from wcnav_core.sim.loop import SimSession

    scenario = load_scenario(TRAPS / "tables_shelf.toml")
    session = SimSession(scenario, scenario.params(Params()), seed=0, controller_factory=PlanningNavigator)
    while not session.finished and session.pose.x < -0.9:
        session.step()
    lm = session.controller.local_map
    assert lm.state_at(0.0, 0.6) == FREE  # under the shelf, in the passage
    assert lm.state_at(-0.38, -1.0) == OCCUPIED  # the near edge of a table top
