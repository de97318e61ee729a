"""Fuzzy goal tracker (paper §3.1): inputs d and phi = theta_T - alpha_R (Eq. 3-5), 5 distance sets,
7 angle sets, zero-order Sugeno outputs V_L and V_R from the 35 rules of Tables 1 and 2.

The membership functions are built with scikit-fuzzy (``skfuzzy.trimf`` / ``skfuzzy.trapmf``) and
tabulated once per parameter set; a call then looks the memberships up (nearest tabulated value),
multiplies them (product t-norm) and takes the weighted mean of the output singletons. Triangles
between neighbouring peaks form a partition of unity, so at most 2 x 2 rules fire at a time.

Units: d [m], phi [rad] (wrapped to (-pi, pi]), wheel speeds [m/s].
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import numpy as np
import skfuzzy

from .config import FlcParams
from .kinematics import wrap_angle

DISTANCE_SETS = ("VS", "S", "M", "L", "VL")
ANGLE_SETS = ("NL", "NM", "NS", "Z", "PS", "PM", "PL")
OUTPUT_SETS = ("Z", "S", "M", "B", "VB")

# Table 1 (V_L): rows d = VS..VL, columns phi = NL..PL.
RULES_VL: tuple[tuple[str, ...], ...] = (
    ("B", "M", "S", "Z", "Z", "S", "S"),
    ("VB", "B", "M", "S", "S", "S", "M"),
    ("VB", "VB", "B", "M", "S", "M", "B"),
    ("VB", "VB", "VB", "B", "M", "B", "B"),
    ("VB", "VB", "VB", "VB", "B", "B", "B"),
)
# Table 2 (V_R). The printed cell d = L, phi = PM reads "B"; it is the only cell that breaks the
# tables' mirror symmetry (V_L at d = L, phi = NM is VB), so it is taken as a misprint (DESIGN.md).
RULES_VR: tuple[tuple[str, ...], ...] = (
    ("S", "S", "Z", "Z", "S", "M", "B"),
    ("M", "S", "S", "S", "M", "B", "VB"),
    ("B", "M", "S", "M", "B", "VB", "VB"),
    ("B", "B", "M", "B", "VB", "VB", "VB"),  # PM: "B" in the print, VB here (misprint)
    ("B", "B", "B", "VB", "VB", "VB", "VB"),
)

#: Tabulation steps: the lookup error of a membership is at most its slope times half a step
#: (|dmu/dd| <= 1/0.6 m^-1 with the default peaks -> <= 0.0021 at 2.5 mm; 0.05 deg in angle).
_D_STEPS = 4000
_PHI_STEP_DEG = 0.05


def singletons(params: FlcParams) -> dict[str, float]:
    """The output singleton of each linguistic value [m/s]."""
    return {"Z": params.z, "S": params.s, "M": params.m, "B": params.b, "VB": params.vb}


def rule_matrix(params: FlcParams, rules: tuple[tuple[str, ...], ...]) -> np.ndarray:
    """The table as a (5, 7) array of output speeds [m/s]."""
    z = singletons(params)
    return np.array([[z[c] for c in row] for row in rules], dtype=float)


def distance_memberships(params: FlcParams, d: np.ndarray) -> np.ndarray:
    """Memberships (len(d), 5) of VS..VL with scikit-fuzzy shapes: VS a left shoulder at the first
    peak, S..L triangles between neighbouring peaks, VL a right shoulder from the last peak to d_max
    (distances beyond d_max count as d_max)."""
    p = params.distance_peaks
    x = np.clip(np.asarray(d, dtype=float), p[0], params.d_max)
    out = np.empty((x.size, 5))
    out[:, 0] = skfuzzy.trimf(x, [p[0], p[0], p[1]])
    for k in range(1, 4):
        out[:, k] = skfuzzy.trimf(x, [p[k - 1], p[k], p[k + 1]])
    out[:, 4] = skfuzzy.trapmf(x, [p[3], p[4], params.d_max, params.d_max])
    return out


def angle_memberships(params: FlcParams, phi_deg: np.ndarray) -> np.ndarray:
    """Memberships (len(phi), 7) of NL..PL; phi in degrees within [-180, 180]. NL and PL are
    shoulders reaching the ends of the range, the others triangles between neighbouring peaks."""
    a = params.angle_peaks_deg
    x = np.clip(np.asarray(phi_deg, dtype=float), -180.0, 180.0)
    out = np.empty((x.size, 7))
    out[:, 0] = skfuzzy.trapmf(x, [-180.0, -180.0, a[0], a[1]])
    for k in range(1, 6):
        out[:, k] = skfuzzy.trimf(x, [a[k - 1], a[k], a[k + 1]])
    out[:, 6] = skfuzzy.trapmf(x, [a[5], a[6], 180.0, 180.0])
    return out


def _sparse_rows(table: np.ndarray) -> list[tuple[tuple[int, float], ...]]:
    # one nonzero() over the whole table: per-row numpy calls made a tracker's start cost ~60 ms
    rows, cols = np.nonzero(table > 0.0)
    vals = table[rows, cols]
    out: list[list[tuple[int, float]]] = [[] for _ in range(table.shape[0])]
    for r, c, v in zip(rows.tolist(), cols.tolist(), vals.tolist()):
        out[r].append((c, v))
    return [tuple(row) for row in out]


class _Tables(NamedTuple):
    mu_d: np.ndarray  # (n_d, 5) distance memberships on the d grid
    mu_phi: np.ndarray  # (n_phi, 7) angle memberships on the phi grid
    z_left: np.ndarray  # (5, 7) rule consequents [m/s]
    z_right: np.ndarray
    sd: tuple[tuple[tuple[int, float], ...], ...]  # the non-zero memberships per grid row
    sp: tuple[tuple[tuple[int, float], ...], ...]
    zl: tuple[tuple[float, ...], ...]
    zr: tuple[tuple[float, ...], ...]


@functools.lru_cache(maxsize=16)
def _tables(params: FlcParams) -> _Tables:
    """The tabulated tracker for one (frozen, hashable) parameter set. Every preview and every simulated
    run makes a new tracker, and the tabulation costs more than a second of simulated driving; the tables
    depend on the parameters alone, so the same parameters share one read-only copy."""
    d_lo, d_hi = float(params.distance_peaks[0]), float(params.d_max)
    d_grid = d_lo + (d_hi - d_lo) / _D_STEPS * np.arange(_D_STEPS + 1)
    phi_grid = -180.0 + _PHI_STEP_DEG * np.arange(round(360.0 / _PHI_STEP_DEG) + 1)
    mu_d = distance_memberships(params, d_grid)
    mu_phi = angle_memberships(params, phi_grid)
    z_left, z_right = rule_matrix(params, RULES_VL), rule_matrix(params, RULES_VR)
    for a in (mu_d, mu_phi, z_left, z_right):
        a.setflags(write=False)
    return _Tables(mu_d, mu_phi, z_left, z_right, tuple(_sparse_rows(mu_d)), tuple(_sparse_rows(mu_phi)),
                   tuple(map(tuple, z_left.tolist())), tuple(map(tuple, z_right.tolist())))


class FuzzyGoalTracker:
    """The paper's zero-order Sugeno goal tracker, tabulated once (see the module doc)."""

    def __init__(self, params: FlcParams) -> None:
        self.params = params
        self.d_lo = float(params.distance_peaks[0])
        self.d_hi = float(params.d_max)
        self._d_step = (self.d_hi - self.d_lo) / _D_STEPS
        self._phi_n = round(360.0 / _PHI_STEP_DEG)
        tables = _tables(params)
        self.mu_d, self.mu_phi, self.z_left, self.z_right = tables.mu_d, tables.mu_phi, tables.z_left, tables.z_right
        # scalar path: only the non-zero memberships, as Python tuples (no numpy call per step)
        self._sd, self._sp, self._zl, self._zr = tables.sd, tables.sp, tables.zl, tables.zr

    def _index_d(self, d: float) -> int:
        i = int((d - self.d_lo) / self._d_step + 0.5)
        return 0 if i < 0 else (_D_STEPS if i > _D_STEPS else i)

    def wheel_speeds(self, d: float, phi: float) -> tuple[float, float]:
        """(v_left, v_right) [m/s] for the target at distance d [m] and relative bearing phi [rad].
        Non-finite inputs give a stop (0, 0)."""
        if not (math.isfinite(d) and math.isfinite(phi)):
            return 0.0, 0.0
        i = self._index_d(d)
        j = int((math.degrees(wrap_angle(phi)) + 180.0) / _PHI_STEP_DEG + 0.5)
        j = min(max(j, 0), self._phi_n)
        num_l = num_r = den = 0.0
        zl, zr = self._zl, self._zr
        for a, mu in self._sd[i]:
            rl, rr = zl[a], zr[a]
            for b, nu in self._sp[j]:
                w = mu * nu
                den += w
                num_l += w * rl[b]
                num_r += w * rr[b]
        if den <= 0.0:  # cannot happen with the default partition; a stop if a user's shapes leave a gap
            return 0.0, 0.0
        return num_l / den, num_r / den

    def wheel_speeds_many(self, d: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`wheel_speeds` over arrays of the same shape (non-finite -> 0)."""
        d = np.asarray(d, dtype=float)
        phi = np.asarray(phi, dtype=float)
        d, phi = np.broadcast_arrays(d, phi)
        bad = ~(np.isfinite(d) & np.isfinite(phi))
        dd = np.where(bad, self.d_lo, d).ravel()
        pp = np.where(bad, 0.0, phi).ravel()
        i = np.clip(np.floor((dd - self.d_lo) / self._d_step + 0.5), 0, _D_STEPS).astype(np.intp)
        wrapped = np.remainder(pp + math.pi, 2.0 * math.pi) - math.pi  # [-pi, pi)
        wrapped = np.where(wrapped == -math.pi, math.pi, wrapped)
        j = np.clip(np.floor((np.degrees(wrapped) + 180.0) / _PHI_STEP_DEG + 0.5), 0, self._phi_n).astype(np.intp)
        md = self.mu_d[i]  # (n, 5)
        mp = self.mu_phi[j]  # (n, 7)
        den = md.sum(axis=1) * mp.sum(axis=1)
        num_l = np.einsum("na,ab,nb->n", md, self.z_left, mp)
        num_r = np.einsum("na,ab,nb->n", md, self.z_right, mp)
        safe = den > 0.0
        vl = np.where(safe & ~bad.ravel(), num_l / np.where(safe, den, 1.0), 0.0)
        vr = np.where(safe & ~bad.ravel(), num_r / np.where(safe, den, 1.0), 0.0)
        return vl.reshape(d.shape), vr.reshape(d.shape)


def _tri(x: float, a: float, b: float, c: float) -> float:
    """A triangle (a <= b <= c) with flat shoulders allowed (a == b or b == c)."""
    if x < a or x > c:
        return 0.0
    if x == b:
        return 1.0
    if x < b:
        return (x - a) / (b - a)
    return (c - x) / (c - b)


def scalar_sugeno(params: FlcParams, d: float, phi: float) -> tuple[float, float]:
    """A plain, scalar, untabulated zero-order Sugeno on the same shapes and rules (the benchmark's
    reference values and the tests' check of the tabulation)."""
    p, a = params.distance_peaks, params.angle_peaks_deg
    x = min(max(d, p[0]), params.d_max)
    mu_d = [1.0 if x <= p[0] else _tri(x, p[0], p[0], p[1])]
    mu_d += [_tri(x, p[k - 1], p[k], p[k + 1]) for k in range(1, 4)]
    mu_d.append(1.0 if x >= p[4] else _tri(x, p[3], p[4], p[4]))
    y = math.degrees(wrap_angle(phi))
    mu_p = [1.0 if y <= a[0] else _tri(y, a[0], a[0], a[1])]
    mu_p += [_tri(y, a[k - 1], a[k], a[k + 1]) for k in range(1, 6)]
    mu_p.append(1.0 if y >= a[6] else _tri(y, a[5], a[6], a[6]))
    z = singletons(params)
    num_l = num_r = den = 0.0
    for r in range(5):
        for c in range(7):
            w = mu_d[r] * mu_p[c]
            den += w
            num_l += w * z[RULES_VL[r][c]]
            num_r += w * z[RULES_VR[r][c]]
    if den <= 0.0:
        return 0.0, 0.0
    return num_l / den, num_r / den


def skfuzzy_control_system(params: FlcParams) -> Any:
    """scikit-fuzzy's ``control`` module on the same sets and the same 35 rules (Mamdani inference,
    centroid defuzzification, narrow triangles around the singletons). Its outputs differ from the
    Sugeno's; the benchmark compares its speed only. Returns a ``skfuzzy.control.ControlSystem``."""
    from skfuzzy import control as ctrl

    p = params.distance_peaks
    dist = ctrl.Antecedent(np.linspace(p[0], params.d_max, 401), "d")
    ang = ctrl.Antecedent(np.linspace(-180.0, 180.0, 361), "phi")
    mu_d = distance_memberships(params, dist.universe)
    for k, name in enumerate(DISTANCE_SETS):
        dist[name] = mu_d[:, k]
    mu_p = angle_memberships(params, ang.universe)
    for k, name in enumerate(ANGLE_SETS):
        ang[name] = mu_p[:, k]
    z = singletons(params)
    lo, hi = min(z.values()) - 0.1, max(z.values()) + 0.1
    universe = np.linspace(lo, hi, 201)
    vl = ctrl.Consequent(universe, "v_left")
    vr = ctrl.Consequent(universe, "v_right")
    for name, value in z.items():
        vl[name] = skfuzzy.trimf(universe, [value - 0.05, value, value + 0.05])
        vr[name] = skfuzzy.trimf(universe, [value - 0.05, value, value + 0.05])
    rules = []
    for r, dn in enumerate(DISTANCE_SETS):
        for c, an in enumerate(ANGLE_SETS):
            rules.append(ctrl.Rule(dist[dn] & ang[an], (vl[RULES_VL[r][c]], vr[RULES_VR[r][c]])))
    return ctrl.ControlSystem(rules)


def arrival_floor(v_left: float, v_right: float, d: float, phi: float, decel: float, cap: float,
                  max_phi: float = math.radians(20.0)) -> tuple[float, float]:
    """The tracker's wheel speeds [m/s] on the final approach, raised (curvature kept) to no less than a stop at
    the target at ``decel`` [m/s²] allows, sqrt(2 decel d), and at most to ``cap`` [m/s]: the rule table slows in
    proportion to d over the last metre, an exponential crawl. Only while the target lies within ``max_phi``
    [rad] of the heading and the tracker drives forward; otherwise (and with ``decel`` 0) unchanged."""
    v = 0.5 * (v_left + v_right)
    if decel <= 0.0 or cap <= 0.0 or v <= 1e-6 or abs(phi) > max_phi or not math.isfinite(d):
        return v_left, v_right
    floor = min(cap, math.sqrt(2.0 * decel * max(d, 0.0)))
    if v >= floor:
        return v_left, v_right
    k = floor / v
    return v_left * k, v_right * k
