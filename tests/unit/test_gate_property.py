"""The safety gate's promise, checked against a chair it does not define (issue 13).

Random worlds, poses, speeds and proposals: whatever the gate lets through, held for the latency budget and
then braked to a standstill by the *simulator's* chair (its own motor lag and braking), never meets a solid by
the *simulator's* exact collision geometry - not by the gate's own sweep.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from wcnav_core.config import Params
from wcnav_core.control.gate import GateScene, Proposal, SafetyGate, gate_points
from wcnav_core.drive.sim import SimulatedChair
from wcnav_core.memory import world_to_body
from wcnav_core.scenario import Obstacle, Scenario, Target
from wcnav_core.sim.collision import clearance, swept_collision
from wcnav_core.sim.world import World
from wcnav_core.types import Pose

PARAMS = Params()
WC = PARAMS.wheelchair
DT = 1.0 / PARAMS.supervisor.control_hz


def _surface_points(o: Obstacle, spacing: float = 0.02) -> np.ndarray:
    """Points on the solid's vertical faces from the floor to the body's top (a perfect world model)."""
    zs = np.arange(0.05, min(WC.height, o.center[2] + 0.5 * (o.size[2] if o.kind == "box" else o.height)), 0.1)
    if o.kind == "cylinder":
        n = max(12, math.ceil(2 * math.pi * o.radius / spacing))
        a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        ring = np.column_stack([o.center[0] + o.radius * np.cos(a), o.center[1] + o.radius * np.sin(a)])
    else:
        hx, hy = 0.5 * o.size[0], 0.5 * o.size[1]
        edges = []
        for (x0, y0), (x1, y1) in (((-hx, -hy), (hx, -hy)), ((hx, -hy), (hx, hy)), ((hx, hy), (-hx, hy)), ((-hx, hy), (-hx, -hy))):
            n = max(2, math.ceil(math.hypot(x1 - x0, y1 - y0) / spacing))
            f = np.linspace(0.0, 1.0, n, endpoint=False)[:, None]
            edges.append(np.array([x0, y0]) + f * np.array([x1 - x0, y1 - y0]))
        local = np.concatenate(edges)
        c, s = math.cos(math.radians(o.yaw_deg)), math.sin(math.radians(o.yaw_deg))
        ring = local @ np.array([[c, s], [-s, c]]) + np.array(o.center[:2])
    return np.concatenate([np.column_stack([ring, np.full(len(ring), z)]) for z in zs])


obstacle = st.one_of(
    st.builds(lambda x, y, sx, sy, yaw: Obstacle("box", (x, y, 0.5), (sx, sy, 1.0), yaw_deg=yaw),
              st.floats(-1.0, 1.8), st.floats(-1.2, 1.2), st.floats(0.05, 1.0), st.floats(0.05, 1.0), st.floats(-90, 90)),
    st.builds(lambda x, y, r: Obstacle("cylinder", (x, y, 0.5), radius=r, height=1.0),
              st.floats(-1.0, 1.8), st.floats(-1.2, 1.2), st.floats(0.02, 0.4)),
)


@settings(max_examples=200, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(
    obstacles=st.lists(obstacle, min_size=1, max_size=5),
    v0=st.floats(0.0, 1.0), w0=st.floats(-1.0, 1.0), spin_up=st.integers(0, 40),
    proposals=st.lists(st.tuples(st.floats(-0.3, 1.0), st.floats(-1.0, 1.0)), min_size=1, max_size=4),
)
def test_what_the_gate_lets_through_never_meets_a_solid(obstacles, v0, w0, spin_up, proposals) -> None:
    gate = SafetyGate(PARAMS)
    chair = SimulatedChair(PARAMS, Pose(0.0, 0.0, 0.0))
    # bring the chair up to speed in open space, gate and chair in lockstep (the gate holds what was sent)
    empty = GateScene(np.zeros((0, 3)))
    for _ in range(spin_up):
        d = gate.decide([Proposal(v0, w0, "spin up")], empty, DT)
        chair.advance((d.v_left, d.v_right), DT)
    start = chair.pose
    # the obstacles are placed about where the chair now stands (chair frame -> world)
    c, s = math.cos(start.heading), math.sin(start.heading)
    placed = tuple(
        Obstacle(o.kind, (start.x + c * o.center[0] - s * o.center[1], start.y + s * o.center[0] + c * o.center[1], o.center[2]),
                 o.size, o.yaw_deg + math.degrees(start.heading), o.radius, o.height)
        for o in obstacles
    )
    world = World(Scenario("gate", "", 60.0, Pose(start.x - 30, start.y - 30, 0.0), Target(start.x + 30, start.y + 30),
                           None, placed))
    assume(clearance(start, world, 0.0, WC) > 0.02)  # the chair stands clear of everything when it decides
    pts = np.concatenate([_surface_points(o) for o in placed])
    scene = GateScene(gate_points(world_to_body(pts, start), WC))
    decision = gate.decide([Proposal(v, w, "proposal") for v, w in proposals], scene, DT)
    if decision.is_stop:
        return  # a stop is always allowed; the chair brakes as it can (the gate's roll-out of the last command)
    # the chair acts on the command for the whole latency budget, then is told to stop until it stands
    hold = DT + WC.latency_s
    poses = [start]
    chair.advance((decision.v_left, decision.v_right), hold)
    poses.append(chair.pose)
    for _ in range(200):
        chair.advance((0.0, 0.0), DT)
        poses.append(chair.pose)
        if chair.wheels == (0.0, 0.0) or max(abs(chair.wheels[0]), abs(chair.wheels[1])) < 1e-4:
            break
    for a, b in zip(poses, poses[1:]):
        assert swept_collision(a, b, world, 0.0, 0.0, WC) is None, (decision, a, b)


def test_the_gate_refuses_driving_into_a_wall_and_takes_the_next_safe_proposal() -> None:
    gate = SafetyGate(PARAMS)
    ys = np.linspace(-1.0, 1.0, 60)
    wall = np.column_stack([np.full(60, WC.front + 0.3), ys, np.full(60, 0.5)])
    scene = GateScene(gate_points(wall, WC))
    for _ in range(20):  # at speed towards the wall
        gate.decide([Proposal(0.8, 0.0, "go")], GateScene(np.zeros((0, 3))), DT)
    d = gate.decide([Proposal(0.8, 0.0, "on"), Proposal(0.0, 0.6, "turn")], scene, DT)
    assert d.proposal is None or d.proposal.reason != "on"


def test_drop_off_markers_block_like_solids() -> None:
    gate = SafetyGate(PARAMS)
    # an edge 6 cm ahead of the bumper: creeping on would bring it within the 5 cm margin
    edge = np.column_stack([np.full(40, WC.front + 0.06), np.linspace(-0.6, 0.6, 40), np.zeros(40)])  # markers at z = 0
    d = gate.decide([Proposal(0.3, 0.0, "on")], GateScene(gate_points(edge, WC)), DT)
    assert d.is_stop
    far = edge + np.array([0.5, 0.0, 0.0])  # the same edge farther off: creeping towards it is fine
    assert not gate.decide([Proposal(0.3, 0.0, "on")], GateScene(gate_points(far, WC)), DT).is_stop
