"""The simulated Kinect as a live frame source (``--sensor sim[:SCENARIO]``).

It renders the scenario's world in real time at ``sensor.rate_hz`` from the pose the loop gives
(``SourceContext.pose_fn``: the simulated chair's odometry composed with the scenario's start),
so `wcnav run --sensor sim:... --drive sim` exercises the live loop, its watchdogs and its
recording exactly as on the chair. Its ``start_pose`` makes the loop report poses, and take the
target, in the scenario's world frame.
"""

from __future__ import annotations

import time

import numpy as np

from ..config import Params
from ..scenario import load_scenario
from ..sensors.base import FrameSource, SourceContext, ThreadedSource, register_source
from ..types import DepthFrame
from .kinect import SimulatedKinect
from .world import World

DEFAULT_SCENARIO = "paper-static"


class SimulatedKinectSource(ThreadedSource):
    name = "sim"

    def __init__(self, scenario_name: str, params: Params, context: SourceContext) -> None:
        super().__init__()
        scenario = load_scenario(scenario_name or DEFAULT_SCENARIO)
        self.scenario = scenario
        self.params = scenario.params(params)
        self.world = World(scenario)
        s = self.params.sensor
        self.kinect = SimulatedKinect(self.world, s, s.width_px, s.height_px, np.random.default_rng(context.seed))
        self.start_pose = scenario.start
        self._pose_fn = context.pose_fn
        self._period = 1.0 / s.rate_hz
        self._t0: float | None = None
        self._next: float | None = None
        self._seq = 0

    def _produce(self) -> DepthFrame | None:
        now = time.monotonic()
        if self._t0 is None:
            self._t0 = self._next = now
        assert self._next is not None
        # pace to the sensor rate; wake early when closed so the worker ends promptly
        if self._closed.wait(max(0.0, self._next - now)):
            return None
        self._next += self._period
        if self._next < time.monotonic() - self._period:  # fell behind (a slow machine): do not burst
            self._next = time.monotonic() + self._period
        pose = self._pose_fn() if self._pose_fn is not None else self.start_pose
        stamp = time.monotonic()
        frame = self.kinect.render(pose, stamp - self._t0)
        self._seq += 1
        return DepthFrame(frame.depth, stamp, frame.intrinsics, self._seq)


def _factory(arg: str, params: Params, context: SourceContext) -> FrameSource:
    return SimulatedKinectSource(arg, params, context)


register_source("sim", _factory)
