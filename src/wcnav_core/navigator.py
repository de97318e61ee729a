"""The reactive layer (DESIGN.md, "The loop"): observation + pose + target -> StepResult.

Per step: the world model merges a new frame -> points relative to the zone origin O -> (th, ph) range
grid -> I, S, J_a, F, G (dvz) -> FLC nominal command -> FLC/DVZ hysteresis -> avoidance law and its
saturation -> *proposals* (the command, braking on its curvature, turning in place, creeping towards the
free heading ...) -> the safety gate, which limits, rolls forward and checks each against the world model
and sends the first safe one. The simulator, the GUI and the live chair all call :meth:`Navigator.step`
(or a planning navigator that composes it); the run monitor decides when a run ends.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from . import dvz
from .config import Params, SupervisorParams, WheelchairParams
from .control.contract import StepInfo, StepResult, StepStatus
from .control.evade import evade_proposals
from .control.gate import V_STOPPED, W_STOPPED, GateScene, MovingObstacle, Proposal, SafetyGate, gate_points
from .flc import FuzzyGoalTracker, arrival_floor
from .kinematics import wheels_to_body, wrap_angle
from .supervisor import Supervisor
from .types import Mode, Observation, Pose, Track, WheelCommand
from .world_model import WorldModel, could_be_walker

__all__ = ["Navigator", "StepInfo", "free_distances", "free_heading", "polar_histogram"]

def polar_histogram(points_body: np.ndarray, reach: float, n_bins: int = 180) -> tuple[np.ndarray, np.ndarray]:
    """The points (N, 3, wheelchair frame) within ``reach`` [m] of the axle reduced to n_bins bearing bins
    about it: (bin centre bearings [rad], nearest range in each [m]) of the bins holding a point. The bins
    within a smaller reach are those whose nearest range is within it."""
    if points_body.size == 0:
        return np.zeros(0), np.zeros(0)
    x, y = points_body[:, 0], points_body[:, 1]
    r = np.hypot(x, y)
    near = r <= reach
    if not near.any():
        return np.zeros(0), np.zeros(0)
    r, x, y = r[near], x[near], y[near]
    width = 2.0 * math.pi / n_bins
    ib = np.floor((np.arctan2(y, x) + math.pi) / width).astype(np.intp) % n_bins
    rmin = np.full(n_bins, np.inf)
    np.minimum.at(rmin, ib, r)
    occ = np.isfinite(rmin)
    return -math.pi + (np.flatnonzero(occ) + 0.5) * width, rmin[occ]


def free_distances(points_body: np.ndarray, directions: np.ndarray, wc: WheelchairParams, margin: float,
                   reach: float, n_bins: int = 180, beside: float = 0.02,
                   histogram: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """How far [m] the body's front could run straight along each direction (K,) [rad, wheelchair
    frame, from the axle] before a point (N, 3) comes within the body's half-width + ``margin`` of
    the run's centre line (inf: free up to ``reach``). Points beside the body (not ahead of its
    front) count with the half-width + ``beside`` (the chair may already be that close to them).

    The points are first reduced to a polar histogram about the axle (:func:`polar_histogram`, n_bins
    bins, nearest range each), so the cost is K x n_bins, not K x N. ``histogram``: that reduction,
    made by the caller for this reach or a larger one (then ``points_body`` is not read)."""
    out = np.full(directions.shape, np.inf)
    beta, rb = histogram if histogram is not None else polar_histogram(points_body, reach, n_bins)
    if histogram is not None:
        within = rb <= reach
        beta, rb = beta[within], rb[within]
    if not rb.size:
        return out
    width = 2.0 * math.pi / n_bins
    delta = directions[:, None] - beta[None, :]
    along = rb * np.cos(delta)
    lat = rb * np.abs(np.sin(delta)) - 0.5 * width * rb  # the bin's own angular width, conservatively
    half = 0.5 * wc.width
    ahead = along > wc.front
    block = (along > 0.0) & (lat <= np.where(ahead, half + margin, half + beside))
    dist = np.where(block, np.maximum(along - wc.front, 0.0), np.inf).min(axis=1)
    # turning on the spot towards a direction sweeps the circle of the front corners: a point inside
    # it (beyond the body's own angular extent at its range) makes every direction past it unreachable
    r_turn = math.hypot(wc.front, half) + margin
    near = rb <= r_turn
    if near.any():
        ext = np.arcsin(np.minimum(1.0, (half + 0.02) / np.maximum(rb[near], 1e-6)))  # body's half-angle there
        bn = beta[near]
        d = directions[:, None]
        # a right turn (d < 0) sweeps bearings [d - ext, -ext], a left turn [ext, d + ext]
        hit_r = (d < 0.0) & (bn[None, :] <= -ext[None, :]) & (bn[None, :] >= d - ext[None, :])
        hit_l = (d > 0.0) & (bn[None, :] >= ext[None, :]) & (bn[None, :] <= d + ext[None, :])
        dist = np.where((hit_r | hit_l).any(axis=1), 0.0, dist)
    return dist


def free_heading(points_body: np.ndarray, phi_goal: float, d_goal: float, phi_prev: float | None,
                 wc: WheelchairParams, spv: SupervisorParams, n_dirs: int = 120, side: int = 0) -> float:
    """The heading [rad, relative to the chair] the FLC aims along: the goal's bearing ``phi_goal``
    when a straight run towards it is free for min(gap_lookahead, d_goal - 0.3 m) [m]; otherwise the
    free heading that minimises |psi - phi_goal| + gap_hysteresis |psi - phi_prev| (so the chair does
    not dither between the two sides of an obstacle); when no heading is free that far, the one with
    the longest free run. ``side`` (+1 left, -1 right) makes headings on the other side cost an extra
    pi (a turn on the spot, once begun, goes on the same way). Points are the obstacle points (N, 3)
    in the wheelchair frame."""
    need = min(spv.gap_lookahead, max(d_goal - 0.3, 0.2))
    dirs = -math.pi + np.arange(n_dirs) * (2.0 * math.pi / n_dirs)
    # the wide clearance first (a wide berth where there is room), then the narrow one (a gap)
    wide = max(spv.gap_margin_wide, spv.gap_margin)
    reaches = [need + wc.front + 0.5 * wc.width + m + 0.5 for m in (wide, spv.gap_margin)]
    hist = polar_histogram(points_body, max(reaches))  # one reduction serves the four runs below
    for (margin, beside), reach in zip(((wide, wide), (spv.gap_margin, 0.02)), reaches):
        if free_distances(points_body, np.array([phi_goal]), wc, margin, reach, beside=beside, histogram=hist)[0] >= need:
            return phi_goal
        free = free_distances(points_body, dirs, wc, margin, reach, beside=beside, histogram=hist)
        ok = free >= need
        if ok.any():
            break
    wrong_side = (dirs * side < -0.05) if side else np.zeros(n_dirs, dtype=bool)
    if not ok.any():
        best = float(np.max(np.where(wrong_side, -1.0, free))) if not wrong_side.all() else float(np.max(free))
        cand = (free >= best - 1e-9) & (~wrong_side | wrong_side.all())
        dev = np.abs(np.angle(np.exp(1j * (dirs - phi_goal))))
        return float(dirs[cand][np.argmin(dev[cand])])
    cost = np.abs(np.angle(np.exp(1j * (dirs - phi_goal)))) + np.where(wrong_side, math.pi, 0.0)
    if phi_prev is not None:
        cost = cost + spv.gap_hysteresis * np.abs(np.angle(np.exp(1j * (dirs - phi_prev))))
    cost = np.where(ok, cost, np.inf)
    return float(dirs[int(np.argmin(cost))])


class Navigator:
    """FLC goal tracking + 3D DVZ avoidance proposing, the safety gate deciding; one :meth:`step` per
    control period. ``world``: the world model to read (a planning navigator shares its own); by default
    the navigator keeps one of its own and updates it from the observations it is given."""

    def __init__(self, params: Params, *, grid: dvz.RangeGrid | None = None, keep_arrays: bool = True,
                 world: WorldModel | None = None, gate: SafetyGate | None = None) -> None:
        self.params = params
        self.geometry = dvz.zone_geometry(params)
        self.grid = grid or dvz.RangeGrid.default(params.dvz)
        self.shape = dvz.zone_shape(self.geometry, self.grid)
        self.flc = FuzzyGoalTracker(params.flc)
        self._owns_world = world is None
        self.world = world if world is not None else WorldModel(params)
        self.gate = gate if gate is not None else SafetyGate(params)
        self.supervisor = Supervisor(params)
        self.keep_arrays = keep_arrays
        self.route: list[tuple[float, float]] = []
        self.timings_ms: dict[str, float] = {}
        self._frame_t = -math.inf  # when the newest frame was merged [s] (its age adds to the gate's latency)
        self._obs_stamp = -math.inf  # the stamp of the last observation this layer was handed
        self._reset_state()

    @property
    def memory(self):
        return self.world.memory

    def _reset_state(self) -> None:
        self._t_prev: float | None = None
        self._last_valid: float | None = None
        self._tie = 0
        self._blocked_since: float | None = None
        self._heading_world: float | None = None
        self._turn_side = 0  # the side of a turn on the spot in progress (+1 left, -1 right)
        self._too_near_since: float | None = None  # since when blind frames are explained by a near obstacle [s]
        self.gate.reset()
        self.last = StepInfo(Mode.STOP, 0.0, self.geometry.c_xmin, 0.0, 0.0, 0.0, "", "not started")

    # -- operator actions ----------------------------------------------------------------------
    def fault(self, reason: str) -> None:
        """Latch a fault: every step returns a stop until :meth:`rearm`."""
        self.supervisor.fault(reason)

    def rearm(self) -> None:
        """Clear a latched fault and the loop's memory of previous commands (not the obstacle memory)."""
        self.supervisor.rearm()
        self._reset_state()

    def set_route(self, waypoints: list[tuple[float, float]]) -> None:
        """Waypoints the FLC follows before the target (each dropped once within 0.4 m)."""
        self.route = [(float(x), float(y)) for x, y in waypoints]

    @property
    def too_near_to_see(self) -> bool:
        """Whether the newest blind frames are explained by an obstacle nearer than the sensor's minimum
        range (the chair does not drive on, and turns only where that is safe), within
        ``blocked_timeout_s`` of the first such frame."""
        since, now = self._too_near_since, self._t_prev
        return since is not None and now is not None and now - since <= self.params.supervisor.blocked_timeout_s

    # -- the loop step ------------------------------------------------------------------------
    def _result(self, cmd: WheelCommand) -> StepResult:
        status = StepStatus.FAULT if self.supervisor.faulted else StepStatus.RUNNING
        return StepResult(cmd, self.last, status)

    def _stop(self, t: float, reason: str, intrusion: float = 0.0, c_x: float | None = None, mode: Mode = Mode.STOP,
              terms: dvz.ZoneTerms | None = None, ranges: np.ndarray | None = None, n_points: int = 0) -> WheelCommand:
        self.gate.stop(reason)
        blocked = 0.0 if self._blocked_since is None else t - self._blocked_since
        self.last = StepInfo(mode, intrusion, c_x if c_x is not None else self.geometry.c_xmin, 0.0, 0.0, blocked,
                             self.supervisor.fault_reason, reason, t,
                             terms.j_alpha_eff if terms else 0.0, terms.f_x if terms else 0.0, n_points, self._tie,
                             "", self._too_near_since is not None,
                             ranges if self.keep_arrays else None,
                             (terms.d if terms is not None else None) if self.keep_arrays else None)
        return WheelCommand.stop(reason)

    def _goal(self, pose: Pose, target: tuple[float, float]) -> tuple[float, float]:
        while self.route and math.hypot(self.route[0][0] - pose.x, self.route[0][1] - pose.y) < 0.4:
            self.route.pop(0)
        gx, gy = self.route[0] if self.route else target
        return gx, gy

    def step(self, observation: Observation, pose: Pose, target: tuple[float, float] | None, t: float, *,
             first: Sequence[Proposal] = (), guard_points: np.ndarray | None = None) -> StepResult:
        """One control period at time t [s]: the command for the chair until the next step.

        The same observation may come again (the simulator senses at 10 Hz and steps at 20 Hz; a live loop
        may pass a frame twice): a repeated ``stamp`` is not merged into the world model again, and the
        sensor counts as stale when no new valid frame has come for sensor_timeout_s.

        ``first``: proposals from a layer above (a planner's recovery) tried before this layer's own.
        ``guard_points``: further obstacle points (N, 3, wheelchair frame at ``pose``) the gate and the free
        heading guard against this step (a planner's map cells)."""
        try:
            cmd = self._step(observation, pose, target, t, tuple(first),
                             np.zeros((0, 3)) if guard_points is None else np.asarray(guard_points, float).reshape(-1, 3))
        except Exception as e:  # a controller exception is a fault: stop and latch (Safety rules)
            self.fault(f"controller error: {type(e).__name__}: {e}")
            cmd = self._stop(t, self.supervisor.fault_reason)
        return self._result(cmd)

    def _step(self, obs: Observation, pose: Pose, target: tuple[float, float] | None, t: float,
              first: tuple[Proposal, ...], map_pts: np.ndarray) -> WheelCommand:
        p = self.params
        tick = time.perf_counter
        t0 = tick()
        sup = self.supervisor
        dt_nom = 1.0 / p.supervisor.control_hz
        dt = dt_nom if self._t_prev is None else min(max(t - self._t_prev, 0.0), 4.0 * dt_nom)
        self._t_prev = t
        new_frame = obs.stamp != self._obs_stamp
        self._obs_stamp = obs.stamp
        if self._last_valid is None or (new_frame and not obs.blind):
            self._last_valid = t
        if new_frame and not obs.blind:
            self._too_near_since = None
        elif new_frame and obs.valid_fraction > 0.0 and self.world.blind_explained(pose, t, map_pts):
            # A frame with too few valid pixels (but some) while the world model holds an obstacle inside the
            # view cone nearer than the minimum range: the sensor works and sees something too near to
            # measure. Not a stale sensor: no forward motion, but turns the gate allows. For at most
            # blocked_timeout_s in a row; a sensor blind longer, blind with nothing near, or with no valid
            # pixel at all (DESIGN.md: "none valid for 200 ms" is a stale sensor) latches.
            if self._too_near_since is None:
                self._too_near_since = t
            if t - self._too_near_since <= p.supervisor.blocked_timeout_s:
                self._last_valid = t
        if sup.faulted:
            return self._stop(t, sup.fault_reason)
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.heading, t)):
            self.fault("pose or time is not finite")
            return self._stop(t, sup.fault_reason)
        if t - self._last_valid > p.supervisor.sensor_timeout_s:
            self.fault(f"sensor stale: no new valid frame for {t - self._last_valid:.2f} s")
            return self._stop(t, sup.fault_reason)
        # 1. the world model merges a new frame at this pose (once per frame); every step then reads it
        if self._owns_world:
            self.world.update(obs, pose, t)
        if new_frame and not obs.blind:
            self._frame_t = t
        tracks = self.world.tracks
        t1 = tick()
        pts, lab = self.world.points_and_labels(pose, t)
        geo = self.geometry
        in_zone_height = (pts[:, 2] <= geo.zone_height) & (pts[:, 2] >= 0.0)  # drop-off markers lie at z = 0
        pts, lab = pts[in_zone_height], lab[in_zone_height]
        moving = lab >= 0
        labels = lab if (tracks and moving.any()) else None
        rel = pts - geo.origin
        t2 = tick()
        ranges, label_grid = dvz.bin_points_and_labels(rel, labels, self.grid)
        t3 = tick()
        v_prev, w_prev = self.gate.last_body
        v_prev = max(v_prev, 0.0)
        c_x = geo.c_x(v_prev)
        vel = np.array([tr.velocity for tr in tracks], dtype=float).reshape(-1, 3) if label_grid is not None else None
        terms = dvz.zone_terms(self.shape, ranges, c_x, label_grid, vel)
        t4 = tick()
        intrusion = terms.intrusion
        mode = sup.update_mode(intrusion)
        if target is None:
            cmd = self._stop(t, "no target", intrusion, c_x, Mode.STOP, terms, ranges, len(pts))
            self._record_times(t0, t1, t2, t3, t4)
            return cmd
        # 2. nominal: the FLC towards the free heading nearest the next waypoint or the target
        wc, spv = p.wheelchair, p.supervisor
        gx, gy = self._goal(pose, target)
        d = math.hypot(gx - pose.x, gy - pose.y)
        phi_goal = wrap_angle(math.atan2(gy - pose.y, gx - pose.x) - pose.heading)
        prev = None if self._heading_world is None else wrap_angle(self._heading_world - pose.heading)
        if v_prev > 0.1:
            self._turn_side = 0  # driving on again: a later turn on the spot chooses afresh
        solid = np.concatenate([pts, map_pts]) if len(map_pts) else pts
        phi = free_heading(solid, phi_goal, d, prev, wc, spv, side=self._turn_side)
        self._heading_world = wrap_angle(pose.heading + phi)
        # a free heading other than the goal's is a tangent past an obstacle: the FLC aims at a point
        # 1.2 m along it (its M distance), which turns it more firmly than the far target would
        vl_nom, vr_nom = self.flc.wheel_speeds(d if phi == phi_goal else min(d, spv.subgoal_distance), phi)
        if phi == phi_goal and math.hypot(gx - target[0], gy - target[1]) < 1e-6:  # the target itself, no waypoint
            vl_nom, vr_nom = arrival_floor(vl_nom, vr_nom, d, phi, spv.arrive_decel, spv.arrive_speed)
        v_nom, w_nom = wheels_to_body(vl_nom, vr_nom, wc.wheelbase)
        reason = "goal seeking" if phi == phi_goal else "goal seeking (free heading)"
        if mode == Mode.FLC:
            self._tie = 0
            v_cmd, w_cmd = v_nom, w_nom
        else:
            v_dot_nom = (v_nom - v_prev) / dt
            goal_side = 1 if phi >= 0.0 else -1
            if p.dvz.law == "paper":
                law = dvz.paper_law(terms, v_prev, p.dvz, geo.lambda_cx)
            else:
                law = dvz.robust_law(terms, v_prev, w_nom, v_dot_nom, p.dvz, geo.lambda_cx, self._tie, goal_side)
            self._tie = law.tie_dir
            v_cmd, w_cmd, _ = dvz.saturate(v_prev, w_prev, law.v_dot, law.w, dt, p.dvz, wc)
            reason = "avoiding"
        # 3. proposals, in order: the command; braking as hard as allowed on the same turn; turning in place;
        #    creeping towards the free heading; turning in place towards it. The gate sends the first safe one
        #    (a stop is always allowed at once).
        turn_dir = 1.0 if phi >= 0.0 else -1.0
        cmd_mode = mode if mode != Mode.STOP else Mode.DVZ
        creep = Proposal(min(max(v_nom, 0.0), spv.creep_speed), w_nom, "creeping towards the free heading", cmd_mode)
        turn = Proposal(0.0, turn_dir * spv.turn_rate, "turning in place towards the free heading", cmd_mode)
        own = [Proposal(v_cmd, w_cmd, reason, cmd_mode),
               Proposal(max(0.0, v_prev - wc.max_decel * dt), w_cmd, "swept footprint: braking", cmd_mode),
               Proposal(0.0, w_cmd, "swept footprint: turning in place", cmd_mode)]
        if mode != Mode.FLC and v_cmd < V_STOPPED and v_prev < V_STOPPED:
            # The robust law never raises V from a standstill inside an intruded zone (dV_I/dt <= 0;
            # DVZ.md §4): in a passage narrower than the zone (1.25 m at rest) it would hold the chair
            # forever. Progress along the free heading then comes first, guarded by the gate.
            own = ([creep] if abs(phi) < math.radians(25.0) else []) + [turn] + own
        elif abs(phi) < math.radians(60.0):
            own.append(creep)
        own.append(turn)
        own.append(Proposal(0.0, -turn_dir * spv.turn_rate, "turning in place away from a blocked turn", cmd_mode))
        if self.world.turn_doubted(pose):
            # the turning circle holds doubted floor (behind a chair set down with its back to floor no frame has
            # seen, or before a drop-off): a turn round would swing the corners over it, so the way out is ahead,
            # over the floor in view, until the turning circle is clear of it
            own.append(Proposal(spv.creep_speed, 0.0, "edging ahead: unseen floor in the turning circle, no room to "
                                "turn round", cmd_mode))
        too_near = self._too_near_since is not None
        if too_near:
            # the view is filled by something too near to measure: turn (or stop), never drive on into it
            own = [Proposal(0.0, q.w, f"too near to see: {q.reason}", q.mode) for q in own if q.v <= 0.0]
        # a no-motion proposal is a deliberate stop only as the FLC's own command (on the target); otherwise
        # it is no candidate (the gate would stop on it before trying the turns after it)
        deliberate = own[0] if (mode == Mode.FLC and not too_near) else None
        movers = self._movers(pts, lab, tracks) + tuple(
            MovingObstacle(ring, vel) for ring, vel in self.world.coasting_walkers(pose, t))
        # a walker predicted where the chair stands: getting out of its way comes before everything else
        escapes = evade_proposals(movers, p)
        if too_near:
            escapes = tuple(q for q in escapes if q.v <= 0.0)
        candidates = [q for q in (*escapes, *first, *own) if q.is_motion or q is deliberate]
        scene = GateScene(self._guard_points(pts, map_pts),
                          lambda v, w, dur: self.world.floor_known_along(pose, v, w, dur),
                          lambda v, w, dur: self.world.floor_doubted_along(pose, v, w, dur),
                          frame_age_s=t - self._frame_t, forward_allowed=not too_near, moving=movers)
        decision = self.gate.decide(candidates, scene, dt, "no free way: swept footprint blocked")
        chosen = decision.proposal
        if chosen is None or (mode != Mode.FLC and not (abs(decision.v) >= V_STOPPED or abs(decision.w) >= W_STOPPED)):
            why = "no free way: swept footprint blocked" if chosen is None else "no free way: the zone leaves no motion"
            if self._blocked_since is None:
                self._blocked_since = t
            cmd = self._stop(t, why, intrusion, c_x, Mode.STOP, terms, ranges, len(pts))
            self._record_times(t0, t1, t2, t3, t4)
            return cmd
        v_l, w_l = decision.v, decision.w
        if chosen.source == "reactive" and v_l < V_STOPPED and abs(w_l) >= W_STOPPED and self._turn_side == 0:
            self._turn_side = 1 if w_l > 0.0 else -1
        if abs(v_l) >= V_STOPPED or abs(w_l) >= W_STOPPED:
            self._blocked_since = None
        blocked = 0.0 if self._blocked_since is None else t - self._blocked_since
        self.last = StepInfo(chosen.mode, intrusion, c_x, max(v_l, 0.0), w_l, blocked, "", chosen.reason, t,
                             terms.j_alpha_eff, terms.f_x, len(pts), self._tie, chosen.source, too_near,
                             ranges if self.keep_arrays else None, terms.d if self.keep_arrays else None)
        self._record_times(t0, t1, t2, t3, t4)
        return WheelCommand(decision.v_left, decision.v_right, chosen.mode, chosen.reason)

    def hold(self, t: float, reason: str, status: StepStatus = StepStatus.RUNNING) -> StepResult:
        """A stop decided by a layer above (a planner with no route): sent through the gate, recorded as this
        step's decision."""
        self._t_prev = t
        cmd = self._stop(t, reason)
        return StepResult(cmd, self.last, StepStatus.FAULT if self.supervisor.faulted else status)

    def floor_known_along(self, pose: Pose, v: float, w: float, duration_s: float) -> bool:
        """The world model's :meth:`WorldModel.floor_known_along` (for a planner's recovery checks)."""
        return self.world.floor_known_along(pose, v, w, duration_s)

    def _guard_points(self, pts: np.ndarray, map_pts: np.ndarray) -> np.ndarray:
        """The points the gate checks as still: the world model's (drop-off markers and the moving tracks' points
        where they are now included) plus the planner's map cells."""
        both = np.concatenate([pts, map_pts]) if len(map_pts) else pts
        return gate_points(both, self.params.wheelchair)

    @staticmethod
    def _movers(pts: np.ndarray, labels: np.ndarray, tracks: tuple[Track, ...], min_speed: float = 0.15,
                cell: float = 0.1) -> tuple[MovingObstacle, ...]:
        """The tracked obstacles moving faster than ``min_speed`` [m/s] for the gate's prediction: each one's
        points thinned to one per ``cell`` [m] (its footprint's outline is what matters, not every voxel)."""
        if not tracks or not len(labels) or not (labels >= 0).any():
            return ()
        out = []
        for k, tr in enumerate(tracks):
            if math.hypot(tr.velocity[0], tr.velocity[1]) <= min_speed or not could_be_walker(tr):
                continue
            p = pts[labels == k, :2]
            if not len(p):
                continue
            _, first = np.unique(np.floor(p / cell).astype(np.int64), axis=0, return_index=True)
            out.append(MovingObstacle(p[first], (float(tr.velocity[0]), float(tr.velocity[1]))))
        return tuple(out)

    def _record_times(self, t0: float, t1: float, t2: float, t3: float, t4: float) -> None:
        t5 = time.perf_counter()
        self.timings_ms = {"memory": (t1 - t0) * 1e3, "gather": (t2 - t1) * 1e3, "bin": (t3 - t2) * 1e3,
                           "zone": (t4 - t3) * 1e3, "control": (t5 - t4) * 1e3, "total": (t5 - t0) * 1e3}
