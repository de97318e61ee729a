"""Ride figures of a run (issue 17): how the trip feels to the person in the chair.

Pure functions of a run's trajectory sampled at the control period ``dt`` [s]: per tick, the simulated
chair's actual forward speed ``v`` [m/s] and turn rate ``w`` [rad/s] (the mean wheel speeds applied over the
tick, what moved the chair) and the commanded turn rate ``w_cmd`` [rad/s] (what the gate sent). The actual
motion gives the accelerations the person feels; the commands give the turn-command reversals (chatter in
the command need not survive the motors' lag, but it is what the controller decided).

- ``mean_speed_ms``: the mean of |v| over the run's ticks [m/s] (path length over time).
- ``turn_reversals_per_s``: changes of sign of the step in the commanded w, counting only steps with
  |Δw| > ``REVERSAL_STEP_RADS``, per second of the run [1/s].
- ``jerk_p95_ms3``: the 95th percentile of |d²v/dt²| [m/s³], from second differences of v.
- ``wheel_reversed_s``: seconds with a wheel of the chair turning backwards (v ± w·L/2 < 0, L the wheel
  track) while the chair moves forward (v > ``FORWARD_MS``) [s]; ``wheel_commanded_back_s`` the same with the
  commanded wheel speeds (the chair's actual v still decides "moves forward").
- ``a_w_ms2``: ISO 2631-1's overall weighted acceleration sqrt(a_wx² + a_wy²) [m/s²] (k = 1 on both axes),
  a_wx and a_wy the RMS of the fore-aft acceleration dv/dt and of the lateral acceleration v·w after the
  Wd weighting (:func:`wd_filter`). ISO 2631-1 Annex C reads below 0.315 m/s² as "not uncomfortable".
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import signal

REVERSAL_STEP_RADS = 0.05  # [rad/s] a step in the commanded w smaller than this is not counted
FORWARD_MS = 0.02  # [m/s] above this the chair "moves forward"
WHEEL_BACK_MS = 1e-3  # [m/s] a wheel slower than -1 mm/s turns backwards (rounding of a standing wheel aside)

# ISO 2631-1:1997 Annex A, Table A.2, weighting Wd (horizontal, seated): band-limiting high-pass f1 with
# Q1 = 1/sqrt(2) (a 2nd-order Butterworth), acceleration-velocity transition f3, f4, Q4; no upward step.
WD_F1_HZ = 0.4
WD_Q1 = 1.0 / math.sqrt(2.0)
WD_F3_HZ = 2.0
WD_F4_HZ = 2.0
WD_Q4 = 0.63


@dataclass(frozen=True)
class RideFigures:
    """The ride figures of one run (units in the names; see the module docstring)."""

    mean_speed_ms: float
    turn_reversals_per_s: float
    jerk_p95_ms3: float
    wheel_reversed_s: float
    wheel_commanded_back_s: float
    a_w_ms2: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def wd_analog(f_hz: ArrayLike) -> np.ndarray:
    """|Wd| of ISO 2631-1 at ``f_hz`` [Hz], the analog transfer function without the 100 Hz low-pass
    (a factor above 0.9999 below 10 Hz)."""
    s = 2j * np.pi * np.asarray(f_hz, dtype=float)
    w1, w3, w4 = 2 * np.pi * WD_F1_HZ, 2 * np.pi * WD_F3_HZ, 2 * np.pi * WD_F4_HZ
    h_high = s**2 / (s**2 + s * w1 / WD_Q1 + w1**2)
    h_t = (1 + s / w3) / (1 + s / (WD_Q4 * w4) + (s / w4) ** 2)
    return np.abs(h_high * h_t)


def _prewarp(f_hz: float, fs_hz: float) -> float:
    """The analog angular frequency [rad/s] that the bilinear transform at ``fs_hz`` maps onto ``f_hz``."""
    return 2.0 * fs_hz * math.tan(math.pi * f_hz / fs_hz)


def wd_coefficients(fs_hz: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The Wd weighting at the sample rate ``fs_hz`` [Hz] as two digital sections (b, a): the band-limiting
    high-pass and the acceleration-velocity transition, each by the bilinear transform with its corner
    frequency prewarped (so 0.4 Hz and 2 Hz fall where the standard puts them even at a 20 Hz control rate).

    The band-limiting 100 Hz low-pass of the standard is left out: it lies far above the Nyquist frequency of
    these sample rates (10 Hz at 20 Hz), where its gain is 1 to within 1e-4, and a bilinear transform cannot
    place a corner above Nyquist at all."""
    if not (fs_hz > 2.0 * WD_F4_HZ):
        raise ValueError(f"Wd needs a sample rate above {2 * WD_F4_HZ:g} Hz, got {fs_hz:g} Hz")
    w1 = _prewarp(WD_F1_HZ, fs_hz)
    w3 = _prewarp(WD_F3_HZ, fs_hz)
    w4 = _prewarp(WD_F4_HZ, fs_hz)
    # H_h(s) = s^2 / (s^2 + s w1/Q1 + w1^2)
    b_h, a_h = signal.bilinear([1.0, 0.0, 0.0], [1.0, w1 / WD_Q1, w1**2], fs_hz)
    # H_t(s) = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2), Table A.2
    b_t, a_t = signal.bilinear([1.0 / w3, 1.0], [1.0 / w4**2, 1.0 / (WD_Q4 * w4), 1.0], fs_hz)
    return [(np.asarray(b_h), np.asarray(a_h)), (np.asarray(b_t), np.asarray(a_t))]


def wd_response(f_hz: ArrayLike, fs_hz: float) -> np.ndarray:
    """|Wd| of the digital weighting at ``fs_hz`` [Hz] at frequencies ``f_hz`` [Hz] (below fs/2)."""
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    h = np.ones(len(f), dtype=complex)
    for b, a in wd_coefficients(fs_hz):
        _, hs = signal.freqz(b, a, worN=f, fs=fs_hz)
        h *= hs
    return np.abs(h)


def wd_filter(x: ArrayLike, fs_hz: float) -> np.ndarray:
    """Acceleration samples ``x`` [m/s²] at ``fs_hz`` weighted by Wd (k = 1), from rest (zero state: the
    chair stands still before the run)."""
    y = np.asarray(x, dtype=float)
    for b, a in wd_coefficients(fs_hz):
        y = signal.lfilter(b, a, y)
    return y


def weighted_rms(x: ArrayLike, fs_hz: float) -> float:
    """The RMS [m/s²] of ``x`` [m/s²] after the Wd weighting; 0 for an empty signal."""
    y = wd_filter(x, fs_hz)
    return float(np.sqrt(np.mean(y**2))) if len(y) else 0.0


def turn_reversals(w_cmd: ArrayLike, min_step: float = REVERSAL_STEP_RADS) -> int:
    """How often the step in the commanded turn rate changes sign, counting only steps with |Δw| >
    ``min_step`` [rad/s] (a small step between two large ones neither breaks nor makes a reversal)."""
    dw = np.diff(np.asarray(w_cmd, dtype=float))
    big = dw[np.abs(dw) > min_step]
    if len(big) < 2:
        return 0
    return int(np.count_nonzero(np.sign(big[1:]) != np.sign(big[:-1])))


def ride_figures(v: ArrayLike, w: ArrayLike, w_cmd: ArrayLike, v_cmd: ArrayLike, dt: float,
                 track_m: float) -> RideFigures:
    """The ride figures of a run of ``len(v)`` control ticks of ``dt`` [s].

    ``v`` [m/s], ``w`` [rad/s]: the chair's actual forward speed and turn rate per tick (mean over the tick);
    ``v_cmd`` [m/s], ``w_cmd`` [rad/s]: the commanded ones; ``track_m``: the distance between the drive
    wheels (a wheel's speed is v ± w·track/2). An empty run has all figures 0."""
    v = np.asarray(v, dtype=float)
    w = np.asarray(w, dtype=float)
    v_cmd = np.asarray(v_cmd, dtype=float)
    w_cmd = np.asarray(w_cmd, dtype=float)
    n = len(v)
    if not (len(w) == len(w_cmd) == len(v_cmd) == n):
        raise ValueError("v, w, v_cmd and w_cmd need one sample per tick each")
    if not dt > 0.0:
        raise ValueError(f"dt must be positive, got {dt}")
    if n == 0:
        return RideFigures(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    duration = n * dt
    fs = 1.0 / dt
    mean_speed = float(np.mean(np.abs(v)))
    reversals = turn_reversals(w_cmd) / duration
    # v_i is the mean over tick i; the chair starts from rest, so the speed before the first tick is 0
    v0 = np.concatenate(([0.0], v))
    accel = np.diff(v0) / dt  # [m/s²] fore-aft, one per tick (the change into tick i)
    jerk = np.diff(accel) / dt  # [m/s³]
    jerk_p95 = float(np.percentile(np.abs(jerk), 95)) if len(jerk) else 0.0
    forward = v > FORWARD_MS
    half = 0.5 * track_m
    back = np.minimum(v - w * half, v + w * half) < -WHEEL_BACK_MS
    back_cmd = np.minimum(v_cmd - w_cmd * half, v_cmd + w_cmd * half) < -WHEEL_BACK_MS
    lateral = v * w  # [m/s²] centripetal acceleration of the chair's centre
    a_wx = weighted_rms(accel, fs)
    a_wy = weighted_rms(lateral, fs)
    return RideFigures(
        mean_speed_ms=mean_speed,
        turn_reversals_per_s=float(reversals),
        jerk_p95_ms3=jerk_p95,
        wheel_reversed_s=float(np.count_nonzero(forward & back) * dt),
        wheel_commanded_back_s=float(np.count_nonzero(forward & back_cmd) * dt),
        a_w_ms2=float(math.hypot(a_wx, a_wy)),
    )


def ride_of_wheels(applied: ArrayLike, commanded: ArrayLike, dt: float, track_m: float) -> RideFigures:
    """:func:`ride_figures` from per-tick wheel speeds [m/s], ``applied`` and ``commanded`` each of shape
    (n, 2) as (left, right)."""
    ap = np.asarray(applied, dtype=float).reshape(-1, 2)
    cm = np.asarray(commanded, dtype=float).reshape(-1, 2)
    cm = np.where(np.isfinite(cm), cm, 0.0)  # a non-finite command is a stop (drive.sim.step_wheels)
    v, w = 0.5 * (ap[:, 0] + ap[:, 1]), (ap[:, 1] - ap[:, 0]) / track_m
    v_cmd, w_cmd = 0.5 * (cm[:, 0] + cm[:, 1]), (cm[:, 1] - cm[:, 0]) / track_m
    return ride_figures(v, w, w_cmd, v_cmd, dt, track_m)
