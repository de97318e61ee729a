"""The safety gate (DESIGN.md, "Safety rules"): the one door to the wheels.

Everything upstream - the FLC, the DVZ law, the planner's waypoints and its recoveries - only *proposes*
(:class:`Proposal`). The gate is the only place that limits a command (speed and acceleration), the only
holder of the command sent last, and the only judge of whether a command is safe:

* each candidate is first limited from the command sent last (what the wheels would really be told);
* it is then rolled forward: held for the latency budget (the frame's age + one control period +
  ``wheelchair.latency_s``), then braked at ``wheelchair.stop_decel`` to a standstill on the same
  curvature. Braking both wheels in proportion keeps the arc, so the swept path is the constant-(V, w) arc
  over an *effective* duration latency + t_brake / 2 (:func:`rollout_duration`);
* the body box grown by ``supervisor.safety_margin`` is swept along that arc against every obstacle point
  the world model hands it (drop-off and no-return markers at z = 0 included: perception puts them on the
  floor, and they block like any solid), and, in real time, against each moving track's predicted footprint
  (constant velocity, grown with its uncertainty): no closer than standing still would leave it;
* driving (|V| above a crawl) must keep the body's outline over known floor for the whole roll-out; a turn on
  the spot (or a crawl about a centre under the body, :func:`is_spot_turn`) must not sweep it over doubted
  floor (behind where the chair was set down, or before a drop-off first seen where the floor's view begins:
  floor never seen at floor level; or hidden behind what a frame saw and not shown since: the side of a ball or
  a pole no frame showed).

A stop is always allowed, at once. Candidates are tried in the order given; the first safe one is sent.

The ride (issue 17) is shaped here too, never at the cost of a safe command: each candidate is first tried
*smoothed* - in the comfort and brisk profiles, the goal tracker's (FLC mode) speeding up along a jerk-limited
profile (:func:`jerk_limited_speed`), and, while the chair rolls forward, a forward turn pivoting on its inner
wheel rather than running it backwards - then, if that is not safe, as limited only. Slowing down is never
smoothed: braking is as asked, at up to max_decel, and a stop is immediate.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..config import Params, WheelchairParams
from ..kinematics import body_to_wheels, limit_wheel_speeds, wheels_to_body
from ..types import Mode

V_STOPPED = 0.02  # [m/s] below this (and |w| below W_STOPPED) the chair counts as stopped
W_STOPPED = 0.05  # [rad/s]


@dataclass(frozen=True)
class RideProfile:
    """How a ride profile shapes speeding up: the share of ``wheelchair.max_accel`` it uses and the jerk [m/s³]
    of the forward speed's profile (None: not shaped, the limiter alone). Braking (max_decel, stop_decel) is
    not the profile's."""

    accel_share: float
    jerk: float | None


#: ``supervisor.profile`` -> its shaping. A seated person's comfort in fore-aft motion falls off above about
#: 1 m/s² and 2 m/s³; ``comfort`` stays well inside both, ``brisk`` keeps the chair's full acceleration with
#: a jerk limit. ``normal`` is, for now, the limiter alone (the chair's max_accel, as before profiles): the
#: shaped ride changed the outcome of three trap worlds (a door off the straight line, a walled-in target, a
#: hole in a corridor) from reached / no route to blocked, so it stays the person's choice until it does not.
RIDE_PROFILES: dict[str, RideProfile] = {
    "comfort": RideProfile(0.5, 0.8),
    "normal": RideProfile(1.0, None),
    "brisk": RideProfile(1.0, 4.0),
}


def jerk_limited_speed(v_prev: float, a_prev: float, v_goal: float, a_max: float, jerk: float, dt: float
                       ) -> tuple[float, float]:
    """One control period of a jerk-limited approach of the speed ``v_goal`` [m/s] from ``v_prev`` with
    acceleration ``a_prev`` [m/s²]: the acceleration changes by at most ``jerk`` * dt, stays within
    ``a_max``, and eases off so that it is about zero when the goal is reached (the time-optimal profile
    of a velocity target under acceleration and jerk bounds: the largest acceleration a with
    a² / (2 jerk) + a dt / 2 <= |v_goal - v|). It never moves away from the goal (an acceleration opposite to the
    way the goal lies is dropped at once) and never past it. Returns (speed, acceleration)."""
    dv = v_goal - v_prev
    if dv == 0.0 or dt <= 0.0 or jerk <= 0.0:
        return v_goal, 0.0
    # easing a off to zero in steps of jerk * dt from a covers a^2 / (2 jerk) + a dt / 2 (the discrete sum)
    a_land = jerk * (math.sqrt(0.25 * dt * dt + 2.0 * abs(dv) / jerk) - 0.5 * dt)
    a_want = math.copysign(min(abs(dv) / dt, a_max, a_land), dv)
    a = min(max(a_want, a_prev - jerk * dt), a_prev + jerk * dt)
    if a * dv < 0.0:
        a = 0.0
    v = v_prev + a * dt
    if (v - v_goal) * dv > 0.0:
        return v_goal, dv / dt
    return v, a


def is_spot_turn(v: float, w: float, wc: WheelchairParams) -> bool:
    """Whether (V [m/s], w [rad/s]) turns like a turn on the spot: slower than a crawl, or about a centre under the
    body (radius |V / w| within half its width), where the sides and the rear swing over floor beside and behind
    the chair that the view ahead does not show. (A door wall passed at 5 cm on the chair's side, its far face never
    in view, was swung into by a 0.05 m/s arc of 0.1 m radius: a crawl the rule for turns did not count as one.)"""
    return abs(v) < V_STOPPED or abs(v) < 0.5 * wc.width * abs(w)


def no_wheel_back(wheels: tuple[float, float], v_sent: float) -> tuple[float, float]:
    """While the chair rolls forward (the command sent last has V >= V_STOPPED), neither wheel is commanded
    backwards: a wheel that would be is held at zero (the turn pivots on it). From standstill, or backing, the
    command is unchanged."""
    if v_sent < V_STOPPED:
        return wheels
    return max(wheels[0], 0.0), max(wheels[1], 0.0)


@dataclass(frozen=True)
class Proposal:
    """A body-velocity command somebody would like sent: V [m/s], w [rad/s], why, and who proposed it."""

    v: float
    w: float
    reason: str
    mode: Mode = Mode.FLC
    source: str = "reactive"  # reactive | recovery | backoff | ...: which proposer (StepInfo.source)

    @property
    def is_motion(self) -> bool:
        return abs(self.v) >= V_STOPPED or abs(self.w) >= W_STOPPED


@dataclass(frozen=True)
class MovingObstacle:
    """A tracked moving obstacle for the gate: its points (M, 2) [m] in the wheelchair frame now and its velocity
    (2,) [m/s] along the chair's axes. The gate predicts it at constant velocity over the roll-out, its footprint
    grown by ``supervisor.track_uncertainty`` [m/s] times the time ahead."""

    points: np.ndarray
    velocity: tuple[float, float]


@dataclass(frozen=True)
class GateScene:
    """What one tick's candidates are checked against, in the wheelchair frame of this tick's pose.

    ``points``: obstacle points (N, 3) [m] between the floor (z = 0: drop-off markers) and the body's top,
    moving tracks' predicted positions already added. ``over_known_floor(v, w, duration_s)``: whether the
    body's outline stays over floor the world model knows while driving that arc (None: not checked).
    ``over_doubted_floor(v, w, duration_s)``: whether a turn on the spot (:func:`is_spot_turn`) would sweep the
    body over floor the world model doubts (behind the start, before a drop-off, hidden behind what a frame saw;
    None: not checked);
    a turn is not held to known floor: its front corners sweep floor beside the chair the 57° view cannot show.
    ``frame_age_s``: how old the newest frame is (it adds to the latency). ``forward_allowed``: False while
    the view is filled by something too near to measure (turns and stops only)."""

    points: np.ndarray
    over_known_floor: Callable[[float, float, float], bool] | None = None
    over_doubted_floor: Callable[[float, float, float], bool] | None = None
    frame_age_s: float = 0.0
    forward_allowed: bool = True
    moving: tuple[MovingObstacle, ...] = ()


@dataclass(frozen=True)
class GateDecision:
    """What the gate sent: wheel speeds [m/s], the body velocity they make, the proposal taken (None: a stop)
    and why."""

    v_left: float
    v_right: float
    v: float
    w: float
    proposal: Proposal | None
    reason: str

    @property
    def is_stop(self) -> bool:
        return self.v_left == 0.0 and self.v_right == 0.0


def limit_command(prev: tuple[float, float], wanted: tuple[float, float], wc: WheelchairParams, dt: float) -> tuple[float, float]:
    """The wheel speeds a request would really be sent as: an exact stop (0, 0), or a non-finite request
    (treated as a stop), passes at once; anything else is limited to |v| <= max_wheel_speed and to
    max_accel/max_decel from ``prev`` (``kinematics.limit_wheel_speeds``, which keeps the curvature).
    Always finite."""
    wl, wr = wanted
    if not (math.isfinite(wl) and math.isfinite(wr)) or (wl == 0.0 and wr == 0.0):
        return 0.0, 0.0
    if not math.isfinite(dt) or dt <= 0.0:
        return 0.0, 0.0
    pl, pr = prev
    if not (math.isfinite(pl) and math.isfinite(pr)):
        pl, pr = 0.0, 0.0
    out = limit_wheel_speeds((pl, pr), (wl, wr), wc.max_wheel_speed, wc.max_accel, wc.max_decel, dt)
    if not (math.isfinite(out[0]) and math.isfinite(out[1])):  # pragma: no cover - defensive
        return 0.0, 0.0
    return out


def rollout_duration(v_left: float, v_right: float, wc: WheelchairParams, latency_s: float) -> float:
    """The effective duration [s] of the roll-out of wheel speeds (v_left, v_right): held for ``latency_s``,
    then both wheels braked at ``stop_decel`` in proportion (the faster one takes t_b = max|v| / stop_decel),
    which keeps the curvature. Along the arc the chair then covers what the constant command covers in
    latency_s + t_b / 2."""
    t_brake = max(abs(v_left), abs(v_right)) / wc.stop_decel
    return latency_s + 0.5 * t_brake


def _outside(local: np.ndarray, wc: WheelchairParams) -> np.ndarray:
    """Signed 2D box distance proxy: > 0 outside the footprint, max of the per-axis excesses [m]."""
    ex = np.maximum(-wc.axle_from_rear - local[..., 0], local[..., 0] - wc.front)
    ey = np.abs(local[..., 1]) - 0.5 * wc.width
    return np.maximum(ex, ey)


def _arc_samples(v: float, w: float, duration_s: float, step_m: float = 0.04, step_rad: float = 0.06,
                 min_steps: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses (tx, ty, heading) along the constant (V, w) arc from the origin, at most ``step_m`` of travel and
    ``step_rad`` of turn apart (finely enough that no body point jumps a thin pole), the end included."""
    n = max(min_steps, math.ceil(abs(v) * duration_s / step_m), math.ceil(abs(w) * duration_s / step_rad))
    ts = np.linspace(duration_s / n, duration_s, n)
    a = w * ts
    if abs(w) < 1e-9:
        return v * ts, np.zeros_like(ts), a
    r = v / w
    return r * np.sin(a), r * (1.0 - np.cos(a)), a


def swept_footprint_blocked(v: float, w: float, points_body: np.ndarray, wc: WheelchairParams, duration_s: float,
                            margin: float) -> bool:
    """Would driving at (V [m/s], w [rad/s]) for ``duration_s`` bring the body box, grown by ``margin``,
    onto an obstacle point (N, 3, wheelchair frame, z between the floor and the body's top), or a point
    already within the margin closer? A point the body already overlaps or grazes may be left (it only
    counts when the motion brings the body nearer), so a chair that stopped close can still leave.
    Turning in place swings the rear, so the whole box is swept, not only the front."""
    if points_body.size == 0 or (v == 0.0 and w == 0.0) or duration_s <= 0.0:
        return False
    p = points_body
    reach = math.hypot(max(wc.front, wc.axle_from_rear), 0.5 * wc.width) + margin + abs(v) * duration_s
    p = p[np.abs(p[:, 0]) <= reach]
    p = p[np.hypot(p[:, 0], p[:, 1]) <= reach]
    if p.size == 0:
        return False
    tx, ty, a = _arc_samples(v, w, duration_s)
    c, s = np.cos(a)[:, None], np.sin(a)[:, None]
    dx = p[None, :, 0] - tx[:, None]
    dy = p[None, :, 1] - ty[:, None]
    local = np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)
    s_k = _outside(local, wc).min(axis=0)
    s_0 = _outside(p[:, :2], wc)
    return bool(np.any((s_k < margin) & (s_k < s_0 - 1e-4)))


def turn_room_blocked(v: float, w: float, points_body: np.ndarray, wc: WheelchairParams, duration_s: float,
                      margin: float) -> bool:
    """Would driving forward at (V, w) for ``duration_s`` bring a point ahead of the bumper (N, 3, wheelchair
    frame) inside the circle the front corners sweep when turning on the spot (radius hypot(front, width/2)
    + margin about the axle)? Then the chair could neither go on nor turn away: it must stop before. Only
    points that come closer to the axle count, so a chair already that close may still leave."""
    if v <= 0.0 or points_body.size == 0:
        return False
    half = 0.5 * wc.width
    radius = math.hypot(wc.front, half) + margin
    p = points_body[np.hypot(points_body[:, 0], points_body[:, 1]) <= radius + abs(v) * duration_s]
    if p.size == 0:
        return False
    a = w * duration_s
    if abs(w) < 1e-9:
        tx, ty = v * duration_s, 0.0
    else:
        tx, ty = v / w * math.sin(a), v / w * (1.0 - math.cos(a))
    c, s = math.cos(a), math.sin(a)
    dx, dy = p[:, 0] - tx, p[:, 1] - ty
    x, y = c * dx + s * dy, -s * dx + c * dy
    r_now = np.hypot(p[:, 0], p[:, 1])
    r_new = np.hypot(x, y)
    bad = (x > wc.front - 0.02) & (np.abs(y) <= half + margin) & (r_new < radius) & (r_new < r_now - 1e-4)
    return bool(bad.any())


def mover_clearances(v: float, w: float, movers: Sequence[MovingObstacle], wc: WheelchairParams, hold_s: float,
                     uncertainty: float, standing_s: float = 0.0, step_s: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Per moving obstacle, per time step: the body's clearance [m] (box distance proxy) from its predicted
    footprint along the roll-out of (V, w) - held for ``hold_s``, braked at stop_decel on the same arc, in real
    time, then standing where it stopped for ``standing_s`` more - and, at the same times, standing still now.
    Each obstacle walks on at its velocity, its footprint grown by ``uncertainty`` [m/s] times the time ahead.
    Returns two arrays (n_movers, n_steps); an obstacle with no points gives +inf rows."""
    wl, wr = body_to_wheels(v, w, wc.wheelbase)
    t_b = max(abs(wl), abs(wr)) / wc.stop_decel
    total = hold_s + t_b
    end = total + max(standing_s, 0.0)
    n = max(4, math.ceil(end / step_s))
    ts = np.linspace(end / n, end, n)
    # the arc parameter: the constant command's time until the braking starts, then slowing linearly to zero
    # (and staying where it stopped after ``total``)
    over = np.clip(ts - hold_s, 0.0, t_b)
    s_eff = np.minimum(ts, hold_s) + over - (over * over / (2.0 * t_b) if t_b > 0.0 else 0.0)
    a = w * s_eff
    if abs(w) < 1e-9:
        tx, ty = v * s_eff, np.zeros_like(s_eff)
    else:
        tx, ty = v / w * np.sin(a), v / w * (1.0 - np.cos(a))
    c, s = np.cos(a)[:, None], np.sin(a)[:, None]
    grow = uncertainty * ts[:, None]
    moving_out = np.full((len(movers), n), np.inf)
    standing_out = np.full((len(movers), n), np.inf)
    for k, m in enumerate(movers):
        p = np.asarray(m.points, dtype=float).reshape(-1, 2)
        if not len(p):
            continue
        qx = p[None, :, 0] + m.velocity[0] * ts[:, None]
        qy = p[None, :, 1] + m.velocity[1] * ts[:, None]
        dx, dy = qx - tx[:, None], qy - ty[:, None]
        moving_out[k] = (_outside(np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1), wc) - grow).min(axis=1)
        standing_out[k] = (_outside(np.stack([qx, qy], axis=-1), wc) - grow).min(axis=1)
    return moving_out, standing_out


def moving_blocked(v: float, w: float, movers: Sequence[MovingObstacle], wc: WheelchairParams, latency_s: float,
                   margin: float, uncertainty: float, step_s: float = 0.05, standing_s: float = 0.0) -> bool:
    """Would the roll-out of (V, w) (:func:`mover_clearances`, held for ``latency_s``) bring the body, grown by
    ``margin``, nearer a moving obstacle's predicted footprint than standing still would, and within the margin?

    Standing still is the reference: a walker who walks into a chair that stopped is not the chair's doing, and
    a motion that gets out of the way is let through. The standing time after the roll-out is what keeps the
    chair from driving into a walker's way: a motion that is clear while it lasts but leaves the chair standing
    where the walker will be a second later is the chair's doing too (it is the walker's way it drove into)."""
    if not movers or (v == 0.0 and w == 0.0):
        return False
    moving, standing = mover_clearances(v, w, movers, wc, latency_s, uncertainty, standing_s, step_s)
    return bool(np.any((moving < margin) & (moving < standing - 1e-4)))


def gate_points(points_body: np.ndarray, wc: WheelchairParams) -> np.ndarray:
    """The points the gate checks: between the floor (z = 0, where perception puts drop-off and no-return
    markers) and the body's top; non-finite points dropped."""
    p = np.asarray(points_body, dtype=float).reshape(-1, 3)
    keep = (p[:, 2] >= 0.0) & (p[:, 2] <= wc.height) & np.isfinite(p).all(axis=1)
    return p[keep]


class SafetyGate:
    """The one door to the wheels: limits, rolls forward and checks every candidate; holds the last command.

    Nobody else limits a command or remembers what was sent: :attr:`last_sent` is read-only, and only
    :meth:`decide` and :meth:`stop` change it."""

    def __init__(self, params: Params) -> None:
        self.params = params
        self._prev: tuple[float, float] = (0.0, 0.0)
        self._accel = 0.0  # [m/s²] the forward acceleration of the command sent last (the ride profile's state)
        self.profile = RIDE_PROFILES[params.supervisor.profile]
        # the limiter is the chair's own in every profile (turns on the spot, avoidance, braking); the goal
        # tracker's speeding up follows the profile's share of that acceleration
        self._cruise_accel = params.wheelchair.max_accel * self.profile.accel_share

    @property
    def last_sent(self) -> tuple[float, float]:
        """The wheel speeds [m/s] of the command sent last."""
        return self._prev

    @property
    def last_body(self) -> tuple[float, float]:
        """(V [m/s], w [rad/s]) of the command sent last."""
        return wheels_to_body(self._prev[0], self._prev[1], self.params.wheelchair.wheelbase)

    def reset(self) -> None:
        """Forget the last command (Re-arm: the chair is standing, a new run starts from rest)."""
        self._prev = (0.0, 0.0)
        self._accel = 0.0

    def stop(self, reason: str) -> GateDecision:
        """A stop: always allowed, at once, never rate-limited."""
        self._prev = (0.0, 0.0)
        self._accel = 0.0
        return GateDecision(0.0, 0.0, 0.0, 0.0, None, reason)

    def limited(self, v: float, w: float, dt: float) -> tuple[float, float]:
        """The body velocity (V, w) that proposing (v, w) now would really send (limits from the last command)."""
        wb = self.params.wheelchair.wheelbase
        out = limit_command(self._prev, body_to_wheels(v, w, wb), self.params.wheelchair, dt)
        return wheels_to_body(out[0], out[1], wb)

    def _shaped(self, wanted: tuple[float, float], dt: float, gentle: bool = True) -> list[tuple[float, float]]:
        """The wheel speeds to try for a wanted command, smoothest first: the limited command with its forward
        speed on the jerk-limited profile and no wheel backwards while rolling forward; the limited command with
        no wheel backwards; the limited command (what braking hardest allows), always last. Duplicates dropped.
        Only speeding up is smoothed: slowing down is as asked (easing off a proposer's braking, the FLC's
        slowing into a turn past an obstacle as much as the avoidance law's, cost a quarter of the clearance).
        ``gentle`` False (the avoidance law, its creeps and turns; the normal profile): the limited command
        alone. Beside obstacles each tick's proposal differs, and a profile begun afresh every tick held the chair
        to a crawl until it counted as blocked; a turn held to a pivot turned too little to get out of a trap."""
        lim = self.params.wheelchair
        raw = limit_command(self._prev, wanted, lim, dt)
        if not gentle or self.profile.jerk is None:
            return [raw]
        wb = lim.wheelbase
        v_sent = self.last_body[0]
        # the profile aims at the speed asked for (capped like the limiter caps it), not at this tick's limited
        # step, and never goes beyond that step
        peak = max(abs(wanted[0]), abs(wanted[1]))
        k = min(1.0, lim.max_wheel_speed / peak) if math.isfinite(peak) and peak > 0.0 else 0.0
        v_goal = 0.5 * (wanted[0] + wanted[1]) * k
        # a forward command with a wheel backwards pivots on that wheel instead; a turn on the spot (or backing)
        # asked for while rolling is left to the limiter, which brakes the forward speed through zero on its way
        kept = no_wheel_back(raw, v_sent) if v_goal >= V_STOPPED else raw
        v_raw, w_raw = wheels_to_body(kept[0], kept[1], wb)
        if abs(v_goal) > abs(v_sent) and v_goal * v_sent >= 0.0:
            v_s, _ = jerk_limited_speed(v_sent, self._accel, v_goal, self._cruise_accel, self.profile.jerk, dt)
            v_s = min(max(v_s, min(v_sent, v_raw)), max(v_sent, v_raw))
        else:
            v_s = v_raw
        # the curvature is kept while the smoothed speed is a motion: the turn follows the speed
        w_s = w_raw * (v_s / v_raw) if abs(v_raw) >= V_STOPPED and abs(v_s) >= V_STOPPED else w_raw
        smooth = body_to_wheels(v_s, w_s, wb)
        smooth = no_wheel_back(smooth, v_sent) if v_goal >= V_STOPPED else smooth
        out = [c for c in (smooth, kept) if c != raw and math.isfinite(c[0]) and math.isfinite(c[1])]
        return [*dict.fromkeys(out), raw]

    def latency_s(self, scene: GateScene, dt: float) -> float:
        """The latency budget [s]: the frame's age, one control period and the chair's own latency."""
        age = scene.frame_age_s if math.isfinite(scene.frame_age_s) else 0.0
        return max(age, 0.0) + dt + self.params.wheelchair.latency_s

    def is_safe(self, v: float, w: float, scene: GateScene, dt: float) -> bool:
        """Whether body velocity (V, w), as it would really be sent now, passes the roll-out checks."""
        wc, spv = self.params.wheelchair, self.params.supervisor
        if not (math.isfinite(v) and math.isfinite(w)):
            return False
        if v >= V_STOPPED and not scene.forward_allowed:
            return False
        wl, wr = body_to_wheels(v, w, wc.wheelbase)
        duration = max(rollout_duration(wl, wr, wc, self.latency_s(scene, dt)), spv.check_horizon_s)
        pts = scene.points
        if swept_footprint_blocked(v, w, pts, wc, duration, spv.safety_margin):
            return False
        if turn_room_blocked(v, w, pts, wc, duration, spv.safety_margin):
            return False
        if abs(v) >= V_STOPPED and scene.over_known_floor is not None and not scene.over_known_floor(v, w, duration):
            return False
        if is_spot_turn(v, w, wc) and scene.over_doubted_floor is not None and scene.over_doubted_floor(v, w, duration):
            return False
        if scene.moving and moving_blocked(v, w, scene.moving, wc, self.latency_s(scene, dt), spv.safety_margin,
                                           spv.track_uncertainty, standing_s=spv.track_standing_s):
            return False
        return True

    def _near(self, scene: GateScene, proposals: Sequence[Proposal], dt: float) -> GateScene:
        """``scene`` with its still points cut to the reach of the farthest roll-out of ``proposals``."""
        pts = scene.points
        if len(pts) < 64 or not proposals:
            return scene
        wc, spv = self.params.wheelchair, self.params.supervisor
        lim = [self.limited(q.v, q.w, dt) for q in proposals]
        v_top = max(abs(v) for v, _ in lim)
        wheel_top = max(abs(v) + 0.5 * wc.wheelbase * abs(w) for v, w in lim)
        duration = max(self.latency_s(scene, dt) + 0.5 * wheel_top / wc.stop_decel, spv.check_horizon_s)
        reach = math.hypot(max(wc.front, wc.axle_from_rear), 0.5 * wc.width) + spv.safety_margin + v_top * duration
        keep = (np.abs(pts[:, 0]) <= reach) & (np.abs(pts[:, 1]) <= reach)
        return dataclasses.replace(scene, points=pts[keep])

    def decide(self, proposals: Sequence[Proposal], scene: GateScene, dt: float, stop_reason: str = "no safe motion"
               ) -> GateDecision:
        """Send the first proposal that is safe as it would really be sent (limited from the last command);
        a proposal that is no motion is a deliberate stop. None safe: a stop.

        The points are cut once to the reach of the farthest roll-out any proposal can make (every candidate
        is limited from the same last command), so each candidate's sweep works on the near ones only."""
        scene = self._near(scene, proposals, dt)
        wb = self.params.wheelchair.wheelbase
        verdicts: dict[tuple[float, float], bool] = {}  # each (V, w) judged once this tick (same scene, same dt)

        def safe(v: float, w: float) -> bool:
            if (v, w) not in verdicts:
                verdicts[(v, w)] = self.is_safe(v, w, scene, dt)
            return verdicts[(v, w)]

        for prop in proposals:
            if not prop.is_motion:
                self._prev = (0.0, 0.0)
                self._accel = 0.0
                return GateDecision(0.0, 0.0, 0.0, 0.0, prop, prop.reason)
            # the ride shaping is the goal tracker's (FLC mode: its cruise, the planner's recoveries); avoidance is
            # sent as limited
            shaped = self._shaped(body_to_wheels(prop.v, prop.w, wb), dt, gentle=prop.mode == Mode.FLC)
            v_lim, w_lim = wheels_to_body(shaped[-1][0], shaped[-1][1], wb)
            if not (abs(v_lim) >= V_STOPPED or abs(w_lim) >= W_STOPPED):
                continue  # the limiter leaves no motion of it (braking through zero): not what was proposed
            for out in shaped:
                v, w = wheels_to_body(out[0], out[1], wb)
                # A gentle start's first ticks are slower than a crawl, which the checks take for no motion (the
                # known floor ahead is not asked about: the chair edged onto unseen floor a few mm a tick); such
                # a command goes only where the command as limited would go.
                if abs(v) < V_STOPPED <= abs(v_lim) and not safe(v_lim, w_lim):
                    continue
                if safe(v, w):
                    self._accel = (v - self.last_body[0]) / dt if dt > 0.0 else 0.0
                    self._prev = out
                    return GateDecision(out[0], out[1], v, w, prop, prop.reason)
        return self.stop(stop_reason)
