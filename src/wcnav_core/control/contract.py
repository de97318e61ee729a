"""The typed step contract (DESIGN.md, "Inside the core"): every controller - the reactive navigator, the
planning navigator, a benchmark baseline - answers ``step(observation, pose, target, t) -> StepResult``.

The live loop, the simulator, the preview and the bench read only this: the command to send, what the step
decided (for views and logs), and a ``status`` for the run monitor. A reason string is for people; nothing
parses it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol, runtime_checkable

import numpy as np

from ..config import Params
from ..types import Mode, Observation, Pose, WheelCommand


class StepStatus(str, Enum):
    """What the controller says of the run after this step (the run monitor decides the outcome)."""

    RUNNING = "running"
    NO_ROUTE = "no_route"  # the planner has confirmed there is no way to the target: stopped for good
    FAULT = "fault"  # a latched fault (sensor stale, controller error ...): stopped until re-armed


@dataclass(frozen=True)
class StepInfo:
    """What one step decided and why (for the GUI, logs and the simulator's result)."""

    mode: Mode
    intrusion: float
    c_x: float  # [m]
    v: float  # [m/s] commanded body speed
    w: float  # [rad/s] commanded turn rate
    blocked_s: float  # [s] how long the chair has been held still by obstacles
    fault: str
    reason: str
    t: float = 0.0
    j_alpha: float = 0.0
    f_x: float = 0.0
    n_points: int = 0
    tie_dir: int = 0
    source: str = ""  # who proposed the command sent ("reactive", "recovery", "backoff"; "" for a stop)
    too_near: bool = False  # the view is filled by something nearer than the sensor's minimum range
    ranges: np.ndarray | None = field(default=None, repr=False, compare=False)
    zone: np.ndarray | None = field(default=None, repr=False, compare=False)


@dataclass(frozen=True)
class StepResult:
    """One step's answer: the command to send until the next step, what was decided, and the status.
    ``route`` is the plan the controller follows (world (x, y) [m], from the chair to the target), empty
    for a controller without one."""

    command: WheelCommand
    info: StepInfo
    status: StepStatus = StepStatus.RUNNING
    route: tuple[tuple[float, float], ...] = ()


@runtime_checkable
class Controller(Protocol):
    """What a loop drives."""

    def step(self, observation: Observation, pose: Pose, target: tuple[float, float] | None, t: float) -> StepResult: ...

    def fault(self, reason: str) -> None: ...

    def rearm(self) -> None: ...


class FunctionController:
    """A bare step function ``(observation, pose, target, t) -> WheelCommand`` (a test's or a script's
    controller) made a :class:`Controller`: its command is only a proposal, and a :class:`SafetyGate` with no
    world to check limits it (speed and acceleration; NaN is a stop), so that whatever drives the loop, one
    gate decides what reaches the wheels. A non-finite command latches a fault, as a controller error."""

    def __init__(self, fn: Callable[[Observation, Pose, tuple[float, float], float], WheelCommand], params: Params) -> None:
        from .gate import SafetyGate

        self.fn = fn
        self.params = params
        self.gate = SafetyGate(params)
        self._fault = ""
        self.last = StepInfo(Mode.STOP, 0.0, 0.0, 0.0, 0.0, 0.0, "", "not started")

    def fault(self, reason: str) -> None:
        self._fault = self._fault or reason

    def rearm(self) -> None:
        self._fault = ""
        self.gate.reset()

    def step(self, observation: Observation, pose: Pose, target: tuple[float, float] | None, t: float) -> StepResult:
        from .gate import GateScene, Proposal

        if self._fault:
            self.gate.stop(self._fault)
            return self._result(WheelCommand.stop(self._fault), t, StepStatus.FAULT)
        cmd = self.fn(observation, pose, target, t)  # type: ignore[arg-type]
        if not isinstance(cmd, WheelCommand):
            raise TypeError(f"the step function returned {type(cmd).__name__}, not a WheelCommand")
        if not cmd.is_finite():
            self._fault = f"non-finite command ({cmd.v_left}, {cmd.v_right})"
            self.gate.stop(self._fault)
            return self._result(WheelCommand.stop(self._fault), t, StepStatus.FAULT)
        if cmd.is_stop or cmd.mode == Mode.STOP:
            self.gate.stop(cmd.reason)
            return self._result(WheelCommand(0.0, 0.0, cmd.mode, cmd.reason), t, StepStatus.RUNNING)
        wb = self.params.wheelchair.wheelbase
        v, w = 0.5 * (cmd.v_left + cmd.v_right), (cmd.v_right - cmd.v_left) / wb
        dt = 1.0 / self.params.supervisor.control_hz
        d = self.gate.decide([Proposal(v, w, cmd.reason, cmd.mode, "function")], GateScene(np.zeros((0, 3))), dt)
        return self._result(WheelCommand(d.v_left, d.v_right, cmd.mode if not d.is_stop else Mode.STOP, cmd.reason), t,
                            StepStatus.RUNNING)

    def _result(self, cmd: WheelCommand, t: float, status: StepStatus) -> StepResult:
        wb = self.params.wheelchair.wheelbase
        v, w = 0.5 * (cmd.v_left + cmd.v_right), (cmd.v_right - cmd.v_left) / wb
        self.last = StepInfo(cmd.mode, 0.0, 0.0, v, w, 0.0, self._fault, cmd.reason, t, source="function")
        return StepResult(cmd, self.last, status)
