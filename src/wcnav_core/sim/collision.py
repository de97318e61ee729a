"""The wheelchair's body box against the world: collision, clearance and a swept (non-tunnelling) check.

DESIGN.md, "The wheelchair body and what counts as a collision": the body is a box in the wheelchair
frame, x from ``-axle_from_rear`` to ``length - axle_from_rear``, y within ``±width/2``, z from 0 to
``height`` (the origin is the axle midpoint on the floor). A collision is any intersection with an
obstacle solid or a wall; clearance is the smallest distance to any solid reaching below the body's
top, 0 on contact. A solid entirely above the body (underside at or above ``height``) is neither.

Every solid here is a vertical prism (a turned box or a vertical cylinder) or a sphere, and the body
is a vertical prism too, so the distance between body and prism is exact and cheap:
``sqrt(d_xy² + d_z²)`` with d_xy the distance between their footprints and d_z the gap between their
height intervals (the distance between two Cartesian products of convex sets).

A fall (issue 15) is any part of the body's footprint over a drop-off region: the region is taken as
the prism of missing floor below z = 0, which the body (z from 0) touches exactly when the footprints
overlap (:func:`swept_fall`).
"""

from __future__ import annotations

import math

import numpy as np

from ..config import WheelchairParams
from ..geometry import circumscribed_radius
from ..scenario import Obstacle
from ..types import Pose
from .world import BOX, CYLINDER, SPHERE, SolidSet, World

DEFAULT_SWEEP_STEP_M = 0.01  # no point of the body moves further than this between two checks


def _body_dims(wc: WheelchairParams) -> tuple[float, float, float, float]:
    """(offset of the box centre ahead of the axle, half length, half width, height) [m]."""
    return (wc.front - wc.axle_from_rear) / 2.0, wc.length / 2.0, wc.width / 2.0, wc.height


def _as_solidset(solids: SolidSet | tuple[Obstacle, ...] | list[Obstacle]) -> SolidSet:
    return solids if isinstance(solids, SolidSet) else SolidSet.from_obstacles(tuple(solids))


_CORNER_SX = np.array([[1.0, 1.0, -1.0, -1.0]])  # a rectangle's four corners, (+-1, +-1)
_CORNER_SY = np.array([[1.0, -1.0, 1.0, -1.0]])


def _pair_distances(
    kind: np.ndarray,
    lx: np.ndarray,
    ly: np.ndarray,
    zc: np.ndarray,
    phi: np.ndarray,
    half: np.ndarray,
    radius: np.ndarray,
    wc: WheelchairParams,
) -> np.ndarray:
    """Exact body-to-solid distances for P pairs (1-D arrays), the solid given in the body-box frame.

    (lx, ly) is the solid's centre relative to the body box's centre along the body's axes, ``zc`` its
    centre height, ``phi`` a box's yaw relative to the body [rad]. Returns (P,) [m], 0 on contact.
    """
    _, hl, hw, height = _body_dims(wc)
    out = np.empty(lx.shape[0])
    zmin, zmax = zc - half[:, 2], zc + half[:, 2]
    gap_z = np.maximum(np.maximum(zmin - height, -zmax), 0.0)

    rnd = kind != BOX
    if np.any(rnd):
        qx = np.maximum(np.abs(lx[rnd]) - hl, 0.0)
        qy = np.maximum(np.abs(ly[rnd]) - hw, 0.0)
        sph = kind[rnd] == SPHERE
        r = radius[rnd]
        # cylinder: footprint distance, then the height gap; sphere: point-to-box distance minus radius
        d_cyl = np.hypot(np.maximum(np.hypot(qx, qy) - r, 0.0), gap_z[rnd])
        qz = np.maximum(np.abs(zc[rnd] - height / 2.0) - height / 2.0, 0.0)
        d_sph = np.maximum(np.sqrt(qx * qx + qy * qy + qz * qz) - r, 0.0)
        out[rnd] = np.where(sph, d_sph, d_cyl)

    box = kind == BOX
    if np.any(box):
        bx, by, hx, hy = lx[box], ly[box], half[box, 0], half[box, 1]
        c, s = np.cos(phi[box]), np.sin(phi[box])
        ac, as_ = np.abs(c), np.abs(s)
        # Separating axes: the body's two axes and the box's two axes.
        overlap = (
            (np.abs(bx) <= hl + ac * hx + as_ * hy)
            & (np.abs(by) <= hw + as_ * hx + ac * hy)
            & (np.abs(c * bx + s * by) <= hx + ac * hl + as_ * hw)
            & (np.abs(-s * bx + c * by) <= hy + as_ * hl + ac * hw)
        )
        # Disjoint convex polygons: the closest pair has a vertex of one of them. The four corners as a
        # second axis (P, 4): one pass per formula instead of one per corner.
        c2, s2, bx2, by2 = c[:, None], s[:, None], bx[:, None], by[:, None]
        hx2, hy2 = hx[:, None], hy[:, None]
        # the box's corners in the body frame, to the body rectangle
        px = bx2 + c2 * _CORNER_SX * hx2 - s2 * _CORNER_SY * hy2
        py = by2 + s2 * _CORNER_SX * hx2 + c2 * _CORNER_SY * hy2
        best = np.hypot(np.maximum(np.abs(px) - hl, 0.0), np.maximum(np.abs(py) - hw, 0.0)).min(axis=1)
        # the body's corners in the box frame, to the box rectangle
        ux, uy = _CORNER_SX * hl - bx2, _CORNER_SY * hw - by2
        qx = c2 * ux + s2 * uy
        qy = -s2 * ux + c2 * uy
        best = np.minimum(best, np.hypot(np.maximum(np.abs(qx) - hx2, 0.0), np.maximum(np.abs(qy) - hy2, 0.0)).min(axis=1))
        d_xy = np.where(overlap, 0.0, best)
        out[box] = np.hypot(d_xy, gap_z[box])
    return out


def _distance_matrix(
    px: np.ndarray,
    py: np.ndarray,
    heading: np.ndarray,
    solids: SolidSet,
    centers: np.ndarray,
    wc: WheelchairParams,
    mode: str,
) -> np.ndarray:
    """Distances (K, M) from K body poses to M solids whose centres at each pose's time are ``centers``.

    Solids entirely above the body get inf. ``mode`` picks the bounding-circle prefilter: ``"contact"``
    computes exactly only the pairs that might touch (the rest get inf), ``"min"`` only the pairs that
    might hold each pose's smallest distance, ``"all"`` every pair.
    """
    off, hl, hw, height = _body_dims(wc)
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    rx = centers[..., 0] - (px + np.cos(heading) * off)[:, None]
    ry = centers[..., 1] - (py + np.sin(heading) * off)[:, None]
    lx, ly = c * rx + s * ry, -s * rx + c * ry
    k, m = lx.shape
    zc = centers[..., 2]
    above = (zc - solids.half[None, :, 2]) >= height
    centre_xy = np.hypot(lx, ly)
    lower = centre_xy - math.hypot(hl, hw) - solids.footprint_radius[None, :]
    if mode == "contact":
        cand = (lower <= 1e-9) & ~above
    elif mode == "min":
        upper = np.where(above, np.inf, np.hypot(centre_xy, zc - height / 2.0))
        cand = (lower <= upper.min(axis=1, keepdims=True)) & ~above
    else:
        cand = ~above
    out = np.full((k, m), np.inf)
    ki, mi = np.nonzero(cand)
    if ki.size:
        phi = solids.yaw[mi] - heading[ki]
        out[ki, mi] = _pair_distances(
            solids.kind[mi], lx[ki, mi], ly[ki, mi], zc[ki, mi], phi, solids.half[mi], solids.radius[mi], wc
        )
    return out


def body_solid_distances(
    pose: Pose, solids: SolidSet | tuple[Obstacle, ...] | list[Obstacle], wc: WheelchairParams
) -> np.ndarray:
    """Distance [m] from the body at ``pose`` to each solid (M,), 0 on contact, inf above the body."""
    ss = _as_solidset(solids)
    if len(ss) == 0:
        return np.zeros(0)
    one = np.array([0.0])
    return _distance_matrix(one + pose.x, one + pose.y, one + pose.heading, ss, ss.center[None], wc, "all")[0]


def point_solid_distances(
    xy: tuple[float, float], solids: SolidSet | tuple[Obstacle, ...] | list[Obstacle], z_max: float
) -> np.ndarray:
    """Horizontal distance [m] from a floor point to the footprint of each solid's part below ``z_max``
    (M,): 0 inside it, inf for a solid entirely above ``z_max``."""
    ss = _as_solidset(solids)
    px, py = float(xy[0]), float(xy[1])
    out = np.full(len(ss), np.inf)
    for j in range(len(ss)):
        r = footprint_radius_below(ss, j, z_max)
        if r is None:
            continue
        cx, cy = ss.center[j, 0] - px, ss.center[j, 1] - py
        if ss.kind[j] == BOX:
            c, s = math.cos(ss.yaw[j]), math.sin(ss.yaw[j])
            qx = max(abs(c * cx + s * cy) - ss.half[j, 0], 0.0)
            qy = max(abs(-s * cx + c * cy) - ss.half[j, 1], 0.0)
            out[j] = math.hypot(qx, qy)
        else:
            out[j] = max(math.hypot(cx, cy) - r, 0.0)
    return out


def footprint_radius_below(ss: SolidSet, j: int, z_max: float) -> float | None:
    """For a cylinder or sphere: the radius of its footprint below ``z_max`` (a sphere reaching only a
    little below it shows a small cap); for a box: its half diagonal. None when entirely above."""
    zc, hz = float(ss.center[j, 2]), float(ss.half[j, 2])
    if zc - hz >= z_max:
        return None
    if ss.kind[j] == SPHERE:
        r = float(ss.radius[j])
        return r if zc <= z_max else math.sqrt(max(r * r - (zc - z_max) ** 2, 0.0))
    if ss.kind[j] == CYLINDER:
        return float(ss.radius[j])
    return math.hypot(ss.half[j, 0], ss.half[j, 1])


def collides(pose: Pose, world: World, t: float, wc: WheelchairParams) -> bool:
    """Whether the body at ``pose`` touches any obstacle or wall at time t [s]."""
    return bool(
        _collides_many(np.array([pose.x]), np.array([pose.y]), np.array([pose.heading]), np.array([t]), world, wc)[0]
    )


def _distances_many(px, py, heading, times, world: World, wc: WheelchairParams, mode: str) -> np.ndarray | None:
    """(K, M) body-to-solid distances of K poses, each at its own time (see ``_distance_matrix`` for
    ``mode``); None in an empty world."""
    solids = world.solids_at(0.0)
    if len(solids) == 0:
        return None
    centers = (
        world.centers_at(times) if world.has_moving else np.broadcast_to(solids.center, (px.shape[0], len(solids), 3))
    )
    return _distance_matrix(px, py, heading, solids, centers, wc, mode)


def _collides_many(px, py, heading, times, world: World, wc: WheelchairParams) -> np.ndarray:
    d = _distances_many(px, py, heading, times, world, wc, "contact")
    return np.zeros(px.shape[0], dtype=bool) if d is None else np.any(d <= 0.0, axis=1)


def _min_distances_many(px, py, heading, times, world: World, wc: WheelchairParams) -> np.ndarray:
    """Each pose's smallest distance [m] to the solids at its time (K,); inf in an empty world."""
    d = _distances_many(px, py, heading, times, world, wc, "min")
    return np.full(px.shape[0], np.inf) if d is None else d.min(axis=1)


def clearance(pose: Pose, world: World, t: float, wc: WheelchairParams) -> float:
    """Smallest 3D distance [m] between the body and any solid reaching below its top, or a wall;
    0 on contact, inf in an empty world."""
    solids = world.solids_at(t)
    if len(solids) == 0:
        return math.inf
    one = np.array([0.0])
    d = _distance_matrix(one + pose.x, one + pose.y, one + pose.heading, solids, solids.center[None], wc, "min")
    return float(d.min())


def swept_collision(
    pose_a: Pose,
    pose_b: Pose,
    world: World,
    t_a: float,
    t_b: float,
    wc: WheelchairParams,
    step_m: float = DEFAULT_SWEEP_STEP_M,
) -> float | None:
    """Time [s] of the first contact while the body moves from ``pose_a`` (at ``t_a``) to ``pose_b``
    (at ``t_b``), or None.

    The motion is interpolated linearly in (x, y, heading) — a chord of the control tick's arc, within
    a fraction of a millimetre for ticks of a few centimetres — and checked at steps where no point
    of the body, and no obstacle, moves more than ``step_m``: nothing thinner than that can slip
    between two checks (a 4 cm table leg needs a step under 4 cm). The time of contact is refined by
    bisection to within 1/64 of a step.
    """
    return _sweep(pose_a, pose_b, world, t_a, t_b, wc, step_m, with_clearance=False)[0]


def swept_collision_and_clearance(
    pose_a: Pose,
    pose_b: Pose,
    world: World,
    t_a: float,
    t_b: float,
    wc: WheelchairParams,
    step_m: float = DEFAULT_SWEEP_STEP_M,
) -> tuple[float | None, float]:
    """:func:`swept_collision` and the :func:`clearance` at ``pose_b`` (time ``t_b``) in one pass over
    the solids (the simulator needs both on every tick). The clearance is 0 after a contact."""
    return _sweep(pose_a, pose_b, world, t_a, t_b, wc, step_m, with_clearance=True)


def sweep_travel(pose_a: Pose, pose_b: Pose, world: World, t_a: float, t_b: float, wc: WheelchairParams) -> float:
    """How far [m] any point of the body, plus any point of an obstacle, can move while the body goes from
    ``pose_a`` to ``pose_b`` (interpolated in x, y, heading) between t_a and t_b [s]: no body-to-solid
    distance changes by more than this."""
    dth = math.remainder(pose_b.heading - pose_a.heading, 2.0 * math.pi)
    travel = math.hypot(pose_b.x - pose_a.x, pose_b.y - pose_a.y) + abs(dth) * circumscribed_radius(wc)
    return travel + world.max_obstacle_speed * abs(t_b - t_a)


def _sweep(
    pose_a: Pose, pose_b: Pose, world: World, t_a: float, t_b: float, wc: WheelchairParams, step_m: float,
    *, with_clearance: bool,
) -> tuple[float | None, float]:
    dth = math.remainder(pose_b.heading - pose_a.heading, 2.0 * math.pi)
    travel = sweep_travel(pose_a, pose_b, world, t_a, t_b, wc)
    n = max(1, math.ceil(travel / step_m))

    def poses_at(f: np.ndarray) -> tuple[np.ndarray, ...]:
        return (
            pose_a.x + f * (pose_b.x - pose_a.x),
            pose_a.y + f * (pose_b.y - pose_a.y),
            pose_a.heading + f * dth,
            t_a + f * (t_b - t_a),
        )

    if with_clearance:
        # The distance from the body to a solid changes by no more than the farthest any point of either
        # moves (travel bounds both): clear by more than that at the end of the tick, the body touched
        # nothing during it, and the samples in between need no check (most ticks of a run).
        d_end = float(_min_distances_many(*poses_at(np.ones(1)), world, wc)[0])
        if d_end > travel:
            return None, d_end
    fr = np.linspace(0.0, 1.0, n + 1)
    if with_clearance:
        # each sample's smallest distance: a contact is one of 0, and the last sample's is the clearance
        d_min = _min_distances_many(*poses_at(fr), world, wc)
        hits = d_min <= 0.0
        clear = float(d_min[-1])
    else:
        hits = _collides_many(*poses_at(fr), world, wc)
        clear = math.inf
    if not np.any(hits):
        return None, clear
    k = int(np.argmax(hits))
    if k == 0:
        return t_a, 0.0
    lo, hi = fr[k - 1], fr[k]
    for _ in range(6):  # bisection: the contact lies between a free and a touching sample
        mid = np.array([(lo + hi) / 2.0])
        if _collides_many(*poses_at(mid), world, wc)[0]:
            hi = mid[0]
        else:
            lo = mid[0]
    return float(t_a + hi * (t_b - t_a)), 0.0


def dropoff_distances(pose: Pose, world: World, wc: WheelchairParams) -> np.ndarray:
    """Horizontal distance [m] from the body's footprint at ``pose`` to each drop-off region of the
    world (M,), 0 when the footprint is over it (a fall); empty without drop-offs."""
    pits = world.pit_solids
    if pits is None:
        return np.zeros(0)
    return body_solid_distances(pose, pits, wc)


def swept_fall(
    pose_a: Pose,
    pose_b: Pose,
    world: World,
    t_a: float,
    t_b: float,
    wc: WheelchairParams,
    step_m: float = DEFAULT_SWEEP_STEP_M,
) -> tuple[float, int] | None:
    """(time [s], index into ``Scenario.dropoffs``) of the first moment the body's footprint is over a
    drop-off while it moves from ``pose_a`` to ``pose_b``, or None. Interpolated and refined as in
    :func:`swept_collision` (no body point moves more than ``step_m`` between two checks)."""
    pits = world.pit_solids
    if pits is None:
        return None
    dth = math.remainder(pose_b.heading - pose_a.heading, 2.0 * math.pi)
    travel = math.hypot(pose_b.x - pose_a.x, pose_b.y - pose_a.y) + abs(dth) * circumscribed_radius(wc)
    if float(np.min(body_solid_distances(pose_b, pits, wc))) > travel:
        return None  # no body point came nearer a region than its end distance less the travel: over none
    n = max(1, math.ceil(travel / step_m))
    centers = pits.center[None]

    def over(f: np.ndarray) -> np.ndarray:
        px, py = pose_a.x + f * (pose_b.x - pose_a.x), pose_a.y + f * (pose_b.y - pose_a.y)
        d = _distance_matrix(px, py, pose_a.heading + f * dth, pits, np.broadcast_to(centers, (f.shape[0], *pits.center.shape)), wc, "contact")
        return d <= 0.0

    fr = np.linspace(0.0, 1.0, n + 1)
    hits = over(fr)
    rows = np.flatnonzero(hits.any(axis=1))
    if not rows.size:
        return None
    k = int(rows[0])
    if k == 0:
        return t_a, int(np.argmax(hits[0]))
    lo, hi = fr[k - 1], fr[k]
    for _ in range(6):  # bisection: the footprint goes over the edge between a clear and an over sample
        mid = (lo + hi) / 2.0
        if over(np.array([mid]))[0].any():
            hi = mid
        else:
            lo = mid
    return float(t_a + hi * (t_b - t_a)), int(np.argmax(over(np.array([hi]))[0]))
