"""Kinematics invariants (hypothesis): limits hold, exact special cases, Eq. 2 converges to the arc."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from wcnav_core.kinematics import (
    body_to_wheels,
    dead_reckon,
    integrate_arc,
    limit_wheel_speeds,
    wheels_to_body,
    wrap_angle,
)
from wcnav_core.types import Pose

speed = st.floats(-2.0, 2.0, allow_nan=False)
anything = st.floats(allow_nan=True, allow_infinity=True)
heading = st.floats(-math.pi, math.pi)


@given(speed, speed, st.floats(0.1, 2.0))
def test_wheel_body_round_trip(vl, vr, wheelbase):
    v, w = wheels_to_body(vl, vr, wheelbase)
    l2, r2 = body_to_wheels(v, w, wheelbase)
    assert math.isclose(l2, vl, abs_tol=1e-12) and math.isclose(r2, vr, abs_tol=1e-12)


@given(heading, st.floats(-1.5, 1.5), st.floats(0.01, 1.0))
def test_straight_line_is_exact(h, v, dt):
    p0 = Pose(1.0, -2.0, h)
    for f in (dead_reckon, integrate_arc):
        p = f(p0, v, v, 0.55, dt)
        assert math.isclose(p.x, 1.0 + v * dt * math.cos(h), abs_tol=1e-12)
        assert math.isclose(p.y, -2.0 + v * dt * math.sin(h), abs_tol=1e-12)
        assert math.isclose(math.cos(p.heading), math.cos(h), abs_tol=1e-12)


@given(heading, st.floats(-1.0, 1.0), st.floats(0.01, 1.0))
def test_pure_rotation_stays_in_place(h, v, dt):
    p0 = Pose(0.3, 0.4, h)
    for f in (dead_reckon, integrate_arc):
        p = f(p0, -v, v, 0.55, dt)
        assert math.isclose(p.x, 0.3, abs_tol=1e-12) and math.isclose(p.y, 0.4, abs_tol=1e-12)
        assert math.isclose(wrap_angle(p.heading - h - 2 * v / 0.55 * dt), 0.0, abs_tol=1e-9)


@settings(max_examples=50)
@given(speed, speed, heading)
def test_eq2_converges_to_exact_arc(vl, vr, h):
    total = 1.0
    exact = integrate_arc(Pose(0.0, 0.0, h), vl, vr, 0.55, total)
    errors = []
    for n in (10, 100, 1000):
        p = Pose(0.0, 0.0, h)
        for _ in range(n):
            p = dead_reckon(p, vl, vr, 0.55, total / n)
        errors.append(math.hypot(p.x - exact.x, p.y - exact.y))
    assert errors[2] <= errors[0] + 1e-12
    assert errors[2] < 0.01


@given(heading, speed, speed, st.floats(0.01, 0.2), st.integers(1, 20))
def test_arc_composes(h, vl, vr, dt, n):
    # Integrating n short arcs is the same as one long arc: the arc is exact.
    p = Pose(0.0, 0.0, h)
    for _ in range(n):
        p = integrate_arc(p, vl, vr, 0.55, dt)
    q = integrate_arc(Pose(0.0, 0.0, h), vl, vr, 0.55, n * dt)
    assert math.hypot(p.x - q.x, p.y - q.y) < 1e-9


@given(st.tuples(anything, anything), st.tuples(anything, anything), st.floats(0.1, 1.8),
       st.floats(0.1, 3.0), st.floats(0.1, 5.0), st.floats(0.01, 0.2))
def test_limits_hold_and_nan_never_passes(prev, wanted, vmax, amax, dmax, dt):
    out = limit_wheel_speeds(prev, wanted, vmax, amax, dmax, dt)
    assert all(math.isfinite(v) for v in out)
    assert all(abs(v) <= vmax + 1e-12 for v in out)
    safe_prev = tuple(p if math.isfinite(p) else 0.0 for p in prev)
    if all(math.isfinite(p) and abs(p) <= vmax for p in prev):
        bound = max(amax, dmax) * dt + 1e-9
        assert all(abs(o - p) <= bound for o, p in zip(out, safe_prev))


@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(0.1, 3.0), st.floats(0.1, 5.0), st.floats(0.01, 0.3))
def test_each_phase_of_a_change_respects_its_own_limit(p, w, amax, dmax, dt):
    out, _ = limit_wheel_speeds((p, p), (w, w), 1.0, amax, dmax, dt)
    if p * w >= 0 and abs(w) >= abs(p):  # speeding up in one direction
        assert abs(out - p) <= amax * dt + 1e-9
    elif p * w >= 0:  # slowing down
        assert abs(out - p) <= dmax * dt + 1e-9
    else:  # through zero: braking first, then speeding up the other way
        t_zero = abs(p) / dmax
        if t_zero >= dt:
            assert abs(out - p) <= dmax * dt + 1e-9 and out * p >= 0
        else:
            assert abs(out) <= amax * (dt - t_zero) + 1e-9


@given(st.tuples(speed, speed), st.floats(0.1, 3.0), st.floats(0.1, 5.0))
def test_limits_keep_curvature(wanted, amax, dmax):
    out = limit_wheel_speeds((0.0, 0.0), wanted, 1.0, amax, dmax, 0.05)
    # from rest the command is a scaled copy of the wanted one: same turn radius
    assert math.isclose(out[0] * wanted[1], out[1] * wanted[0], abs_tol=1e-9)


@given(st.floats(-100, 100))
def test_wrap_angle_range(a):
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
