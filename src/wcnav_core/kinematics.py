"""Differential-drive kinematics: the unicycle model (Eq. 1), dead reckoning (Eq. 2), an exact
arc integrator, wheel <-> body velocity conversions, and speed/acceleration limiting.

All functions are pure. Units: m, s, rad, m/s, rad/s, m/s².
"""

from __future__ import annotations

import math

from .types import Pose


def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi] [rad]."""
    w = math.remainder(a, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def wheels_to_body(v_left: float, v_right: float, wheelbase: float) -> tuple[float, float]:
    """Wheel speeds [m/s] -> (V [m/s], w [rad/s]); V = (V_R+V_L)/2, w = (V_R-V_L)/L."""
    return 0.5 * (v_right + v_left), (v_right - v_left) / wheelbase


def body_to_wheels(v: float, w: float, wheelbase: float) -> tuple[float, float]:
    """(V [m/s], w [rad/s]) -> (v_left, v_right) [m/s]."""
    half = 0.5 * w * wheelbase
    return v - half, v + half


def unicycle_rates(pose: Pose, v: float, w: float) -> tuple[float, float, float]:
    """Eq. 1: (x_dot, y_dot, alpha_dot) for body speeds V, w."""
    return v * math.cos(pose.heading), v * math.sin(pose.heading), w


def dead_reckon(pose: Pose, v_left: float, v_right: float, wheelbase: float, dt: float) -> Pose:
    """Eq. 2, the paper's Euler dead reckoning over one period T = dt [s]."""
    v, w = wheels_to_body(v_left, v_right, wheelbase)
    return Pose(
        pose.x + dt * v * math.cos(pose.heading),
        pose.y + dt * v * math.sin(pose.heading),
        wrap_angle(pose.heading + dt * w),
    )


def integrate_arc(pose: Pose, v_left: float, v_right: float, wheelbase: float, dt: float) -> Pose:
    """Exact integration of constant wheel speeds over dt: a circular arc (or a line)."""
    v, w = wheels_to_body(v_left, v_right, wheelbase)
    a0 = pose.heading
    dth = w * dt
    if abs(dth) < 1e-9:
        # The chord formula loses precision as w -> 0; its limit is the straight line
        # (with a second-order correction for the tiny rotation).
        am = a0 + 0.5 * dth
        return Pose(pose.x + v * dt * math.cos(am), pose.y + v * dt * math.sin(am), wrap_angle(a0 + dth))
    r = v / w
    return Pose(
        pose.x + r * (math.sin(a0 + dth) - math.sin(a0)),
        pose.y - r * (math.cos(a0 + dth) - math.cos(a0)),
        wrap_angle(a0 + dth),
    )


def _finite_or_zero(x: float) -> float:
    return x if math.isfinite(x) else 0.0


def limit_wheel_speeds(
    prev: tuple[float, float],
    wanted: tuple[float, float],
    max_speed: float,
    max_accel: float,
    max_decel: float,
    dt: float,
) -> tuple[float, float]:
    """Limit wanted wheel speeds to |v| <= max_speed and to the acceleration limits from prev.

    Speeding up (|v| growing in the same direction) is limited by max_accel, slowing down by
    max_decel. Both wheels are scaled by the same factor so that the curvature of the wanted
    command is kept. A NaN or infinite input is treated as a stop request; the result is
    always finite. A stop is reached at max_decel: callers that must stop at once send zero
    directly (a stop is never rate-limited at the drive link).
    """
    pl, pr = _finite_or_zero(prev[0]), _finite_or_zero(prev[1])
    wl, wr = wanted
    if not (math.isfinite(wl) and math.isfinite(wr)):
        wl, wr = 0.0, 0.0
    # speed cap, keeping the ratio
    peak = max(abs(wl), abs(wr))
    if peak > max_speed:
        k = max_speed / peak
        wl, wr = wl * k, wr * k
    # acceleration cap: the largest fraction s in [0, 1] of the step prev -> wanted that keeps
    # each wheel within its own accel/decel bound.
    s = 1.0
    for p, w in ((pl, wl), (pr, wr)):
        dv = w - p
        if dv == 0.0:
            continue
        if p * w < 0.0:
            # Crossing zero: brake to zero at max_decel, then speed up the other way at max_accel.
            t_zero = abs(p) / max_decel
            bound = max_decel * dt if t_zero >= dt else abs(p) + max_accel * (dt - t_zero)
        else:
            speeding_up = abs(w) > abs(p)
            bound = (max_accel if speeding_up else max_decel) * dt
        if abs(dv) > bound:
            s = min(s, bound / abs(dv))
    out_l, out_r = pl + s * (wl - pl), pr + s * (wr - pr)
    # rounding can put a wheel a hair over the cap
    out_l = max(-max_speed, min(max_speed, out_l))
    out_r = max(-max_speed, min(max_speed, out_r))
    return out_l, out_r
