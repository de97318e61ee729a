"""Peer controllers (DWA, APF, VFH+): geometry helpers, the shared limits, and closed loops in the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from wcnav_core.bench.baselines import (
    BASELINES,
    BaselineFactory,
    ClearanceMap,
    DwaController,
    Footprint,
    footprint_clearance,
    predict_arcs,
)
from wcnav_core.config import Params
from wcnav_core.kinematics import integrate_arc, wheels_to_body
from wcnav_core.scenario import loads_scenario
from wcnav_core.sim.loop import simulate
from wcnav_core.types import Mode, Observation, Pose

PARAMS = Params()


def test_footprint_outline_and_exact_distance() -> None:
    wc = PARAMS.wheelchair
    fp = Footprint.of(wc)
    xs, ys = fp.samples[:, 0], fp.samples[:, 1]
    assert xs.min() == pytest.approx(-wc.axle_from_rear) and xs.max() == pytest.approx(wc.front)
    assert np.abs(ys).max() == pytest.approx(wc.width / 2)
    assert np.allclose(fp.distance(fp.samples), 0.0)  # the samples lie on the box
    pts = np.array([[wc.front + 0.3, 0.0], [0.0, wc.width / 2 + 0.2], [wc.front + 0.3, wc.width / 2 + 0.4], [0.1, 0.0]])
    assert np.allclose(fp.distance(pts), [0.3, 0.2, 0.5, 0.0])


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2)), min_size=1, max_size=30),
    st.floats(-1.5, 1.5),
    st.floats(-1.5, 1.5),
    st.floats(-math.pi, math.pi),
)
def test_clearance_never_overstates_the_true_distance(pts, x, y, heading) -> None:
    fp = Footprint.of(PARAMS.wheelchair)
    points = np.array(pts)
    c, s = math.cos(heading), math.sin(heading)
    rel = points - (x, y)
    body = np.column_stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1]])
    outside = fp.distance(body) > 0.0  # the outline check is for points that have not got inside the box
    assume(outside.any())
    points, body = points[outside], body[outside]
    cmap = ClearanceMap(points, (0.0, 0.0), 4.0, 0.02)
    got = float(footprint_clearance(cmap, fp, np.array(x), np.array(y), np.array(heading)))
    true = float(fp.distance(body).min())
    assert got <= true + 1e-9
    # and not far below it: the outline's slack, plus half a cell diagonal three times (the point's
    # cell, the sample's cell, and the half diagonal the map takes off to stay on the safe side)
    assert got >= true - (fp.slack + 3 * 0.02 * math.sqrt(0.5)) - 1e-9 or true > 3.0


def test_predicted_arcs_are_the_exact_arcs() -> None:
    pose = Pose(0.3, -0.2, 0.7)
    v, w = np.array([0.5, 0.4, 0.0]), np.array([0.6, 0.0, -0.8])
    x, y, th, times = predict_arcs(pose, v, w, 1.0, 0.25)
    for k in range(3):
        vl, vr = v[k] - w[k] * 0.5 * 0.55, v[k] + w[k] * 0.5 * 0.55
        end = integrate_arc(pose, vl, vr, 0.55, float(times[-1]))
        assert (x[k, -1], y[k, -1]) == pytest.approx((end.x, end.y), abs=1e-9)
        assert math.remainder(th[k, -1] - end.heading, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_dwa_window_keeps_both_wheels_within_the_cap() -> None:
    dwa = DwaController(PARAMS)
    vs, ws = dwa.window(0.8, 0.3)
    half = PARAMS.wheelchair.wheelbase / 2
    assert len(vs) > 10
    assert np.all(np.abs(vs) + np.abs(ws) * half <= PARAMS.wheelchair.max_wheel_speed + 1e-9)
    assert vs.min() >= 0.8 - PARAMS.wheelchair.max_decel * dwa.cfg.window_s - 1e-9


def test_dwa_chooses_an_arc_it_can_brake_on_before_a_wall() -> None:
    dwa = DwaController(PARAMS)
    wc = PARAMS.wheelchair
    pose = Pose(0.0, 0.0, 0.0)
    wall = np.column_stack([np.full(61, 1.3), np.linspace(-1.5, 1.5, 61)])  # 0.55 m ahead of the front
    cmap = ClearanceMap(wall, (0.0, 0.0), 4.0, 0.02)
    for v_now in (0.0, 0.3, 0.6):
        vl, vr = dwa.plan(cmap, pose, (4.0, 0.0), v_now, 0.0, 0.0)
        v, w = wheels_to_body(vl, vr, wc.wheelbase)
        x, y, th, times = predict_arcs(pose, np.array([v]), np.array([w]), 6.0, 0.02)
        clear = footprint_clearance(cmap, dwa.footprint, x, y, th)[0]
        contact = np.nonzero(clear <= dwa.cfg.margin_m)[0]
        if len(contact):  # Fox et al.'s admissibility: it can stop before the first contact
            assert v**2 <= 2.0 * wc.max_decel * dwa.cfg.decel_fraction * abs(v) * times[contact[0]] + 1e-9


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_commands_respect_the_limits_and_nan_stops(name: str) -> None:
    ctl = BaselineFactory(name)(PARAMS)
    wc = PARAMS.wheelchair
    dt = 1.0 / PARAMS.supervisor.control_hz
    rng = np.random.default_rng(3)
    pose = Pose(0.0, 0.0, 0.0)
    prev = (0.0, 0.0)
    for k in range(40):
        pts = np.column_stack([rng.uniform(1.0, 3.0, 200), rng.uniform(-1.5, 1.5, 200), rng.uniform(0.05, 1.0, 200)])
        cmd = ctl.step(Observation(points=pts.astype(np.float32), stamp=k * dt), pose, (5.0, 0.5), k * dt).command
        assert cmd.is_finite()
        assert max(abs(cmd.v_left), abs(cmd.v_right)) <= wc.max_wheel_speed + 1e-9
        for p, c in zip(prev, (cmd.v_left, cmd.v_right)):
            assert abs(c - p) <= max(wc.max_accel, wc.max_decel) * dt + 1e-9
        prev = (cmd.v_left, cmd.v_right)
    nan_cmd = ctl.step(Observation.empty(40 * dt), Pose(math.nan, 0.0, 0.0), (5.0, 0.5), 40 * dt).command
    assert nan_cmd.mode is Mode.STOP and nan_cmd.is_finite()
    assert abs(nan_cmd.v_left) < abs(prev[0]) + 1e-9 or prev[0] == 0.0  # braking, never speeding up


OPEN_ROOM = """
name = "bench-open"
duration_s = 20
[start]
x = -1.5
y = 0.0
heading_deg = 0
[target]
x = 1.5
y = 0.3
tolerance_m = 0.2
[room]
bounds = [-3.0, -2.5, 3.0, 2.5]
[[obstacles]]
kind = "cylinder"
center = [0.0, 0.0, 0.5]
radius = 0.2
height = 1.0
"""


def test_dwa_goes_round_a_pole_in_the_simulator() -> None:
    sc = loads_scenario(OPEN_ROOM)
    res = simulate(sc, sc.params(PARAMS), seed=0, controller_factory=BaselineFactory("dwa"))
    assert res.outcome == "reached", res.verdict()
    assert res.min_clearance_m > 0.0
    assert res.path_length_m < 4.0  # round the pole, not a tour of the room
