"""The one outcome rulebook (DESIGN.md, "Safety rules"): when a run ends and why, the same in the simulator,
the preview, ``wcnav run`` and the GUI.

The monitor reads only the controller's :class:`StepResult` and the chair's pose. Its rules, in order:

* **reached**: the axle midpoint within the target's tolerance;
* **fault**: the controller latched a fault (sensor stale, controller error ...);
* **no_route**: the planner confirmed there is no way to the target;
* **blocked**: no progress *along the route* for ``supervisor.blocked_timeout_s``. Progress is the
  remaining route length (from the point of the route nearest the chair to the target; the straight line
  when there is no route), so a detour that leads away from the target is progress; a new plan carries
  the progress made over (neither progress nor a loss of it), so a chair that flickers between plans in a
  dead end does not count as moving on, and one that drives on through replans does; coming nearer the
  target in a straight line is progress too (a planner flipping between two ways round an obstacle);
* **time limit**: the run's own limit (a scenario's duration, ``run --duration``).

Collisions and falls are the simulator's judgement of the world, not the controller's; the simulator
reports them before asking the monitor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

from .config import Params
from .control.contract import StepResult, StepStatus
from .types import Pose

PROGRESS_M = 0.1  # [m] the remaining route must shrink by this much to count as progress


class RunEnd(str, Enum):
    """How a run ended (the rulebook's verdicts; the simulator adds collision and fell)."""

    REACHED = "reached"
    FAULT = "fault"
    NO_ROUTE = "no_route"
    BLOCKED = "blocked"
    TIME_LIMIT = "time_limit"


@dataclass(frozen=True)
class Verdict:
    """A run's end: which rule and the words for a person."""

    end: RunEnd
    reason: str


def remaining_route_m(pose: Pose, route: Sequence[tuple[float, float]], target: tuple[float, float]) -> float:
    """The length [m] of the route still to drive: from the point of the route nearest the chair along it to
    its end and on to the target (the straight line from the chair when there is no route)."""
    pts = [tuple(p) for p in route]
    if not pts or math.dist(pts[-1], target) > 1e-6:
        pts.append((float(target[0]), float(target[1])))
    if len(pts) == 1:
        return math.hypot(pts[0][0] - pose.x, pts[0][1] - pose.y)
    best = (math.inf, 0, 0.0)  # (distance to the segment, segment index, fraction along it)
    for i, (a, b) in enumerate(zip(pts, pts[1:])):
        dx, dy = b[0] - a[0], b[1] - a[1]
        ll = dx * dx + dy * dy
        f = 0.0 if ll == 0.0 else min(1.0, max(0.0, ((pose.x - a[0]) * dx + (pose.y - a[1]) * dy) / ll))
        d = math.hypot(a[0] + f * dx - pose.x, a[1] + f * dy - pose.y)
        if d < best[0] - 1e-9:
            best = (d, i, f)
    _, i, f = best
    seg = math.dist(pts[i], pts[i + 1])
    rest = sum(math.dist(p, q) for p, q in zip(pts[i + 1 :], pts[i + 2 :]))
    # along the route only: how far the chair strays beside it (cutting a corner, a swerve round a pole) is
    # no loss of progress, and would make the measure's least value a bar set by noise
    return (1.0 - f) * seg + rest


class RunMonitor:
    """Decides when a run ends. Call :meth:`update` once per control step with the step's result and the
    pose the chair has reached; it returns a :class:`Verdict` once, then the run is over."""

    def __init__(self, params: Params, target: tuple[float, float], tolerance_m: float,
                 time_limit_s: float | None = None, start_t: float = 0.0) -> None:
        self.params = params
        self.target = (float(target[0]), float(target[1]))
        self.tolerance_m = tolerance_m
        self.time_limit_s = time_limit_s
        self._start_t = start_t
        self._best = math.inf  # the least remaining route length so far [m]
        self._best_direct = math.inf  # the least straight-line distance to the target so far [m]
        self._since = start_t  # when progress was last made [s]
        self._route: tuple[tuple[float, float], ...] | None = None
        self.remaining_m = math.inf  # the remaining route length at the last update [m]
        self.verdict: Verdict | None = None

    def update(self, t: float, pose: Pose, result: StepResult | None) -> Verdict | None:
        """The verdict at time ``t`` [s] with the chair at ``pose`` after ``result`` (None: no step ran)."""
        if self.verdict is not None:
            return self.verdict
        verdict = self._judge(t, pose, result)
        self.verdict = verdict
        return verdict

    def _judge(self, t: float, pose: Pose, result: StepResult | None) -> Verdict | None:
        d = math.hypot(pose.x - self.target[0], pose.y - self.target[1])
        if d <= self.tolerance_m:
            return Verdict(RunEnd.REACHED, "")
        if result is not None and result.status == StepStatus.FAULT:
            return Verdict(RunEnd.FAULT, result.info.fault or result.info.reason or "fault")
        if result is not None and result.status == StepStatus.NO_ROUTE:
            return Verdict(RunEnd.NO_ROUTE, "no route to the target")
        route = result.route if result is not None else ()
        remaining = remaining_route_m(pose, route, self.target)
        if route != self._route and self._route is not None and math.isfinite(self._best):
            # a new plan measures the way differently: carry the progress made over (the best so far moves by
            # what the new plan adds or saves here), so a replan is neither progress nor a loss of it
            self._best += remaining - remaining_route_m(pose, self._route, self.target)
        self._route = route
        self.remaining_m = remaining
        if not math.isfinite(self._best):
            self._best = remaining  # the first measure: no progress yet
        elif remaining < self._best - PROGRESS_M:
            self._since = t
            self._best = remaining
        # getting nearer the target is progress too: when the planner flips between two routes round an
        # obstacle, the chair follows each for a while and the carried measure can lag behind what it gained
        if d < self._best_direct - PROGRESS_M:
            self._since = t
            self._best_direct = d
        timeout = self.params.supervisor.blocked_timeout_s
        if t - self._since >= timeout:
            why = result.info.reason if result is not None and result.info.reason else "no free way"
            return Verdict(RunEnd.BLOCKED, f"no progress for {timeout:.0f} s with {remaining:.1f} m of the route to go ({why})")
        if self.time_limit_s is not None and t - self._start_t >= self.time_limit_s - 1e-9:
            return Verdict(RunEnd.TIME_LIMIT, f"time limit {self.time_limit_s:.0f} s")
        return None
