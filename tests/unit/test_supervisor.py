"""Supervisor: limits on every command (hypothesis), immediate stops, hysteresis, swept footprint,
latched faults."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from wcnav_core.config import Params, WheelchairParams
from wcnav_core.control.gate import SafetyGate, gate_points, limit_command, swept_footprint_blocked
from wcnav_core.supervisor import Supervisor, select_mode
from wcnav_core.types import Mode

WC = WheelchairParams()
anything = st.floats(allow_nan=True, allow_infinity=True)
speed = st.floats(-WC.max_wheel_speed, WC.max_wheel_speed)


@settings(max_examples=400)
@given(speed, speed, anything, anything, st.floats(0.001, 0.5) | anything)
def test_no_input_yields_a_command_over_the_limits_or_a_nan(pl, pr, wl, wr, dt):
    out = limit_command((pl, pr), (wl, wr), WC, dt)
    assert all(math.isfinite(v) for v in out)
    assert all(abs(v) <= WC.max_wheel_speed + 1e-12 for v in out)
    if out != (0.0, 0.0):
        assert math.isfinite(dt) and dt > 0
        for p, v in zip((pl, pr), out):
            # speeding up forward or backward from a standstill-or-same-sign speed: max_accel;
            # anything else (slowing, or crossing zero) at most max_decel (kinematics doc)
            up = abs(v) > abs(p) and p * v > 0
            bound = (WC.max_accel if up else max(WC.max_accel, WC.max_decel)) * dt
            assert abs(v - p) <= bound + 1e-9


@given(speed, speed)
def test_a_stop_is_always_allowed_at_once(pl, pr):
    assert limit_command((pl, pr), (0.0, 0.0), WC, 0.05) == (0.0, 0.0)


def test_hysteresis():
    assert select_mode(Mode.FLC, 0.001, 0.002, 0.0005) == Mode.FLC
    assert select_mode(Mode.FLC, 0.003, 0.002, 0.0005) == Mode.DVZ
    assert select_mode(Mode.DVZ, 0.001, 0.002, 0.0005) == Mode.DVZ
    assert select_mode(Mode.DVZ, 0.0004, 0.002, 0.0005) == Mode.FLC
    assert select_mode(Mode.FLC, float("nan"), 0.002, 0.0005) == Mode.DVZ


def test_turning_in_place_swings_the_rear_into_a_post():
    post = np.array([[-0.25, -0.36, 0.5]])  # just right of the body near its rear, inside the rear corner's circle
    assert not swept_footprint_blocked(0.3, 0.0, post, WC, 0.5, 0.02)  # driving forward: fine
    assert swept_footprint_blocked(0.0, 1.0, post, WC, 0.5, 0.02)  # turning left swings the rear right
    ahead = np.array([[0.95, 0.0, 0.5]])
    assert swept_footprint_blocked(0.6, 0.0, ahead, WC, 0.5, 0.05)
    above = np.array([[0.95, 0.0, WC.height + 0.1]])
    assert len(gate_points(above, WC)) == 0  # the gate checks only what the body can reach
    marker = np.array([[0.95, 0.0, 0.0]])  # a drop-off marker lies on the floor: it blocks like a solid
    assert swept_footprint_blocked(0.6, 0.0, gate_points(marker, WC), WC, 0.5, 0.05)


def test_faults_latch_until_rearmed():
    s = Supervisor(Params())
    s.fault("link silent")
    assert s.faulted
    s.fault("other")
    assert s.fault_reason == "link silent"
    s.rearm()
    assert not s.faulted


def test_the_gate_stops_at_once_and_forgets_on_reset():
    gate = SafetyGate(Params())
    gate.decide([], gate_scene(), 0.05)
    assert gate.last_sent == (0.0, 0.0)
    from wcnav_core.control.gate import Proposal

    d = gate.decide([Proposal(0.5, 0.0, "go")], gate_scene(), 0.05)
    assert 0.0 < d.v_left <= Params().wheelchair.max_accel * 0.05 + 1e-9  # limited from standstill
    assert gate.last_sent == (d.v_left, d.v_right)
    assert gate.stop("stop").is_stop and gate.last_sent == (0.0, 0.0)  # a stop is never rate-limited


def gate_scene():
    from wcnav_core.control.gate import GateScene

    return GateScene(np.zeros((0, 3)))
