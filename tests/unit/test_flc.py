"""FLC goal tracker: the 35 rules cell by cell, tabulation vs the plain Sugeno, mirror symmetry, and
a kinematic closed loop from 200 random starts in an empty room."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wcnav_core import flc
from wcnav_core.config import FlcParams, WheelchairParams
from wcnav_core.kinematics import integrate_arc, limit_wheel_speeds, wheels_to_body, wrap_angle
from wcnav_core.types import Pose

# Tables 1 and 2 as printed (rows d = VS S M L VL, columns phi = NL NM NS Z PS PM PL)
TABLE_1 = """B M S Z Z S S
VB B M S S S M
VB VB B M S M B
VB VB VB B M B B
VB VB VB VB B B B"""
TABLE_2_PRINTED = """S S Z Z S M B
M S S S M B VB
B M S M B VB VB
B B M B VB B VB
B B B VB VB VB VB"""


def _parse(text: str) -> list[list[str]]:
    return [row.split() for row in text.splitlines()]


@pytest.mark.parametrize("r", range(5))
@pytest.mark.parametrize("c", range(7))
def test_rules_match_the_tables_cell_by_cell(r, c):
    assert flc.RULES_VL[r][c] == _parse(TABLE_1)[r][c]
    printed = _parse(TABLE_2_PRINTED)[r][c]
    expected = "VB" if (r, c) == (3, 5) else printed  # the one misprint (DESIGN.md)
    assert flc.RULES_VR[r][c] == expected


def test_tables_are_mirror_symmetric():
    for r in range(5):
        for c in range(7):
            assert flc.RULES_VL[r][c] == flc.RULES_VR[r][6 - c]


@pytest.mark.parametrize("r", range(5))
@pytest.mark.parametrize("c", range(7))
def test_each_rule_fires_alone_at_its_peaks(r, c):
    p = FlcParams()
    t = flc.FuzzyGoalTracker(p)
    z = flc.singletons(p)
    d = p.distance_peaks[r] if r < 4 else p.d_max
    phi = math.radians(p.angle_peaks_deg[c])
    vl, vr = t.wheel_speeds(d, phi)
    assert vl == pytest.approx(z[flc.RULES_VL[r][c]], abs=1e-9)
    assert vr == pytest.approx(z[flc.RULES_VR[r][c]], abs=1e-9)


def test_tabulated_matches_plain_sugeno():
    p = FlcParams()
    t = flc.FuzzyGoalTracker(p)
    rng = np.random.default_rng(1)
    d = rng.uniform(0.0, 12.0, 500)
    phi = rng.uniform(-math.pi, math.pi, 500)
    vl, vr = t.wheel_speeds_many(d, phi)
    for k in range(500):
        ref = flc.scalar_sugeno(p, float(d[k]), float(phi[k]))
        one = t.wheel_speeds(float(d[k]), float(phi[k]))
        # nearest-value tabulation: |error| <= slope x half a step (module doc)
        assert one[0] == pytest.approx(ref[0], abs=3e-3) and one[1] == pytest.approx(ref[1], abs=3e-3)
        assert vl[k] == pytest.approx(one[0], abs=1e-12) and vr[k] == pytest.approx(one[1], abs=1e-12)


def test_mirrored_inputs_give_mirrored_speeds():
    t = flc.FuzzyGoalTracker(FlcParams())
    rng = np.random.default_rng(2)
    for d, phi in zip(rng.uniform(0, 11, 300), rng.uniform(-3.1, 3.1, 300)):
        vl, vr = t.wheel_speeds(float(d), float(phi))
        ml, mr = t.wheel_speeds(float(d), float(-phi))
        assert (vl, vr) == pytest.approx((mr, ml), abs=1e-9)


def test_non_finite_inputs_stop():
    t = flc.FuzzyGoalTracker(FlcParams())
    assert t.wheel_speeds(float("nan"), 0.0) == (0.0, 0.0)
    assert t.wheel_speeds(1.0, float("inf")) == (0.0, 0.0)
    vl, vr = t.wheel_speeds_many(np.array([np.nan, 1.0]), np.array([0.0, np.nan]))
    assert vl.tolist() == [0.0, 0.0] and vr.tolist() == [0.0, 0.0]


def test_on_target_it_stops_and_target_left_turns_left():
    t = flc.FuzzyGoalTracker(FlcParams())
    assert t.wheel_speeds(0.0, 0.0) == (0.0, 0.0)
    vl, vr = t.wheel_speeds(3.0, math.radians(60))
    assert vr > vl > 0.0


def test_skfuzzy_control_system_builds_the_35_rules():
    system = flc.skfuzzy_control_system(FlcParams())
    assert len(list(system.rules)) == 35


def test_empty_room_200_random_starts_reach_without_oscillating():
    """Kinematics alone (accel-limited wheels, exact arcs, 20 Hz): every start reaches the target
    within 0.15 m in 60 s, never reverses its turning direction, and never loops (the heading
    turned in all is at most the initial bearing error plus pi)."""
    p, wc = FlcParams(), WheelchairParams()
    t = flc.FuzzyGoalTracker(p)
    rng = np.random.default_rng(7)
    dt, tol = 0.05, 0.15
    for _ in range(200):
        start = Pose(rng.uniform(-3.5, 3.5), rng.uniform(-3.5, 3.5), rng.uniform(-math.pi, math.pi))
        while True:
            gx, gy = rng.uniform(-3.5, 3.5, 2)
            if math.hypot(gx - start.x, gy - start.y) > 1.2:
                break
        phi0 = abs(wrap_angle(math.atan2(gy - start.y, gx - start.x) - start.heading))
        pose, prev, time_s, turned, last_sign, flips = start, (0.0, 0.0), 0.0, 0.0, 0, 0
        while time_s < 60.0:
            d = math.hypot(gx - pose.x, gy - pose.y)
            if d < tol:
                break
            phi = wrap_angle(math.atan2(gy - pose.y, gx - pose.x) - pose.heading)
            cmd = limit_wheel_speeds(prev, t.wheel_speeds(d, phi), wc.max_wheel_speed, wc.max_accel, wc.max_decel, dt)
            _, w = wheels_to_body(*cmd, wc.wheelbase)
            if abs(w) > 0.05:
                sign = 1 if w > 0 else -1
                flips += last_sign not in (0, sign)
                last_sign = sign
            turned += abs(w) * dt
            pose = integrate_arc(pose, *cmd, wc.wheelbase, dt)
            prev = cmd
            time_s += dt
        assert math.hypot(gx - pose.x, gy - pose.y) < tol, f"start {start} target ({gx:.2f}, {gy:.2f}) not reached"
        assert flips == 0
        assert turned <= phi0 + math.pi


def test_the_final_approach_is_never_slower_than_a_stop_at_the_target_allows():
    # The rule table's crawl over the last metre is raised to sqrt(2 a d), at most to the cap, curvature kept;
    # a target off to the side (the tracker turning towards it) or a = 0 leave the tracker's speeds alone.
    tracker = flc.FuzzyGoalTracker(FlcParams())
    a, cap = 0.25, 0.3
    for d in (0.05, 0.15, 0.3, 0.6, 1.0):
        for phi in (0.0, math.radians(10.0), math.radians(-15.0)):
            vl, vr = tracker.wheel_speeds(d, phi)
            ol, or_ = flc.arrival_floor(vl, vr, d, phi, a, cap)
            v0, v = 0.5 * (vl + vr), 0.5 * (ol + or_)
            assert v == pytest.approx(max(v0, min(cap, math.sqrt(2 * a * d))))
            assert ol * vr == pytest.approx(or_ * vl)  # the same curvature
    slow = tracker.wheel_speeds(0.3, 0.0)
    assert 0.5 * sum(slow) < 0.1  # the table's own speed there: the crawl this raises
    side = tracker.wheel_speeds(0.3, math.radians(60.0))
    assert flc.arrival_floor(*side, 0.3, math.radians(60.0), a, cap) == side
    assert flc.arrival_floor(*slow, 0.3, 0.0, 0.0, cap) == slow
