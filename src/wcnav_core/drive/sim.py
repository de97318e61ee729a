"""A simulated chair: commanded wheel speeds reached within the acceleration limits, odometry by
integrating the actual speeds (exact arcs over short steps).

The wheels follow the command at ``max_accel`` when speeding up and ``max_decel`` when slowing
down (DESIGN.md: the simulator brakes at ``max_decel``), so a stop takes v / max_decel seconds
on the simulated chair as it would on the real one, while the *command* to stop is immediate.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from ..config import Params
from ..kinematics import integrate_arc, limit_wheel_speeds
from ..types import Pose
from .base import DriveLink, DriveStatus, register_drive


def step_wheels(actual: tuple[float, float], commanded: tuple[float, float], params: Params,
                dt: float) -> tuple[float, float]:
    """The simulated motors: move the actual speeds towards the command within the limits [m/s]."""
    w = params.wheelchair
    return limit_wheel_speeds(actual, commanded, w.max_wheel_speed, w.max_accel, w.max_decel, dt)


class SimDrive(DriveLink):
    """The simulated chair. ``clock`` is injectable so a test can run it in simulated time."""

    kind = "sim"
    MAX_STEP = 0.01  # [s] integration step

    def __init__(self, params: Params, clock: Callable[[], float] = time.monotonic,
                 start_pose: Pose | None = None) -> None:
        super().__init__(params, name="sim")
        self.clock = clock
        self._actual: tuple[float, float] = (0.0, 0.0)
        self._t = clock()
        self._pose = start_pose or Pose(0.0, 0.0, 0.0)
        self._closed = False

    def _advance(self) -> None:
        now = self.clock()
        while now - self._t > 1e-9:
            dt = min(self.MAX_STEP, now - self._t)
            new = step_wheels(self._actual, self._commanded, self.params, dt)
            # integrate the mean of the speeds over the step (they change linearly within it)
            vl, vr = 0.5 * (new[0] + self._actual[0]), 0.5 * (new[1] + self._actual[1])
            self._pose = integrate_arc(self._pose, vl, vr, self.wheelbase, dt)
            self._actual = new
            self._t += dt

    def _write_command(self, v_left: float, v_right: float) -> None:
        self._advance()

    def _write_stop(self) -> None:
        self._advance()

    def odometry(self) -> Pose:
        with self._lock:
            self._advance()
            return self._pose

    def wheel_speeds(self) -> tuple[float, float]:
        with self._lock:
            self._advance()
            return self._actual

    def _status_locked(self) -> DriveStatus:
        self._advance()
        return DriveStatus(self._fault, 0, 0.0, self._commanded, self._actual, dict(self.counters))

    def _close(self) -> None:
        self._closed = True


def _open_sim(port: str, params: Params) -> SimDrive:
    return SimDrive(params)


register_drive("sim", _open_sim, needs_port=False, doc="simulated chair")
