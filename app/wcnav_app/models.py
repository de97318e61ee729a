"""The session model: everything the window shows, as one QObject with signals.

Views take this model in ``__init__`` and subscribe to its signals (STYLE.md: napari's ``Qt*`` views);
they never talk to each other. The model also owns the safety gating of DESIGN.md, "Safety rules":

* Execute is allowed only after a preview that reached the target without a collision, for the same
  target, parameters, world and sensor source; any change to one of them invalidates the preview.
* A Stop or a fault latches: nothing moves again until ``rearm()``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from PySide6.QtCore import QObject, Signal

from wcnav_core.config import Params
from wcnav_core.places import Place, PlacesError, check_unique
from wcnav_core.sim.result import SimResult

from .runner import Telemetry

__all__ = ["IDLE", "LATCHED", "RUNNING", "Fingerprint", "Preview", "SessionModel", "Telemetry"]

#: Execution states: idle (nothing running), running, latched (stopped by Stop or a fault, needs Re-arm).
IDLE, RUNNING, LATCHED = "idle", "running", "latched"


@dataclass(frozen=True)
class Fingerprint:
    """What a preview was computed for; Execute needs the current fingerprint to equal the preview's."""

    world: tuple[str, int]  # (scenario source, revision): a reload counts as a different world
    target: tuple[float, float]
    params: Params
    sensor: str


@dataclass(frozen=True)
class Preview:
    result: SimResult
    fingerprint: Fingerprint

    @property
    def safe(self) -> bool:
        """Reached the target and never touched anything."""
        return self.result.reached and not self.result.collided and self.result.collision_t is None


class SessionModel(QObject):
    """Params, world, target, preview and execution state of one GUI session."""

    paramsChanged = Signal(object)  # Params
    scenarioChanged = Signal(object)  # Scenario | None
    targetChanged = Signal(float, float)
    previewChanged = Signal(object)  # Preview | None
    previewStarted = Signal()  # a new preview began: views drop what belonged to the last one (the route)
    gateChanged = Signal(bool, str)  # execute allowed, why not (for the tooltip)
    executionChanged = Signal(str, str)  # state, reason
    telemetryChanged = Signal(object)  # Telemetry
    scrubChanged = Signal(object)  # Sample | None: the previewed sample being shown
    message = Signal(str)  # one line for the status bar / the user
    sourcesChanged = Signal(str, str)  # sensor spec, drive spec
    placesChanged = Signal(object)  # list[Place]
    floorPlanChanged = Signal(object)  # FloorPlan | None

    def __init__(self, params: Params | None = None, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.params: Params = params if params is not None else Params()
        self.scenario: Any = None
        self.live_world = False  # the shown world is a live sensor's snapshot
        self.world_source: str = ""
        self._world_rev = 0
        self.target: tuple[float, float] = (0.0, 0.0)
        self.preview: Preview | None = None
        self.state: str = IDLE
        self.reason: str = ""
        self.sensor_spec: str = "sim"
        self.drive_spec: str = "sim"
        self.profile_path: str = ""
        self.telemetry = Telemetry()
        self.have_pose = False  # telemetry of this world arrived (the chair's pose is known, not just its start)
        self.floor_plan: Any = None  # the planner's FloorPlan, in the world's frame (simulated worlds)
        self.places: list[Place] = []
        self.places_frame = ""  # what the places' coordinates are measured in (see places_frame_for)
        self.target_name = ""  # the place the target was chosen from ('' for a clicked or typed target)
        self._gate: tuple[bool, str] = (False, "")

    # --- inputs -----------------------------------------------------------------------------
    def set_params(self, params: Params) -> None:
        if params == self.params:
            return
        self.params = params
        self.paramsChanged.emit(params)
        self._update_gate()

    def set_scenario(self, source: str, scenario: Any, params: Params | None = None) -> None:
        """Switch the world; the target and (when given) the parameters follow the scenario."""
        self.scenario = scenario
        self.live_world = False
        self.world_source = source
        self._world_rev += 1
        self.have_pose = False
        self.scenarioChanged.emit(scenario)
        if params is not None:
            self.set_params(params)
        if scenario is not None:
            self.set_target(float(scenario.target.x), float(scenario.target.y))
        self._update_gate()

    def show_world(self, scenario: Any) -> None:
        """Show a world built from a live sensor's snapshot. It is not a new world for the gating: for a live
        sensor the world is the sensor itself (part of the fingerprint), and the preview was made for it."""
        self.scenario = scenario
        self.live_world = True
        self.scenarioChanged.emit(scenario)

    def set_target(self, x: float, y: float, name: str = "") -> None:
        """The target [m]; ``name``: the place it was chosen from ('' for a clicked or typed one)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            self.message.emit("target: x and y must be finite numbers")
            return
        from wcnav_core.scenario import MAX_COORD_M

        if max(abs(x), abs(y)) > MAX_COORD_M:  # what the planner's map is sized for, as in a scenario file
            self.message.emit(f"target: x and y must be within ±{MAX_COORD_M:g} m")
            return
        if (x, y) == self.target:
            if name and name != self.target_name:  # the same point, now by its place's name
                self.target_name = name
                self.targetChanged.emit(self.target[0], self.target[1])
            return
        self.target_name = name
        self.target = (float(x), float(y))
        self.targetChanged.emit(self.target[0], self.target[1])
        self._update_gate()

    def set_floor_plan(self, plan: Any) -> None:
        """A floor plan for the route planner (None: none). A new plan is a new world for the gate."""
        self.floor_plan = plan
        self._world_rev += 1
        self.floorPlanChanged.emit(plan)
        self._update_gate()

    # --- places ---------------------------------------------------------------------------
    def set_places(self, places: list[Place], frame: str = "") -> None:
        check_unique(places)
        self.places = list(places)
        self.places_frame = frame
        self.placesChanged.emit(self.places)

    def add_place(self, place: Place) -> bool:
        """Add a place (or move the one of that name); a refused one is a message, not an exception."""
        others = [p for p in self.places if p.name.casefold() != place.name.casefold()]
        try:
            self.set_places([*others, place], self.places_frame or places_frame_for(self))
        except PlacesError as e:
            self.message.emit(f"Place refused: {e}")
            return False
        return True

    def remove_place(self, name: str) -> None:
        self.set_places([p for p in self.places if p.name != name], self.places_frame)

    def choose_place(self, place: Place) -> None:
        """Make a place the target (the verdict then names it)."""
        self.set_target(place.x, place.y, place.name)

    def set_start(self, x: float, y: float, heading: float) -> bool:
        """Where the chair stands at the start (x, y [m], heading [rad]): the caregiver's start pose. It is a
        new world for the gating (a preview from the old start does not hold); refused, with a message, when
        the chair cannot stand there."""
        if self.scenario is None or self.live_world:
            self.message.emit("Start pose: choose a simulated world first (a live sensor's start is where the chair is)")
            return False
        if not all(math.isfinite(v) for v in (x, y, heading)):
            self.message.emit("Start pose: x, y and the heading must be finite numbers")
            return False
        from dataclasses import replace

        from wcnav_core.types import Pose

        pose = Pose(float(x), float(y), math.atan2(math.sin(heading), math.cos(heading)))
        why = start_problem(self.scenario, pose, self.params)
        if why:
            self.message.emit(f"Start pose refused: {why}")
            return False
        self.scenario = replace(self.scenario, start=pose)
        self._world_rev += 1
        self.have_pose = False
        self.scenarioChanged.emit(self.scenario)
        self._update_gate()
        self.message.emit(f"Start pose: x {pose.x:.2f} m, y {pose.y:.2f} m, heading {math.degrees(pose.heading):.0f}°")
        return True

    def chair_pose(self) -> tuple[float, float, float]:
        """Where the chair is: its last pose of an execution in this world, else the world's start (x, y [m],
        heading [rad])."""
        if self.have_pose:
            t = self.telemetry
            return t.x, t.y, t.heading
        if self.scenario is not None:
            s = self.scenario.start
            return float(s.x), float(s.y), float(s.heading)
        return 0.0, 0.0, 0.0

    def set_sources(self, sensor: str, drive: str) -> None:
        if (sensor, drive) == (self.sensor_spec, self.drive_spec):
            return
        self.sensor_spec, self.drive_spec = sensor, drive
        self.sourcesChanged.emit(sensor, drive)
        self._update_gate()

    def fingerprint(self) -> Fingerprint:
        return Fingerprint((self.world_source, self._world_rev), self.target, self.params, self.sensor_spec)

    def preview_started(self) -> None:
        """A new preview is being computed; the last one stays the gate's until the new one arrives."""
        self.previewStarted.emit()

    def set_preview(self, preview: Preview | None) -> None:
        self.preview = preview
        self.previewChanged.emit(preview)
        self._update_gate()

    # --- execution state --------------------------------------------------------------------
    def execute_allowed(self) -> tuple[bool, str]:
        """(allowed, reason when not). The one place the Execute rule lives."""
        if self.state == RUNNING:
            return False, "already executing"
        if self.state == LATCHED:
            return False, f"stopped ({self.reason}): press Re-arm first" if self.reason else "stopped: press Re-arm first"
        if self.preview is None:
            return False, "preview the path first"
        if self.preview.result.outcome == "no_route":
            return False, "no route to the target: move the target or change the world, then preview again"
        if not self.preview.safe:
            return False, "the preview did not reach the target safely"
        if self.preview.fingerprint != self.fingerprint():
            return False, "target, parameters or world changed since the preview: preview again"
        return True, ""

    def _update_gate(self) -> None:
        gate = self.execute_allowed()
        if gate != self._gate:
            self._gate = gate
            self.gateChanged.emit(*gate)

    def set_running(self) -> None:
        self.state, self.reason = RUNNING, ""
        self.executionChanged.emit(self.state, "")
        self._update_gate()

    def latch(self, reason: str) -> None:
        """A Stop or a fault: the chair is stopped and stays stopped until Re-arm."""
        self.state, self.reason = LATCHED, reason
        self.executionChanged.emit(self.state, reason)
        self.message.emit(f"Chair stopped: {reason}. Press Re-arm to allow motion again.")
        self._update_gate()

    def finish(self, reason: str) -> None:
        """A run that ended by itself (target reached, duration over)."""
        self.state, self.reason = IDLE, reason
        self.executionChanged.emit(self.state, reason)
        self.message.emit(reason)
        self._update_gate()

    def rearm(self) -> bool:
        if self.state != LATCHED:
            return False
        self.state, self.reason = IDLE, ""
        self.executionChanged.emit(self.state, "re-armed")
        self.message.emit("Re-armed: Execute is possible again after a valid preview.")
        self._update_gate()
        return True

    def set_telemetry(self, tel: Telemetry) -> None:
        self.telemetry = tel
        self.have_pose = True
        self.telemetryChanged.emit(tel)


def start_problem(scenario: Any, pose: Any, params: Params) -> str:
    """Why the chair cannot start at ``pose`` in ``scenario`` ('' when it can): outside the room, or its body
    touching an obstacle or a wall (the scenario file's own rule for its start)."""
    from wcnav_core.sim.collision import body_solid_distances

    room = getattr(scenario, "room", None)
    if room is not None and not room.contains(pose.x, pose.y):
        return f"({pose.x:.2f}, {pose.y:.2f}) m lies outside the room"
    solids = scenario.solids(0.0)
    if solids:
        d = body_solid_distances(pose, solids, params.wheelchair)
        for i, dist in enumerate(d):
            if dist <= 0.0:
                name = getattr(solids[i], "name", "") or f"obstacle {i + 1}"
                return f"the chair's body there touches {name}"
    return ""


def places_frame_for(model: SessionModel) -> str:
    """The frame new places are measured in: the floor plan's when there is one, else the world's (the plan
    is drawn in the world's frame, as ``wcnav simulate --floor-plan`` takes it)."""
    if model.floor_plan is not None:
        from pathlib import Path

        return f"floor plan {Path(str(model.floor_plan.source)).name}"
    name = getattr(model.scenario, "name", "") if model.scenario is not None else ""
    return f"scenario {name}" if name else ""
