"""Short-term obstacle memory (DVZ.md §2, §6): a world-frame voxel set of obstacle points, moved
into the chair's frame by odometry, so that obstacles that leave the Kinect's 57° view or enter its
0.5 m blind zone keep deforming the zone and keep guarding the swept footprint.

Rules, each for a reason:
* What the current frame sees replaces what memory holds inside that frame's view (the sensor
  sees through a point that is gone), so moving obstacles do not leave trails inside the view.
* A voxel outside the view is kept for ``memory_s`` since it was last seen, then forgotten
  (odometry drift, people who walked away) ...
* ... except a voxel within ``memory_keep_near`` of the body box: expiry must not make a stopped
  chair forget the door post it is next to (DVZ.md §6: a 4 s memory "forgot" door posts while
  stopped, then drove through a 0.9 m door with 0.12 m clearance). Those go when the chair has
  moved away from them, or when the view sees them gone.
* Voxels farther than ``memory_radius`` from the chair are dropped.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .config import DvzParams, SensorParams, WheelchairParams
from .geometry import camera_rotation
from .types import Pose

VisibleFn = Callable[[np.ndarray], np.ndarray]
OccludedFn = Callable[[np.ndarray, np.ndarray], np.ndarray]

_OFF = 1 << 20  # voxel index offset so packed keys stay positive (+-1M voxels per axis)


def sensor_view(sensor: SensorParams) -> VisibleFn:
    """A function telling which wheelchair-frame points (N, 3) the sensor would see now: inside the
    pinhole frustum (width_px x height_px with fx..cy) and between min_range and max_range in depth
    (occlusion is not modelled here: :func:`sensor_occlusion` tells which remembered points a frame hides)."""
    rot = camera_rotation(sensor.pitch_deg, sensor.yaw_deg)  # optical -> body
    mount = np.array([sensor.mount_x, sensor.mount_y, sensor.mount_z])
    w, h = sensor.width_px, sensor.height_px

    def visible(points_body: np.ndarray) -> np.ndarray:
        q = (np.asarray(points_body, dtype=float) - mount) @ rot  # body -> optical
        z = q[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = sensor.fx * q[:, 0] / z + sensor.cx
            v = sensor.fy * q[:, 1] / z + sensor.cy
        return (z >= sensor.min_range) & (z <= sensor.max_range) & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)

    return visible


OCCLUSION_GAP_M = 0.15  # [m] a frame's point this much nearer along (about) the same ray hides a remembered one
# [m] the same for the floor (SeenArea.hidden): a floor column is hidden where a return stands this much nearer along
# its ray (three depth sigmas at 3 m): just behind the seen face of a ball the floor is not seen
SEEN_OCCLUSION_GAP_M = 0.05
_OCCLUSION_BINS_X = 80  # the image is binned this many pixel blocks across (8 px at 640, 2 px at 160)


def sensor_occlusion(sensor: SensorParams, gap: float = OCCLUSION_GAP_M) -> OccludedFn:
    """A function telling which remembered wheelchair-frame points (M, 3) a frame's points (N, 3) hide: the
    frame has a point nearer by at least ``gap`` [m] in the same block of pixels or a neighbouring one
    (a person stepping in front of a box hides the box; it does not show the box gone). Points at the floor
    (perception's drop-off markers, z < 2 cm) are no returns and hide nothing."""
    rot = camera_rotation(sensor.pitch_deg, sensor.yaw_deg)  # optical -> body
    mount = np.array([sensor.mount_x, sensor.mount_y, sensor.mount_z])
    block = max(1.0, sensor.width_px / _OCCLUSION_BINS_X)
    nu, nv = int(sensor.width_px / block) + 1, int(sensor.height_px / block) + 1

    ku, kv, cu, cv = sensor.fx / block, sensor.fy / block, sensor.cx / block, sensor.cy / block
    # plain floats: a numpy float64 scalar would turn a float32 frame into float64 arrays
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = (tuple(float(x) for x in row) for row in rot)
    mx, my, mz = (float(x) for x in mount)

    def project(points_body: np.ndarray, z_max: float = math.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(indices of the points in front of the camera and inside the image, nearer than ``z_max`` in depth;
        their block index (u * nv + v); their depth [m])."""
        # column by column: a (N, 3) @ (3, 3) product is several times slower for a frame's 30k points
        dx, dy, dz = points_body[:, 0] - mx, points_body[:, 1] - my, points_body[:, 2] - mz
        z = dx * r02 + dy * r12 + dz * r22
        idx = np.flatnonzero((z > 0.05) & (z < z_max))
        dx, dy, dz, z = dx[idx], dy[idx], dz[idx], z[idx]
        inv = 1.0 / z
        u = (dx * r00 + dy * r10 + dz * r20) * inv * ku + cu
        v = (dx * r01 + dy * r11 + dz * r21) * inv * kv + cv
        ok = (u >= 0) & (u < nu) & (v >= 0) & (v < nv)  # inside the image: truncation is floor
        return idx[ok], u[ok].astype(np.intp) * nv + v[ok].astype(np.intp), z[ok]

    def occluded(remembered_body: np.ndarray, frame_body: np.ndarray) -> np.ndarray:
        rem = np.asarray(remembered_body, dtype=float).reshape(-1, 3)
        out = np.zeros(len(rem), dtype=bool)
        fr = np.asarray(frame_body).reshape(-1, 3)
        fr = fr[fr[:, 2] >= 0.02]
        if not len(rem) or not len(fr):
            return out
        ri, rb, rz = project(rem)
        if not len(ri):
            return out
        # only a frame point nearer than the farthest remembered one by the gap can hide anything
        _, fb, fz = project(fr, float(rz.max()) - gap)
        if not len(fb):
            return out
        nearest = np.full((nu + 2) * (nv + 2), np.inf, dtype=fz.dtype)  # one dtype: ufunc.at has a fast path
        # the grid has a border of one block all round, so each block's neighbours are plain offsets
        fb = (fb // nv + 1) * (nv + 2) + fb % nv + 1
        np.minimum.at(nearest, fb, fz)
        grid = nearest.reshape(nu + 2, nv + 2)
        grown = grid.copy()  # each block takes its neighbours' nearest return too
        for du in (-1, 0, 1):
            for dv in (-1, 0, 1):
                if du or dv:
                    np.minimum(grown[1:-1, 1:-1], grid[1 + du:nu + 1 + du, 1 + dv:nv + 1 + dv], out=grown[1:-1, 1:-1])
        out[ri] = grown[rb // nv + 1, rb % nv + 1] <= rz - gap
        return out

    return occluded


def sensor_blind_cone(sensor: SensorParams, beyond_m: float = 0.0) -> VisibleFn:
    """A function telling which wheelchair-frame points (N, 3) stand right in front of the sensor: within
    its horizontal field of view and nearer than its minimum range plus ``beyond_m``, horizontally (the
    obstacle is taken as a column: a small body's remembered points lie below a high camera's lower image
    edge, while the obstacle's upper part fills the image). A frame (almost) without valid pixels while
    such points are remembered is explained: the view is filled by something too near to measure, not a
    dead sensor."""
    half_fov = math.atan2(0.5 * sensor.width_px, sensor.fx)  # [rad] horizontal half field of view
    yaw = math.radians(sensor.yaw_deg)
    reach = sensor.min_range + beyond_m

    def inside(points_body: np.ndarray) -> np.ndarray:
        p = np.asarray(points_body, dtype=float).reshape(-1, 3)
        dx, dy = p[:, 0] - sensor.mount_x, p[:, 1] - sensor.mount_y
        bearing = np.abs(np.angle(np.exp(1j * (np.arctan2(dy, dx) - yaw))))
        return (np.hypot(dx, dy) < reach) & (bearing <= half_fov)

    return inside


def _pack_voxels(index: np.ndarray) -> np.ndarray:
    """One int64 key per global voxel index (N, 3)."""
    i = index + _OFF
    return (i[:, 0] << 42) | (i[:, 1] << 21) | i[:, 2]


def unique_first(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted unique keys and the index of each one's first occurrence (a stable sort; numpy 2's
    ``np.unique(..., return_index=True)`` measured ~3 ms for 30k keys here, this ~0.5 ms)."""
    order = np.argsort(keys, kind="stable")
    ks = keys[order]
    first = np.empty(ks.size, dtype=bool)
    first[:1] = True
    np.not_equal(ks[1:], ks[:-1], out=first[1:])
    return ks[first], order[first]


def world_to_body(points_world: np.ndarray, pose: Pose) -> np.ndarray:
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    dx = points_world[:, 0] - pose.x
    dy = points_world[:, 1] - pose.y
    return np.stack([c * dx + s * dy, -s * dx + c * dy, points_world[:, 2]], axis=1)


def body_to_world(points_body: np.ndarray, pose: Pose) -> np.ndarray:
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    x, y = points_body[:, 0], points_body[:, 1]
    return np.stack([pose.x + c * x - s * y, pose.y + s * x + c * y, points_body[:, 2]], axis=1)


def box_distance(points_body: np.ndarray, wc: WheelchairParams) -> np.ndarray:
    """Horizontal distance [m] from points (N, 3) to the body's footprint (0 inside)."""
    dx = np.maximum(np.maximum(-wc.axle_from_rear - points_body[:, 0], points_body[:, 0] - wc.front), 0.0)
    dy = np.maximum(np.abs(points_body[:, 1]) - 0.5 * wc.width, 0.0)
    return np.hypot(dx, dy)


class ObstacleMemory:
    """World-frame voxel memory of obstacle points with the time each voxel was last seen.

    Each voxel keeps one real point of the frame that last saw it (not the voxel centre), so the
    remembered obstacle is where the sensor saw it, within one voxel. Deduplication uses a dense
    scratch grid around the chair (no sort): a frame of ~25k points merges in a few numpy passes."""

    def __init__(self, params: DvzParams, wheelchair: WheelchairParams | None = None) -> None:
        self.params = params
        self.wheelchair = wheelchair or WheelchairParams()
        self.voxel = params.memory_voxel
        # the scratch grid: a square of half-size memory_radius around the chair, z from the floor
        # to 3 m (perception cuts at the zone top; a taller zone is clipped at 3 m) [voxels]
        self._half = math.ceil(params.memory_radius / self.voxel) + 2
        self._nz = math.ceil(3.0 / self.voxel) + 1
        self._n_xy = 2 * self._half
        self._scratch = np.full(self._n_xy * self._n_xy * self._nz, -1, dtype=np.int32)
        self._near = np.full(self._scratch.size, np.inf, dtype=np.float32)  # per cell: the nearest squared range [m²]
        self.clear()

    def __len__(self) -> int:
        return int(self.stamps.size)

    def clear(self) -> None:
        self.index = np.zeros((0, 3), dtype=np.int64)  # global voxel indices
        self.points = np.zeros((0, 3))  # world frame [m]: one seen point per voxel
        self.stamps = np.zeros(0)
        self.labels = np.zeros(0, dtype=np.intp)  # track index in the latest frame's tracks, or -1
        # world points [m] of voxels forgotten by age, one per voxel, until a frame sees their place: the memory
        # no longer holds all of what stood there, so whoever relies on it there must not (forgotten_xy)
        self._forgotten = np.zeros((0, 3))

    @property
    def keys(self) -> np.ndarray:
        """One int64 key per voxel (its packed global index)."""
        return _pack_voxels(self.index)

    def _cells(self, idx: np.ndarray, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Scratch-grid cell of voxel indices (N, 3) around ``pose`` and which lie inside it."""
        bx = math.floor(pose.x * (1.0 / self.voxel)) - self._half
        by = math.floor(pose.y * (1.0 / self.voxel)) - self._half
        ix, iy, iz = idx[:, 0] - bx, idx[:, 1] - by, idx[:, 2]
        n = self._n_xy
        inside = (ix >= 0) & (ix < n) & (iy >= 0) & (iy < n) & (iz >= 0) & (iz < self._nz)
        return (ix * n + iy) * self._nz + iz, inside

    def _keep(self, keep: np.ndarray) -> None:
        self.index, self.points, self.stamps = self.index[keep], self.points[keep], self.stamps[keep]
        self.labels = self.labels[keep]

    def update(self, points_wheelchair: np.ndarray, pose: Pose, t: float, visible: VisibleFn | None = None,
               labels: np.ndarray | None = None, occluded: OccludedFn | None = None) -> None:
        """Merge one frame's obstacle points (N, 3, wheelchair frame, seen at ``pose``, time ``t`` [s]).

        ``visible`` tells which wheelchair-frame points the sensor sees now (see :func:`sensor_view`);
        remembered voxels inside it are replaced by what this frame saw (seen-through ones go).
        ``None`` clears nothing (an all-around source that always re-observes). ``occluded`` (see
        :func:`sensor_occlusion`) keeps those the frame's nearer points hide: seeing a place free needs a
        return from beyond it, not a person standing in front of it. ``labels`` (N,) are
        the points' track indices in this frame (-1: static); older voxels lose theirs (a track
        index means something only in the frame that made it)."""
        p = self.params
        pts = np.asarray(points_wheelchair).reshape(-1, 3)
        lab = np.full(len(pts), -1, dtype=np.intp) if labels is None else np.asarray(labels, dtype=np.intp).reshape(-1)
        self.labels[:] = -1
        # old voxels: drop seen-through, expired (unless next to the body) and far ones; the places forgotten
        # before go too where this frame sees them (free, or again: the memory is current there) or far off
        if self.stamps.size or len(self._forgotten):
            body, lost = world_to_body(self.points, pose), world_to_body(self._forgotten, pose)
            seen, seen_lost = self._seen_now(body, lost, pts, visible, occluded)
            r2 = p.memory_radius**2
            kept_lost = ~seen_lost & (lost[:, 0] * lost[:, 0] + lost[:, 1] * lost[:, 1] <= r2)
            if not kept_lost.all():
                self._forgotten = self._forgotten[kept_lost]
            keep = ~seen & (body[:, 0] * body[:, 0] + body[:, 1] * body[:, 1] <= r2)
            old = (t - self.stamps) > p.memory_s
            if old.any():
                near = box_distance(body, self.wheelchair) <= p.memory_keep_near
                aged = keep & old & ~near
                keep &= ~aged
                if aged.any():
                    self._note_forgotten(self.points[aged])
            if not keep.all():
                self._keep(keep)
        if not pts.size:
            return
        if not np.isfinite(pts).all():
            fin = np.isfinite(pts).all(axis=1)
            pts, lab = pts[fin], lab[fin]
        # world coordinates relative to the scratch grid's corner, in voxels (float32 is exact to
        # well under a millimetre over the grid's 9 m): one pass per axis, no (N, 3) temporaries
        c, s = math.cos(pose.heading), math.sin(pose.heading)
        inv = 1.0 / self.voxel
        bx = math.floor(pose.x * inv) - self._half
        by = math.floor(pose.y * inv) - self._half
        x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
        gx = (x * c - y * s + (pose.x - bx * self.voxel)) * inv
        gy = (x * s + y * c + (pose.y - by * self.voxel)) * inv
        ix, iy, iz = gx.astype(np.int32), gy.astype(np.int32), (z * inv).astype(np.int32)  # >= 0 inside: truncation = floor
        n, nz = self._n_xy, self._nz
        inside = (gx >= 0) & (gx < n) & (gy >= 0) & (gy < n) & (z >= 0) & (iz < nz)
        cell = (ix * n + iy) * nz + iz
        # one point per cell: the one nearest the chair (a corner stays where it was seen, not up to
        # a voxel diagonal away from it), then among equals the last writer (scatter, gather, compare)
        r2 = (x * x + y * y).astype(np.float32)  # range from the axle, the same in any frame
        if not inside.all():
            cell, r2, lab, sel = cell[inside], r2[inside], lab[inside], np.flatnonzero(inside)
        else:
            sel = None
        near = self._near
        np.minimum.at(near, cell, r2)
        nearest = r2 <= near[cell]
        near[cell] = np.inf
        g = self._scratch
        order = np.arange(cell.size, dtype=np.int32)
        g[cell[nearest]] = order[nearest]
        won = g[cell] == order
        k = np.flatnonzero(won) if sel is None else sel[won]
        new_cells, new_lab = cell[won], lab[won]
        new_idx = np.column_stack([ix[k] + bx, iy[k] + by, iz[k]]).astype(np.int64)
        new_pts = np.column_stack([(gx[k] * self.voxel + bx * self.voxel), (gy[k] * self.voxel + by * self.voxel),
                                   z[k]]).astype(np.float64)
        if self.stamps.size:
            # an old voxel the frame saw again is replaced by the new one
            old_cell, old_in = self._cells(self.index, pose)
            again = np.zeros(old_cell.size, dtype=bool)
            again[old_in] = g[old_cell[old_in]] >= 0
            if again.any():
                self._keep(~again)
        g[new_cells] = -1  # leave the scratch grid clean for the next frame
        self.index = np.concatenate([new_idx, self.index])
        self.points = np.concatenate([new_pts, self.points])
        self.stamps = np.concatenate([np.full(new_idx.shape[0], float(t)), self.stamps])
        self.labels = np.concatenate([new_lab, self.labels])

    @staticmethod
    def _seen_now(body: np.ndarray, lost: np.ndarray, frame: np.ndarray, visible: VisibleFn | None,
                  occluded: OccludedFn | None) -> tuple[np.ndarray, np.ndarray]:
        """Which remembered points (``body``) and forgotten ones (``lost``), wheelchair frame, this frame sees: in
        view and not hidden behind a nearer return of it (one occlusion test for both: it projects the frame)."""
        if visible is None:
            return np.zeros(len(body), dtype=bool), np.zeros(len(lost), dtype=bool)
        both = np.concatenate([body, lost]) if len(lost) else body
        seen = visible(both)
        if occluded is not None and seen.any():
            hidden = np.zeros_like(seen)
            hidden[seen] = occluded(both[seen], frame)
            seen &= ~hidden
        return seen[:len(body)], seen[len(body):]

    def _note_forgotten(self, points_world: np.ndarray) -> None:
        """Add points forgotten by age to the forgotten places, one per voxel (the first noted stays)."""
        both = np.concatenate([self._forgotten, points_world])
        _, first = unique_first(_pack_voxels(np.floor(both / self.voxel).astype(np.int64)))
        self._forgotten = both[np.sort(first)]

    def forgotten_xy(self) -> np.ndarray:
        """World (x, y) [m] of voxels the memory forgot by age (memory_s) and no frame has seen since: the
        memory's points no longer cover what stood there (a box that left the view keeps only the points that
        were next to the body when the rest expired)."""
        return self._forgotten[:, :2]

    def points_in_body_frame(self, pose: Pose, t: float) -> np.ndarray:
        """The remembered points (M, 3) in the wheelchair frame of ``pose`` [m] (the ones still
        valid at time ``t``: not yet expired, or next to the body)."""
        return self.points_and_labels(pose, t)[0]

    def points_in_world_frame(self, pose: Pose, t: float) -> np.ndarray:
        """The points of :meth:`points_in_body_frame`, left in the world frame (M, 3) [m], where the memory
        keeps them: only the expired ones are moved to the body frame, to find those next to it. The
        array may be the memory's own: read it, do not write to it."""
        if not self.stamps.size:
            return np.zeros((0, 3))
        alive = (t - self.stamps) <= self.params.memory_s
        if alive.all():
            return self.points
        old = np.flatnonzero(~alive)
        alive[old] = box_distance(world_to_body(self.points[old], pose), self.wheelchair) <= self.params.memory_keep_near
        return self.points[alive]

    def points_and_labels(self, pose: Pose, t: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`points_in_body_frame` and each point's track label (-1: static or not from the
        latest frame)."""
        if not self.stamps.size:
            return np.zeros((0, 3)), np.zeros(0, dtype=np.intp)
        body = world_to_body(self.points, pose)
        alive = (t - self.stamps) <= self.params.memory_s
        if alive.all():
            return body, self.labels
        alive |= box_distance(body, self.wheelchair) <= self.params.memory_keep_near
        return body[alive], self.labels[alive]


class SeenArea:
    """Which floor cells (world frame, ``cell`` [m]) the chair knows: inside the sensor's view in some
    frame, or under its own body at some step. The sensor looks only ahead (57°), so a turn sweeps
    the body's sides over floor that may never have been seen (a box passed on the right, out of
    view, was hit by the front corner when the chair turned right): motion must stay over known
    floor. A dense grid ``size`` [m] square, re-centred on the chair when it nears an edge."""

    def __init__(self, sensor: SensorParams, wheelchair: WheelchairParams, cell: float = 0.1, size: float = 24.0) -> None:
        self.cell = cell
        self.n = round(size / cell)
        self.known = np.zeros((self.n, self.n), dtype=bool)
        # floor with reason to doubt it is there (behind the start; the blind band before a drop-off seen at the
        # near edge of the view), until the floor itself is seen there with no drop-off, or the body stands on it
        self.doubt = np.zeros((self.n, self.n), dtype=bool)
        # floor proved there: seen at floor level with no drop-off on it, stood on, or the start's own circle. The
        # view's column cells (0.3, 0.6 m up) prove nothing is in the way, not that the floor is there
        self.floored = np.zeros((self.n, self.n), dtype=bool)
        # in the view cone but hidden by a nearer return in the latest frame that looked there, and not stood on since
        # (the far side of a ball, a pole, a box): the sensor looked and could not see; what stands there is unknown
        self.hidden = np.zeros((self.n, self.n), dtype=bool)
        self.origin: tuple[int, int] | None = None  # world cell index of known[0, 0]
        self.wheelchair = wheelchair
        # the view's floor cells in the body frame: where the sensor sees the column above the floor
        # at 0.05, 0.3 or 0.6 m (pitched down from 0.9 m it sees the floor only from ~1.4 m ahead;
        # the band nearer is seen at mid height, and was seen lower down from farther away)
        xs = np.arange(0.0, sensor.max_range + 1.0, 0.5 * cell)
        ys = np.arange(-sensor.max_range, sensor.max_range, 0.5 * cell)
        gx, gy = np.meshgrid(xs, ys)
        flat = np.stack([gx.ravel(), gy.ravel()], axis=1)
        view = sensor_view(sensor)
        seen = np.zeros(len(flat), dtype=bool)
        lowest = np.full(len(flat), np.nan)  # the lowest of those heights in view at each sample
        for z in (0.05, 0.3, 0.6):
            in_view = view(np.column_stack([flat, np.full(len(flat), z)]))
            lowest[in_view & ~seen] = z
            seen |= in_view
        self._view = flat[seen]
        # the same view as 3D points, each sample at the lowest height in view there: a frame's nearer return hides
        # it (see :meth:`update`). The lowest, not any: above a ball the column is in view, and the floor under it
        # is not seen free.
        self._view_points = np.column_stack([self._view, lowest[seen]])
        # the floor itself in view (where a hole shows as a drop-off marker): nearer than this the view has only
        # seen the columns above the floor, which proves no floor (see :meth:`_cast_doubt`)
        floor_seen = view(np.column_stack([flat, np.zeros(len(flat))]))
        self._floor_view = flat[floor_seen]
        self._view_and_floor = np.concatenate([self._view_points,
                                               np.column_stack([self._floor_view, np.zeros(len(self._floor_view))])])
        self._camera = (sensor.mount_x, sensor.mount_y)
        # per degree of bearing from the camera (its centre), where the floor's view begins along that ray [m from
        # the camera] (inf: never in view), walked in 1 cm steps
        # (ahead only: the sensor looks forward)
        bearing = np.radians(np.arange(-90, 90) + 0.5)
        r = np.arange(0.01, 5.0, 0.01)
        rays = np.column_stack([(self._camera[0] + np.cos(bearing)[:, None] * r[None, :]).ravel(),
                                (self._camera[1] + np.sin(bearing)[:, None] * r[None, :]).ravel(),
                                np.zeros(bearing.size * r.size)])
        hit = view(rays).reshape(bearing.size, r.size)
        self._floor_near = np.full(360, np.inf)
        self._floor_near[90:270] = np.where(hit.any(axis=1), r[np.argmax(hit, axis=1)], np.inf)
        # the body's footprint, and the circle it sweeps turning on the spot (known at the start)
        bx = np.arange(-wheelchair.axle_from_rear, wheelchair.front + 1e-9, 0.5 * cell)
        by = np.arange(-0.5 * wheelchair.width, 0.5 * wheelchair.width + 1e-9, 0.5 * cell)
        fx, fy = np.meshgrid(bx, by)
        self._body = np.stack([fx.ravel(), fy.ravel()], axis=1)
        r = math.hypot(max(wheelchair.front, wheelchair.axle_from_rear), 0.5 * wheelchair.width) + 0.1
        cx, cy = np.meshgrid(np.arange(-r, r, 0.5 * cell), np.arange(-r, r, 0.5 * cell))
        disc = np.stack([cx.ravel(), cy.ravel()], axis=1)
        disc = disc[np.hypot(disc[:, 0], disc[:, 1]) <= r]
        # The band between the front of the body and the nearest floor the mount sees is never in
        # view from the start pose (the 0.5 m blind zone, below the lower edge), whatever the heading
        # the chair turns to first: the start is taken as clear out to that band all round, like the
        # turning circle (a body turning on the spot at the start and then driving off would otherwise
        # find its first metre unknown in every new heading and never move: a small body under a high
        # Kinect, a Jackal). For a body whose front reaches the nearest seen floor this adds nothing.
        half = 0.5 * wheelchair.width
        ahead = self._view[(np.abs(self._view[:, 1]) <= half) & (self._view[:, 0] >= wheelchair.front)]
        if len(ahead):
            near = float(ahead[:, 0].min()) + 0.5 * cell  # half a cell: the view's own cells reach that far
            r_band = math.hypot(near, half)
            if r_band > r:
                cx, cy = np.meshgrid(np.arange(-r_band, r_band, 0.5 * cell), np.arange(-r_band, r_band, 0.5 * cell))
                disc = np.stack([cx.ravel(), cy.ravel()], axis=1)
                disc = disc[np.hypot(disc[:, 0], disc[:, 1]) <= r_band]
        # Never the floor behind the body's rear edge: the chair may have been set down with its back to a
        # drop (a stair landing, a kerb), and that floor is one no frame can have seen. Backing off at the
        # start, or turning round there and driving off, must not go over it (issue 15, the blind band).
        # The cells of the rear edge itself are the body's (it stands on them). That floor is *doubted*, not
        # only unknown: elsewhere the floor beside a chair that drove there was in view from farther back
        # (or holds what memory saw of it), but no frame of this run can have seen behind the start, so a turn
        # on the spot must not sweep the front corners over it either.
        behind = disc[:, 0] < -wheelchair.axle_from_rear
        self._disc = disc[~behind]
        self._behind = disc[behind]

    def clear(self) -> None:
        self.known[:] = False
        self.doubt[:] = False
        self.floored[:] = False
        self.hidden[:] = False
        self.origin = None

    def _recentre(self, pose: Pose) -> None:
        ci, cj = math.floor(pose.x / self.cell), math.floor(pose.y / self.cell)
        if self.origin is None:
            self.origin = (ci - self.n // 2, cj - self.n // 2)
            return
        oi, oj = self.origin
        margin = self.n // 4
        if margin <= ci - oi < self.n - margin and margin <= cj - oj < self.n - margin:
            return
        new = (ci - self.n // 2, cj - self.n // 2)
        di, dj = new[0] - oi, new[1] - oj

        def shifted(grid: np.ndarray) -> np.ndarray:
            out = np.zeros_like(grid)
            src = grid[max(di, 0):self.n + min(di, 0), max(dj, 0):self.n + min(dj, 0)]
            out[max(-di, 0):max(-di, 0) + src.shape[0], max(-dj, 0):max(-dj, 0) + src.shape[1]] = src
            return out

        self.known, self.doubt, self.floored = shifted(self.known), shifted(self.doubt), shifted(self.floored)
        self.hidden = shifted(self.hidden)
        self.origin = new

    def _index(self, world_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        assert self.origin is not None
        i = np.floor(world_xy[:, 0] / self.cell).astype(np.intp) - self.origin[0]
        j = np.floor(world_xy[:, 1] / self.cell).astype(np.intp) - self.origin[1]
        ok = (i >= 0) & (i < self.n) & (j >= 0) & (j < self.n)
        return i, j, ok

    def _cells(self, body_xy: np.ndarray, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The grid cells (i, j) of wheelchair-frame points (N, 2) at ``pose``, and which lie inside the grid."""
        assert self.origin is not None
        c, s = math.cos(pose.heading), math.sin(pose.heading)
        bx, by = body_xy[:, 0], body_xy[:, 1]
        # the same arithmetic as _index (x / cell), so a marked point reads back from its own cell
        i = np.floor((pose.x + c * bx - s * by) / self.cell).astype(np.intp) - self.origin[0]
        j = np.floor((pose.y + s * bx + c * by) / self.cell).astype(np.intp) - self.origin[1]
        ok = (i >= 0) & (i < self.n) & (j >= 0) & (j < self.n)
        return i, j, ok

    def _mark(self, body_xy: np.ndarray, pose: Pose, grid: np.ndarray | None = None) -> None:
        i, j, ok = self._cells(body_xy, pose)
        (self.known if grid is None else grid)[i[ok], j[ok]] = True

    def update(self, pose: Pose, new_frame: bool, dropoffs: np.ndarray | None = None,
               frame_points: np.ndarray | None = None, occluded: OccludedFn | None = None) -> None:
        """Mark the body's footprint at ``pose`` (and, for a new frame, the view) as known; the
        first call also marks the circle the body sweeps turning on the spot, but for the floor behind its
        rear edge (the start is clear around the chair; what lies behind it was never seen: it is doubted).
        ``dropoffs``: the new frame's drop-off markers (N, 2+, wheelchair frame): where the floor itself is in view
        and holds none, the floor is proved there and doubt is lifted; a marker at the near edge of the floor's
        view casts doubt towards the chair (:meth:`_cast_doubt`) onto floor not proved there.
        ``frame_points`` (N, 3, wheelchair frame) with ``occluded`` (:func:`sensor_occlusion`): where the frame's
        returns hide the view (the far side of a ball, a pole or a box is in the view cone but not seen), the floor
        is *hidden* until a frame shows it or the body stands on it, and it is not proved there. Hidden floor is
        doubted (:meth:`any_doubted`): a turn on the spot may not sweep it."""
        first = self.origin is None
        self._recentre(pose)
        if first:
            self._mark(self._disc, pose)
            self._mark(self._disc, pose, self.floored)
            self._mark(self._behind, pose, self.doubt)
        bi, bj, ok = self._cells(self._body, pose)  # stood on: known, floor proved, not hidden
        bi, bj = bi[ok], bj[ok]
        self.known[bi, bj] = True
        self.floored[bi, bj] = True
        self.hidden[bi, bj] = False
        if new_frame:
            view, floor_view = self._view, self._floor_view
            vi, vj, ok = self._cells(view, pose)
            if occluded is not None and frame_points is not None:
                # the latest evidence counts: hidden where this frame's returns hide the view, shown where not (a
                # cell with both is shown: cleared after)
                if len(frame_points):
                    both = occluded(self._view_and_floor, frame_points)  # one test for both: it projects the frame
                    hid = both[:len(view)]
                    floor_view = floor_view[~both[len(view):]]
                else:
                    hid = np.zeros(len(view), dtype=bool)
                self.hidden[vi[ok & hid], vj[ok & hid]] = True
                self.hidden[vi[ok & ~hid], vj[ok & ~hid]] = False
            self.known[vi[ok], vj[ok]] = True
            if dropoffs is None or not len(dropoffs):
                self._mark(floor_view, pose, self.floored)
            else:
                marks = np.asarray(dropoffs, dtype=float)[:, :2]
                holes = np.zeros_like(self.floored)
                self._mark(marks, pose, holes)
                fi, fj, ok = self._cells(floor_view, pose)
                fi, fj = fi[ok], fj[ok]
                clear = ~holes[fi, fj]
                self.floored[fi[clear], fj[clear]] = True
                self._cast_doubt(marks, pose)
        # floor proved there is never doubted (a cell the start's circle reaches into is the start's: rounding)
        self.doubt &= ~self.floored

    def _cast_doubt(self, marks: np.ndarray, pose: Pose, step: float = 0.05, edge_band: float = 0.15) -> None:
        """Doubt the floor between the body and each drop-off marker (wheelchair frame) that lies at the near edge
        of the floor's view: the sensor sees the floor only from about a metre out, so a hole first seen there may
        reach nearer, over floor that was in view only at column height (a chair that turned round beside a hole
        and drove at it found the near edge 0.4 m nearer than the first markers). A marker farther along its ray
        than the floor's view begins (by more than ``edge_band`` [m]) has floor in view before it, its edge there,
        and casts nothing. Floor proved there (seen at floor level from
        farther back, as on any head-on approach, or stood on) is not doubted: only floor the view crossed at
        column height, never at floor level."""
        cam = np.asarray(self._camera, dtype=float)
        rel = marks - cam
        dist = np.hypot(rel[:, 0], rel[:, 1])
        ok = dist > 2.0 * step
        marks, rel, dist = marks[ok], rel[ok], dist[ok]
        if not len(marks):
            return
        unit = rel / dist[:, None]
        bins = np.floor(np.degrees(np.arctan2(rel[:, 1], rel[:, 0]))).astype(np.intp) + 180
        edge = dist <= self._floor_near[np.clip(bins, 0, 359)] + edge_band
        marks, unit, dist = marks[edge], unit[edge], dist[edge]
        if not len(marks):
            return
        n = math.ceil(float(dist.max()) / step)
        k = np.arange(1, n + 1, dtype=float) * step
        pts = marks[:, None, :] - unit[:, None, :] * k[None, :, None]  # (M, n, 2): from the marker to the camera
        keep = (k[None, :] < dist[:, None]).ravel()
        self._mark(pts.reshape(-1, 2)[keep], pose, self.doubt)  # :meth:`update` lifts it where floor is proved

    def all_known(self, world_xy: np.ndarray) -> bool:
        """Whether every floor point (N, 2, world frame) lies in a known cell."""
        if self.origin is None:
            return False
        i, j, ok = self._index(world_xy)
        return bool(ok.all() and (self.known[i, j] & ~self.doubt[i, j]).all())

    def any_doubted(self, world_xy: np.ndarray) -> bool:
        """Whether any floor point (N, 2, world frame) lies in a doubted cell or a hidden one (see :meth:`update`)."""
        if self.origin is None:
            return False
        i, j, ok = self._index(world_xy)
        return bool((self.doubt[i[ok], j[ok]] | self.hidden[i[ok], j[ok]]).any())
