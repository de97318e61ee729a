"""The one outcome rulebook (issue 13): reached, fault, no route, blocked = no progress along the route."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wcnav_core.config import Params
from wcnav_core.control.contract import StepInfo, StepResult, StepStatus
from wcnav_core.run_monitor import RunEnd, RunMonitor, remaining_route_m
from wcnav_core.types import Mode, Pose, WheelCommand

PARAMS = Params()
TIMEOUT = PARAMS.supervisor.blocked_timeout_s


def _result(route=(), status=StepStatus.RUNNING, reason="goal seeking", fault="") -> StepResult:
    info = StepInfo(Mode.FLC, 0.0, 0.0, 0.0, 0.0, 0.0, fault, reason)
    return StepResult(WheelCommand(0.1, 0.1), info, status, tuple(route))


def test_remaining_route_follows_the_route_not_the_straight_line() -> None:
    route = [(0.0, 0.0), (0.0, 4.0), (4.0, 4.0)]
    # on the first leg, 1 m in: 3 m of it left, then 4 m
    assert remaining_route_m(Pose(0.0, 1.0, 0.0), route, (4.0, 4.0)) == pytest.approx(7.0)
    # 0.5 m beside the route: straying beside it is no loss of progress
    assert remaining_route_m(Pose(0.5, 2.0, 0.0), route, (4.0, 4.0)) == pytest.approx(2.0 + 4.0)
    assert remaining_route_m(Pose(1.0, 1.0, 0.0), (), (4.0, 5.0)) == pytest.approx(5.0)


def test_a_detour_away_from_the_target_is_progress() -> None:
    # a U-shaped route: the chair drives away from the target for 20 s, along the route
    route = [(0.0, 0.0), (-6.0, 0.0), (-6.0, 2.0), (2.0, 2.0)]
    mon = RunMonitor(PARAMS, (2.0, 2.0), 0.15)
    for k in range(400):
        t = 0.05 * k
        x = -0.3 * t  # 0.3 m/s along the first leg, away from the target
        assert mon.update(t, Pose(x, 0.0, math.pi), _result(route)) is None


@pytest.mark.parametrize("replans", [False, True])
def test_no_progress_for_the_timeout_ends_the_run_as_blocked(replans: bool) -> None:
    """Standing (or flickering between plans) in front of a dead end ends as blocked after the one timer,
    with plain words, and not before."""
    mon = RunMonitor(PARAMS, (5.0, 0.0), 0.15)
    rng = np.random.default_rng(1)
    verdict, t = None, 0.0
    while verdict is None and t < 3 * TIMEOUT:
        route = [(0.0, 0.0), (2.0, float(rng.uniform(-1, 1))), (5.0, 0.0)] if replans else [(0.0, 0.0), (5.0, 0.0)]
        pose = Pose(0.6 + 0.02 * math.sin(t), 0.0, 0.0)  # jitters in place
        verdict = mon.update(t, pose, _result(route, reason="no free way: swept footprint blocked"))
        t += 0.05
    assert verdict is not None and verdict.end == RunEnd.BLOCKED
    assert TIMEOUT - 0.1 <= t <= TIMEOUT + 0.2
    assert "no progress for 15 s" in verdict.reason and "m of the route to go" in verdict.reason


def test_driving_on_through_replans_is_progress() -> None:
    mon = RunMonitor(PARAMS, (20.0, 0.0), 0.15)
    rng = np.random.default_rng(2)
    for k in range(int(3 * TIMEOUT / 0.05)):
        t = 0.05 * k
        x = 0.15 * t  # a slow creep along the way, a new plan every tick
        route = [(x, 0.0), (x + 2.0, float(rng.uniform(-1, 1))), (20.0, 0.0)]
        assert mon.update(t, Pose(x, 0.0, 0.0), _result(route)) is None


def test_reached_fault_and_no_route_come_from_the_pose_and_the_status() -> None:
    assert RunMonitor(PARAMS, (1.0, 0.0), 0.15).update(1.0, Pose(0.9, 0.0, 0.0), _result()).end == RunEnd.REACHED
    v = RunMonitor(PARAMS, (5.0, 0.0), 0.15).update(1.0, Pose(0.0, 0.0, 0.0), _result(status=StepStatus.FAULT, fault="sensor stale"))
    assert v.end == RunEnd.FAULT and v.reason == "sensor stale"
    v = RunMonitor(PARAMS, (5.0, 0.0), 0.15).update(1.0, Pose(0.0, 0.0, 0.0), _result(status=StepStatus.NO_ROUTE))
    assert v.end == RunEnd.NO_ROUTE
    mon = RunMonitor(PARAMS, (5.0, 0.0), 0.15, time_limit_s=2.0)
    ends = [mon.update(0.05 * k, Pose(0.01 * k, 0.0, 0.0), _result()) for k in range(60)]
    assert next(e for e in ends if e is not None).end == RunEnd.TIME_LIMIT
