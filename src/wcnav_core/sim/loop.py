"""The closed loop in simulation: simulated Kinect -> the chair's perception -> the controller (its
proposals, the safety gate) -> the simulated chair (``drive.sim.SimulatedChair``: motor lag, acceleration and
braking limits, exact arcs), with the collision and clearance check of DESIGN.md at every control tick and
the run monitor's rulebook deciding when the run ends.

The same ``Perception.fast`` and controller as the live chair run here; only the frame source and the chair
are simulated. Same seed -> same trajectory.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ..config import Params
from ..control.contract import Controller, StepResult
from ..drive.sim import SimulatedChair
from ..run_monitor import RunEnd, RunMonitor
from ..scenario import Scenario
from ..types import DepthFrame, Observation, Pose
from .collision import dropoff_distances, sweep_travel, swept_collision_and_clearance, swept_fall
from .kinect import SimulatedKinect
from .result import Contact, Sample, SimResult, is_mode_switch
from .ride import ride_of_wheels
from .world import World

if TYPE_CHECKING:
    from ..perception.pipeline import PerceptionSettings


ControllerFactory = Callable[[Params], Controller]


def _default_controller(params: Params) -> Controller:
    # The route planner on top of the reactive FLC + DVZ (issue 9): it reaches targets the reactive
    # layer cannot (U-shaped walls, dead ends, doors off the line), says "no route" when there is
    # none, and its map does not forget what left the Kinect's narrow view.
    from ..planner import PlanningNavigator

    return PlanningNavigator(params)


def reactive_controller(params: Params) -> Controller:
    """The paper's reactive FLC + DVZ alone, without the route planner."""
    from ..navigator import Navigator

    return Navigator(params)


class SimSession:
    """One simulated run, advanced one control tick at a time.

    ``simulate`` runs it to the end; the GUI steps it itself to execute in a simulated world.
    """

    def __init__(
        self,
        scenario: Scenario,
        params: Params,
        *,
        seed: int = 0,
        resolution: tuple[int, int] | None = (160, 120),
        sensor_hz: float = 10.0,
        target: tuple[float, float] | None = None,
        controller_factory: ControllerFactory | None = None,
        perception: PerceptionSettings | None = None,
    ) -> None:
        from ..perception.pipeline import Perception

        self.scenario = scenario
        self.params = params
        self.world = World(scenario)
        width, height = resolution or (params.sensor.width_px, params.sensor.height_px)
        self.kinect = SimulatedKinect(self.world, params.sensor, width, height, np.random.default_rng(seed))
        self.perception = Perception(params, settings=perception)
        self.controller: Controller = (controller_factory or _default_controller)(params)
        self.target = target if target is not None else (scenario.target.x, scenario.target.y)
        self.tolerance = scenario.target.tolerance_m
        self.dt = 1.0 / params.supervisor.control_hz
        self.frame_period = 1.0 / sensor_hz
        self.pose = scenario.start
        self.chair = SimulatedChair(params, scenario.start)
        self.monitor = RunMonitor(params, self.target, self.tolerance, scenario.duration_s)
        self.t = 0.0
        self.tick = 0
        self.wheels = (0.0, 0.0)  # the mean wheel speeds of the last tick [m/s]
        self.last_step: StepResult | None = None
        self._moved_t = -math.inf  # when the chair last moved (|v| > 0.02 m/s or |w| > 0.05 rad/s) [s]
        self.observation: Observation = Observation.empty(stamp=-math.inf)
        self.last_points_world: np.ndarray | None = None
        self.last_frame: DepthFrame | None = None  # the newest simulated depth frame (for views)
        self.last_frame_pose: Pose | None = None  # the chair's pose when it was taken
        self._next_frame_t = 0.0
        self._last_mode: str | None = None
        self.result = SimResult(scenario.name)
        self._last_route: list[tuple[float, float]] | None = None
        self.finished = False
        self._clear_bound = -math.inf  # a lower bound [m] of the body's clearance now (see step)

    @property
    def duration_s(self) -> float:
        return self.scenario.duration_s

    def _sense(self) -> None:
        frame = self.kinect.render(self.pose, self.t)
        self.last_frame = frame
        self.last_frame_pose = self.pose
        # with the pose, perception clusters and tracks too (Observation.tracks / labels), as on the
        # live chair (live.py): the navigator's moving-obstacle term G needs them
        self.observation = self.perception.fast(frame, self.pose)
        pts = self.observation.points
        if len(pts):
            c, s = math.cos(self.pose.heading), math.sin(self.pose.heading)
            world = np.empty_like(pts, dtype=np.float64)
            world[:, 0] = self.pose.x + c * pts[:, 0] - s * pts[:, 1]
            world[:, 1] = self.pose.y + s * pts[:, 0] + c * pts[:, 1]
            world[:, 2] = pts[:, 2]
            self.last_points_world = world
        else:
            self.last_points_world = np.zeros((0, 3))

    def _finish(self, outcome: str, reason: str = "") -> None:
        self.result.outcome = outcome
        self.result.reason = reason
        self.result.time_s = self.t
        # the final pose, reached by the last applied speeds; the chair stands still from here
        last_i = self.result.samples[-1].intrusion if self.result.samples else 0.0
        self.result.samples.append(Sample(self.t, self.pose.x, self.pose.y, self.pose.heading, 0.0, 0.0, "STOP", last_i))
        # the ride over the control ticks: the final sample above is the end of the run, not a tick (the chair's
        # braking after it is not simulated, so it would count as a one-tick stop)
        ticks = self.result.samples[: len(self.result.commands)]
        self.result.ride = ride_of_wheels([(s.v_left, s.v_right) for s in ticks], self.result.commands, self.dt,
                                          self.params.wheelchair.wheelbase)
        self.finished = True

    def _note_route(self, route: tuple[tuple[float, float], ...]) -> None:
        # The JSON's `route` is the first complete plan, made from the start: what the operator
        # previews. Replans along the way are counted, not kept.
        if route and list(route) != self._last_route:
            self._last_route = list(route)
            self.result.replans += 1
            if not self.result.route:
                self.result.route = [(float(x), float(y)) for x, y in route]

    def step(self) -> Sample:
        """Advance one control tick and return its sample (pose at t, wheel speeds applied from t)."""
        if self.finished:
            raise RuntimeError("the run has ended")
        wc = self.params.wheelchair
        # yielding walkers (pedestrians) see the chair once per tick (World.observe_chair); without
        # this call they walk their path blind, straight into a stopped chair
        self.world.observe_chair(self.pose, self.t, wc)
        if self.t + 1e-9 >= self._next_frame_t:
            self._sense()
            self._next_frame_t += self.frame_period
        res = self.controller.step(self.observation, self.pose, self.target, self.t)
        self.last_step = res
        cmd = res.command
        # the chair follows the command as its motors allow (lag, acceleration, braking at max_decel)
        applied = self.chair.advance((cmd.v_left, cmd.v_right), self.dt)
        new_pose = self.chair.pose
        self._note_route(res.route)
        intrusion = float(res.info.intrusion) if math.isfinite(res.info.intrusion) else 0.0
        mode = cmd.mode.value
        sample = Sample(self.t, self.pose.x, self.pose.y, self.pose.heading, applied[0], applied[1], mode, intrusion)
        self.result.samples.append(sample)
        self.result.commands.append((cmd.v_left, cmd.v_right))
        if self._last_mode is not None and is_mode_switch(self._last_mode, mode):  # defined in result.py
            self.result.mode_switches += 1
        self._last_mode = mode
        self.result.max_intrusion = max(self.result.max_intrusion, intrusion)
        v, w = 0.5 * (applied[0] + applied[1]), (applied[1] - applied[0]) / wc.wheelbase
        if abs(v) > 0.02 or abs(w) > 0.05:
            self._moved_t = self.t + self.dt

        self.result.path_length_m += math.hypot(new_pose.x - self.pose.x, new_pose.y - self.pose.y)
        # The clearance changes by no more than the tick's travel: while the last measured one, less all the
        # travel since, stays above the run's minimum (and so above 0), the body touched nothing and the
        # minimum is unchanged, and nothing need be measured (the figures are the same as measuring each tick)
        travel = sweep_travel(self.pose, new_pose, self.world, self.t, self.t + self.dt, wc)
        if self._clear_bound - travel > max(self.result.min_clearance_m, 0.0) and math.isfinite(self._clear_bound):
            self._clear_bound -= travel
            hit_t, clear_m = None, math.inf
        else:
            hit_t, clear_m = swept_collision_and_clearance(self.pose, new_pose, self.world, self.t, self.t + self.dt, wc)
            self._clear_bound = clear_m
        # a drop-off under the footprint is a fall (issue 15), judged like a contact: whichever comes first
        fall = swept_fall(self.pose, new_pose, self.world, self.t, self.t + self.dt, wc)
        fell_first = fall is not None and (hit_t is None or fall[0] < hit_t)
        self.wheels = applied
        self.tick += 1
        if fall is not None and fell_first:
            self.pose, self.t, self.result.collision_t = new_pose, self.tick * self.dt, fall[0]
            d = self.scenario.dropoffs[fall[1]]
            self._finish("fell", f"the body went over dropoffs[{fall[1]}], {d.describe()}, at t = {fall[0]:.2f} s")
            return sample
        if hit_t is not None:
            self.pose = new_pose
            self.t = self.tick * self.dt
            self.result.min_clearance_m = 0.0
            self.result.collision_t = float(hit_t)
            self.result.contacts.append(self._contact(float(hit_t), new_pose))
            c = self.result.contacts[0]
            self._finish("collision", f"the body touched {c.obstacle} at t = {hit_t:.2f} s ({c.kind.replace('_', ' ')})")
            return sample
        self.pose = new_pose
        self.t = self.tick * self.dt
        self.result.min_clearance_m = min(self.result.min_clearance_m, clear_m)
        self._note_dropoffs(new_pose)
        verdict = self.monitor.update(self.t, self.pose, res)
        if verdict is not None:
            outcome = {RunEnd.REACHED: "reached", RunEnd.FAULT: "stopped", RunEnd.NO_ROUTE: "no_route",
                       RunEnd.BLOCKED: "blocked", RunEnd.TIME_LIMIT: "timeout"}[verdict.end]
            self._finish(outcome, verdict.reason)
        return sample

    def _note_dropoffs(self, pose: Pose) -> None:
        """Keep the body's least distance to the world's drop-offs, and which: the verdict names it."""
        d = dropoff_distances(pose, self.world, self.params.wheelchair)
        if not len(d):
            return
        j = int(d.argmin())
        if self.result.dropoff_clearance_m is None or float(d[j]) < self.result.dropoff_clearance_m:
            self.result.dropoff_clearance_m = float(d[j])
            self.result.nearest_dropoff = f"dropoffs[{j}], {self.scenario.dropoffs[j].describe()}"

    def _contact(self, hit_t: float, pose: Pose) -> Contact:
        """The first contact: when, with what (the solid nearest the body then), and whether the chair drove
        into it (it moved at some time in the second before) or was struck while standing."""
        from .collision import body_solid_distances

        solids = self.world.solids_at(hit_t)
        d = body_solid_distances(pose, solids, self.params.wheelchair)
        name = solids.names[int(d.argmin())] if len(d) else "an obstacle"
        kind = "driven_into" if hit_t - self._moved_t <= 1.0 + 1e-9 else "struck_while_standing"
        return Contact(hit_t, name, kind)


def simulate(
    scenario: Scenario,
    params: Params,
    *,
    seed: int = 0,
    resolution: tuple[int, int] | None = (160, 120),
    sensor_hz: float = 10.0,
    progress: Callable[[float], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    target: tuple[float, float] | None = None,
    controller_factory: ControllerFactory | None = None,
    perception: PerceptionSettings | None = None,
) -> SimResult:
    """Run a scenario to its end (reached, collision, fell, timeout, no route, stopped or cancelled).

    ``perception``: the perception pipeline's settings (default: its defaults)."""
    session = SimSession(
        scenario,
        params,
        seed=seed,
        resolution=resolution,
        sensor_hz=sensor_hz,
        target=target,
        controller_factory=controller_factory,
        perception=perception,
    )
    every = max(1, round(0.5 / session.dt))
    while not session.finished:
        session.step()
        if session.tick % every == 0:
            if cancel is not None and cancel():
                session._finish("stopped", "cancelled")
                break
            if progress is not None:
                progress(min(1.0, session.t / session.duration_s))
    if session.result.samples and not math.isfinite(session.result.min_clearance_m):
        session.result.min_clearance_m = float("inf")
    return session.result
