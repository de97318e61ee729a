"""The supervisor (DESIGN.md, "Safety rules"): FLC <-> DVZ hysteresis, speed and acceleration
limits on every command, the swept-footprint check against the obstacle memory, and latched faults.

A stop (zero speed) is always allowed at once; every other command stays within the limits; NaN
never leaves this module.
"""

from __future__ import annotations

import math

import numpy as np

from .config import Params, WheelchairParams
from .kinematics import limit_wheel_speeds
from .types import Mode


def select_mode(mode: Mode, intrusion: float, i_flc_to_dvz: float, i_dvz_to_flc: float) -> Mode:
    """The paper's switching with hysteresis: DVZ takes over when I > I_FLCtoDVZ, the FLC returns
    when I < I_DVZtoFLC. STOP is left the same way as DVZ (a STOP came from the avoidance side).
    A non-finite intrusion counts as an obstacle (DVZ)."""
    if not math.isfinite(intrusion):
        return Mode.DVZ
    if mode == Mode.FLC:
        return Mode.DVZ if intrusion > i_flc_to_dvz else Mode.FLC
    return Mode.FLC if intrusion < i_dvz_to_flc else Mode.DVZ


def limit_command(prev: tuple[float, float], wanted: tuple[float, float], wc: WheelchairParams, dt: float) -> tuple[float, float]:
    """The command actually sent: an exact stop (0, 0), or a non-finite request (treated as a stop),
    passes at once; anything else is limited to |v| <= max_wheel_speed and to max_accel/max_decel
    from ``prev`` (``kinematics.limit_wheel_speeds``, which keeps the curvature). Always finite."""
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


def _outside(local: np.ndarray, wc: WheelchairParams) -> np.ndarray:
    """Signed 2D box distance proxy: > 0 outside the footprint, max of the per-axis excesses [m]."""
    ex = np.maximum(-wc.axle_from_rear - local[..., 0], local[..., 0] - wc.front)
    ey = np.abs(local[..., 1]) - 0.5 * wc.width
    return np.maximum(ex, ey)


def swept_footprint_blocked(v: float, w: float, points_body: np.ndarray, wc: WheelchairParams, horizon_s: float,
                            margin: float, n_steps: int = 10) -> bool:
    """Would driving at (V [m/s], w [rad/s]) for ``horizon_s`` bring the body box, grown by
    ``margin``, onto an obstacle point (N, 3, wheelchair frame), or a point already within the
    margin closer? Points above the body's top or on the floor do not count. Turning in place
    swings the rear, so the whole box is swept, not only the front."""
    if points_body.size == 0 or (v == 0.0 and w == 0.0):
        return False
    p = points_body[(points_body[:, 2] <= wc.height) & (points_body[:, 2] > 0.0)]
    if p.size == 0:
        return False
    reach = math.hypot(max(wc.front, wc.axle_from_rear), 0.5 * wc.width) + margin + abs(v) * horizon_s
    p = p[np.hypot(p[:, 0], p[:, 1]) <= reach]
    if p.size == 0:
        return False
    ts = np.linspace(horizon_s / n_steps, horizon_s, n_steps)
    a = w * ts
    if abs(w) < 1e-9:
        tx, ty = v * ts, np.zeros_like(ts)
    else:
        r = v / w
        tx, ty = r * np.sin(a), r * (1.0 - np.cos(a))
    c, s = np.cos(a)[:, None], np.sin(a)[:, None]
    dx = p[None, :, 0] - tx[:, None]
    dy = p[None, :, 1] - ty[:, None]
    local = np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)
    s_k = _outside(local, wc).min(axis=0)
    s_0 = _outside(p[:, :2], wc)
    return bool(np.any((s_k < margin) & (s_k < s_0 - 1e-4)))


def turn_room_blocked(v: float, w: float, points_body: np.ndarray, wc: WheelchairParams, horizon_s: float,
                      margin: float) -> bool:
    """Would driving forward at (V, w) for ``horizon_s`` bring a point ahead of the bumper (N, 3,
    wheelchair frame) inside the circle the front corners sweep when turning on the spot (radius
    hypot(front, width/2) + margin about the axle)? Then the chair could neither go on nor turn
    away, and it cannot back up (front-only sensor): it must stop before. Only points that come
    closer to the axle count, so a chair already that close may still leave."""
    if v <= 0.0 or points_body.size == 0:
        return False
    half = 0.5 * wc.width
    radius = math.hypot(wc.front, half) + margin
    p = points_body[(points_body[:, 2] <= wc.height) & (points_body[:, 2] > 0.0)]
    p = p[np.hypot(p[:, 0], p[:, 1]) <= radius + abs(v) * horizon_s]
    if p.size == 0:
        return False
    a = w * horizon_s
    if abs(w) < 1e-9:
        tx, ty = v * horizon_s, 0.0
    else:
        tx, ty = v / w * math.sin(a), v / w * (1.0 - math.cos(a))
    c, s = math.cos(a), math.sin(a)
    dx, dy = p[:, 0] - tx, p[:, 1] - ty
    x, y = c * dx + s * dy, -s * dx + c * dy
    r_now = np.hypot(p[:, 0], p[:, 1])
    r_new = np.hypot(x, y)
    bad = (x > wc.front - 0.02) & (np.abs(y) <= half + margin) & (r_new < radius) & (r_new < r_now - 1e-4)
    return bool(bad.any())


class Supervisor:
    """Mode hysteresis, latched faults and the last command (for the acceleration limits)."""

    def __init__(self, params: Params) -> None:
        self.params = params
        self.mode = Mode.FLC
        self.fault_reason = ""
        self.prev = (0.0, 0.0)

    def fault(self, reason: str) -> None:
        """Latch a fault: every command is a stop until :meth:`rearm`."""
        if not self.fault_reason:
            self.fault_reason = reason or "fault"

    def rearm(self) -> None:
        self.fault_reason = ""
        self.mode = Mode.FLC
        self.prev = (0.0, 0.0)

    @property
    def faulted(self) -> bool:
        return bool(self.fault_reason)

    def update_mode(self, intrusion: float) -> Mode:
        dv = self.params.dvz
        base = Mode.DVZ if self.mode == Mode.STOP else self.mode
        self.mode = select_mode(base, intrusion, dv.i_flc_to_dvz, dv.i_dvz_to_flc)
        return self.mode

    def limited(self, wanted: tuple[float, float], dt: float) -> tuple[float, float]:
        """What :meth:`output` would send for ``wanted``, without committing it."""
        return (0.0, 0.0) if self.faulted else limit_command(self.prev, wanted, self.params.wheelchair, dt)

    def output(self, wanted: tuple[float, float], dt: float) -> tuple[float, float]:
        """The limited command; a latched fault gives a stop."""
        cmd = (0.0, 0.0) if self.faulted else limit_command(self.prev, wanted, self.params.wheelchair, dt)
        self.prev = cmd
        return cmd
