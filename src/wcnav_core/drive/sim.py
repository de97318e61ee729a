"""The simulated chair, one model under the preview, the simulator and ``run --drive sim``.

Its wheels answer a command as a motor does: a first-order lag (time constant ``wheelchair.motor_lag_s``),
never faster than ``max_accel`` speeding up or ``max_decel`` braking (DESIGN.md: the simulator brakes at
``max_decel``), so a stop takes at least v / max_decel seconds on the simulated chair as on a real one, while
the *command* to stop is immediate. This is the chair the safety gate is tested against; the gate's own
model (``latency_s``, ``stop_decel``) is a separate, conservative one, as it would be for a real chair.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from ..config import Params
from ..kinematics import integrate_arc, limit_wheel_speeds
from ..types import Pose
from .base import DriveLink, DriveStatus, register_drive


def step_wheels(actual: tuple[float, float], commanded: tuple[float, float], params: Params,
                dt: float) -> tuple[float, float]:
    """The simulated motors over ``dt`` [s]: the actual speeds [m/s] move towards the command by the lag's
    share 1 - exp(-dt / motor_lag_s), within the acceleration and braking limits."""
    w = params.wheelchair
    cl, cr = commanded
    if not (math.isfinite(cl) and math.isfinite(cr)):
        cl, cr = 0.0, 0.0
    if w.motor_lag_s > 0.0:
        k = 1.0 - math.exp(-dt / w.motor_lag_s)
        cl, cr = actual[0] + k * (cl - actual[0]), actual[1] + k * (cr - actual[1])
    return limit_wheel_speeds(actual, (cl, cr), w.max_wheel_speed, w.max_accel, w.max_decel, dt)


class SimulatedChair:
    """The simulated chair's state: actual wheel speeds [m/s] and pose (exact arcs over steps of at most
    ``MAX_STEP``). :meth:`advance` runs it for a while under one command; the simulator steps it in lockstep
    with the controller, :class:`SimDrive` by a clock."""

    MAX_STEP = 0.01  # [s] integration step

    def __init__(self, params: Params, start_pose: Pose | None = None) -> None:
        self.params = params
        self.wheels: tuple[float, float] = (0.0, 0.0)
        self.pose = start_pose or Pose(0.0, 0.0, 0.0)

    def advance(self, commanded: tuple[float, float], duration_s: float) -> tuple[float, float]:
        """Run for ``duration_s`` [s] under ``commanded`` wheel speeds; returns the mean wheel speeds over it
        (what moved the chair: the pose change is the arc of these within a millimetre)."""
        left = duration_s
        sl = sr = 0.0
        wb = self.params.wheelchair.wheelbase
        while left > 1e-9:
            dt = min(self.MAX_STEP, left)
            new = step_wheels(self.wheels, commanded, self.params, dt)
            # integrate the mean of the speeds over the step (they change nearly linearly within it)
            vl, vr = 0.5 * (new[0] + self.wheels[0]), 0.5 * (new[1] + self.wheels[1])
            self.pose = integrate_arc(self.pose, vl, vr, wb, dt)
            sl += vl * dt
            sr += vr * dt
            self.wheels = new
            left -= dt
        if duration_s <= 0.0:
            return self.wheels
        return sl / duration_s, sr / duration_s


class SimDrive(DriveLink):
    """The simulated chair. ``clock`` is injectable so a test can run it in simulated time."""

    kind = "sim"

    def __init__(self, params: Params, clock: Callable[[], float] = time.monotonic,
                 start_pose: Pose | None = None) -> None:
        super().__init__(params, name="sim")
        self.clock = clock
        self.chair = SimulatedChair(params, start_pose)
        self._t = clock()
        self._closed = False

    def _advance(self) -> None:
        now = self.clock()
        if now - self._t > 1e-9:
            self.chair.advance(self._commanded, now - self._t)
            self._t = now

    def _write_command(self, v_left: float, v_right: float) -> None:
        self._advance()

    def _write_stop(self) -> None:
        self._advance()

    def odometry(self) -> Pose:
        with self._lock:
            self._advance()
            return self.chair.pose

    def wheel_speeds(self) -> tuple[float, float]:
        with self._lock:
            self._advance()
            return self.chair.wheels

    def _status_locked(self) -> DriveStatus:
        self._advance()
        return DriveStatus(self._fault, 0, 0.0, self._commanded, self.chair.wheels, dict(self.counters))

    def _close(self) -> None:
        self._closed = True


def _open_sim(port: str, params: Params) -> SimDrive:
    return SimDrive(params)


register_drive("sim", _open_sim, needs_port=False, doc="simulated chair")
