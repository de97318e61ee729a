"""The local map (issue 9): a 2D occupancy grid in the world (odometry) frame built from the Kinect.

What counts: an obstacle point that reaches below the zone top (``dvz.zone_height``) occupies its cell;
points above the zone top are dropped by perception, so an obstacle the chair can pass under leaves its
cells free. Free space comes from the floor the camera sees: a cell is seen free when its floor patch
projects into the image within range and no obstacle return in the same direction (azimuth from the
sensor) is nearer — a 2D ray from the sensor to each return clears every cell in front of it. The chair's
own footprint is free (it stands there). Everything else is unknown. Evidence is kept as log-odds, so a
person who walked away is forgotten after a few frames of floor seen where they stood, while one hit is
enough to mark a cell occupied (when in doubt, treat it as an obstacle). The map lives for the whole run
and grows as the chair goes; the DVZ's short obstacle memory is a separate thing and stays as it is.

Grid convention: cell (row, col) covers x in [ox + col·r, ox + (col+1)·r), y in [oy + row·r, oy + (row+1)·r)
with r the resolution and (ox, oy) the map origin (its lower-left corner) [m].
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ..config import Params, SensorParams, WheelchairParams
from ..geometry import body_corners, camera_to_wheelchair, zone_top
from ..types import Pose
from .params import PlannerParams

# Occupancy classes of :meth:`LocalMap.states`
UNKNOWN = 0
FREE = 1
OCCUPIED = 2

_MAX_CELLS_PER_SIDE = 4000  # 400 m at 0.1 m: beyond this the map stops growing (points outside are ignored)
_GROW_CHUNK_M = 4.0  # grow by at least this much so a drive does not reallocate every frame
_LOW_HIT_Z = 0.25  # [m] a hit below this height shows the obstacle stands on the floor: its floor seen means it went
_AZIMUTH_BIN_RAD = math.radians(1.0)  # 6 cm wide at 3.5 m: finer than a table leg's shadow needs


def chair_to_world(points_xy: np.ndarray, pose: Pose) -> np.ndarray:
    """Wheelchair-frame (x forward, y left) points (N, 2) [m] to the world frame at ``pose``."""
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    out = np.empty((len(points_xy), 2))
    out[:, 0] = pose.x + c * points_xy[:, 0] - s * points_xy[:, 1]
    out[:, 1] = pose.y + s * points_xy[:, 0] + c * points_xy[:, 1]
    return out


class LocalMap:
    """A growing log-odds occupancy grid in the world frame; see the module doc for the rules."""

    def __init__(self, planner: PlannerParams, bounds: tuple[float, float, float, float]) -> None:
        """``bounds`` = (xmin, ymin, xmax, ymax) [m]: the area to cover from the start (it grows later)."""
        self.planner = planner
        self.resolution = planner.resolution_m
        r = self.resolution
        xmin, ymin, xmax, ymax = bounds
        # a caller's target of 1e308 once reached here as an OverflowError deep in the planner: say what is wrong
        # (inputs are bounded where users give them: scenario.MAX_COORD_M, wcnav run's --target)
        if not all(math.isfinite(v) and abs(v) / r < 1e12 for v in bounds):
            raise ValueError(f"local map: bounds {bounds} are not finite coordinates the map can hold")
        self.origin = (math.floor(xmin / r) * r, math.floor(ymin / r) * r)
        nx = max(1, math.ceil((xmax - self.origin[0]) / r))
        ny = max(1, math.ceil((ymax - self.origin[1]) / r))
        self.log_odds = np.zeros((ny, nx), dtype=np.float32)
        self.seen = np.zeros((ny, nx), dtype=bool)
        # A floor plan's cells: always occupied / known free (sensing adds to them, see floorplan.py).
        self.static_occupied = np.zeros((ny, nx), dtype=bool)
        self.static_free = np.zeros((ny, nx), dtype=bool)
        # Cells a still obstacle's points hit, and cells any point hit low (below _LOW_HIT_Z). A cell hit by a
        # still obstacle but never low is one whose floor the camera may see beneath the obstacle (a suspended
        # box, or anything seen only from near, its lower part below the view): seeing that floor does not
        # clear it (random world 1088: cells under a box with its underside at 0.6 m were cleared so, the DVZ
        # memory had forgotten the box, and the chair grazed its edge)
        self.still_hit = np.zeros((ny, nx), dtype=bool)
        self.low_hit = np.zeros((ny, nx), dtype=bool)
        self.version = 0  # bumped whenever a cell changes class (unknown / free / occupied)
        self._mount_for: SensorParams | None = None  # what _mount_tf was built for
        self._mount_tf = np.eye(4)
        self._box_for: SensorParams | None = None
        self._box_key: tuple | None = None
        self._box = (0.0, 0.0, -1.0, -1.0)

    # --- geometry -------------------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        return self.log_odds.shape  # type: ignore[return-value]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) [m] of the whole grid."""
        ny, nx = self.shape
        ox, oy = self.origin
        return ox, oy, ox + nx * self.resolution, oy + ny * self.resolution

    def cell_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of world points (N, 2) [m]; may lie outside the grid."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        cols = np.floor((xy[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        rows = np.floor((xy[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return rows, cols

    def cell_center(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """World (x, y) [m] of cell centres, (N, 2)."""
        r = self.resolution
        return np.stack([self.origin[0] + (np.asarray(cols) + 0.5) * r, self.origin[1] + (np.asarray(rows) + 0.5) * r], -1)

    def inside(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        ny, nx = self.shape
        return (rows >= 0) & (rows < ny) & (cols >= 0) & (cols < nx)

    def ensure_covers(self, xmin: float, ymin: float, xmax: float, ymax: float) -> None:
        """Grow the grid (keeping every cell's content) so that it covers this box [m]."""
        bx0, by0, bx1, by1 = self.bounds
        if xmin >= bx0 and ymin >= by0 and xmax <= bx1 and ymax <= by1:
            return
        r = self.resolution
        ny, nx = self.shape
        left = math.ceil((bx0 - xmin + _GROW_CHUNK_M) / r) if xmin < bx0 else 0
        down = math.ceil((by0 - ymin + _GROW_CHUNK_M) / r) if ymin < by0 else 0
        right = math.ceil((xmax - bx1 + _GROW_CHUNK_M) / r) if xmax > bx1 else 0
        up = math.ceil((ymax - by1 + _GROW_CHUNK_M) / r) if ymax > by1 else 0
        # never past the size cap: the far side simply stops growing
        left = min(left, max(0, _MAX_CELLS_PER_SIDE - nx))
        right = min(right, max(0, _MAX_CELLS_PER_SIDE - nx - left))
        down = min(down, max(0, _MAX_CELLS_PER_SIDE - ny))
        up = min(up, max(0, _MAX_CELLS_PER_SIDE - ny - down))
        if not (left or right or down or up):
            return
        pad = ((down, up), (left, right))
        self.log_odds = np.pad(self.log_odds, pad)
        self.seen = np.pad(self.seen, pad)
        self.static_occupied = np.pad(self.static_occupied, pad)
        self.static_free = np.pad(self.static_free, pad)
        self.still_hit = np.pad(self.still_hit, pad)
        self.low_hit = np.pad(self.low_hit, pad)
        self.origin = (self.origin[0] - left * r, self.origin[1] - down * r)

    # --- classes ---------------------------------------------------------------------------------------------
    @property
    def occupied(self) -> np.ndarray:
        return (self.log_odds >= self.planner.l_occupied) | self.static_occupied

    def occupied_window(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """:attr:`occupied` of the rows r0:r1 and columns c0:c1 alone (a new array)."""
        return (self.log_odds[r0:r1, c0:c1] >= self.planner.l_occupied) | self.static_occupied[r0:r1, c0:c1]

    @property
    def free(self) -> np.ndarray:
        sensed_free = self.seen & (self.log_odds <= self.planner.l_free)
        return (sensed_free | self.static_free) & ~self.occupied

    @property
    def unknown(self) -> np.ndarray:
        return ~(self.occupied | self.free)

    def states(self) -> np.ndarray:
        """int8 grid of UNKNOWN (0), FREE (1), OCCUPIED (2)."""
        out = np.zeros(self.shape, dtype=np.int8)
        out[self.free] = FREE
        out[self.occupied] = OCCUPIED
        return out

    def state_at(self, x: float, y: float) -> int:
        """Class of the cell holding the world point (x, y) [m]; UNKNOWN outside the grid."""
        rows, cols = self.cell_of(np.array([[x, y]]))
        if not self.inside(rows, cols)[0]:
            return UNKNOWN
        return int(self.states()[rows[0], cols[0]])

    def _cells_between(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of every grid cell of the box between the world points lo and hi [m], row-major
        (``np.mgrid`` costs several times more at the sizes of a frame's window)."""
        rows, cols = self.cell_of(np.array([lo, hi]))
        r0, r1 = max(int(rows[0]), 0), min(int(rows[1]) + 1, self.shape[0])
        c0, c1 = max(int(cols[0]), 0), min(int(cols[1]) + 1, self.shape[1])
        if r0 >= r1 or c0 >= c1:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        nc = c1 - c0
        flat = np.arange((r1 - r0) * nc, dtype=np.int64)
        return flat // nc + r0, flat % nc + c0

    def _mount(self, sensor: SensorParams) -> np.ndarray:
        """``camera_to_wheelchair(sensor)``, kept while the same parameter object comes (every frame):
        building it, or hashing the parameters to look it up, costs more than using it."""
        if self._mount_for is not sensor:
            self._mount_for, self._mount_tf = sensor, camera_to_wheelchair(sensor)
        return self._mount_tf

    def _floor_box(self, sensor: SensorParams, reach: float) -> tuple[float, float, float, float]:
        key = (id(sensor), reach)
        if self._box_key != key or self._box_for is not sensor:
            self._box_key, self._box_for = key, sensor
            self._box = _visible_floor_box(sensor, round(reach, 6), self.resolution)
        return self._box

    # --- updates ---------------------------------------------------------------------------------------------
    def _class_window(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        lo = self.log_odds[r0:r1, c0:c1]
        seen = self.seen[r0:r1, c0:c1]
        cls = np.where(lo >= self.planner.l_occupied, OCCUPIED, np.where(seen & (lo <= self.planner.l_free), FREE, UNKNOWN))
        return cls.astype(np.int8)

    def update_cells(
        self, hit: tuple[np.ndarray, np.ndarray], free: tuple[np.ndarray, np.ndarray], *, force_free: bool = False
    ) -> bool:
        """Add one frame's evidence: ``hit`` and ``free`` are (rows, cols) inside the grid; a cell hit in this
        frame is never cleared by the same frame. ``force_free`` sets free cells to l_min (the chair stands
        there). Returns True when some cell changed class."""
        p = self.planner
        hr, hc = hit
        fr, fc = free
        if len(hr) == 0 and len(fr) == 0:
            return False
        rows = np.concatenate([hr, fr])
        cols = np.concatenate([hc, fc])
        r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        before = self._class_window(r0, r1, c0, c1)
        # masks over the touched window (each cell once, however many points fell in it)
        hit_m = np.zeros((r1 - r0, c1 - c0), dtype=bool)
        hit_m[hr - r0, hc - c0] = True
        free_m = np.zeros_like(hit_m)
        free_m[fr - r0, fc - c0] = True
        free_m &= ~hit_m
        lo = self.log_odds[r0:r1, c0:c1]  # views: the updates land in the map
        if force_free:
            lo[free_m] = p.l_min
        else:
            lo[free_m] = np.maximum(lo[free_m] + p.l_miss, p.l_min)
        lo[hit_m] = np.minimum(lo[hit_m] + p.l_hit, p.l_max)
        self.seen[r0:r1, c0:c1] |= free_m | hit_m
        changed = bool(np.any(before != self._class_window(r0, r1, c0, c1)))
        if changed:
            self.version += 1
        return changed

    def integrate(self, points: np.ndarray, pose: Pose, params: Params, remembered_xy: np.ndarray | None = None,
                  still: np.ndarray | None = None) -> bool:
        """Add one observation: obstacle points (N, 3) in the wheelchair frame [m], seen from ``pose`` (the
        chair's pose when the frame was taken). ``remembered_xy`` (M, 2): world positions [m] of obstacle
        points the DVZ's short memory still holds (below the zone top); they count as hits too, because the
        camera cannot see what is nearer than its 0.5 m minimum range, and its floor beyond such a thing
        would otherwise look clear. ``still`` (N,) bool: which points belong to still obstacles (not a walking
        track); a cell such a point hits is not cleared by its floor seen later unless some point also hit
        it low (see ``still_hit``). Returns True when the map changed class somewhere."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        ok = np.isfinite(pts).all(axis=1) & (pts[:, 2] < zone_top(params))
        still_pts = None if still is None else np.asarray(still, dtype=bool).reshape(-1)[ok]
        pts = pts[ok]
        mount = self._mount(params.sensor)
        sensor_xy = chair_to_world(mount[None, :2, 3], pose)[0]
        reach = min(self.planner.free_range_m, params.sensor.max_range)
        hits_xy = chair_to_world(pts[:, :2], pose)
        if remembered_xy is not None and len(remembered_xy):
            extra = np.asarray(remembered_xy, dtype=float).reshape(-1, 2)
            hits_xy = np.vstack([hits_xy, extra[np.isfinite(extra).all(axis=1)]])
        box = np.vstack([hits_xy, sensor_xy - reach, sensor_xy + reach])
        self.ensure_covers(box[:, 0].min(), box[:, 1].min(), box[:, 0].max(), box[:, 1].max())
        hr, hc = self.cell_of(hits_xy)
        keep = self.inside(hr, hc)
        n = len(pts)  # the frame's own points come first in hits_xy, the remembered ones after
        own_r, own_c, own_in = hr[:n], hc[:n], keep[:n]
        low = own_in & (pts[:, 2] < _LOW_HIT_Z)
        self.low_hit[own_r[low], own_c[low]] = True
        if still_pts is not None:
            mark = own_in & still_pts
            self.still_hit[own_r[mark], own_c[mark]] = True
        hr, hc = hr[keep], hc[keep]
        fr, fc = self._seen_floor_cells(hits_xy[keep], sensor_xy, pose, params, reach)
        if len(fr):
            clearable = ~(self.still_hit[fr, fc] & ~self.low_hit[fr, fc])
            fr, fc = fr[clearable], fc[clearable]
        return self.update_cells((hr, hc), (fr, fc))

    def _seen_floor_cells(
        self, hits_xy: np.ndarray, sensor_xy: np.ndarray, pose: Pose, params: Params, reach: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Cells whose floor the camera sees, in front of the nearest return in their direction."""
        r = self.resolution
        # only the cells around the floor patch the camera can see at all (a few times fewer than the
        # square around the sensor): its chair-frame box, turned into the world, then the square's rule
        x0, y0, x1, y1 = self._floor_box(params.sensor, reach)
        box = chair_to_world(np.array([[x0, y0], [x0, y1], [x1, y0], [x1, y1]]), pose)
        lo = np.maximum(box.min(axis=0), sensor_xy - reach)
        hi = np.minimum(box.max(axis=0), sensor_xy + reach)
        if np.any(lo > hi):
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        rr, cc = self._cells_between(lo, hi)
        centers = self.cell_center(rr, cc)
        d = centers - sensor_xy
        rng = np.hypot(d[:, 0], d[:, 1])
        near = rng <= reach
        rr, cc, centers, d, rng = rr[near], cc[near], centers[near], d[near], rng[near]
        vis = floor_visible(centers, pose, params.sensor, self._mount(params.sensor))
        rr, cc, d, rng = rr[vis], cc[vis], d[vis], rng[vis]
        if len(hits_xy):
            # 2D shadow of the returns: per azimuth bin the nearest return; a cell is clear only in front of
            # the nearest return of its own bin and both neighbours (a cell near the sensor spans several bins)
            nbins = math.ceil(2 * math.pi / _AZIMUTH_BIN_RAD)
            hd = hits_xy - sensor_xy
            hb = (np.floor((np.arctan2(hd[:, 1], hd[:, 0]) + math.pi) / _AZIMUTH_BIN_RAD).astype(np.int64)) % nbins
            nearest = np.full(nbins, np.inf)
            np.minimum.at(nearest, hb, np.hypot(hd[:, 0], hd[:, 1]))
            nearest = np.minimum(nearest, np.minimum(np.concatenate((nearest[-1:], nearest[:-1])),
                                                     np.concatenate((nearest[1:], nearest[:1]))))  # both neighbours
            cb = (np.floor((np.arctan2(d[:, 1], d[:, 0]) + math.pi) / _AZIMUTH_BIN_RAD).astype(np.int64)) % nbins
            clear = rng < nearest[cb] - r
            rr, cc = rr[clear], cc[clear]
        return rr, cc

    def clear_footprint(self, pose: Pose, wheelchair: WheelchairParams) -> bool:
        """Mark the cells under the body box free: the chair stands there, so nothing else does."""
        corners = body_corners(pose, wheelchair)
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        self.ensure_covers(lo[0], lo[1], hi[0], hi[1])
        rr, cc = self._cells_between(lo, hi)
        centers = self.cell_center(rr, cc)
        c, s = math.cos(pose.heading), math.sin(pose.heading)
        dx, dy = centers[:, 0] - pose.x, centers[:, 1] - pose.y
        along, across = c * dx + s * dy, -s * dx + c * dy
        # shrink by half a cell so a wall the chair is touching is never erased
        m = self.resolution / 2
        inside = (along <= wheelchair.front - m) & (along >= -wheelchair.axle_from_rear + m) & (np.abs(across) <= wheelchair.width / 2 - m)
        empty = np.zeros(0, np.int64)
        return self.update_cells((empty, empty), (rr[inside], cc[inside]), force_free=True)


@functools.lru_cache(maxsize=16)
def _visible_floor_box(sensor: SensorParams, reach: float, resolution: float) -> tuple[float, float, float, float]:
    """Chair-frame box (xmin, ymin, xmax, ymax) [m] holding every floor point the camera sees within
    ``reach`` of the chair, padded by a cell: found once by sampling the floor at a quarter cell."""
    step = resolution / 4.0
    g = np.arange(-reach - 1.0, reach + 1.0 + step, step)
    xx, yy = np.meshgrid(g, g)
    pts = np.stack([xx.ravel(), yy.ravel()], -1)
    vis = floor_visible(pts, Pose(0.0, 0.0, 0.0), sensor)
    if not vis.any():
        return (0.0, 0.0, -1.0, -1.0)  # an empty box
    lo, hi = pts[vis].min(axis=0) - resolution, pts[vis].max(axis=0) + resolution
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def floor_visible(points_xy: np.ndarray, pose: Pose, sensor: SensorParams, mount: np.ndarray | None = None) -> np.ndarray:
    """Whether the floor at each world point (N, 2) [m] lies in the camera's image and valid range.
    ``mount``: ``camera_to_wheelchair(sensor)``, when the caller keeps it."""
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    dx, dy = points_xy[:, 0] - pose.x, points_xy[:, 1] - pose.y
    t = camera_to_wheelchair(sensor) if mount is None else mount
    # wheelchair -> optical, R^T (p - t), written out per axis for floor points (z = 0): a (N, 3) @ (3, 3)
    # product costs more than the nine multiply-adds
    px, py, pz = c * dx + s * dy - t[0, 3], -s * dx + c * dy - t[1, 3], -t[2, 3]
    rot = t[:3, :3]
    cx_, cy_, z = (px * rot[0, k] + py * rot[1, k] + pz * rot[2, k] for k in range(3))
    ok = z > 1e-6
    zs = np.where(ok, z, 1.0)
    u = sensor.fx * cx_ / zs + sensor.cx
    v = sensor.fy * cy_ / zs + sensor.cy
    ok &= (u >= 0) & (u <= sensor.width_px - 1) & (v >= 0) & (v <= sensor.height_px - 1)
    ok &= (z >= sensor.min_range) & (cx_ * cx_ + cy_ * cy_ + z * z <= sensor.max_range**2)
    return ok
