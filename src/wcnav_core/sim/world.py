"""The simulated 3D world: a scenario's solids at time t, and a vectorised raycast against them.

Solids are boxes (turned about z), vertical cylinders (with caps) and spheres, plus the floor z = 0
and the room's walls (0.1 m boxes whose inner faces are the room bounds). Drop-offs (pits) cut holes
in the floor: a ray whose floor crossing lies inside one goes on down to the pit's lower floor or its
vertical side, whichever it meets first (:func:`pit_floor`). A ray is ``o + s * d``;
distances are in units of ``|d|`` (metres for unit directions; the simulated Kinect passes rays
whose optical-axis component is 1, so the distance it gets back is the depth z itself).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..config import WheelchairParams
from ..scenario import Dropoff, Obstacle, Scenario
from ..types import Pose

BOX, CYLINDER, SPHERE = 0, 1, 2
_KIND_CODE = {"box": BOX, "cylinder": CYLINDER, "sphere": SPHERE}


@dataclass(frozen=True)
class SolidSet:
    """Solids as arrays (M,) / (M, 3) for vectorised geometry; all positions at one instant.

    ``half`` is the half extents along the solid's own axes (cylinder: r, r, h/2; sphere: r, r, r),
    ``yaw`` [rad] turns a box about z, ``radius`` is the cylinder/sphere radius (0 for boxes).
    ``is_wall`` marks the room's walls. ``index`` maps back to ``Scenario.solids()`` order.
    """

    kind: np.ndarray
    center: np.ndarray
    half: np.ndarray
    yaw: np.ndarray
    radius: np.ndarray
    is_wall: np.ndarray
    names: tuple[str, ...]

    @staticmethod
    def from_obstacles(solids: tuple[Obstacle, ...] | list[Obstacle], n_walls: int = 0) -> SolidSet:
        m = len(solids)
        is_wall = np.zeros(m, dtype=bool)
        if n_walls:
            is_wall[m - n_walls :] = True
        return SolidSet(
            kind=np.array([_KIND_CODE[o.kind] for o in solids], dtype=np.int8),
            center=np.array([o.center for o in solids], dtype=float).reshape(m, 3),
            half=np.array([o.half_extents for o in solids], dtype=float).reshape(m, 3),
            yaw=np.array([math.radians(o.yaw_deg) for o in solids], dtype=float),
            radius=np.array([o.radius for o in solids], dtype=float),
            is_wall=is_wall,
            names=tuple(o.name or f"{o.kind} {i}" for i, o in enumerate(solids)),
        )

    def __len__(self) -> int:
        return int(self.kind.shape[0])

    @property
    def z_min(self) -> np.ndarray:
        return self.center[:, 2] - self.half[:, 2]

    @property
    def z_max(self) -> np.ndarray:
        return self.center[:, 2] + self.half[:, 2]

    @cached_property
    def footprint_radius(self) -> np.ndarray:
        """Radius of the vertical cylinder about each centre that holds the solid [m]."""
        return np.where(self.kind == BOX, np.hypot(self.half[:, 0], self.half[:, 1]), self.radius)

    @cached_property
    def bounding_radius(self) -> np.ndarray:
        """Radius of the sphere about each centre that holds the solid [m]."""
        return np.linalg.norm(self.half, axis=1)

    def moved(self, center: np.ndarray) -> SolidSet:
        """The same solids at other centres (the radii, which do not depend on them, carried over)."""
        out = SolidSet(self.kind, center, self.half, self.yaw, self.radius, self.is_wall, self.names)
        out.__dict__["footprint_radius"] = self.footprint_radius
        out.__dict__["bounding_radius"] = self.bounding_radius
        return out


@dataclass(frozen=True)
class PitSet:
    """Drop-off regions as arrays (M,) / (M, 2): the holes in the floor, in ``Scenario.dropoffs`` order.

    ``half`` is a box's half extents (x, y) along its own axes (a cylinder: r, r), ``yaw`` [rad] turns a
    box, ``radius`` is a cylinder's (0 for boxes), ``depth`` how far below z = 0 the lower floor lies.
    """

    is_box: np.ndarray
    center: np.ndarray
    half: np.ndarray
    yaw: np.ndarray
    radius: np.ndarray
    depth: np.ndarray

    @staticmethod
    def from_dropoffs(dropoffs: tuple[Dropoff, ...] | list[Dropoff]) -> PitSet:
        m = len(dropoffs)
        return PitSet(
            is_box=np.array([d.kind == "box" for d in dropoffs], dtype=bool),
            center=np.array([d.center for d in dropoffs], dtype=float).reshape(m, 2),
            half=np.array(
                [(d.size[0] / 2, d.size[1] / 2) if d.kind == "box" else (d.radius, d.radius) for d in dropoffs],
                dtype=float,
            ).reshape(m, 2),
            yaw=np.array([math.radians(d.yaw_deg) for d in dropoffs], dtype=float),
            radius=np.array([d.radius for d in dropoffs], dtype=float),
            depth=np.array([d.depth for d in dropoffs], dtype=float),
        )

    def __len__(self) -> int:
        return int(self.is_box.shape[0])

    @cached_property
    def footprint_radius(self) -> np.ndarray:
        """Radius of the disc about each centre that holds the region [m]."""
        return np.where(self.is_box, np.hypot(self.half[:, 0], self.half[:, 1]), self.radius)


def pit_floor(pits: PitSet, ox, oy, oz, dx, dy, dz, s_floor: np.ndarray, reach: float = math.inf) -> np.ndarray | None:
    """Distances along rays (1-D arrays) whose floor crossing ``s_floor`` lies inside a drop-off: to the
    pit's lower floor or side wall, whichever the ray meets first. Returns a new array of the distances
    (``s_floor`` where no pit is crossed), or None when no ray enters a pit (the floor stands).

    ``ox, oy, oz`` are scalars or per-ray arrays; pits farther than ``reach`` from a (scalar) origin are
    skipped. Regions should not overlap: each pit's sides are walls even where another region touches.
    """
    with np.errstate(invalid="ignore"):  # inf * 0 for rays that never meet the floor: NaN, inside nothing
        fx = ox + s_floor * dx
        fy = oy + s_floor * dy
    out = None
    scalar = np.ndim(ox) == 0
    for j in range(len(pits)):
        cx, cy = float(pits.center[j, 0]), float(pits.center[j, 1])
        if scalar and math.hypot(cx - ox, cy - oy) - float(pits.footprint_radius[j]) > reach:
            continue
        lx, ly = fx - cx, fy - cy
        hx, hy = float(pits.half[j, 0]), float(pits.half[j, 1])
        with np.errstate(invalid="ignore"):
            if pits.is_box[j]:
                c, s = math.cos(pits.yaw[j]), math.sin(pits.yaw[j])
                inside = (np.abs(c * lx + s * ly) <= hx) & (np.abs(-s * lx + c * ly) <= hy)
            else:
                inside = lx * lx + ly * ly <= hx * hx
        idx = np.flatnonzero(inside)
        if not idx.size:
            continue
        rdx, rdy, rdz = dx[idx], dy[idx], dz[idx]
        rox = ox if scalar else ox[idx]
        roy = oy if scalar else oy[idx]
        roz = oz if scalar else oz[idx]
        with np.errstate(divide="ignore", invalid="ignore"):
            exit_s = (-float(pits.depth[j]) - roz) / rdz  # the lower floor
            if pits.is_box[j]:
                # the far side of each slab along the box's own axes (the ray is inside the box there)
                qx, qy = c * (rox - cx) + s * (roy - cy), -s * (rox - cx) + c * (roy - cy)
                ux, uy = c * rdx + s * rdy, -s * rdx + c * rdy
                sx = (np.copysign(hx, ux) - qx) / ux
                sy = (np.copysign(hy, uy) - qy) / uy
                exit_s = np.fmin(exit_s, np.fmin(np.where(ux != 0, sx, np.inf), np.where(uy != 0, sy, np.inf)))
            else:
                qx, qy = rox - cx, roy - cy
                a = rdx * rdx + rdy * rdy
                b = qx * rdx + qy * rdy
                disc = b * b - a * (qx * qx + qy * qy - hx * hx)
                side = (-b + np.sqrt(np.maximum(disc, 0.0))) / a
                exit_s = np.fmin(exit_s, np.where(a > 1e-18, side, np.inf))
        if out is None:
            out = np.array(s_floor, dtype=float, copy=True)
        out[idx] = np.maximum(exit_s, s_floor[idx])  # never nearer than the opening (rounding at its rim)
    return out


class _WalkerClock:
    """A yielding walker's own clock tau(t): piecewise linear in t with slope +1 (walking on along its
    path), -1 (walking back) or 0 (waiting); its centre at t is its free path's centre at tau(t)."""

    def __init__(self) -> None:
        self.knots_t = np.array([0.0])
        self.knots_tau = np.array([0.0])
        self.slope = 1.0
        self.direction = 1.0  # the last non-zero slope
        self.last_t = -math.inf

    def tau(self, times: np.ndarray) -> np.ndarray:
        kt, ktau = self.knots_t, self.knots_tau
        inside = np.interp(times, kt, ktau)
        return np.where(times > kt[-1], ktau[-1] + self.slope * (times - kt[-1]), inside)

    def set_slope(self, t: float, slope: float) -> None:
        if slope == self.slope:
            return
        tau_t = float(self.tau(np.array([t]))[0])
        if t > self.knots_t[-1]:
            self.knots_t = np.append(self.knots_t, t)
            self.knots_tau = np.append(self.knots_tau, tau_t)
        self.slope = slope
        if slope != 0.0:
            self.direction = slope


class World:
    """A scenario's solids over time, and raycasts against them (the floor z = 0 counts as a hit).

    Moving obstacles that ``yield`` (pedestrians) only do so when the loop tells the world where the
    chair is, once per control tick, with :meth:`observe_chair`; otherwise they walk their path blind.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.room = scenario.room
        self.obstacles = scenario.obstacles
        walls = scenario.room.walls() if scenario.room is not None else ()
        self._static = SolidSet.from_obstacles(tuple(scenario.obstacles) + walls, n_walls=len(walls))
        self._moving = [i for i, o in enumerate(scenario.obstacles) if o.is_moving]
        # Constant-velocity and shuttling obstacles, prepared for vectorised positions over many times.
        self._vel = {
            i: np.array(scenario.obstacles[i].velocity)
            for i in self._moving
            if scenario.obstacles[i].velocity is not None
        }
        self._shuttle: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, float]] = {}
        for i in self._moving:
            o = scenario.obstacles[i]
            if o.waypoints is not None:
                pts = np.array(o.waypoints, dtype=float)
                cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
                self._shuttle[i] = (pts[:, 0], pts[:, 1], cum, o.speed)
        self._clocks = {i: _WalkerClock() for i in self._moving if scenario.obstacles[i].yields}
        self.dropoffs = scenario.dropoffs
        self.pits: PitSet | None = PitSet.from_dropoffs(scenario.dropoffs) if scenario.dropoffs else None
        # the same regions as prisms below the floor, for the fall check (sim.collision.swept_fall)
        self.pit_solids: SolidSet | None = (
            SolidSet.from_obstacles(tuple(d.as_prism() for d in scenario.dropoffs)) if scenario.dropoffs else None
        )

    @property
    def has_moving(self) -> bool:
        return bool(self._moving)

    @cached_property
    def max_obstacle_speed(self) -> float:
        """The fastest obstacle's speed [m/s] (0 for a static world)."""
        speeds = [float(np.linalg.norm(v)) for v in self._vel.values()]
        speeds += [sh[3] for sh in self._shuttle.values()]
        return max(speeds, default=0.0)

    def centers_at(self, times: np.ndarray) -> np.ndarray:
        """Every solid's centre at each of ``times`` (K,): (K, M, 3) [m]."""
        times = np.asarray(times, dtype=float).reshape(-1)
        out = np.broadcast_to(self._static.center, (times.shape[0], *self._static.center.shape)).copy()
        for i, v in self._vel.items():
            out[:, i, :] = self._static.center[i] + self._own_time(i, times)[:, None] * v
        for i in self._shuttle:
            out[:, i, :2] = self._shuttle_xy(i, self._own_time(i, times))
        return out

    def _own_time(self, i: int, times: np.ndarray) -> np.ndarray:
        clock = self._clocks.get(i)
        return clock.tau(times) if clock is not None else np.maximum(times, 0.0)

    def _shuttle_xy(self, i: int, tau: np.ndarray) -> np.ndarray:
        """(K, 2) positions of shuttling obstacle ``i`` after walking for ``tau`` [s] (negative: backwards)."""
        xs, ys, cum, speed = self._shuttle[i]
        total = cum[-1]
        if total <= 0.0:
            return np.column_stack((np.full(tau.shape, xs[0]), np.full(tau.shape, ys[0])))
        s = np.mod(speed * tau, 2.0 * total)
        s = np.where(s > total, 2.0 * total - s, s)  # walking back
        return np.column_stack((np.interp(s, cum, xs), np.interp(s, cum, ys)))

    def _center_after(self, i: int, tau: np.ndarray) -> np.ndarray:
        """(K, 3) centres of moving obstacle ``i`` at its own times ``tau``."""
        c = np.broadcast_to(self._static.center[i], (tau.shape[0], 3)).copy()
        if i in self._vel:
            c += tau[:, None] * self._vel[i]
        else:
            c[:, :2] = self._shuttle_xy(i, tau)
        return c

    def observe_chair(
        self, pose: Pose, t: float, wc: WheelchairParams, lookahead_s: float = 0.5, gap_m: float = 0.1
    ) -> None:
        """Let the yielding walkers decide how to move from t [s] until the next call, seeing the chair
        at ``pose``.

        A walker keeps going when the spot it would reach ``lookahead_s`` later is more than ``gap_m``
        from the chair's body; otherwise it turns back if that way is clear, and waits if neither is:
        a person does not walk into a wheelchair (the chair driving into a person is still a collision).
        Call it once per control tick with increasing t; a call for an earlier t changes nothing.
        """
        if not self._clocks:
            return
        from .collision import body_solid_distances  # collision builds on this module

        for i, clock in self._clocks.items():
            if t <= clock.last_t:
                continue
            clock.last_t = t
            tau = float(clock.tau(np.array([t]))[0])
            d = clock.direction
            probe = self._center_after(i, np.array([tau + d * lookahead_s, tau - d * lookahead_s]))
            pair = SolidSet(
                self._static.kind[[i, i]],
                probe,
                self._static.half[[i, i]],
                self._static.yaw[[i, i]],
                self._static.radius[[i, i]],
                self._static.is_wall[[i, i]],
                (self._static.names[i],) * 2,
            )
            ahead, behind = body_solid_distances(pose, pair, wc)
            if ahead > gap_m:
                clock.set_slope(t, d)
            elif behind > gap_m:
                clock.set_slope(t, -d)
            else:
                clock.set_slope(t, 0.0)

    def solids_at(self, t: float) -> SolidSet:
        """Obstacles then walls, positioned at time t [s]."""
        if not self._moving:
            return self._static
        return self._static.moved(self.centers_at(np.array([t]))[0])

    def raycast(self, origins: np.ndarray, dirs: np.ndarray, t: float = 0.0, max_range: float = math.inf) -> np.ndarray:
        """Distance along each ray ``o + s d`` to the first solid or the floor, in units of |d|.

        ``origins`` is (3,) (one for all rays) or (N, 3); ``dirs`` is (N, 3). Returns (N,) float64,
        ``inf`` where nothing is hit within ``max_range``. A ray starting inside a solid gets 0.
        """
        d = np.asarray(dirs, dtype=float)
        if d.ndim != 2 or d.shape[1] != 3:
            raise ValueError(f"dirs must be (N, 3), got {d.shape}")
        o = np.asarray(origins, dtype=float)
        if o.shape == (3,):
            ox, oy, oz = float(o[0]), float(o[1]), float(o[2])
        elif o.shape == d.shape:
            ox, oy, oz = o[:, 0], o[:, 1], o[:, 2]
        else:
            raise ValueError(f"origins must be (3,) or {d.shape}, got {o.shape}")
        dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
        best = ray_floor(oz, dz)
        if self.pits is not None:
            pit = pit_floor(self.pits, ox, oy, oz, dx, dy, dz, best)
            best = best if pit is None else pit
        solids = self.solids_at(t)
        walls_done = False
        if self.room is not None and _inside_room(self.room.bounds, self.room.height, ox, oy, oz):
            best = np.minimum(best, ray_room_interior(self.room.bounds, self.room.height, ox, oy, oz, dx, dy, dz))
            walls_done = True
        reach = max_range * float(np.max(np.linalg.norm(d, axis=1))) if d.shape[0] else 0.0
        origin_pts = np.reshape(o, (-1, 3))
        for j in range(len(solids)):
            if walls_done and solids.is_wall[j]:
                continue
            c = solids.center[j]
            if math.isfinite(reach):
                gap = float(np.min(np.linalg.norm(origin_pts - c, axis=1))) - float(solids.bounding_radius[j])
                if gap > reach:  # cull: out of range
                    continue
            best = np.minimum(best, ray_solid(solids, j, ox, oy, oz, dx, dy, dz))
        best = np.where(best <= max_range, best, np.inf)
        return best


def _inside_room(bounds: tuple[float, float, float, float], height: float, ox, oy, oz) -> bool:
    x0, y0, x1, y1 = bounds
    return bool(np.all((ox > x0) & (ox < x1) & (oy > y0) & (oy < y1) & (oz >= 0.0) & (oz < height)))


def ray_floor(oz, dz: np.ndarray) -> np.ndarray:
    """Distance to the floor plane z = 0 for rays going down from above it; inf otherwise."""
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -oz / dz
    return np.where((dz < 0) & (s >= 0), s, np.inf)


def ray_room_interior(bounds, height: float, ox, oy, oz, dx, dy, dz, inv: tuple | None = None) -> np.ndarray:
    """Distance to the room's walls from inside it (the walls' inner faces; nothing above ``height``).

    Cheaper than four box slab tests: from inside, each axis has one exit face, the farther of the
    two plane crossings (±inf for a ray parallel to it). ``inv``: (1/dx, 1/dy, 1/dz) when the caller
    has them.
    """
    x0, y0, x1, y1 = bounds
    with np.errstate(divide="ignore", invalid="ignore"):
        ix, iy = (1.0 / dx, 1.0 / dy) if inv is None else inv[:2]
        tx = np.maximum((x0 - ox) * ix, (x1 - ox) * ix)
        ty = np.maximum((y0 - oy) * iy, (y1 - oy) * iy)
    s = np.minimum(tx, ty)
    z = oz + s * dz
    return np.where(z <= height, s, np.inf)


def ray_solid(solids: SolidSet, j: int, ox, oy, oz, dx, dy, dz, inv: tuple | None = None) -> np.ndarray:
    """Distance to solid ``j`` of ``solids`` along each ray (inf for a miss). ``inv``: (1/dx, 1/dy, 1/dz)
    when the caller has them (an unturned box's slab test then divides nothing)."""
    kind = int(solids.kind[j])
    c = solids.center[j]
    if kind == BOX:
        return ray_box(ox - c[0], oy - c[1], oz - c[2], dx, dy, dz, solids.half[j], float(solids.yaw[j]), inv)
    if kind == CYLINDER:
        return ray_cylinder(
            ox - c[0], oy - c[1], oz - c[2], dx, dy, dz, float(solids.radius[j]), float(solids.half[j, 2])
        )
    return ray_sphere(ox - c[0], oy - c[1], oz - c[2], dx, dy, dz, float(solids.radius[j]))


def _interval_hit(lo, hi) -> np.ndarray:
    """First non-negative entry of the interval [lo, hi] along each ray, inf when empty or behind."""
    return np.where((lo <= hi) & (hi >= 0), np.maximum(lo, 0.0), np.inf)


def ray_box(ox, oy, oz, dx, dy, dz, half: np.ndarray, yaw: float, inv: tuple | None = None) -> np.ndarray:
    """Slab test for a box centred at the origin with half extents ``half``, turned by ``yaw`` [rad].
    ``inv``: (1/dx, 1/dy, 1/dz) when the caller has them (used for an unturned box)."""
    if yaw != 0.0:
        c, s = math.cos(yaw), math.sin(yaw)
        ox, oy = c * ox + s * oy, -s * ox + c * oy
        dx, dy = c * dx + s * dy, -s * dx + c * dy
        inv = None
    lo = hi = None
    with np.errstate(divide="ignore", invalid="ignore"):
        if inv is None:
            inv = (1.0 / dx, 1.0 / dy, 1.0 / dz)
        for o, i_d, h in ((ox, inv[0], half[0]), (oy, inv[1], half[1]), (oz, inv[2], half[2])):
            t1 = (-h - o) * i_d
            t2 = (h - o) * i_d
            a, b = np.minimum(t1, t2), np.maximum(t1, t2)
            lo = a if lo is None else np.maximum(lo, a)
            hi = b if hi is None else np.minimum(hi, b)
    return _interval_hit(lo, hi)


def ray_cylinder(ox, oy, oz, dx, dy, dz, radius: float, half_height: float) -> np.ndarray:
    """A vertical cylinder centred at the origin: the side's quadratic intersected with the caps' slab."""
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy  # half of the usual b
    c = ox * ox + oy * oy - radius * radius
    disc = b * b - a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.sqrt(np.maximum(disc, 0.0))
        t_in = (-b - root) / a
        t_out = (-b + root) / a
        inv = 1.0 / dz
        z1 = (-half_height - oz) * inv
        z2 = (half_height - oz) * inv
    # A vertical ray (a = 0) is inside the side for all s when its origin is within the radius.
    vertical = a <= 1e-18
    t_in = np.where(vertical, np.where(c <= 0, -np.inf, np.inf), t_in)
    t_out = np.where(vertical, np.where(c <= 0, np.inf, -np.inf), t_out)
    miss = (disc < 0) & ~vertical
    lo = np.maximum(t_in, np.minimum(z1, z2))
    hi = np.minimum(t_out, np.maximum(z1, z2))
    return np.where(miss, np.inf, _interval_hit(lo, hi))


def ray_sphere(ox, oy, oz, dx, dy, dz, radius: float) -> np.ndarray:
    a = dx * dx + dy * dy + dz * dz
    b = ox * dx + oy * dy + oz * dz
    c = ox * ox + oy * oy + oz * oz - radius * radius
    disc = b * b - a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t_in = (-b - root) / a
        t_out = (-b + root) / a
    return np.where(disc < 0, np.inf, _interval_hit(t_in, t_out))
