"""The 3D Deformable Virtual Zone (DVZ.md): undeformed zone d_h, range grid, intrusion and its
derivatives, the paper's and the robust avoidance laws.

Conventions (DVZ.md §0): robot frame x forward, y left, z up; directions
e_r(th, ph) = (cos th cos ph, sin th cos ph, sin ph) from the zone origin O; the measure is
dA = dth dph (not the solid angle). Grids are arrays shaped (n_phi, n_theta).

The zone is an ellipsoid with centre (k c_x, 0, 0) from O and semi-axes (c_x, r_y c_x, r_z c_x),
c_x = lambda V^2 + c_xmin (paper: k = 2/3, r_y = r_z = sqrt5/3, so O is the rear focus). Every
shape function is therefore c_x times a function of direction only, tabulated once per grid
(:class:`ZoneShape`): a step only scales and sums.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from .config import ConfigError, DvzParams, Params, WheelchairParams

SQRT5_3 = math.sqrt(5.0) / 3.0
CENTRE_RATIO = 2.0 / 3.0  # a_x / c_x: the centre lies AHEAD of O (DVZ.md §1, sign of a_x)


# --------------------------------------------------------------------------------------------
# Zone geometry and its derived defaults (DVZ.md §5, §7)


@dataclass(frozen=True)
class ZoneGeometry:
    """The resolved zone parameters [m, s²/m]. O sits at (-origin_back, 0, origin_height) in the
    wheelchair frame; points are given to the DVZ relative to O."""

    c_xmin: float
    lambda_cx: float
    zone_height: float
    origin_height: float
    origin_back: float
    ratio_y: float
    ratio_z: float
    centre_ratio: float = CENTRE_RATIO

    def c_x(self, v: float) -> float:
        """c_x = lambda V^2 + c_xmin [m] (Eq. of §3.3; V in m/s)."""
        return self.lambda_cx * v * v + self.c_xmin

    @property
    def origin(self) -> np.ndarray:
        """O in the wheelchair frame [m]."""
        return np.array([-self.origin_back, 0.0, self.origin_height])

    def radius(self, direction: np.ndarray, c_x: float) -> np.ndarray:
        """d_h [m] along unit directions (N, 3) from O."""
        return c_x * _rho_dirs(np.asarray(direction, dtype=float), self.ratio_y, self.ratio_z, self.centre_ratio)

    def contains(self, points_origin: np.ndarray, c_x: float) -> np.ndarray:
        """Which points (N, 3), relative to O, lie inside the (untruncated) ellipsoid."""
        p = np.asarray(points_origin, dtype=float) / c_x
        return (p[:, 0] - self.centre_ratio) ** 2 + (p[:, 1] / self.ratio_y) ** 2 + (p[:, 2] / self.ratio_z) ** 2 <= 1.0


def _rho_dirs(e: np.ndarray, ry: float, rz: float, k: float) -> np.ndarray:
    """d_h / c_x along unit directions e (N, 3): the positive root of A d^2 + B d + C = 0 (§1)."""
    a = e[:, 0] ** 2 + (e[:, 1] / ry) ** 2 + (e[:, 2] / rz) ** 2
    b = -2.0 * k * e[:, 0]
    c = k * k - 1.0
    return _stable_root(a, b, c)


def _stable_root(a: np.ndarray, b: np.ndarray, c: float) -> np.ndarray:
    """The positive root of a d^2 + b d + c = 0 with c < 0 (O inside the zone), without the
    cancellation of (-b + sqrt(D)) / 2a when b > 0 (DVZ.md §1)."""
    sq = np.sqrt(b * b - 4.0 * a * c)
    with np.errstate(divide="ignore", invalid="ignore"):
        plus = (-b + sq) / (2.0 * a)
        alt = -2.0 * c / (b + sq)
    return np.where(b > 0.0, alt, plus)


def undeformed_radius(theta: np.ndarray, phi: np.ndarray, c_x: float, ratio_y: float = SQRT5_3,
                      ratio_z: float = SQRT5_3, centre_ratio: float = CENTRE_RATIO) -> np.ndarray:
    """d_h(th, ph) [m] in the robot frame (DVZ.md §1): for the paper's ratios 5 c_x / (3 (3 - 2u))."""
    th, ph = np.broadcast_arrays(np.asarray(theta, float), np.asarray(phi, float))
    e = np.stack([np.cos(th) * np.cos(ph), np.sin(th) * np.cos(ph), np.sin(ph)], axis=-1).reshape(-1, 3)
    return (c_x * _rho_dirs(e, ratio_y, ratio_z, centre_ratio)).reshape(th.shape)


def _box_corners(wc: WheelchairParams, top: float) -> np.ndarray:
    """The 8 corners of the body box in the wheelchair frame (z from the floor to ``top``)."""
    xs = (-wc.axle_from_rear, wc.front)
    ys = (-0.5 * wc.width, 0.5 * wc.width)
    zs = (0.0, top)
    return np.array([[x, y, z] for x in xs for y in ys for z in zs], dtype=float)


def _required_c_x(points_origin: np.ndarray, ry: float, rz: float, k: float) -> float:
    """Smallest c_x whose zone contains every point (relative to O): d_h scales with c_x, so a point
    at range r along e is inside iff c_x >= r / rho(e)."""
    r = np.linalg.norm(points_origin, axis=1)
    e = points_origin / np.maximum(r, 1e-12)[:, None]
    return float(np.max(r / _rho_dirs(e, ry, rz, k)))


#: The cross-section of the zone at the floor and at its top, as a fraction of the one at O's
#: height, that the derived r_z keeps at c_xmin: sqrt(1 - (h/c_z)^2) = 0.8 <=> c_z = h / 0.6.
_SECTION_KEPT = 0.8


def zone_geometry(params: Params) -> ZoneGeometry:
    """Resolve the zone parameters, deriving every unset one from the body size (DVZ.md §5, §7).

    * ``zone_height`` = body height + 0.05 m, never below the body height (a set value under it is
      raised to it: points above the zone top are not obstacles, and the head must stay covered).
    * ``origin_height`` z0 = zone_height / 2, so the zone's elevations stay away from the poles of
      the (th, ph) grid (§7: a table top 0.75 m high 0.6 m ahead sits at ~23°, not 51°).
    * ``ratio_z`` (c_z / c_x): the paper's sqrt5/3 makes the zone only 5 c_x / 9 tall above and below
      O, so with O at mid-height it would miss low obstacles next to the chair. The zone is
      truncated by the floor and by zone_height anyway, so it is made taller: at c_xmin its
      cross-section at the floor and at the top is 80 % of the one at O's height
      (c_z >= h / 0.6 with h = max(z0, zone_height - z0)); never below the paper's value.
    * ``origin_back`` and ``c_xmin`` — footprint coverage vs doors: the whole 3D body box (length x
      width x zone_height) must lie inside the V = 0 zone, so that anything touching the chair
      deforms the zone (and turning in place, which swings the rear, is seen). Since d_h scales
      with c_x, the smallest such c_x is max over the 8 corners of |q| / rho(q/|q|). It is
      minimised over O's offset behind the axle (scanned in 1 cm steps from the axle to the rear
      edge); for the default body (1.10 x 0.65 x 1.40 m, axle 0.35 m from the rear) O lands at the
      rear edge and c_xmin = 0.84 m (DVZ.md §5: 1.28 m with O at the axle, 0.75 m in 2D at the rear
      edge). The price is the door width: the zone is 2 r_y c_x = 1.49 c_x wide, so at standstill
      ~1.25 m: doors narrower than that stop the chair (§5 asks c_xmin < 0.67 W_d); set a smaller
      ``c_xmin`` for a door run (the supervisor's swept-footprint check still guards the body).
    * ``lambda_cx`` = 3 / (10 a_brake) with a_brake = max_decel / 2 (§5: the law then brakes at
      a_brake with the obstacle on the zone's tip; half of max_decel keeps the braking comfortable
      for the seated user and leaves the rest for the supervisor's stops).
    """
    wc, dv = params.wheelchair, params.dvz
    zone_height = dv.zone_height if dv.zone_height is not None else wc.height + 0.05
    zone_height = max(zone_height, wc.height)
    z0 = dv.origin_height if dv.origin_height is not None else 0.5 * zone_height
    if not 0.0 <= z0 <= zone_height:
        raise ConfigError("dvz.origin_height: must lie between the floor and dvz.zone_height")
    lam = dv.lambda_cx if dv.lambda_cx is not None else 3.0 / (10.0 * 0.5 * wc.max_decel)
    ry = dv.ratio_y
    corners = _box_corners(wc, zone_height)

    def rz_for(cxmin: float) -> float:
        if dv.ratio_z is not None:
            return dv.ratio_z
        h = max(z0, zone_height - z0)
        return max(SQRT5_3, h / (math.sqrt(1.0 - _SECTION_KEPT**2) * cxmin))

    def need(back: float) -> tuple[float, float]:
        """(c_xmin, r_z) covering the body box with O `back` behind the axle."""
        o = np.array([-back, 0.0, z0])
        flat = corners.copy()
        flat[:, 2] = z0  # the 2D footprint at O's height fixes r_z first
        c2 = _required_c_x(flat - o, ry, 10.0, CENTRE_RATIO)
        rz = rz_for(c2)
        return max(c2, _required_c_x(corners - o, ry, rz, CENTRE_RATIO)), rz

    if dv.origin_back is not None:
        back = dv.origin_back
    else:
        candidates = np.arange(0.0, wc.axle_from_rear + 1e-9, 0.01)
        back = float(min(candidates, key=lambda b: need(float(b))[0]))
    c_needed, rz = need(back)
    c_xmin = dv.c_xmin if dv.c_xmin is not None else math.ceil(c_needed * 100.0) / 100.0
    return ZoneGeometry(c_xmin=c_xmin, lambda_cx=lam, zone_height=zone_height, origin_height=z0,
                        origin_back=back, ratio_y=ry, ratio_z=rz)


# --------------------------------------------------------------------------------------------
# The (th, ph) range grid and the binning of points (DVZ.md §2)


@dataclass(frozen=True)
class RangeGrid:
    """A regular (th, ph) grid [rad]: bins [theta_min + i dth, ...), [phi_min + j dph, ...).

    The default is full-azimuth, fed by the obstacle memory (DVZ.md §2: the FOV border then acts
    as a silhouette against free space and needs no special terms)."""

    n_theta: int
    n_phi: int
    theta_min: float = -math.pi
    theta_max: float = math.pi
    phi_min: float = -math.radians(66.0)
    phi_max: float = math.radians(66.0)

    def __post_init__(self) -> None:
        if self.n_theta < 2 or self.n_phi < 1:
            raise ConfigError("range grid: needs at least 2 x 1 bins")
        if not (self.theta_max > self.theta_min and self.phi_max > self.phi_min):
            raise ConfigError("range grid: empty extent")
        if self.theta_max - self.theta_min > 2.0 * math.pi + 1e-9 or self.phi_min < -math.pi / 2 or self.phi_max > math.pi / 2:
            raise ConfigError("range grid: theta spans at most 2 pi and |phi| <= pi/2")

    @staticmethod
    def default(dvz: DvzParams) -> RangeGrid:
        """Full azimuth, |ph| <= dvz.grid_elevation_deg, square bins of dvz.grid_deg."""
        step = math.radians(dvz.grid_deg)
        half = math.radians(dvz.grid_elevation_deg)
        n_phi = max(1, round(2.0 * half / step))
        return RangeGrid(n_theta=round(2.0 * math.pi / step), n_phi=n_phi, phi_min=-half, phi_max=half)

    @property
    def full_azimuth(self) -> bool:
        return abs(self.theta_max - self.theta_min - 2.0 * math.pi) < 1e-9

    @property
    def d_theta(self) -> float:
        return (self.theta_max - self.theta_min) / self.n_theta

    @property
    def d_phi(self) -> float:
        return (self.phi_max - self.phi_min) / self.n_phi

    @property
    def shape(self) -> tuple[int, int]:
        return (self.n_phi, self.n_theta)

    def theta_centres(self) -> np.ndarray:
        return self.theta_min + (np.arange(self.n_theta) + 0.5) * self.d_theta

    def phi_centres(self) -> np.ndarray:
        return self.phi_min + (np.arange(self.n_phi) + 0.5) * self.d_phi


def bin_indices(points_origin_frame: np.ndarray, grid: RangeGrid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(flat bin index, range [m], kept mask) of points (N, 3) relative to O; points outside the
    grid's extent or at O itself are not kept."""
    p = np.asarray(points_origin_frame)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be an (N, 3) array, got shape {p.shape}")
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    rh2 = x * x + y * y
    r = np.sqrt(rh2 + z * z)
    th = np.arctan2(y, x)
    ph = np.arctan2(z, np.sqrt(rh2))
    it = np.floor((th - grid.theta_min) * (1.0 / grid.d_theta)).astype(np.intp)
    ip = np.floor((ph - grid.phi_min) * (1.0 / grid.d_phi)).astype(np.intp)
    if grid.full_azimuth:
        it %= grid.n_theta  # th = +pi lands in the first bin
    keep = (it >= 0) & (it < grid.n_theta) & (ip >= 0) & (ip < grid.n_phi) & (r > 0.0) & np.isfinite(r)
    return ip * grid.n_theta + it, r, keep


def bin_points(points_origin_frame: np.ndarray, grid: RangeGrid) -> np.ndarray:
    """Per-bin minimum range c [m] (n_phi, n_theta), inf where no point falls (DVZ.md §2.2).

    Uses the unbuffered ``np.minimum.at``, which numpy >= 1.25 runs on a fast path (measured
    0.04 ms for 30k points here; a sort-based reduction costs ~0.4 ms)."""
    return _ranges_from(*bin_indices(points_origin_frame, grid), grid)


def bin_labels(points_origin_frame: np.ndarray, labels: np.ndarray, grid: RangeGrid, ranges: np.ndarray) -> np.ndarray:
    """The label (track index or -1) of the point that set each bin's range (n_phi, n_theta)."""
    return _labels_from(*bin_indices(points_origin_frame, grid), labels, grid, ranges)


def bin_points_and_labels(
    points_origin_frame: np.ndarray, labels: np.ndarray | None, grid: RangeGrid
) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`bin_points` and, with ``labels``, :func:`bin_labels`, from one binning of the points (the
    navigator needs both on every control tick; the two arctangents per point are most of the cost)."""
    flat, r, keep = bin_indices(points_origin_frame, grid)
    ranges = _ranges_from(flat, r, keep, grid)
    return ranges, (None if labels is None else _labels_from(flat, r, keep, labels, grid, ranges))


def _ranges_from(flat: np.ndarray, r: np.ndarray, keep: np.ndarray, grid: RangeGrid) -> np.ndarray:
    out = np.full(grid.n_phi * grid.n_theta, np.inf)
    np.minimum.at(out, flat[keep], r[keep])
    return out.reshape(grid.shape)


def _labels_from(flat: np.ndarray, r: np.ndarray, keep: np.ndarray, labels: np.ndarray, grid: RangeGrid,
                 ranges: np.ndarray) -> np.ndarray:
    out = np.full(grid.n_phi * grid.n_theta, -1, dtype=np.intp)
    lab = np.asarray(labels, dtype=np.intp)
    sel = keep & (lab >= 0)
    sel[sel] = r[sel] <= ranges.ravel()[flat[sel]]
    out[flat[sel]] = lab[sel]
    return out.reshape(grid.shape)


# --------------------------------------------------------------------------------------------
# Shape functions tabulated once per grid (everything scales with c_x)


def _bearing_flow(th: np.ndarray, ph: np.ndarray, ev: tuple[float, float, float]) -> dict[str, np.ndarray]:
    """W = (a, b), div W and u_v for a unit translation ev of the robot (DVZ.md §3)."""
    ex, ey, ez = ev
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(ph), np.sin(ph)
    a = (ex * st - ey * ct) / cp
    b = ex * ct * sp + ey * st * sp - ez * cp
    div = (ex * ct + ey * st) * (1.0 / cp + cp) + ez * sp
    uv = ex * ct * cp + ey * st * cp + ez * sp
    return {"a": a, "b": b, "div": div, "uv": uv}


def _rho_and_gradient(th: np.ndarray, ph: np.ndarray, ry: float, rz: float, k: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """rho = d_h/c_x and its partial derivatives in th and ph, from the implicit quadratic:
    d rho = -(dA rho^2 + dB rho) / (2 A rho + B), and 2 A rho + B = sqrt(B^2 - 4AC) > 0."""
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(ph), np.sin(ph)
    iy, iz = 1.0 / (ry * ry), 1.0 / (rz * rz)
    a = ct * ct * cp * cp + st * st * cp * cp * iy + sp * sp * iz
    b = -2.0 * k * ct * cp
    rho = _stable_root(a, b, k * k - 1.0)
    a_th = 2.0 * st * ct * cp * cp * (iy - 1.0)
    b_th = 2.0 * k * st * cp
    a_ph = -2.0 * sp * cp * (ct * ct + st * st * iy) + 2.0 * sp * cp * iz
    b_ph = 2.0 * k * ct * sp
    den = 2.0 * a * rho + b
    return rho, -(a_th * rho * rho + b_th * rho) / den, -(a_ph * rho * rho + b_ph * rho) / den


@dataclass
class ZoneShape:
    """Direction-only tables of one geometry on one grid (c_x = 1): rho, its gradient, the bearing
    flows for ex, ey, ez at bin centres and at the edges between neighbouring bins."""

    geometry: ZoneGeometry
    grid: RangeGrid
    rho: np.ndarray = field(init=False)
    rho_th: np.ndarray = field(init=False)
    rho_ph: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        g, z = self.grid, self.geometry
        th, ph = np.meshgrid(g.theta_centres(), g.phi_centres())
        self.rho, self.rho_th, self.rho_ph = _rho_and_gradient(th, ph, z.ratio_y, z.ratio_z, z.centre_ratio)
        self.flow = {axis: _bearing_flow(th, ph, ev) for axis, ev in (("x", (1.0, 0.0, 0.0)), ("y", (0.0, 1.0, 0.0)), ("z", (0.0, 0.0, 1.0)))}
        # edges between th-neighbours (j, j+1) [wrapping when full azimuth] and ph-neighbours (i, i+1)
        th_e = th + 0.5 * g.d_theta
        ph_e = ph[:-1] + 0.5 * g.d_phi
        rho_te = _rho_and_gradient(th_e, ph, z.ratio_y, z.ratio_z, z.centre_ratio)[0]
        rho_pe = _rho_and_gradient(th[:-1], ph_e, z.ratio_y, z.ratio_z, z.centre_ratio)[0]
        if not g.full_azimuth:
            th_e, rho_te = th_e[:, :-1], rho_te[:, :-1]
        self.rho_th_edge = rho_te
        self.rho_ph_edge = rho_pe
        self.a_edge = {axis: _bearing_flow(th_e, ph[:, : th_e.shape[1]], ev)["a"] for axis, ev in (("x", (1.0, 0.0, 0.0)), ("y", (0.0, 1.0, 0.0)), ("z", (0.0, 0.0, 1.0)))}
        self.b_edge = {axis: _bearing_flow(th[:-1], ph_e, ev)["b"] for axis, ev in (("x", (1.0, 0.0, 0.0)), ("y", (0.0, 1.0, 0.0)), ("z", (0.0, 0.0, 1.0)))}
        self.d_area = g.d_theta * g.d_phi

    def radius(self, c_x: float) -> np.ndarray:
        """d_h [m] at the bin centres."""
        return c_x * self.rho


# --------------------------------------------------------------------------------------------
# Intrusion and its derivatives (DVZ.md §3)


@functools.lru_cache(maxsize=16)
def zone_shape(geometry: ZoneGeometry, grid: RangeGrid) -> ZoneShape:
    """The :class:`ZoneShape` of a geometry on a grid, tabulated once per process: every simulated run and
    preview makes a navigator, and the tables (direction-only, read-only) depend on these two alone."""
    shape = ZoneShape(geometry, grid)
    for a in (shape.rho, shape.rho_th, shape.rho_ph, shape.rho_th_edge, shape.rho_ph_edge,
              *shape.a_edge.values(), *shape.b_edge.values()):
        a.setflags(write=False)
    return shape


@dataclass(frozen=True)
class ZoneTerms:
    """I, S, J_a, F for one range grid at one c_x. J_V = (2 lambda V / c_x) S is built from S.

    ``j_alpha`` is the exact world-frame derivative about O; ``j_alpha_eff`` adds O's sideways
    motion when O is behind the axle (the chair turns about the axle): J_a - x_o F_y (§5).
    ``f_x``/``f_y``/``f_z``: dI/dt per unit speed of the robot along its axes, silhouettes included.
    """

    intrusion: float
    s: float
    j_alpha: float
    j_alpha_eff: float
    f_x: float
    f_y: float
    f_z: float
    g: float
    c_x: float
    n_intruded: int
    d_h: np.ndarray
    d: np.ndarray
    intruded: np.ndarray

    def j_v(self, v: float, lambda_cx: float) -> float:
        """J_V = dI/dV = (2 lambda V / c_x) S."""
        return 2.0 * lambda_cx * v * self.s / self.c_x


def _silhouette_weights(inv1: np.ndarray, inv2: np.ndarray, m1: np.ndarray, m2: np.ndarray,
                        sel1: np.ndarray | None, sel2: np.ndarray | None,
                        dh_edge: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(1/d_1 - 1/d_2, w) for each pair of neighbour bins: its silhouette term is (d_h/2) w (W.n_near->far) ds.

    Without a selection, w = (1/d_near - 1/d_far)^2 on the pairs with a bin in Omega (DVZ.md §3). With one
    (the bins of a moving segment, for G), the square is split by what moves. The outline moves with its
    foreground, so the nearer bin's segment takes it (DVZ.md §3: a still pole in front of an approaching
    wall takes no velocity from the wall) - all of it but the farther side's own edge term,
    1/d_far^2 - 1/d_h^2: what the smooth sum's integration by parts (its d_h/d^2 and 1/d_h parts) leaves
    at the edge of the background's region, which the background's segment takes when it moves. Without
    that share an approaching wall's G behind a still pole came out 2-3 % low against finite differences
    (the unsafe side). A farther bin outside Omega has no region there: its share stays with the nearer.
    The shares add up to the square, so all segments moving together give F's silhouettes back."""
    jump = inv1 - inv2  # > 0 when bin 1 is nearer
    on = m1 | m2
    if sel1 is None or sel2 is None:
        return jump, np.where(on, jump * jump, 0.0)
    one_near = jump > 0
    far = np.minimum(inv1, inv2)
    far_share = far * far - 1.0 / (dh_edge * dh_edge)
    near_sel = np.where(one_near, sel1, sel2)
    far_owner = np.where(np.where(one_near, m2, m1), np.where(one_near, sel2, sel1), near_sel)
    weight = np.where(near_sel, jump * jump - far_share, 0.0) + np.where(far_owner, far_share, 0.0)
    return jump, np.where(on, weight, 0.0)


def _translation_rates(shape: ZoneShape, c_x: float, d_h: np.ndarray, d: np.ndarray, mask: np.ndarray, axis: str,
                       select: np.ndarray | None = None) -> float:
    """F for a unit translation along ``axis``: the smooth sum over Omega plus the silhouettes
    (DVZ.md §3). ``select`` restricts both to a set of bins (one moving segment): the smooth sum to its bins,
    the silhouettes to its share of each outline (:func:`_silhouette_weights`)."""
    fl = shape.flow[axis]
    m = mask if select is None else (mask & select)
    dh, dd = d_h[m], d[m]
    grad_w = c_x * (fl["a"][m] * shape.rho_th[m] + fl["b"][m] * shape.rho_ph[m])  # W . grad d_h
    p = dh * fl["uv"][m] + 0.5 * (dh * fl["div"][m] + grad_w)
    q = 0.5 * (fl["div"][m] / dh - grad_w / (dh * dh))
    smooth = float(np.sum(p / (dd * dd) - q))
    g = shape.grid
    inv = 1.0 / d
    # th-neighbours: bins (i, j) and (i, j+1); the normal from near to far is +e_th if d_j < d_j+1
    if g.full_azimuth:
        d1, d2 = inv, np.roll(inv, -1, axis=1)
        m1, m2 = mask, np.roll(mask, -1, axis=1)
        sel1, sel2 = (None, None) if select is None else (select, np.roll(select, -1, axis=1))
    else:
        d1, d2 = inv[:, :-1], inv[:, 1:]
        m1, m2 = mask[:, :-1], mask[:, 1:]
        sel1, sel2 = (None, None) if select is None else (select[:, :-1], select[:, 1:])
    dh_e = c_x * shape.rho_th_edge
    jump, weight = _silhouette_weights(d1, d2, m1, m2, sel1, sel2, dh_e)
    total_th = float(np.sum(0.5 * dh_e * weight * shape.a_edge[axis] * np.sign(jump))) * g.d_phi
    # ph-neighbours: bins (i, j) and (i+1, j)
    sel1, sel2 = (None, None) if select is None else (select[:-1], select[1:])
    dh_e = c_x * shape.rho_ph_edge
    jump, weight = _silhouette_weights(inv[:-1], inv[1:], mask[:-1], mask[1:], sel1, sel2, dh_e)
    total_ph = float(np.sum(0.5 * dh_e * weight * shape.b_edge[axis] * np.sign(jump))) * g.d_theta
    return smooth * shape.d_area + total_th + total_ph


def zone_terms(shape: ZoneShape, ranges: np.ndarray, c_x: float, labels: np.ndarray | None = None,
               track_velocities: np.ndarray | None = None) -> ZoneTerms:
    """I, S, J_a, F (and G for moving segments) of the range grid ``ranges`` (n_phi, n_theta) [m]
    for the zone of size c_x [m] (DVZ.md §3). Bins with ranges >= d_h are outside Omega and add
    exactly 0 to I.

    ``labels`` (n_phi, n_theta) gives each bin's moving segment (track index, -1 = static) and
    ``track_velocities`` (n_tracks, 3) their ground velocities in the robot's axes [m/s]:
    G = -sum_k v_k . F_k with F_k over segment k's bins (§3, moving obstacles)."""
    d_h = c_x * shape.rho
    c = np.asarray(ranges, dtype=float)
    mask = c < d_h
    n = int(np.count_nonzero(mask))
    d = np.where(mask, c, d_h)
    if n == 0:
        zero = np.zeros_like(d_h, dtype=bool)
        return ZoneTerms(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, c_x, 0, d_h, d, zero)
    dh_m, c_m = d_h[mask], c[mask]
    da = shape.d_area
    intrusion = float(np.sum(dh_m / c_m - 1.0)) * da
    s = float(np.sum(dh_m / c_m)) * da
    j_alpha = -float(np.sum(c_x * shape.rho_th[mask] / c_m)) * da  # -sum (1/d) dd_h/dth
    f_x = _translation_rates(shape, c_x, d_h, d, mask, "x")
    f_y = _translation_rates(shape, c_x, d_h, d, mask, "y")
    f_z = _translation_rates(shape, c_x, d_h, d, mask, "z")
    g = 0.0
    if labels is not None and track_velocities is not None and len(track_velocities):
        vel = np.asarray(track_velocities, dtype=float)
        for k in np.unique(labels[mask & (labels >= 0)]):
            sel = labels == k
            vk = vel[int(k)]
            g -= sum(float(vk[i]) * _translation_rates(shape, c_x, d_h, d, mask, ax, sel)
                     for i, ax in enumerate("xyz") if vk[i] != 0.0)
    x_o = shape.geometry.origin_back
    return ZoneTerms(intrusion, s, j_alpha, j_alpha - x_o * f_y, f_x, f_y, f_z, g, c_x, n, d_h, d, mask)


def intrusion_only(shape: ZoneShape, ranges: np.ndarray, c_x: float) -> float:
    """I alone [-] (tests, finite differences)."""
    d_h = c_x * shape.rho
    m = ranges < d_h
    return float(np.sum(d_h[m] / ranges[m] - 1.0)) * shape.d_area


def paper_radial_f(shape: ZoneShape, ranges: np.ndarray, c_x: float) -> float:
    """The paper's F^Rob.vel = sum d_h cos th cos ph / d^2 (only the radial part, DVZ.md §3)."""
    d_h = c_x * shape.rho
    m = ranges < d_h
    return float(np.sum(d_h[m] * shape.flow["x"]["uv"][m] / ranges[m] ** 2)) * shape.d_area


# --------------------------------------------------------------------------------------------
# Control laws (DVZ.md §4) and saturation


@dataclass(frozen=True)
class LawOutput:
    """What an avoidance law asks for: V_dot [m/s²] and w [rad/s], before saturation."""

    v_dot: float
    w: float
    tie_dir: int  # the latched tie-break side (+1 left, -1 right, 0 none)


def sat(x: float) -> float:
    return max(-1.0, min(1.0, x))


def robust_law(terms: ZoneTerms, v: float, w_nom: float, v_dot_nom: float, dvz: DvzParams, lambda_cx: float,
               tie_dir: int, goal_side: int) -> LawOutput:
    """The recommended robust law (DVZ.md §4), dV_I/dt <= 0 before saturation.

    w_av = -W_s sat((J_a/S)/kappa_a) (scale-free); head-on (|J_a/S| < 0.02 while approaching) it
    turns W_s to the latched ``tie_dir``, chosen once per episode as ``goal_side``; the nominal
    steering is added only if it does not raise I; V_dot = min(V_dot_nom,
    -K_V J_V I - max(0, r)/J_V(max(V, V_eps))) with r = F V + J_a w + G."""
    if terms.n_intruded == 0:
        return LawOutput(v_dot_nom, w_nom, 0)
    ja = terms.j_alpha_eff
    ratio = ja / terms.s
    w_av = -dvz.w_s * sat(ratio / dvz.kappa_a)
    forward_f = terms.f_x
    if abs(ratio) < 0.02 and forward_f > 0.0:
        if tie_dir == 0:
            tie_dir = goal_side if goal_side != 0 else 1
        w_av = tie_dir * dvz.w_s
    w = w_av + (w_nom if ja * w_nom <= 0.0 else 0.0)
    r = forward_f * v + ja * w + terms.g
    jv = terms.j_v(v, lambda_cx)
    jv_eps = terms.j_v(max(v, dvz.v_eps), lambda_cx)
    v_dot = min(v_dot_nom, -dvz.k_v * jv * terms.intrusion - max(0.0, r) / jv_eps)
    return LawOutput(v_dot, w, tie_dir)


def paper_law(terms: ZoneTerms, v: float, dvz: DvzParams, lambda_cx: float, eps: float = 1e-3) -> LawOutput:
    """The paper's law (DVZ.md §4): V_dot = -K_V J_V I - F V / J_V - G J_V/(J_V^2 + eps^2),
    w = -K_r J_a I, with F V / J_V written F c_x / (2 lambda S) (no singularity at V = 0)."""
    if terms.n_intruded == 0:
        return LawOutput(0.0, 0.0, 0)
    jv = terms.j_v(v, lambda_cx)
    drift = terms.f_x * terms.c_x / (2.0 * lambda_cx * terms.s)
    dyn = terms.g * jv / (jv * jv + eps * eps)
    v_dot = -dvz.k_v * jv * terms.intrusion - drift - dyn
    w = -dvz.k_r * terms.j_alpha_eff * terms.intrusion
    return LawOutput(v_dot, w, 0)


def saturate(v_prev: float, w_prev: float, v_dot: float, w: float, dt: float, dvz: DvzParams,
             wc: WheelchairParams, v_max: float | None = None) -> tuple[float, float, bool]:
    """Apply DVZ.md §4's limits: |V_dot| <= accel/decel, 0 <= V <= v_max (no reversing with a
    front-only sensor), |w| <= W_max, |dw/dt| <= dw_max, |V +- wL/2| <= v_wheel.
    Returns (V, w, saturated) with saturated True when any limit changed the command."""
    v_top = wc.max_wheel_speed if v_max is None else min(v_max, wc.max_wheel_speed)
    sat_hit = False
    a_up, a_dn = wc.max_accel, wc.max_decel
    vd = v_dot
    if vd > a_up:
        vd, sat_hit = a_up, True
    elif vd < -a_dn:
        vd, sat_hit = -a_dn, True
    v = v_prev + vd * dt
    if v < 0.0:
        v, sat_hit = 0.0, True
    elif v > v_top:
        v, sat_hit = v_top, True
    wn = w
    if abs(wn) > dvz.w_max:
        wn, sat_hit = math.copysign(dvz.w_max, wn), True
    dw = dvz.dw_max * dt
    if wn > w_prev + dw:
        wn, sat_hit = w_prev + dw, True
    elif wn < w_prev - dw:
        wn, sat_hit = w_prev - dw, True
    half = 0.5 * abs(wn) * wc.wheelbase
    if v + half > wc.max_wheel_speed:
        # keep the turn, give up speed (turning away is what avoids the obstacle)
        v = max(0.0, wc.max_wheel_speed - half)
        sat_hit = True
        if half > wc.max_wheel_speed:
            wn = math.copysign(2.0 * wc.max_wheel_speed / wc.wheelbase, wn)
    return v, wn, sat_hit
