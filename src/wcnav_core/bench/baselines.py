"""Peer controllers for the navigation benchmarks: DWA, an artificial potential field (APF) and VFH+.

Each is our own implementation of the published method, driving the same simulated chair through the
same interface as :class:`wcnav_core.navigator.Navigator`: ``step(observation, pose, target, t) ->
WheelCommand``. They see what wcnav sees: the observation's obstacle points (wheelchair frame, from
the same simulated Kinect and perception), kept in the same :class:`wcnav_core.memory.ObstacleMemory`
(so obstacles that leave the 57° view or enter the 0.5 m blind zone are remembered the same way).

Shared rules, the same for every peer (and what wcnav's supervisor does too):

- Every command passes :func:`wcnav_core.kinematics.limit_wheel_speeds` from the previous one (wheel
  speed cap, acceleration and braking limits); a NaN anywhere (pose, target, result) stops the chair.
- Obstacles are the remembered points below the body's top (a point above it cannot touch the body).
- The body is the wheelchair's box (its outline sampled every 5 cm, :class:`Footprint`), checked
  against a clearance map (distance to the nearest obstacle point, :class:`ClearanceMap`).
- A footprint guard (APF and VFH+; DWA checks every arc it scores anyway): before a command is sent its
  arc over ``guard_horizon_s`` is checked; if the body would come closer than the margin, the chair
  turns on the spot if that is clear, else stops.

Methods:

- DWA: Fox, Burgard, Thrun, "The dynamic window approach to collision avoidance", IEEE RAM 1997.
  Circular arcs (v, w), backwards down to -0.2 m/s, sampled in the window reachable within ``window_s``;
  admissible when the chair can brake before the arc's first contact (v ≤ sqrt(2 · dist · decel)); the
  best of α·heading + β·dist + γ·velocity (dist: the free arc length before a contact, capped), each term on a fixed [0, 1] scale, plus a progress term
  (the arc's gain in distance to the target, as ROS's dwa_local_planner scores goal distance).
- APF: Khatib, "Real-time obstacle avoidance for manipulators and mobile robots", IJRR 1986. Attractive
  force to the target (conic far, quadratic near), repulsion ``k (1/d − 1/d0) / d²`` from every point
  within d0 of the body, with a tangential (vortex, De Luca & Oriolo 1994) part so that an obstacle on
  the line to the target is circled rather than a trap; the chair steers along the resulting force,
  its speed set by the force's direction and a braking law on the free distance ahead.
- VFH+: Ulrich, Borenstein, "VFH+: reliable obstacle avoidance for fast mobile robots", ICRA 1998. Polar
  histogram of obstacle magnitudes ``a − b·d²`` enlarged by the body's half width plus a safety
  distance, a binary histogram with hysteresis, a mask for the sectors the turning radius blocks, and
  the candidate direction of least cost μ1·Δ(target) + μ2·Δ(heading) + μ3·Δ(previous).

When a peer has stood still for ``supervisor.blocked_timeout_s`` its ``last.blocked_s`` says so and the
simulation ends the run as blocked, as it does for wcnav.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import ndimage

from ..config import Params, WheelchairParams
from ..control.contract import StepInfo, StepResult, StepStatus
from ..kinematics import body_to_wheels, integrate_arc, limit_wheel_speeds, wheels_to_body, wrap_angle
from ..types import Mode, Observation, Pose, WheelCommand

# ----------------------------------------------------------------------------- shared geometry


@dataclass(frozen=True)
class Footprint:
    """The body box's outline, sampled every ``spacing`` [m] or closer, in the body frame.

    An obstacle point can only get into the box by crossing its outline, and a point on the outline
    is within half a spacing of a sample, so "every sample is farther than m + spacing / 2 from every
    point" means the box is at least m from them (``slack`` = spacing / 2 is taken off the clearance).
    """

    samples: np.ndarray  # (M, 2) [m] outline points (x forward of the axle, y left)
    slack: float  # [m] half the largest spacing between neighbouring samples
    rear: float  # [m] the box's extent behind the axle
    front: float  # [m] ... ahead of it
    half_width: float  # [m]

    @staticmethod
    def of(wc: WheelchairParams, spacing: float = 0.05) -> Footprint:
        rear, front, hw = wc.axle_from_rear, wc.front, wc.width / 2.0
        n_long = max(1, math.ceil(wc.length / spacing))
        n_wide = max(1, math.ceil(wc.width / spacing))
        xs = np.linspace(-rear, front, n_long + 1)
        ys = np.linspace(-hw, hw, n_wide + 1)
        pts = np.concatenate(
            [
                np.column_stack([xs, np.full_like(xs, hw)]),
                np.column_stack([xs, np.full_like(xs, -hw)]),
                np.column_stack([np.full_like(ys[1:-1], front), ys[1:-1]]),
                np.column_stack([np.full_like(ys[1:-1], -rear), ys[1:-1]]),
            ]
        )
        slack = 0.5 * max(wc.length / n_long, wc.width / n_wide)
        return Footprint(pts, slack, rear, front, hw)

    def distance(self, points_body: np.ndarray) -> np.ndarray:
        """Exact distance [m] from body-frame points (N, ≥2) to the box's footprint (0 inside)."""
        dx = np.maximum(np.maximum(-self.rear - points_body[:, 0], points_body[:, 0] - self.front), 0.0)
        dy = np.maximum(np.abs(points_body[:, 1]) - self.half_width, 0.0)
        return np.hypot(dx, dy)


class ClearanceMap:
    """Distance [m] from any place of a square window of the floor to the nearest obstacle point.

    A Euclidean distance transform of the points rasterised on a grid of ``cell`` [m]; places outside
    the window are ``half_size`` from everything (nothing is known there). Looking up a place returns the
    distance of its cell's centre less half a cell diagonal, so the map never overstates a clearance.
    """

    def __init__(self, points_xy: np.ndarray, center_xy: tuple[float, float], half_size: float, cell: float) -> None:
        self.cell = cell
        self.half_size = half_size
        self.n = max(2, math.ceil(2.0 * half_size / cell))
        self.x0 = center_xy[0] - half_size
        self.y0 = center_xy[1] - half_size
        occ = np.zeros((self.n, self.n), dtype=bool)
        if len(points_xy):
            ix = np.floor((points_xy[:, 0] - self.x0) / cell).astype(np.int64)
            iy = np.floor((points_xy[:, 1] - self.y0) / cell).astype(np.int64)
            ok = (ix >= 0) & (ix < self.n) & (iy >= 0) & (iy < self.n)
            occ[ix[ok], iy[ok]] = True
        self.empty = not occ.any()
        if self.empty:
            self.dist = np.full((self.n, self.n), half_size)
        else:
            self.dist = ndimage.distance_transform_edt(~occ) * cell - cell * math.sqrt(0.5)
            np.minimum(self.dist, half_size, out=self.dist)

    def distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Distance to the nearest obstacle point from each place (x, y) [m], same shape as x."""
        ix = np.floor((x - self.x0) / self.cell).astype(np.int64)
        iy = np.floor((y - self.y0) / self.cell).astype(np.int64)
        inside = (ix >= 0) & (ix < self.n) & (iy >= 0) & (iy < self.n)
        out = np.full(np.shape(x), self.half_size)
        out[inside] = self.dist[ix[inside], iy[inside]]
        return out


def arc_poses(pose: Pose, v: np.ndarray, w: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses on constant-(v, w) arcs (exact circles) at ``times`` (K, S) [s]: x, y, heading (K, S)."""
    v = np.asarray(v, dtype=float)[:, None]
    w = np.asarray(w, dtype=float)[:, None]
    th = pose.heading + w * times
    straight = np.abs(w) < 1e-6
    w_safe = np.where(straight, 1.0, w)
    sx = np.where(straight, v * times * np.cos(pose.heading), v / w_safe * (np.sin(th) - math.sin(pose.heading)))
    sy = np.where(straight, v * times * np.sin(pose.heading), -v / w_safe * (np.cos(th) - math.cos(pose.heading)))
    return pose.x + sx, pose.y + sy, th


def predict_arcs(
    pose: Pose, v: np.ndarray, w: np.ndarray, horizon_s: float, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Poses along constant-(v, w) arcs every dt up to horizon_s: x, y, heading (K, S) and times (S,) [s]."""
    times = dt * np.arange(1, max(1, round(horizon_s / dt)) + 1)
    x, y, th = arc_poses(pose, v, w, np.broadcast_to(times, (len(np.atleast_1d(v)), len(times))))
    return x, y, th, times


def footprint_clearance(cmap: ClearanceMap, fp: Footprint, x: np.ndarray, y: np.ndarray, th: np.ndarray) -> np.ndarray:
    """Clearance [m] of the body box at each pose (any shape): its outline's nearest distance less the slack."""
    c, s = np.cos(th)[..., None], np.sin(th)[..., None]
    sx, sy = fp.samples[:, 0], fp.samples[:, 1]
    px = x[..., None] + c * sx - s * sy
    py = y[..., None] + s * sx + c * sy
    return cmap.distance(px, py).min(axis=-1) - fp.slack


def _finite_pose(pose: Pose) -> bool:
    return math.isfinite(pose.x) and math.isfinite(pose.y) and math.isfinite(pose.heading)


def to_world(points_body: np.ndarray, pose: Pose) -> np.ndarray:
    """Body-frame points (N, ≥2) to world-frame (N, 2) [m]."""
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    px, py = points_body[:, 0], points_body[:, 1]
    return np.stack([pose.x + c * px - s * py, pose.y + s * px + c * py], axis=1)


# ----------------------------------------------------------------------------- the shared controller shell


def _memory_factory(params: Params) -> Any:
    from ..memory import ObstacleMemory

    return ObstacleMemory(params.dvz, params.wheelchair)


class BaselineController:
    """The shell every peer shares: obstacle memory, clearance map, limits, NaN stop, blocked timer.

    Subclasses implement :meth:`plan` (wanted wheel speeds from the clearance map) and may leave the
    guard on. The memory is wcnav's ObstacleMemory, fed once per new frame with the sensor's view.
    """

    name = "baseline"
    guard = True

    def __init__(self, params: Params) -> None:
        self.params = params
        self.wc = params.wheelchair
        self.dt = 1.0 / params.supervisor.control_hz
        self.footprint = Footprint.of(self.wc)
        self.memory = _memory_factory(params)
        from ..memory import sensor_view

        self._visible = sensor_view(params.sensor)
        self._seen_stamp = -math.inf
        self.wheels = (0.0, 0.0)  # the last command sent (the drive applies exactly this: same limits)
        self.last = StepInfo(Mode.STOP, 0.0, 0.0, 0.0, 0.0, 0.0, "", "not started", source=self.name)
        self._still_since: float | None = None
        self._map: ClearanceMap | None = None
        self._map_key: tuple[float, float, float] | None = None
        self.margin = 0.03  # [m] clearance kept around the body; subclasses set it from their params
        self.guard_horizon_s = 1.0  # [s] (holds the braking time from the top speed)

    # -- obstacle points
    def _obstacle_points(self, observation: Observation, pose: Pose, t: float) -> np.ndarray:
        """Remembered obstacle points below the body's top, world frame (N, 2) [m]."""
        if observation.stamp != self._seen_stamp and math.isfinite(observation.stamp):
            # a new frame: merge it (what the view sees now replaces what memory held inside it)
            self._seen_stamp = observation.stamp
            self.memory.update(observation.points, pose, t, self._visible)
        pts = np.asarray(self.memory.points_in_body_frame(pose, t), dtype=float).reshape(-1, 3)
        pts = pts[np.isfinite(pts).all(axis=1)]
        pts = pts[pts[:, 2] < self.wc.height]
        return to_world(pts, pose)

    def _clearance_map(self, observation: Observation, pose: Pose, t: float) -> ClearanceMap:
        # The memory changes only when a frame arrives: the map (in the world frame) is rebuilt then, or
        # when the chair has moved far enough from the window's centre to need re-centring.
        if (
            self._map is not None
            and self._map_key is not None
            and self._map_key[0] == observation.stamp
            and math.hypot(pose.x - self._map_key[1], pose.y - self._map_key[2]) < 0.5
        ):
            return self._map
        pts = self._obstacle_points(observation, pose, t)
        self._map = ClearanceMap(pts, (pose.x, pose.y), self.map_half_size(), self.map_cell())
        self._map_key = (observation.stamp, pose.x, pose.y)
        return self._map

    def map_half_size(self) -> float:
        # [m] 3 m holds every arc and the VFH+ window; beyond it everything scores as free
        return min(self.params.dvz.memory_radius, 3.0)

    def map_cell(self) -> float:
        return 0.02

    # -- the control step
    def step(self, observation: Observation, pose: Pose, target: tuple[float, float] | None, t: float) -> StepResult:
        if target is None or not _finite_pose(pose) or not all(math.isfinite(c) for c in target):
            return self._send((0.0, 0.0), Mode.STOP, "no valid pose or target", t)
        if observation.blind:
            return self._send((0.0, 0.0), Mode.STOP, "sensor blind", t)
        cmap = self._clearance_map(observation, pose, t)
        v_now, w_now = wheels_to_body(*self.wheels, self.wc.wheelbase)
        wanted = self.plan(cmap, pose, (float(target[0]), float(target[1])), v_now, w_now, t)
        if not all(math.isfinite(x) for x in wanted):
            return self._send((0.0, 0.0), Mode.STOP, "non-finite command", t)
        if self.guard:
            wanted = self._guarded(cmap, pose, wanted)
        return self._send(wanted, Mode.FLC, "", t)

    def plan(
        self, cmap: ClearanceMap, pose: Pose, target: tuple[float, float], v: float, w: float, t: float
    ) -> tuple[float, float]:
        """Wanted wheel speeds (v_left, v_right) [m/s]; subclasses implement."""
        raise NotImplementedError

    def _arc_clear(self, cmap: ClearanceMap, pose: Pose, v: float, w: float) -> bool:
        """Whether holding (v, w) keeps the margin for guard_horizon_s, as the drive would follow it:
        from the current wheel speeds through the acceleration and braking limits."""
        wc = self.wc
        target = body_to_wheels(v, w, wc.wheelbase)
        wheels = self.wheels
        xs, ys, hs = [], [], []
        p = pose
        for _ in range(max(1, round(self.guard_horizon_s / self.dt))):
            wheels = limit_wheel_speeds(wheels, target, wc.max_wheel_speed, wc.max_accel, wc.max_decel, self.dt)
            p = integrate_arc(p, wheels[0], wheels[1], wc.wheelbase, self.dt)
            xs.append(p.x)
            ys.append(p.y)
            hs.append(p.heading)
        clear = footprint_clearance(cmap, self.footprint, np.array(xs), np.array(ys), np.array(hs))
        return bool(clear.min() > self.margin)

    def _free_ahead(self, cmap: ClearanceMap, pose: Pose) -> float:
        """How far [m] the body can go straight ahead before its discs come within the margin."""
        s = np.arange(0.0, 3.0, 0.05)
        x = pose.x + s * math.cos(pose.heading)
        y = pose.y + s * math.sin(pose.heading)
        clear = footprint_clearance(cmap, self.footprint, x, y, np.full_like(s, pose.heading))
        bad = np.nonzero(clear <= self.margin)[0]
        return float(s[bad[0]]) if len(bad) else 3.0

    def _guarded(self, cmap: ClearanceMap, pose: Pose, wanted: tuple[float, float]) -> tuple[float, float]:
        """The footprint guard: the wanted command if its arc stays clear; else turn on the spot (the
        wanted way, then either way), else back off slowly, else stop."""
        v, w = wheels_to_body(*wanted, self.wc.wheelbase)
        if abs(v) < 1e-6 and abs(w) < 1e-6:
            return (0.0, 0.0)
        if self._arc_clear(cmap, pose, v, w):
            return wanted
        turn = 0.5 if w >= 0.0 else -0.5  # [rad/s]
        for v_try, w_try in ((0.0, w if abs(w) > 0.2 else turn), (0.0, -turn), (-0.1, 0.0)):
            if self._arc_clear(cmap, pose, v_try, w_try):
                return body_to_wheels(v_try, w_try, self.wc.wheelbase)
        return (0.0, 0.0)

    def fault(self, reason: str) -> None:
        """A baseline keeps no latch: the benchmark never re-arms one."""

    def rearm(self) -> None:
        self.wheels = (0.0, 0.0)

    def _send(self, wanted: tuple[float, float], mode: Mode, reason: str, t: float) -> StepResult:
        wc = self.wc
        out = limit_wheel_speeds(self.wheels, wanted, wc.max_wheel_speed, wc.max_accel, wc.max_decel, self.dt)
        if not all(math.isfinite(x) for x in out):  # never reached: the limiter returns finite values
            out = (0.0, 0.0)
        self.wheels = out
        v, w = wheels_to_body(*out, wc.wheelbase)
        if abs(v) < 0.02 and abs(w) < 0.05:
            self._still_since = t if self._still_since is None else self._still_since
        else:
            self._still_since = None
        if mode is Mode.STOP or (out[0] == 0.0 and out[1] == 0.0):
            mode = Mode.STOP
        blocked = 0.0 if self._still_since is None else t - self._still_since
        # a baseline has its own limiter and guard: it is the reference wcnav's gate is compared against
        self.last = StepInfo(mode, 0.0, 0.0, v, w, blocked, "", reason, t, source=self.name)
        return StepResult(WheelCommand(out[0], out[1], mode, reason), self.last, StepStatus.RUNNING)


def _goal_brake_speed(pose: Pose, target: tuple[float, float], decel: float) -> float:
    """The largest speed from which the chair still stops on the target [m/s]: sqrt(2 · d · decel)."""
    return math.sqrt(2.0 * max(0.0, math.hypot(target[0] - pose.x, target[1] - pose.y)) * decel)


# ----------------------------------------------------------------------------- DWA


@dataclass(frozen=True)
class DwaParams:
    """The Dynamic Window Approach's parameters (Fox et al. 1997; names after the paper)."""

    v_samples: int = 7  # samples of v in the window
    w_samples: int = 15  # samples of w in the window
    window_s: float = 0.5  # [s] the window holds the speeds reachable in this time
    horizon_s: float = 2.5  # [s] arcs are simulated this far
    sim_dt: float = 0.2  # [s] step along the arcs (at the horizon; longer arcs take as many steps)
    lookahead_m: float = 1.0  # [m] slow arcs are followed until this long ...
    max_horizon_s: float = 8.0  # [s] ... or for this long
    heading_gain: float = 0.6  # α
    clearance_gain: float = 1.0  # β, on dist: the free arc length before a contact
    velocity_gain: float = 0.3  # γ
    progress_gain: float = 0.6  # the goal-distance term of ROS's dwa_local_planner (not in Fox et al.)
    clearance_cap_m: float = 1.0  # [m] a free arc length beyond this scores the same
    margin_m: float = 0.05  # [m] an arc closer than this to an obstacle is a contact
    w_max: float = 1.0  # [rad/s]
    v_reverse: float = 0.2  # [m/s] the fastest backwards speed the window may hold (like ROS min_vel_x = -0.2)
    decel_fraction: float = 0.8  # admissibility and the stop on the target brake at this fraction of max_decel


class DwaController(BaselineController):
    """The Dynamic Window Approach: the best admissible circular arc in the reachable velocity window."""

    name = "dwa"
    guard = False  # every scored arc is already checked for contact

    def __init__(self, params: Params, dwa: DwaParams | None = None) -> None:
        super().__init__(params)
        self.cfg = dwa or DwaParams()
        self.margin = self.cfg.margin_m

    def window(self, v: float, w: float) -> tuple[np.ndarray, np.ndarray]:
        """The (v, w) samples [m/s, rad/s] reachable within ``window_s`` that the wheels can follow (flattened)."""
        c, wc = self.cfg, self.wc
        half_l = wc.wheelbase / 2.0
        v_max = wc.max_wheel_speed
        w_cap = min(c.w_max, v_max / half_l)
        dv_up, dv_down = wc.max_accel * c.window_s, wc.max_decel * c.window_s
        # A wheel's acceleration limit bounds the body's angular acceleration by 2 a / L.
        dw = 2.0 * wc.max_accel / wc.wheelbase * c.window_s
        vs = np.linspace(max(-c.v_reverse, v - dv_down), min(v_max, v + dv_up), c.v_samples)
        ws = np.linspace(max(-w_cap, w - dw), min(w_cap, w + dw), c.w_samples)
        ws = np.union1d(ws, [0.0]) if ws[0] < 0.0 < ws[-1] else ws
        vs = np.union1d(vs, [0.0]) if vs[0] < 0.0 < vs[-1] else vs
        vv, ww = np.meshgrid(vs, ws, indexing="ij")
        vv, ww = vv.ravel(), ww.ravel()
        ok = np.abs(vv) + np.abs(ww) * half_l <= v_max + 1e-9  # both wheels within the cap
        return vv[ok], ww[ok]

    def plan(
        self, cmap: ClearanceMap, pose: Pose, target: tuple[float, float], v: float, w: float, t: float
    ) -> tuple[float, float]:
        c, wc = self.cfg, self.wc
        vs, ws = self.window(v, w)
        if len(vs) == 0:
            return (0.0, 0.0)
        # Each arc is followed for the horizon, or until it is lookahead_m long when that takes longer:
        # a time horizon alone lets a slow arc look free up to the obstacle it creeps towards.
        n_steps = max(1, round(c.horizon_s / c.sim_dt))
        span = np.maximum(c.horizon_s, np.minimum(c.lookahead_m / np.maximum(np.abs(vs), 1e-6), c.max_horizon_s))
        times = span[:, None] * (np.arange(1, n_steps + 1) / n_steps)[None, :]  # (K, S)
        x, y, th = arc_poses(pose, vs, ws, times)
        clear = footprint_clearance(cmap, self.footprint, x, y, th)  # (K, S)
        # Contact: closer than the margin. Once the chair is inside the margin, an arc must lead out (end
        # clearer than now, never closer than now on the way), so slow creeping cannot close the gap.
        now = float(footprint_clearance(cmap, self.footprint, np.array(pose.x), np.array(pose.y), np.array(pose.heading)))
        decel = wc.max_decel * c.decel_fraction
        if now > c.margin_m:
            hit = clear <= c.margin_m
            any_hit = hit.any(axis=1)
            rows = np.arange(len(vs))
            step = span / n_steps
            t_hit = np.where(any_hit, times[rows, np.argmax(hit, axis=1)] - step, np.inf)
            # dist: the arc length before the first contact (Fox et al.'s dist(v, w)); a free arc scores
            # the length it was followed for (a spin on the spot, free, scores the cap)
            free_len = np.where(np.abs(vs) > 1e-6, np.abs(vs) * span, np.inf)
            dist = np.where(any_hit, np.abs(vs) * np.maximum(np.where(any_hit, t_hit, 0.0), 0.0), free_len)
            # admissible: the chair can brake before the contact (Fox et al.: v ≤ sqrt(2 · dist · decel)),
            # contact not within the next step, and a turn on the spot must not touch at all (the rear's
            # swing has no braking distance)
            admissible = (vs**2 <= 2.0 * decel * np.where(any_hit, dist, np.inf)) & (t_hit > 0.0)
            admissible &= ~(any_hit & (np.abs(vs) < 1e-6))
        else:
            admissible = (clear.min(axis=1) >= now - 1e-3) & (clear[:, -1] > now + 0.01)
            dist = np.where(admissible, np.inf, 0.0)
        # Standing still is the fallback when nothing else is admissible, never a choice: a DWA that
        # may choose to stand still stops for good in front of any obstacle on the line to the target.
        admissible &= (np.abs(vs) > 1e-6) | (np.abs(ws) > 1e-6)
        if not admissible.any():
            return (0.0, 0.0)
        # The run ends on the target, so each arc is scored where it comes closest to it (its end when
        # it does not pass the target): heading there, and the progress made up to there.
        d_arc = np.hypot(target[0] - x, target[1] - y)
        k_end = np.argmin(d_arc, axis=1)
        rows = np.arange(len(vs))
        x_e, y_e, th_e, d_end = x[rows, k_end], y[rows, k_end], th[rows, k_end], d_arc[rows, k_end]
        # heading: the angle between the chair's heading there and the direction to the target
        bearing = np.arctan2(target[1] - y_e, target[0] - x_e)
        err = np.abs(np.angle(np.exp(1j * (bearing - th_e))))
        heading = np.where(d_end < 0.05, 1.0, 1.0 - err / math.pi)
        clearance = np.minimum(dist, c.clearance_cap_m)
        velocity = vs / max(wc.max_wheel_speed, 1e-9)
        # progress: how much nearer the target the arc comes, per the most any arc of the horizon could gain
        d0 = math.hypot(target[0] - pose.x, target[1] - pose.y)
        progress = (d0 - d_end) / max(wc.max_wheel_speed * c.horizon_s, 1e-9)
        score = (
            c.heading_gain * heading
            + c.clearance_gain * clearance / c.clearance_cap_m
            + c.velocity_gain * velocity
            + c.progress_gain * progress
        )
        score = np.where(admissible, score, -np.inf)
        k = int(np.argmax(score))
        v_best, w_best = float(vs[k]), float(ws[k])
        v_best = min(v_best, _goal_brake_speed(pose, target, wc.max_decel * c.decel_fraction))
        return body_to_wheels(v_best, w_best, wc.wheelbase)


# ----------------------------------------------------------------------------- APF


@dataclass(frozen=True)
class ApfParams:
    """The artificial potential field's parameters (Khatib 1986, planar, for a differential drive)."""

    k_att: float = 1.0  # attractive gain [1/m] (quadratic within att_radius_m, conic beyond)
    att_radius_m: float = 1.0  # [m]
    k_rep: float = 0.15  # repulsive gain [m²]
    influence_m: float = 0.8  # d0 [m]: points farther than this from the body do not repel
    k_w: float = 1.5  # turn rate per radian of heading error [1/s]
    w_max: float = 1.0  # [rad/s]
    margin_m: float = 0.03  # [m] the guard's clearance
    decel_fraction: float = 0.8  # the braking law uses this fraction of max_decel
    vortex_gain: float = 1.0  # tangential part of the repulsion, per unit of its radial part
    time_to_contact_s: float = 1.5  # [s] the speed never brings the free distance ahead closer than this


class ApfController(BaselineController):
    """The artificial potential field: steer along attraction to the target plus repulsion from points."""

    name = "apf"

    def __init__(self, params: Params, apf: ApfParams | None = None) -> None:
        super().__init__(params)
        self.cfg = apf or ApfParams()
        self.margin = self.cfg.margin_m
        self._points = np.zeros((0, 2))

    def _obstacle_points(self, observation: Observation, pose: Pose, t: float) -> np.ndarray:
        self._points = super()._obstacle_points(observation, pose, t)
        return self._points

    def force(self, pose: Pose, target: tuple[float, float]) -> tuple[float, float]:
        """The total force (Fx, Fy) in the world frame at the chair's pose."""
        c = self.cfg
        gx, gy = target[0] - pose.x, target[1] - pose.y
        dg = math.hypot(gx, gy)
        # quadratic potential near the target, conic (constant pull) beyond att_radius
        scale = c.k_att if dg <= c.att_radius_m else c.k_att * c.att_radius_m / dg
        fx, fy = scale * gx, scale * gy
        pts = self._points
        if len(pts):
            # distance from each point to the body box, and the direction from the box's nearest point
            ch, sh = math.cos(pose.heading), math.sin(pose.heading)
            rx, ry = pts[:, 0] - pose.x, pts[:, 1] - pose.y
            bx, by = ch * rx + sh * ry, -sh * rx + ch * ry  # body frame
            fp = self.footprint
            nx = np.clip(bx, -fp.rear, fp.front)
            ny = np.clip(by, -fp.half_width, fp.half_width)
            ex, ey = bx - nx, by - ny
            d_raw = np.hypot(ex, ey)
            d = np.maximum(d_raw, 0.02)
            near = d < c.influence_m
            if near.any():
                d_n = d[near]
                # push away from the point, along the line from it to the box (inside: straight back)
                ux_b = np.where(d_raw[near] > 1e-6, -ex[near] / np.maximum(d_raw[near], 1e-6), -np.sign(bx[near]))
                uy_b = np.where(d_raw[near] > 1e-6, -ey[near] / np.maximum(d_raw[near], 1e-6), 0.0)
                ux, uy = ch * ux_b - sh * uy_b, sh * ux_b + ch * uy_b
                mag = c.k_rep * (1.0 / d_n - 1.0 / c.influence_m) / d_n**2
                # Each point stands for a voxel of surface: normalise by the count so that a dense wall
                # and a sparse one push alike (otherwise the gain depends on the sensor's resolution).
                weight = 1.0 / max(1.0, math.sqrt(near.sum()))
                rx_f, ry_f = weight * float(np.sum(mag * ux)), weight * float(np.sum(mag * uy))
                # Vortex field (De Luca & Oriolo 1994): a tangential part turns the chair round an
                # obstacle on the line to the target, where plain repulsion and attraction cancel.
                # It circulates towards the side the target lies on (left when straight behind it).
                side = 1.0 if gx * ry_f - gy * rx_f <= 0.0 else -1.0
                fx += rx_f - side * c.vortex_gain * ry_f
                fy += ry_f + side * c.vortex_gain * rx_f
        return fx, fy

    def plan(
        self, cmap: ClearanceMap, pose: Pose, target: tuple[float, float], v: float, w: float, t: float
    ) -> tuple[float, float]:
        c, wc = self.cfg, self.wc
        fx, fy = self.force(pose, target)
        if math.hypot(fx, fy) < 1e-9:
            return (0.0, 0.0)
        err = wrap_angle(math.atan2(fy, fx) - pose.heading)
        w_cmd = max(-c.w_max, min(c.w_max, c.k_w * err))
        # speed: along the force when facing it, and never faster than the chair can brake within the
        # free distance straight ahead (the clearance map's distance from the front disc)
        decel = wc.max_decel * c.decel_fraction
        ahead = self._free_ahead(cmap, pose)
        v_cmd = wc.max_wheel_speed * max(0.0, math.cos(err)) ** 2
        free = max(0.0, ahead - c.margin_m)
        v_cmd = min(v_cmd, math.sqrt(2.0 * decel * free), free / c.time_to_contact_s, _goal_brake_speed(pose, target, decel))
        return body_to_wheels(v_cmd, w_cmd, wc.wheelbase)

# ----------------------------------------------------------------------------- VFH+


@dataclass(frozen=True)
class VfhParams:
    """VFH+'s parameters (Ulrich & Borenstein 1998; names after the paper)."""

    sector_deg: float = 5.0  # α
    window_m: float = 3.0  # radius of the active window [m]
    safety_m: float = 0.08  # d_s, added to the body's half width for the enlargement angle [m]
    tau_low: float = 0.3  # binary histogram thresholds (hysteresis), on magnitudes a - b d² with a = 1
    tau_high: float = 0.6
    wide_valley_sectors: int = 16  # s_max
    mu_target: float = 5.0  # μ1
    mu_heading: float = 2.0  # μ2
    mu_previous: float = 2.0  # μ3
    k_w: float = 1.5  # turn rate per radian of heading error [1/s]
    w_max: float = 1.0  # [rad/s]
    margin_m: float = 0.03  # [m] the guard's clearance
    decel_fraction: float = 0.8
    h_m: float = 3.0  # the speed falls to zero as the heading sector's smoothed magnitude reaches h_m


class VfhController(BaselineController):
    """VFH+: the candidate direction of least cost among the free valleys of a masked polar histogram."""

    name = "vfh"

    def __init__(self, params: Params, vfh: VfhParams | None = None) -> None:
        super().__init__(params)
        self.cfg = vfh or VfhParams()
        self.margin = self.cfg.margin_m
        self.n_sectors = round(360.0 / self.cfg.sector_deg)
        self._binary = np.zeros(self.n_sectors, dtype=bool)
        self._previous: float | None = None  # previous chosen direction [rad, world]
        self._points = np.zeros((0, 2))

    def _obstacle_points(self, observation: Observation, pose: Pose, t: float) -> np.ndarray:
        self._points = super()._obstacle_points(observation, pose, t)
        return self._points

    def histogram(self, pose: Pose) -> np.ndarray:
        """The primary polar histogram H^p (n_sectors,), sector k covering world angles [k α, (k+1) α)."""
        c = self.cfg
        h = np.zeros(self.n_sectors)
        pts = self._points
        if not len(pts):
            return h
        dx, dy = pts[:, 0] - pose.x, pts[:, 1] - pose.y
        d = np.hypot(dx, dy)
        keep = (d < c.window_m) & (d > 1e-3)
        if not keep.any():
            return h
        dx, dy, d = dx[keep], dy[keep], d[keep]
        beta = np.mod(np.arctan2(dy, dx), 2 * math.pi)
        r = self.wc.width / 2.0 + c.safety_m
        gamma = np.arcsin(np.clip(r / np.maximum(d, r), 0.0, 1.0))  # enlargement angle
        mag = 1.0 - (d / c.window_m) ** 2  # a - b d² with a = 1, b = 1 / window²
        alpha = math.radians(c.sector_deg)
        centers = (np.arange(self.n_sectors) + 0.5) * alpha
        # a point adds to every sector whose centre lies within its enlargement angle
        diff = np.abs(np.angle(np.exp(1j * (centers[None, :] - beta[:, None]))))
        inside = diff <= gamma[:, None]
        h = (inside * mag[:, None]).sum(axis=0)
        # Each memory voxel is a point of surface: scale by the voxel size so the thresholds do not
        # depend on the memory's resolution (a 5 cm voxel counts 1).
        return h * (self.params.dvz.memory_voxel / 0.05)

    def plan(
        self, cmap: ClearanceMap, pose: Pose, target: tuple[float, float], v: float, w: float, t: float
    ) -> tuple[float, float]:
        c, wc = self.cfg, self.wc
        hp = self.histogram(pose)
        # binary histogram with hysteresis
        binary = np.where(hp > c.tau_high, True, np.where(hp < c.tau_low, False, self._binary))
        self._binary = binary
        # masked histogram: a differential drive turns on the spot, so the turning-radius mask only blocks
        # sectors behind an obstacle beside the chair when moving fast; with r = v / w_max:
        masked = binary.copy()
        r_turn = abs(v) / c.w_max if c.w_max > 0 else 0.0
        if r_turn > 0.05 and len(self._points):
            masked |= self._turn_mask(pose, r_turn)
        free = ~masked
        alpha = math.radians(c.sector_deg)
        k_target = int(np.mod(math.atan2(target[1] - pose.y, target[0] - pose.x), 2 * math.pi) // alpha)
        k_heading = int(np.mod(pose.heading, 2 * math.pi) // alpha) % self.n_sectors
        if not free.any():
            return (0.0, 0.0)
        candidates = self._candidates(free, k_target)
        k_prev = k_heading if self._previous is None else int(np.mod(self._previous, 2 * math.pi) // alpha)
        n = self.n_sectors

        def delta(a: int, b: int) -> int:
            d = abs(a - b) % n
            return min(d, n - d)

        costs = [c.mu_target * delta(k, k_target) + c.mu_heading * delta(k, k_heading) + c.mu_previous * delta(k, k_prev) for k in candidates]
        k_best = candidates[int(np.argmin(costs))]
        direction = (k_best + 0.5) * alpha
        if k_best == k_target:
            direction = math.atan2(target[1] - pose.y, target[0] - pose.x)
        self._previous = direction
        err = wrap_angle(direction - pose.heading)
        w_cmd = max(-c.w_max, min(c.w_max, c.k_w * err))
        h_c = float(hp[k_heading])
        decel = wc.max_decel * c.decel_fraction
        v_cmd = wc.max_wheel_speed * (1.0 - min(h_c, c.h_m) / c.h_m) * max(0.0, math.cos(err)) ** 2
        v_cmd *= 1.0 - abs(w_cmd) / (2.0 * c.w_max)  # slow down in tight turns (VFH+'s speed law)
        free = max(0.0, self._free_ahead(cmap, pose) - c.margin_m)
        v_cmd = min(v_cmd, math.sqrt(2.0 * decel * free), _goal_brake_speed(pose, target, decel))
        return body_to_wheels(v_cmd, w_cmd, wc.wheelbase)

    def _turn_mask(self, pose: Pose, r_turn: float) -> np.ndarray:
        """Sectors blocked by an obstacle inside the left or right turning circle (VFH+'s masked histogram)."""
        c = self.cfg
        pts = self._points
        ch, sh = math.cos(pose.heading), math.sin(pose.heading)
        dx, dy = pts[:, 0] - pose.x, pts[:, 1] - pose.y
        lx, ly = ch * dx + sh * dy, -sh * dx + ch * dy  # body frame
        r_s = self.wc.width / 2.0 + c.safety_m
        d = np.hypot(lx, ly)
        near = d < c.window_m
        left_block = near & (np.hypot(lx, ly - r_turn) < r_turn + r_s)
        right_block = near & (np.hypot(lx, ly + r_turn) < r_turn + r_s)
        alpha = math.radians(c.sector_deg)
        beta = np.arctan2(ly, lx)  # body-frame bearing
        phi_left = float(beta[left_block & (beta > 0)].min()) if (left_block & (beta > 0)).any() else math.pi
        phi_right = float(beta[right_block & (beta < 0)].max()) if (right_block & (beta < 0)).any() else -math.pi
        rel = np.angle(np.exp(1j * ((np.arange(self.n_sectors) + 0.5) * alpha - pose.heading)))
        return (rel > phi_left) | (rel < phi_right)

    def _candidates(self, free: np.ndarray, k_target: int) -> list[int]:
        """Candidate sectors: each valley's edges (offset s_max/2 into a wide valley) and the target's, if free."""
        n, s_max = self.n_sectors, self.cfg.wide_valley_sectors
        if free.all():
            return [k_target]
        out: list[int] = []
        # rotate so that the array starts at an occupied sector: valleys never wrap then
        start = int(np.argmin(free))
        rolled = np.roll(free, -start)
        k = 0
        while k < n:
            if not rolled[k]:
                k += 1
                continue
            j = k
            while j < n and rolled[j]:
                j += 1
            lo, hi = (k + start) % n, (j - 1 + start) % n
            width = j - k
            if width > s_max:
                out += [(lo + s_max // 2) % n, (hi - s_max // 2) % n]
                if free[k_target % n] and any((k + start + i) % n == k_target for i in range(width)):
                    out.append(k_target % n)
            else:
                out.append((lo + width // 2) % n)
            k = j
        return out


# ----------------------------------------------------------------------------- registry

BASELINES: dict[str, type[BaselineController]] = {"dwa": DwaController, "apf": ApfController, "vfh": VfhController}


def baseline_names() -> tuple[str, ...]:
    return tuple(BASELINES)


@dataclass
class BaselineFactory:
    """A picklable ``controller_factory(params)`` for :func:`wcnav_core.sim.loop.simulate`."""

    name: str
    kwargs: dict[str, Any] = field(default_factory=dict)

    def __call__(self, params: Params) -> BaselineController:
        try:
            cls = BASELINES[self.name]
        except KeyError:
            raise ValueError(f"unknown baseline {self.name!r} (known: {', '.join(BASELINES)})") from None
        return cls(params, **self.kwargs)
