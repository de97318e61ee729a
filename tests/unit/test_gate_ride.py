"""The gate's ride shaping (issue 17): a jerk-limited forward speed, no wheel backwards while rolling forward,
the ride profile changing how the chair speeds up but never how it stops."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wcnav_core.config import Params
from wcnav_core.control.gate import (
    RIDE_PROFILES,
    GateScene,
    Proposal,
    SafetyGate,
    jerk_limited_speed,
    no_wheel_back,
)
from wcnav_core.dvz import zone_geometry
from wcnav_core.kinematics import wheels_to_body

DT = 0.05
OPEN = GateScene(np.zeros((0, 3)))


SHAPED = sorted(n for n, prof in RIDE_PROFILES.items() if prof.jerk is not None)


def _params(profile: str = "comfort") -> Params:
    return Params().with_value("supervisor.profile", profile)


def _drive(gate: SafetyGate, v: float, w: float, ticks: int, scene: GateScene = OPEN) -> list[tuple[float, float]]:
    out = []
    for _ in range(ticks):
        d = gate.decide([Proposal(v, w, "go")], scene, DT)
        out.append((d.v, d.w))
    return out


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.sampled_from(SHAPED))
def test_the_speed_profile_keeps_its_jerk_bound_and_never_overshoots(v0, a0, goal, name):
    prof = RIDE_PROFILES[name]
    a_max = 0.8 * prof.accel_share
    a0 = max(-a_max, min(a_max, a0))
    v, a = jerk_limited_speed(v0, a0, goal, a_max, prof.jerk, DT)
    # never past the goal, never away from it
    assert min(v0, goal) - 1e-12 <= v <= max(v0, goal) + 1e-12
    if v != goal:
        assert abs(a) <= a_max + 1e-12
        # the acceleration changes by at most jerk * dt, unless it is dropped to zero rather than push away
        assert abs(a - a0) <= prof.jerk * DT + 1e-12 or a == 0.0


@pytest.mark.parametrize("name", SHAPED)
def test_speeding_up_follows_an_s_curve_to_the_wanted_speed(name):
    gate = SafetyGate(_params(name))
    vs = [v for v, _ in _drive(gate, 0.6, 0.0, 200)]
    acc = np.diff([0.0, *vs]) / DT
    jerk = np.diff([0.0, *acc]) / DT
    prof = RIDE_PROFILES[name]
    assert vs[-1] == pytest.approx(0.6, abs=1e-6)  # it gets there
    assert max(vs) <= 0.6 + 1e-9  # and not past it
    assert acc.max() <= Params().wheelchair.max_accel * prof.accel_share + 1e-9
    # the acceleration ramps up and down (no bang-bang step of a whole max_accel in one tick); the landing tick,
    # where the discrete ramp meets the speed, may be up to a fifth over
    assert np.abs(jerk[:-1]).max() <= 1.2 * prof.jerk
    assert np.sort(np.abs(jerk))[-2] <= prof.jerk + 1e-6


def test_the_gentler_profile_speeds_up_more_slowly_but_stops_the_same():
    t_to = {}
    for name in ("comfort", "normal", "brisk"):
        gate = SafetyGate(_params(name))
        vs = [v for v, _ in _drive(gate, 0.6, 0.0, 200)]
        t_to[name] = next(i for i, v in enumerate(vs) if v >= 0.55) * DT
        assert gate.stop("stop").is_stop  # a stop is at once in every profile
    # normal is the chair's limiter alone (a ramp at max_accel), brisk adds a jerk limit to it
    assert t_to["comfort"] > t_to["brisk"] > t_to["normal"]


def test_the_normal_profile_is_the_limiter_alone():
    gate = SafetyGate(_params("normal"))
    vs = [v for v, _ in _drive(gate, 0.6, 0.0, 20)]
    step = Params().wheelchair.max_accel * DT
    assert vs[:5] == pytest.approx([step * (i + 1) for i in range(5)])


@pytest.mark.parametrize("name", sorted(RIDE_PROFILES))
def test_slowing_down_is_never_smoothed(name):
    """Braking is as asked in every profile, in open space as near a wall: the profile eases starts only."""
    wc = Params().wheelchair
    for asked in (0.5, 0.3, 0.05):
        gate = SafetyGate(_params(name))
        _drive(gate, 0.6, 0.0, 200)
        d = gate.decide([Proposal(asked, 0.0, "slower")], OPEN, DT)
        assert d.v == pytest.approx(max(asked, 0.6 - wc.max_decel * DT), abs=1e-9)
    # and a stop asked for is at once
    gate = SafetyGate(_params(name))
    _drive(gate, 0.6, 0.0, 200)
    assert gate.decide([Proposal(0.0, 0.0, "stop here")], OPEN, DT).is_stop


def test_a_smooth_start_is_refused_where_the_limited_one_is_too():
    """The smooth command is tried first but judged like any other: into a wall, no start at all."""
    wc = Params().wheelchair
    ys = np.linspace(-1.0, 1.0, 41)
    wall = GateScene(np.column_stack([np.full_like(ys, wc.front + 0.06), ys, np.full_like(ys, 0.5)]))
    gate = SafetyGate(_params("comfort"))
    assert gate.decide([Proposal(0.6, 0.0, "go")], wall, DT).is_stop
    assert gate.decide([Proposal(0.6, 0.0, "go")], OPEN, DT).v > 0.0


def test_no_wheel_turns_backwards_while_the_chair_rolls_forward():
    """A sharp forward turn asked for while rolling (its inner wheel would run backwards) pivots on that wheel."""
    gate = SafetyGate(_params())
    _drive(gate, 0.4, 0.0, 100)
    wb = Params().wheelchair.wheelbase
    for _ in range(40):
        d = gate.decide([Proposal(0.2, 1.2, "sharp left")], OPEN, DT)
        v, _w = wheels_to_body(*gate.last_sent, wb)
        assert d.v_left >= 0.0 and d.v_right > 0.0
    assert d.v_left == 0.0 and v >= 0.02  # pivoting on the left wheel, still rolling
    # from standstill the same command may turn a wheel back (no forward roll to fight)
    still = SafetyGate(_params())
    assert still.decide([Proposal(0.2, 1.2, "sharp left")], OPEN, DT).v_left < 0.0


def test_from_standstill_or_backing_the_wheels_are_unchanged():
    assert no_wheel_back((-0.2, 0.2), 0.0) == (-0.2, 0.2)
    assert no_wheel_back((-0.2, -0.1), -0.1) == (-0.2, -0.1)
    assert no_wheel_back((-0.2, 0.3), 0.1) == (0.0, 0.3)


@pytest.mark.parametrize("name", sorted(RIDE_PROFILES))
def test_every_profile_has_the_same_safety_model(name):
    # the zone's growth with speed (DVZ.md §4) and the gate's judgement of a command are the profile's to keep
    base, p = zone_geometry(Params()), zone_geometry(_params(name))
    assert p.lambda_cx == base.lambda_cx and p.c_xmin == base.c_xmin
    wall = np.array([[Params().wheelchair.front + 0.3, 0.0, 0.5]])
    for v in (0.1, 0.3, 0.6):
        assert SafetyGate(_params(name)).is_safe(v, 0.0, GateScene(wall), DT) == SafetyGate(Params()).is_safe(
            v, 0.0, GateScene(wall), DT)
