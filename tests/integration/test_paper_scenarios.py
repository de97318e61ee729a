"""The paper's five experiments in the closed-loop simulator (issue 5): simulated Kinect at the
preview's 160x120 @ 10 Hz -> Perception.fast -> Navigator.step, default seed. Each reaches its
target with no collision; in the suspended ones the chair passes under the object whose underside
is above the body and keeps its footprint off those that reach below the body's top; in the dynamic
one perception tracks the walking person and the chair keeps clear of it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from wcnav_core.config import Params
from wcnav_core.scenario import Obstacle, load_scenario
from wcnav_core.sim.collision import body_solid_distances
from wcnav_core.sim.loop import SimSession
from wcnav_core.types import Pose

PAPER = ("paper-static", "paper-suspended-sim", "paper-real-static", "paper-dynamic", "paper-suspended")


def _run(name: str) -> tuple[SimSession, list[float], float]:
    """Run a scenario to its end; also the fastest track speed [m/s] perception reported in each
    frame, and the body's smallest distance [m] to a moving obstacle where the world really put it."""
    scenario = load_scenario(name)
    session = SimSession(scenario, scenario.params(Params()), seed=0, resolution=(160, 120), sensor_hz=10.0)
    moving = [i for i, o in enumerate(scenario.obstacles) if o.is_moving]
    wc = session.params.wheelchair
    speeds: list[float] = []
    gap = math.inf
    last = None
    while not session.finished:
        session.step()
        obs = session.observation
        if obs is not last:
            last = obs
            speeds.append(max((math.hypot(tr.velocity[0], tr.velocity[1]) for tr in obs.tracks), default=0.0))
        if moving:
            d = body_solid_distances(session.pose, session.world.solids_at(session.t), wc)
            gap = min(gap, float(d[moving].min()))
    return session, speeds, gap


@pytest.fixture(scope="module")
def runs() -> dict[str, tuple[SimSession, list[float], float]]:
    return {}


def _get(runs: dict, name: str) -> tuple[SimSession, list[float], float]:
    if name not in runs:
        runs[name] = _run(name)
    return runs[name]


def _footprint_column(o: Obstacle) -> Obstacle:
    """The obstacle's footprint as a column from the floor to its top (a 2D overlap test in 3D)."""
    top = o.center[2] + 0.5 * o.size[2]
    return replace(o, center=(o.center[0], o.center[1], 0.5 * top), size=(o.size[0], o.size[1], top))


def _underside(o: Obstacle) -> float:
    return o.center[2] - 0.5 * o.size[2]


@pytest.mark.parametrize("name", PAPER)
def test_reaches_the_target_without_collision(runs, name):
    session, _, _ = _get(runs, name)
    r = session.result
    assert r.outcome == "reached", r.verdict()
    assert r.collision_t is None
    assert r.min_clearance_m > 0.0
    tx, ty = session.target
    last = r.samples[-1]
    assert math.hypot(last.x - tx, last.y - ty) <= session.tolerance + 1e-9


@pytest.mark.parametrize("name", ["paper-suspended", "paper-suspended-sim"])
def test_suspended_passes_under_the_high_object_and_keeps_off_the_low_ones(runs, name):
    session, _, _ = _get(runs, name)
    r = session.result
    assert r.outcome == "reached", r.verdict()
    wc = session.params.wheelchair
    high = [o for o in session.scenario.obstacles if _underside(o) > wc.height]
    low = [o for o in session.scenario.obstacles if _underside(o) < wc.height]
    assert len(high) == 1 and len(low) >= 1
    h = high[0]
    xs = np.array([s.x for s in r.samples])
    ys = np.array([s.y for s in r.samples])
    under = (np.abs(xs - h.center[0]) <= 0.5 * h.size[0]) & (np.abs(ys - h.center[1]) <= 0.5 * h.size[1])
    assert under.any(), "the path never went under the high object"
    columns = [_footprint_column(o) for o in low]
    for s in r.samples:
        gaps = body_solid_distances(Pose(s.x, s.y, s.heading_rad), columns, wc)
        assert np.all(gaps > 0.0), f"the body's footprint overlapped a low object at t = {s.t:.2f} s"


def test_dynamic_tracks_the_person_and_keeps_clear(runs):
    session, speeds, gap = _get(runs, "paper-dynamic")
    r = session.result
    assert r.outcome == "reached", r.verdict()
    # perception reported the walker as a moving track (it walks at 0.3 m/s) in some frames
    assert max(speeds) > 0.15
    assert gap > 0.05
