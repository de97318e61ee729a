"""The planning navigator (issue 9): a global route on the local map, followed by the reactive Navigator.

Each step: add the new Kinect frame to the local map (at the pose the frame was taken from), mark the
chair's footprint free, replan when needed, and hand the route's waypoints to an inner
:class:`wcnav_core.navigator.Navigator` (``set_route``). The inner navigator's FLC steers to the waypoints
and its DVZ and supervisor still guard every step: the route only says where to go, never that it is safe.

Replanning: at once when there is no route, when the target changes, or when the remaining route passes
within the body's half width of a cell now occupied; otherwise at most every ``replan_period_s`` while the
map keeps changing. Unknown floor is passable at a cost, so the chair explores around what it has not seen.
When the search finds nothing for ``no_route_confirm_s`` (the map must agree with itself for a while, so a
noise point or a person in a doorway does not end the run), the chair stops, ``no_route`` is True and the
reason is "no route to the target"; that stop latches until :meth:`rearm` (or a new target).
"""

from __future__ import annotations

import math
from collections import deque
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from scipy import ndimage

from ..config import Params
from ..control.contract import StepInfo, StepResult, StepStatus
from ..control.gate import Proposal
from ..geometry import circumscribed_radius, zone_top
from ..kinematics import wrap_angle
from ..types import Mode, Observation, Pose
from ..world_model import WALKER_MIN_TRAVEL_M, WorldModel, could_be_walker
from .floorplan import FloorPlan, load_floor_plan
from .grid_search import cheapest_path, cost_grid, segment_cells, shorten_path
from .local_map import LocalMap, chair_to_world
from .params import PlannerParams

if TYPE_CHECKING:
    from ..navigator import Navigator

NO_ROUTE_REASON = "no route to the target"
RECOVERY_REASON = "turning towards the route"
BACKOFF_REASON = "backing off to see the floor ahead"
_ESCAPE_COST = 50.0  # per metre: leaving the inflation is allowed, never preferred
_TARGET_MOVED_M = 1e-6


def hard_radius(params: Params, planner: PlannerParams) -> float:
    """How close [m] the axle midpoint may come to an occupied cell: half the body width plus a margin."""
    return params.wheelchair.width / 2 + planner.inflation_margin_m


def soft_radius(params: Params, planner: PlannerParams) -> float:
    """Where the wall-keeping cost ends [m]: unless set, the body's circumscribed radius plus 0.3 m, so that
    a route keeps the room to turn on the spot wherever there is room (the chair does not reverse: in a
    dead end it must turn round where it stands), and follows a corridor's centre line."""
    if planner.soft_radius_m is not None:
        return planner.soft_radius_m
    return circumscribed_radius(params.wheelchair) + 0.3


_NEIGHBOURS = np.array([(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1)], dtype=np.int64)  # a cell and its 8
_CELL_OFF = 1 << 30  # world cell indices within +-2^30 (10^8 km at 0.1 m) pack into one int64


def _pack_cells(i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """One int64 key per world cell (i along x, j along y): a 1-D unique and a dict of ints instead of
    row-wise uniques and tuples, which cost more than the rest of the bookkeeping of a frame."""
    return (np.asarray(i, dtype=np.int64) + _CELL_OFF) * (2 * _CELL_OFF) + (np.asarray(j, dtype=np.int64) + _CELL_OFF)


_TRAIL_MIN_TRAVEL_M = WALKER_MIN_TRAVEL_M  # how far [m] a track must have gone before its cells count as a walker's trail
_PENDING_CELLS_MAX = 20_000  # cells kept aside per track before it counts as walking (a bound on memory)
_GUARD_MARGIN_M = 0.3  # how far [m] the chair may move before the guard cells are searched again


class _GuardCells(NamedTuple):
    """One search of the guard's occupied cells (see PlanningNavigator._map_points_near)."""

    key: tuple  # (map origin, map shape, reach, trail version, no exclusion) it was made for
    x: float  # [m] where the chair was
    y: float
    rows: np.ndarray  # the cells, relative to the window, row-major
    cols: np.ndarray
    xy: np.ndarray  # (5 K, 2) world centres, then each corner, of the K cells [m]
    window: tuple[int, int, int, int]  # (r0, r1, c0, c1) of the map
    occupancy: np.ndarray  # the window's occupancy then
    version: int  # the map version it was last found valid for


_PACKED_NEIGHBOURS = _NEIGHBOURS[:, 0] * (2 * _CELL_OFF) + _NEIGHBOURS[:, 1]  # key of cell (i+di, j+dj) - key of (i, j)


class PlanningNavigator:
    """Same interface as :class:`wcnav_core.navigator.Navigator`: ``step``, ``rearm``, ``fault``, ``last``;
    plus ``route`` (the current plan, world (x, y) [m] from the chair to the target), ``no_route`` and
    ``local_map``."""

    def __init__(
        self,
        params: Params,
        floor_plan: FloorPlan | str | Path | None = None,
        *,
        planner: PlannerParams | None = None,
        inner: Navigator | None = None,
    ) -> None:
        """``floor_plan``: a loaded plan or the path of a map_server YAML (used from the first step).
        ``inner``: the reactive navigator to compose (default: a new ``Navigator(params)`` reading this
        navigator's world model; one given shares its own world model, which this navigator then updates)."""
        self.params = params
        self.planner = planner or PlannerParams()
        if isinstance(floor_plan, (str, Path)):
            floor_plan = load_floor_plan(floor_plan)
        self.floor_plan: FloorPlan | None = floor_plan
        if inner is None:
            from ..navigator import Navigator

            inner = Navigator(params, world=WorldModel(params))
        self.inner: Navigator = inner
        self.world: WorldModel = inner.world  # one world model: updated here once per frame, read by every layer
        self.local_map: LocalMap | None = None
        self._route: list[tuple[float, float]] = []
        self._swath_key: tuple | None = None  # what _swaths were computed for
        self._swaths: dict[tuple[tuple[int, int], tuple[int, int]], np.ndarray] = {}
        self._blocked_memo: tuple[tuple, bool] | None = None  # ((map version, route cells, swath key), blocked)
        self._no_route = False
        self._target: tuple[float, float] | None = None
        self._fail_since: float | None = None
        self._last_plan_t = -math.inf
        self._plan_t = 0.0  # the time of the step that may plan [s] (walkers are predicted to it)
        self._planned_version = -1
        self._last_frame_stamp: float | None = None
        self._poses: deque[tuple[float, Pose]] = deque(maxlen=64)
        self.plans = 0  # how many searches ran (for benchmarks and tests)
        self._anchor: tuple[float, Pose] = (-math.inf, Pose(math.inf, math.inf, 0.0))
        self._recovering: float | None = None  # since when the rotate-to-route recovery runs [s]
        self._recovery_side = 0  # the side of that turn once begun (+1 left, -1 right)
        self._turn_back_held = False  # a turn back was boxed in here: none at once again before moving
        self._backing: tuple[float, Pose] | None = None  # since when and from where the back-off runs
        self._moving_cells: dict[int, float] = {}  # packed world cell (_pack_cells) -> when a moving track last hit it [s]
        self._moving_version = 0  # bumped whenever _moving_cells changes
        self._track_start: dict[int, tuple[float, float, float]] = {}  # track id -> world (x, y) first seen, last seen [s]
        self._track_cells: dict[int, set[int]] = {}  # track id -> cells hit while it had a speed, not yet walking
        self._guard_memo: _GuardCells | None = None  # the last guard-cell search (_map_points_near)

    # --- the Controller interface ---------------------------------------------------------------------------
    @property
    def last(self) -> StepInfo:
        """The reactive layer's StepInfo of the last step."""
        return self.inner.last

    @property
    def route(self) -> list[tuple[float, float]]:
        """The current plan: world (x, y) [m] from where the chair was when it was planned to the target."""
        return list(self._route)

    @property
    def too_near_to_see(self) -> bool:
        """The reactive layer's :attr:`Navigator.too_near_to_see`."""
        return self.inner.too_near_to_see

    @property
    def no_route(self) -> bool:
        """True once the search has failed for ``no_route_confirm_s``: the chair is stopped for good."""
        return self._no_route

    def rearm(self) -> None:
        """Clear a latched stop (the inner navigator's faults and "no route"); the map is kept."""
        self._no_route = False
        self._fail_since = None
        self._route = []
        self._reset_recovery()
        # a new run may count its time from 0 again: nothing kept by time from the last one may match it
        self._poses.clear()
        self._moving_cells.clear()
        self._moving_version += 1
        self._track_start.clear()
        self._track_cells.clear()
        self.inner.rearm()

    def _reset_recovery(self) -> None:
        """Forget a recovery turn or back-off in progress: after Re-arm or for a new target each starts
        from its own checks again (stood still for stuck_s, unknown floor ahead...)."""
        self._recovering = None
        self._backing = None
        self._anchor = (-math.inf, Pose(math.inf, math.inf, 0.0))

    def fault(self, reason: str) -> None:
        """Latch a fault stop (passed to the inner navigator, which owns the fault latch)."""
        self.inner.fault(reason)

    def step(self, observation: Observation | None, pose: Pose, target: tuple[float, float] | None, t: float) -> StepResult:
        """One control step: the world model and the map take the new frame, replan when needed, then the
        reactive layer's step with this layer's recovery proposals first; the gate decides."""
        self._poses.append((t, pose))
        if target is not None:
            target = (float(target[0]), float(target[1]))
            if self._target is None or math.dist(target, self._target) > _TARGET_MOVED_M:
                self._set_target(target, pose)
        self._ensure_map(pose, target)
        assert self.local_map is not None
        obs = observation if observation is not None else Observation.empty(-math.inf)
        integrated = False
        remembered = self._remembered_xy(pose, t)  # the world model as it stands before this frame
        self.world.update(obs, pose, t)  # once per frame: the reactive layer reads the same model
        if not obs.blind and obs.stamp != self._last_frame_stamp:
            if math.isfinite(obs.stamp):
                frame_pose = self._pose_at(obs.stamp, pose)
                walking = self._walking_tracks(obs, frame_pose, t)
                self.local_map.integrate(obs.points, frame_pose, self.params, remembered,
                                         still=self._still_points(obs, walking))
                self._note_moving(obs, frame_pose, t, walking=walking)
                self._last_frame_stamp = obs.stamp
                integrated = True
        # only a frame changes the map, and a plan starts from the chair's cells: the footprint is cleared
        # then (and before each plan), not on every control tick in between
        if integrated or self.plans == 0:
            self.local_map.clear_footprint(pose, self.params.wheelchair)
        if target is None:
            return self.inner.step(obs, pose, target, t)
        if self._no_route:
            return self._with_route(self.inner.hold(t, NO_ROUTE_REASON, StepStatus.NO_ROUTE))
        if self._needs_plan(pose, t):
            self._plan(pose, target, t)
            if self._no_route:
                return self._with_route(self.inner.hold(t, NO_ROUTE_REASON, StepStatus.NO_ROUTE))
        # the map remembers beyond the memory's few seconds: a pole that slipped into the blind zone ahead of a
        # slow chair still guards the gate's sweep (only cells with no remembered point in or next to them:
        # where the memory holds the obstacle its points are exact, a 0.1 m cell's corners would stand up to
        # 7 cm off it and close gaps that are there)
        guard = self._map_points_near(pose, circumscribed_radius(self.params.wheelchair) + 0.5, remembered,
                                      self.world.forgotten_xy())
        # while the view is filled by something too near to measure, the reactive layer alone proposes
        first: list[Proposal] = []
        near = self.inner.too_near_to_see
        turn = None if near else self._recovery_turn(pose, target, t)
        if turn is not None:
            first = [Proposal(0.0, w, RECOVERY_REASON, Mode.FLC, "recovery") for w in turn]
        elif not near and not self.last.fault:
            back = self._recovery_backoff(pose, t)
            if back is not None:
                first = [Proposal(back, 0.0, BACKOFF_REASON, Mode.FLC, "backoff")]
        res = self.inner.step(obs, pose, target, t, first=first, guard_points=guard)
        self._after_recovery(first, res, pose, t)
        return self._with_route(res)

    def _with_route(self, res: StepResult) -> StepResult:
        status = StepStatus.NO_ROUTE if self._no_route and res.status == StepStatus.RUNNING else res.status
        return StepResult(res.command, res.info, status, tuple(self._route))

    # --- recovery proposals ----------------------------------------------------------------------------------
    def _after_recovery(self, proposed: list[Proposal], res: StepResult, pose: Pose, t: float) -> None:
        """What the gate made of this tick's recovery proposals: a turn it let through keeps its side; a turn it
        refused means the chair is boxed in here (the reactive layer's blocked timeout takes over, and no
        at-once turn back again before the chair has moved); a refused back-off ends the back-off."""
        if not proposed:
            return
        taken = res.info.source == proposed[0].source
        if proposed[0].source == "recovery":
            if taken:
                self._recovery_side = 1 if res.info.w > 0 else -1
            else:
                self._recovering = None
                self._turn_back_held = True
                self._anchor = (t, pose)
        elif taken:
            if self._backing is None:
                self._backing = (t, pose)
        else:
            self._backing = None
            self._anchor = (t, pose)

    def _recovery_turn(self, pose: Pose, target: tuple[float, float], t: float) -> tuple[float, ...] | None:
        """Rotate-to-route recovery: when the chair has stood still for ``stuck_s`` with the route's next point
        well off its heading, propose turning on the spot towards it (the turn rates [rad/s] to try, in order;
        the gate decides whether either touches anything). None: nothing to propose. The reactive DVZ cannot
        know the way on lies behind the chair (a dead end, a wrong guess about unknown floor); the planner
        does."""
        p = self.planner
        anchor_t, anchor = self._anchor
        moved = math.hypot(pose.x - anchor.x, pose.y - anchor.y) > 0.15 or abs(wrap_angle(pose.heading - anchor.heading)) > math.radians(15)
        if moved or not self._route:
            self._anchor = (t, pose)
            self._turn_back_held = False
            if moved and self._recovering is not None and t - self._recovering > 1.0:
                self._recovering = None
            if self._recovering is None:
                return None
        goal = self._route[1] if len(self._route) > 1 else target
        remaining = self.inner.route
        if remaining:
            goal = remaining[0]
        phi = wrap_angle(math.atan2(goal[1] - pose.y, goal[0] - pose.x) - pose.heading)
        if self._recovering is None:
            # a point just behind is an overshoot the FLC's arc makes up for; one far behind is the way back
            behind = abs(phi) >= math.radians(p.turn_back_deg) and math.dist(goal, (pose.x, pose.y)) > 1.0 \
                and not self._turn_back_held
            if not behind and (t - anchor_t < p.stuck_s or abs(phi) < math.radians(45)):
                return None
            self._recovering = t
            self._recovery_side = 0
        if abs(phi) < math.radians(20) or t - self._recovering > 2 * math.pi / p.recovery_turn_rate + 2.0:
            self._recovering = None
            self._anchor = (t, pose)
            return None
        side = float(self._recovery_side) or (1.0 if phi > 0 else -1.0)
        # once begun, a turn keeps its side: switching each tick as the two checks flicker holds the chair
        sides = (side,) if self._recovery_side else (side, -side)
        return tuple(sd * p.recovery_turn_rate for sd in sides)

    def _recovery_backoff(self, pose: Pose, t: float) -> float | None:
        """Back-off recovery: when the chair has stood still for ``stuck_s`` facing its route (the turn
        recovery does not apply) and the reactive layer holds it because the floor just ahead is unknown,
        propose backing straight off at ``backoff_speed`` [m/s] for up to ``backoff_m``: the floor between the
        body's front and the nearest floor in view (the 0.5 m blind zone, and what poles hid) can only be
        seen from farther back. The gate lets it through only over known floor (the body's own trail, what
        was in view) and where the sweep is clear. None: nothing to propose. Returns the (negative) speed."""
        p = self.planner
        if self._backing is not None:
            since, start = self._backing
            if math.hypot(pose.x - start.x, pose.y - start.y) >= p.backoff_m or t - since > p.backoff_m / p.backoff_speed + 2.0:
                self._backing = None
                self._anchor = (t, pose)
                return None
        else:
            anchor_t, _ = self._anchor
            if t - anchor_t < p.stuck_s or self.last.v > 0.02:
                return None
            if not self._unknown_ahead(pose):
                return None
        return -p.backoff_speed

    def _unknown_ahead(self, pose: Pose) -> bool:
        """Whether driving straight on for a moment would take the body over floor the world model does not
        know, which holds the chair where it stands."""
        return not self.world.floor_known_along(pose, 0.1, 0.0, self.params.supervisor.check_horizon_s)

    def _walking_tracks(self, observation: Observation, pose: Pose, t: float, keep_s: float = 30.0) -> np.ndarray:
        """Which of the observation's tracks count as walking (bool per track): a track counts only once its
        centroid has gone _TRAIL_MIN_TRAVEL_M from where it was first seen. The centroid of a big box coming
        into view as the chair turns, or of two poles merged into one cluster, jumps and gives a still
        obstacle a speed for a moment (random world 49: a box's cells, taken for a trail, were left out of
        the guard, and a turn on the spot swung the body's side into its corner)."""
        for tid in [k for k, (_, _, seen_t) in self._track_start.items() if t - seen_t > keep_s]:
            del self._track_start[tid]
            self._track_cells.pop(tid, None)
        walking = np.zeros(len(observation.tracks), dtype=bool)
        for k, tr in enumerate(observation.tracks):
            wx, wy = chair_to_world(np.array([tr.centroid[:2]], dtype=float), pose)[0]
            x0, y0, _ = self._track_start.get(tr.track_id, (wx, wy, t))
            self._track_start[tr.track_id] = (x0, y0, t)
            walking[k] = math.hypot(wx - x0, wy - y0) >= _TRAIL_MIN_TRAVEL_M and could_be_walker(tr)
        return walking

    @staticmethod
    def _still_points(observation: Observation, walking: np.ndarray, speed_ms: float = 0.15) -> np.ndarray:
        """Which of the observation's points belong to still obstacles: not a track walking faster than
        ``speed_ms``."""
        n = len(observation.points)
        labels = observation.labels
        if labels is None or not observation.tracks or len(labels) != n:
            return np.ones(n, dtype=bool)
        speed = np.array([math.hypot(tr.velocity[0], tr.velocity[1]) for tr in observation.tracks])
        moving = walking & (speed > speed_ms)
        lab = np.asarray(labels)
        ok = (lab >= 0) & (lab < len(moving))
        still = np.ones(n, dtype=bool)
        still[ok] = ~moving[lab[ok]]
        return still

    def _note_moving(self, observation: Observation, pose: Pose, t: float, speed_ms: float = 0.15,
                     keep_s: float = 30.0, walking: np.ndarray | None = None) -> None:
        """Remember the map cells (and their neighbours) that points of walking tracks (``walking``, from
        :meth:`_walking_tracks`, found here when not given) moving faster than ``speed_ms`` hit in this frame,
        for ``keep_s``: a walking person leaves occupied cells behind in the map where the camera no longer
        looks, and those must not guard the chair's footprint as if solid. Until a track counts as walking,
        the cells its points hit while it had a speed are kept aside; a walker's are then all its trail,
        from where it started (or they would stand in the map where it was first seen)."""
        lm = self.local_map
        if lm is None:
            return
        stale = [k for k, seen_t in self._moving_cells.items() if t - seen_t > keep_s]
        for key in stale:
            del self._moving_cells[key]
        if stale:
            self._moving_version += 1
        if walking is None:
            walking = self._walking_tracks(observation, pose, t, keep_s)
        labels = observation.labels
        if labels is None or not observation.tracks or len(labels) != len(observation.points):
            return
        speed = np.array([math.hypot(tr.velocity[0], tr.velocity[1]) for tr in observation.tracks])
        lab = np.asarray(labels)
        moving = (lab >= 0) & (lab < len(speed))
        moving[moving] = speed[lab[moving]] > speed_ms
        if not moving.any():
            return
        xy = chair_to_world(np.asarray(observation.points, dtype=float)[moving, :2], pose)
        keys = np.floor(xy / lm.resolution).astype(np.int64)
        packed = _pack_cells(keys[:, 0], keys[:, 1])
        mov_lab = lab[moving]
        trail: list[int] = []
        for k in np.unique(mov_lab).tolist():
            tid = observation.tracks[k].track_id
            cells = np.unique(packed[mov_lab == k])
            around = (cells[:, None] + _PACKED_NEIGHBOURS[None, :]).ravel().tolist()
            if walking[k]:
                trail.extend(self._track_cells.pop(tid, ()))
                trail.extend(around)
            else:
                pending = self._track_cells.setdefault(tid, set())
                if len(pending) < _PENDING_CELLS_MAX:
                    pending.update(around)
        if trail:
            self._moving_cells.update(dict.fromkeys(trail, t))
            self._moving_version += 1
            # a walker's trail is no still obstacle: its floor seen again clears it (LocalMap.still_hit)
            packed_trail = np.unique(np.array(trail, dtype=np.int64))
            ci = packed_trail // (2 * _CELL_OFF) - _CELL_OFF - round(lm.origin[0] / lm.resolution)
            ri = packed_trail % (2 * _CELL_OFF) - _CELL_OFF - round(lm.origin[1] / lm.resolution)
            inside = lm.inside(ri, ci)
            lm.still_hit[ri[inside], ci[inside]] = False

    def _on_trail(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Which map cells (rows, cols of the full map) lie on a walker's trail: a walking track hit them lately
        (:meth:`_note_moving`) and no still obstacle did - a divider's end seen in part through a door makes a
        small cluster whose centroid slides as the chair moves, taken for a walker; its cells must not leave the
        gate's guard while still points keep hitting them (door-rooms: a corner was driven onto)."""
        lm = self.local_map
        if lm is None or not self._moving_cells or not len(rows):
            return np.zeros(len(rows), dtype=bool)
        oi, oj = round(lm.origin[0] / lm.resolution), round(lm.origin[1] / lm.resolution)
        keys = _pack_cells(cols + oi, rows + oj).tolist()
        trail = np.fromiter((k in self._moving_cells for k in keys), dtype=bool, count=len(keys))
        inside = lm.inside(rows, cols)
        trail[inside] &= ~lm.still_hit[rows[inside], cols[inside]]
        return trail

    def _still_forgotten(self, forgotten_xy: np.ndarray, pose: Pose, reach: float) -> np.ndarray:
        """The points the memory forgot by age (world (x, y) [m]) within ``reach`` of the chair, less those in
        a cell a walking track hit lately where no still obstacle was hit (a walker's trail, :meth:`_note_moving`):
        a still obstacle stays guarded until a frame sees its place, whatever the map made of its cells (a wall
        met at a grazing angle is carved free by the rays that hit it farther on)."""
        near = forgotten_xy[np.hypot(forgotten_xy[:, 0] - pose.x, forgotten_xy[:, 1] - pose.y) <= reach]
        lm = self.local_map
        if not len(near) or lm is None:
            return near
        return near[~self._on_trail(*lm.cell_of(near))]

    def _map_points_near(self, pose: Pose, reach: float, exclude_xy: np.ndarray | None = None,
                         forgotten_xy: np.ndarray | None = None) -> np.ndarray:
        """The local map's occupied cells around the chair as body-frame points (their corners and centres):
        the map remembers beyond the DVZ memory's few seconds, which matters most while standing still.
        ``exclude_xy`` (M, 2) world points [m], given for the inner navigator's guard: cells holding one of
        them, or next to one, are left out, and so are cells a moving track hit lately (:meth:`_note_moving`).
        ``forgotten_xy`` (M, 2) [m]: where the memory forgot points by age and no frame has looked since; they
        guard too (:meth:`_still_forgotten`): the memory keeps only those that were next to the body then."""
        lm = self.local_map
        if lm is None:
            return np.zeros((0, 3))
        # The occupied cells (less a walker's trail) change only with the map and the trail: they are found
        # again when either changes or the chair has left the area they were found for (reach +
        # _GUARD_MARGIN_M around where it was). What the memory holds changes every tick (points expire),
        # so that exclusion is applied on each call. A cell within reach of the chair lies in the area, so
        # the points kept below, and their order, are those of a search of the cells within reach alone.
        # (A new frame changes the map somewhere nearly every time, mostly far off: the memo's window is
        # compared cell by cell then, not found again.)
        key = (lm.origin, lm.shape, reach, self._moving_version, exclude_xy is None)
        memo = self._guard_memo
        if memo is not None and memo.key == key and memo.version != lm.version:
            r0, r1, c0, c1 = memo.window
            if np.array_equal(lm.occupied_window(r0, r1, c0, c1), memo.occupancy):
                memo = self._guard_memo = memo._replace(version=lm.version)
        if memo is None or memo.key != key or memo.version != lm.version or abs(pose.x - memo.x) > _GUARD_MARGIN_M \
                or abs(pose.y - memo.y) > _GUARD_MARGIN_M:
            memo = self._guard_memo = _GuardCells(
                key, pose.x, pose.y, *self._guard_cells(pose, reach + _GUARD_MARGIN_M, exclude_xy is not None),
                lm.version)
        rows, cols, xy, window = memo.rows, memo.cols, memo.xy, memo.window
        if len(rows) and exclude_xy is not None and len(exclude_xy):
            # a cell holding a remembered point, or next to one, is left out: the held cells marked in the
            # window one cell larger all round (a point just outside still rules out its neighbour inside)
            r0, r1, c0, c1 = window
            h, w = r1 - r0, c1 - c0
            er, ec = lm.cell_of(exclude_xy)
            er, ec = er - r0, ec - c0
            held = np.zeros((h + 2, w + 2), dtype=bool)
            inside = (er >= -1) & (er <= h) & (ec >= -1) & (ec <= w)
            held[er[inside] + 1, ec[inside] + 1] = True
            near = np.zeros((h, w), dtype=bool)
            for dr, dc in _NEIGHBOURS.tolist():
                near |= held[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]
            free_of_memory = ~near[rows, cols]
            xy = xy[np.tile(free_of_memory, 5)]
        if forgotten_xy is not None and len(forgotten_xy):
            xy = np.concatenate([xy, self._still_forgotten(np.asarray(forgotten_xy, dtype=float), pose, reach)])
        c, s = math.cos(pose.heading), math.sin(pose.heading)
        dx, dy = xy[:, 0] - pose.x, xy[:, 1] - pose.y
        keep = np.hypot(dx, dy) <= reach
        z = np.full(int(keep.sum()), 0.5 * min(zone_top(self.params), self.params.wheelchair.height))
        return np.stack([(c * dx + s * dy)[keep], (-s * dx + c * dy)[keep], z], -1)

    def _guard_cells(self, pose: Pose, reach: float, skip_trail: bool
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, int, int, int], np.ndarray]:
        """The occupied cells in the square of half side ``reach`` [m] around the chair, less a walker's
        trail when ``skip_trail``: (rows, cols) relative to the window, row-major; the world (x, y) [m] of
        their centres, then of each corner (5 blocks of len(rows)); the window (r0, r1, c0, c1); the
        window's occupancy (before the trail is taken out)."""
        lm = self.local_map
        assert lm is not None
        rows, cols = lm.cell_of(np.array([[pose.x - reach, pose.y - reach], [pose.x + reach, pose.y + reach]]))
        r0, r1 = max(int(rows[0]), 0), min(int(rows[1]) + 1, lm.shape[0])
        c0, c1 = max(int(cols[0]), 0), min(int(cols[1]) + 1, lm.shape[1])
        none = np.zeros(0, np.int64)
        if r0 >= r1 or c0 >= c1:
            return none, none, np.zeros((0, 2)), (0, 0, 0, 0), np.zeros((0, 0), dtype=bool)
        occ = lm.occupied_window(r0, r1, c0, c1)
        seen_occ = occ.copy()
        if skip_trail and self._moving_cells and occ.any():
            # cells a moving track hit are not solid either (see _note_moving)
            rr, cc = np.nonzero(occ)
            trail = self._on_trail(rr + r0, cc + c0)
            occ[rr[trail], cc[trail]] = False
        orr, occ_c = np.nonzero(occ)
        centers = lm.cell_center(orr + r0, occ_c + c0)
        h = lm.resolution / 2
        xy = np.concatenate([centers + np.array(o) for o in ((0, 0), (-h, -h), (-h, h), (h, -h), (h, h))])
        return orr, occ_c, xy, (r0, r1, c0, c1), seen_occ

    def _set_target(self, target: tuple[float, float], pose: Pose) -> None:
        self._target = target
        self._reset_recovery()
        self._no_route = False
        self._fail_since = None
        self._route = []
        self._planned_version = -1
        if self.local_map is not None:
            m = self.planner.map_margin_m
            self.local_map.ensure_covers(min(pose.x, target[0]) - m, min(pose.y, target[1]) - m,
                                         max(pose.x, target[0]) + m, max(pose.y, target[1]) + m)

    def _ensure_map(self, pose: Pose, target: tuple[float, float] | None) -> None:
        if self.local_map is not None:
            return
        m = self.planner.map_margin_m
        xs = [pose.x] + ([target[0]] if target else [])
        ys = [pose.y] + ([target[1]] if target else [])
        self.local_map = LocalMap(self.planner, (min(xs) - m, min(ys) - m, max(xs) + m, max(ys) + m))
        if self.floor_plan is not None:
            self.floor_plan.apply_to(self.local_map)

    def _remembered_xy(self, pose: Pose, t: float) -> np.ndarray:
        """World (x, y) of the world model's remembered obstacle points between the floor and the zone top."""
        pts = self.world.points_in_world_frame(pose, t)
        return pts[(pts[:, 2] > 0.0) & (pts[:, 2] < zone_top(self.params)), :2]

    def _pose_at(self, stamp: float, fallback: Pose) -> Pose:
        """The chair's pose when the frame was taken (the nearest control tick), so the map is not smeared."""
        if not self._poses:
            return fallback
        return min(self._poses, key=lambda tp: abs(tp[0] - stamp))[1]

    def _add_walker_cost(self, cost: np.ndarray, offset: tuple[int, int], hard_radius: float) -> None:
        """Make the cells a walker will cross in the next ``walker_horizon_s`` expensive (finite cells only): its
        predicted positions at constant velocity, grown by its radius and the body's half width."""
        walkers = self.world.walkers(self._plan_t)
        lm = self.local_map
        if not walkers or lm is None:
            return
        p = self.planner
        res = lm.resolution
        mark = np.zeros(cost.shape, dtype=bool)
        taus = np.arange(0.0, p.walker_horizon_s + 1e-9, 0.25)
        for x, y, vx, vy, radius in walkers:
            reach = radius + hard_radius
            k = math.ceil(reach / res)
            dr, dc = np.mgrid[-k : k + 1, -k : k + 1]
            disc = (dr * dr + dc * dc) * res * res <= reach * reach
            xy = np.column_stack([x + vx * taus, y + vy * taus])
            rr, cc = lm.cell_of(xy)
            rr = (rr[:, None] - offset[0] + dr[disc][None, :]).ravel()
            cc = (cc[:, None] - offset[1] + dc[disc][None, :]).ravel()
            ok = (rr >= 0) & (rr < cost.shape[0]) & (cc >= 0) & (cc < cost.shape[1])
            mark[rr[ok], cc[ok]] = True
        finite = np.isfinite(cost)
        cost[mark & finite] += p.walker_cost

    def _needs_plan(self, pose: Pose, t: float) -> bool:
        assert self.local_map is not None
        self._plan_t = t
        if not self._route or self._fail_since is not None:
            return True
        if self.world.walkers(t) and t - self._last_plan_t >= self.planner.replan_period_s:
            return True  # a walker's way moves with the walker
        if self.local_map.version == self._planned_version:
            return False
        if t - self._last_plan_t >= self.planner.replan_period_s:
            return True
        return self._route_blocked(pose)

    def _route_blocked(self, pose: Pose) -> bool:
        """Whether the rest of the route (from the chair on) passes too close to an occupied cell."""
        lm = self.local_map
        assert lm is not None
        pts = [(pose.x, pose.y), *self._remaining_waypoints(pose)]
        if len(pts) < 2:
            return False
        r = hard_radius(self.params, self.planner)
        # the cells near a segment depend only on its end cells and the grid: they are kept until the grid
        # changes (a replan keeps most of the route's cells, the chair's own cell changes every few ticks),
        # so a check is one lookup of the map's cells
        key = (lm.origin, lm.shape, r)
        if key != self._swath_key or len(self._swaths) > 512:
            self._swath_key, self._swaths = key, {}
        # (the arithmetic of LocalMap.cell_of, in Python for these few points)
        ox, oy, res = lm.origin[0], lm.origin[1], lm.resolution
        cells = [(math.floor((y - oy) / res), math.floor((x - ox) / res)) for x, y in pts]
        # between two frames the map is the same: the answer changes only when the chair enters a new cell
        # or passes a waypoint
        check = (lm.version, tuple(cells), key)
        if self._blocked_memo is not None and self._blocked_memo[0] == check:
            return self._blocked_memo[1]
        parts = []
        for a, b in zip(cells, cells[1:]):
            if (a, b) not in self._swaths:
                self._swaths[(a, b)] = self._swath(a, b, r)
            parts.append(self._swaths[(a, b)])
        idx = np.concatenate(parts)
        occupied = lm.log_odds.reshape(-1)[idx] >= lm.planner.l_occupied
        blocked = bool(occupied.any() or lm.static_occupied.reshape(-1)[idx].any())
        self._blocked_memo = (check, blocked)
        return blocked

    def _swath(self, a: tuple[int, int], b: tuple[int, int], radius: float) -> np.ndarray:
        """Flat indices of the map cells whose centre lies within ``radius`` [m] of a cell the segment
        between the cells a and b crosses."""
        lm = self.local_map
        assert lm is not None
        sr, sc = segment_cells(a, b)
        k = math.ceil(radius / lm.resolution)
        dr, dc = np.mgrid[-k : k + 1, -k : k + 1]
        disc = (dr * dr + dc * dc) * lm.resolution**2 < radius * radius
        rr = (sr[:, None] + dr[disc][None, :]).ravel()
        cc = (sc[:, None] + dc[disc][None, :]).ravel()
        ok = lm.inside(rr, cc)
        return np.unique(np.ravel_multi_index((rr[ok], cc[ok]), lm.shape))

    def _remaining_waypoints(self, pose: Pose) -> list[tuple[float, float]]:
        """The route's points after the one nearest the chair."""
        if len(self._route) < 2:
            return list(self._route)
        d = [math.hypot(x - pose.x, y - pose.y) for x, y in self._route]
        i = d.index(min(d))  # the first of the nearest, as argmin: no array for a few points
        return list(self._route[i + 1 :]) if i + 1 < len(self._route) else [self._route[-1]]

    def _plan(self, pose: Pose, target: tuple[float, float], t: float) -> None:
        lm = self.local_map
        assert lm is not None
        lm.clear_footprint(pose, self.params.wheelchair)
        self.plans += 1
        self._last_plan_t = t
        self._planned_version = lm.version
        cells = self._search(pose, target)
        if cells is None:
            if self._fail_since is None:
                self._fail_since = t
            if t - self._fail_since >= self.planner.no_route_confirm_s:
                self._no_route = True
                self._route = []
            return
        self._fail_since = None
        centers = lm.cell_center(np.array([c[0] for c in cells]), np.array([c[1] for c in cells]))
        route = [(pose.x, pose.y)] + [(float(x), float(y)) for x, y in centers[1:-1]] + [target]
        self._route = route
        self.inner.set_route(route[1:])

    def _search(self, pose: Pose, target: tuple[float, float]) -> list[tuple[int, int]] | None:
        """Cell path (rows, cols of the full map) from the chair to the target, or None."""
        lm = self.local_map
        assert lm is not None
        p = self.planner
        m = p.map_margin_m
        lm.ensure_covers(min(pose.x, target[0]) - m, min(pose.y, target[1]) - m,
                         max(pose.x, target[0]) + m, max(pose.y, target[1]) + m)
        # search only the known part of the map plus a margin: beyond it everything is unknown anyway
        known = lm.seen | lm.static_occupied | lm.static_free
        kr, kc = np.nonzero(known)
        pr, pc = lm.cell_of(np.array([[pose.x, pose.y], [target[0], target[1]]]))
        margin = math.ceil(m / lm.resolution)
        r0 = max(0, min(int(pr.min()), int(kr.min()) if len(kr) else int(pr.min())) - margin)
        r1 = min(lm.shape[0], max(int(pr.max()), int(kr.max()) if len(kr) else int(pr.max())) + margin + 1)
        c0 = max(0, min(int(pc.min()), int(kc.min()) if len(kc) else int(pc.min())) - margin)
        c1 = min(lm.shape[1], max(int(pc.max()), int(kc.max()) if len(kc) else int(pc.max())) + margin + 1)
        occ = lm.occupied[r0:r1, c0:c1]
        unk = lm.unknown[r0:r1, c0:c1]
        hr = hard_radius(self.params, p)
        cost = cost_grid(occ, unk, lm.resolution, hard_radius=hr, soft_radius=soft_radius(self.params, p),
                         soft_cost=p.soft_cost, unknown_cost=p.unknown_cost)
        self._add_walker_cost(cost, (r0, c0), hr)
        start = (int(pr[0]) - r0, int(pc[0]) - c0)
        _free_start(cost, occ, start, lm.resolution, circumscribed_radius(self.params.wheelchair))
        goals = _goal_cells(lm, target, p.goal_tolerance_m, (r0, c0), cost.shape)
        path = cheapest_path(cost, start, goals)
        if path is None:
            return None
        path = shorten_path(path, cost)
        return [(r + r0, c + c0) for r, c in path]


def _free_start(cost: np.ndarray, occupied: np.ndarray, start: tuple[int, int], resolution: float, radius: float) -> None:
    """Let the chair leave where it stands: when the start cell itself is inside the inflation (the chair
    stopped close to a wall), the inflated, not occupied cells around it within ``radius`` [m] that connect
    to it become passable at a high cost, so it can back out instead of being told there is no route."""
    if np.isfinite(cost[start]) or occupied[start]:
        return
    k = math.ceil(radius / resolution)
    r0, r1 = max(0, start[0] - k), min(cost.shape[0], start[0] + k + 1)
    c0, c1 = max(0, start[1] - k), min(cost.shape[1], start[1] + k + 1)
    rr, cc = np.mgrid[r0:r1, c0:c1]
    near = (rr - start[0]) ** 2 + (cc - start[1]) ** 2 <= k * k
    window = cost[r0:r1, c0:c1]
    escape = near & ~np.isfinite(window) & ~occupied[r0:r1, c0:c1]
    labels, _ = ndimage.label(escape, structure=np.ones((3, 3)))
    own = labels[start[0] - r0, start[1] - c0]
    window[labels == own] = _ESCAPE_COST


def _goal_cells(
    lm: LocalMap, target: tuple[float, float], tolerance: float, offset: tuple[int, int], shape: tuple[int, int]
) -> list[tuple[int, int]]:
    """Cells of the cropped grid within ``tolerance`` [m] of the target (at least the target's own cell)."""
    tr, tc = lm.cell_of(np.array([target]))
    k = math.ceil(tolerance / lm.resolution)
    out = []
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            if (dr == 0 and dc == 0) or math.hypot(dr, dc) * lm.resolution <= tolerance:
                r, c = int(tr[0]) + dr - offset[0], int(tc[0]) + dc - offset[1]
                if 0 <= r < shape[0] and 0 <= c < shape[1]:
                    out.append((r, c))
    return out
