"""Depth frame -> obstacle points, floor, obstacles and tracks (the paper's §3.2, made fast).

Two paths share one geometry:

* :meth:`Perception.fast` is the command path (target well under 2 ms on 640x480): the organized depth
  image is min-pooled (the nearest return of each k x k block survives, so a thin chair leg is not
  decimated away), turned into points in the wheelchair frame with per-pixel rays rotated once, then
  range crop, floor cut by height (plus a noise guard), the chair's own body, the zone-height cut, and
  drop-off markers where the floor should be seen and is not (DESIGN.md, "Safety rules").
* :meth:`Perception.full` adds the voxel grid, the RANSAC floor plane, grid clustering, tracks and the
  floor calibration, with per-stage timings (target <= 15 ms; it may run beside the command path).

Why this order and not the paper's (VoxelGrid 1 cm on the whole cloud first): pooling the organized
image is a strided reduction that costs ~0.1 ms, while a voxel grid over 300k points is a sort (tens of
ms in Open3D). The voxel grid then only evens out the density of the few points that remain.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ..config import Params
from ..geometry import camera_to_wheelchair, pixel_rays, zone_top
from ..types import DepthFrame, Intrinsics, Observation, Pose, Track
from .calibration import MountCheck, MountEstimate, check_mount, estimate_mount, transform_plane
from .clusters import (
    Cluster,
    ClusterSettings,
    OrganizedSettings,
    cluster_organized,
    cluster_points,
    clusters_from_labels,
    merge_touching,
)
from .floor import FloorPlane, FloorSettings, dot3, find_floor, local_triplets
from .tracking import Tracker, TrackerSettings

_CAMERA_UP = np.array([0.0, -1.0, 0.0])  # the optical frame's up (y points down)
_CHAIR_UP = np.array([0.0, 0.0, 1.0])


def depth_sigma(z: np.ndarray) -> np.ndarray:
    """Kinect v1 random depth error σ(z) = 0.0012 + 0.0019 (z − 0.4)² [m] (Nguyen et al. 2012); the
    pipeline itself uses its camera's, ``SensorParams.depth_sigma`` (``sensor.model``)."""
    return 0.0012 + 0.0019 * (z - 0.4) ** 2


@dataclass(frozen=True)
class PerceptionSettings:
    """Perception's own tuning (distances in metres). Defaults explained where they are set."""

    decimation: int = 4  # fast path: k x k min-pooling (0.44° blocks, the DVZ grid is 2°)
    full_decimation: int = 4  # full path
    min_pooled_width_px: int = 80  # smaller frames are pooled less: 0.7° per pooled pixel at most (DVZ bins: 2°)
    voxel_m: float = 0.03  # full path voxel grid (obstacle points are counted after it)
    floor_band_m: float = 0.04  # points lower than this over the floor are floor
    guard_sigmas: float = 2.5  # ... plus this many σ(z) of depth noise, so far floor is not an obstacle
    body_margin_m: float = 0.03  # points this close to the chair's body box are the chair itself
    dropoff_range_m: float = 2.5  # the floor must be seen up to this far ahead of the axle
    dropoff_half_width_m: float = 1.0  # ... and this far left and right of the centre line
    dropoff_step_m: float = 0.06  # a return this far below the floor (plus the guard) is a step down
    dropoff_min_px: int = 3  # holes narrower than this many pooled pixels are speckle, not a hazard
    # False: no drop-off / no-return markers at all. Never on a chair: it exists for the test that must
    # see the chair fall without them (tests/integration/test_dropoff_worlds.py), or that test proves nothing
    dropoff_markers: bool = True
    dead_band_fraction: float = 0.9  # an image column / row this empty is the sensor's dead border
    mount_tolerance_m: float = 0.05  # warn when the measured floor is this far from the mount ...
    mount_tolerance_deg: float = 3.0  # ... or tilted this much
    recalibrate_every: int = 30  # fast path with an unknown mount: refit the floor every n frames
    seed: int = 0
    floor: FloorSettings = field(default_factory=FloorSettings)
    clusters: ClusterSettings = field(default_factory=ClusterSettings)
    organized: OrganizedSettings = field(default_factory=OrganizedSettings)
    tracker: TrackerSettings = field(default_factory=TrackerSettings)


@dataclass
class PerceptionResult:
    """What the full path found in one frame. ``frame`` names the coordinates of everything here:
    ``"wheelchair"`` (mount known), ``"floor"`` (estimated from the floor), ``"camera"`` (neither)."""

    frame: str
    valid_points: int
    valid_fraction: float
    blind: bool
    points: np.ndarray  # obstacle points after the voxel grid (N, 3) [m]
    floor: FloorPlane | None
    camera_height_m: float | None
    pitch_deg: float | None
    roll_deg: float | None
    obstacles: list[Cluster]
    tracks: tuple[Track, ...]
    dropoff_points: np.ndarray  # drop-off / no-return markers on the floor (M, 3) [m]
    observation: Observation
    warnings: tuple[str, ...] = ()
    mount_check: MountCheck | None = None
    timings_ms: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, object]:
        """The ``perceive --json`` object of DESIGN.md."""
        floor = None
        if self.floor is not None:
            floor = {
                "normal": [round(v, 5) + 0.0 for v in self.floor.normal],
                "offset_m": round(self.floor.offset, 4),
                "inliers": int(self.floor.inliers),
                "camera_height_m": None if self.camera_height_m is None else round(self.camera_height_m, 4),
                "pitch_deg": None if self.pitch_deg is None else round(self.pitch_deg, 3),
                "roll_deg": None if self.roll_deg is None else round(self.roll_deg, 3),
            }
        return {
            "frame": self.frame,
            "valid_points": int(self.valid_points),
            "blind": bool(self.blind),
            "floor": floor,
            "obstacles": [c.to_json() for c in self.obstacles],
            "dropoff_points": len(self.dropoff_points),
            "warnings": list(self.warnings),
            "timings_ms": {k: round(v, 3) for k, v in self.timings_ms.items()},
        }


def pool_min(depth: np.ndarray, k: int) -> np.ndarray:
    """The nearest valid return of each k x k block (k a power of two) of a depth image [m].

    A block with no valid return (0, NaN, negative) comes out as 0 or NaN. Trick: for positive floats
    the IEEE bit patterns sort like the values; subtracting 1 from the bits as uint32 sends 0.0 to the
    largest integer, and NaN and negatives already lie above +inf, so an integer minimum ignores them.
    """
    h, w = depth.shape
    h, w = h - h % k, w - w % k
    bits = np.ascontiguousarray(depth[:h, :w], dtype=np.float32).view(np.uint32) - np.uint32(1)
    while k > 1:
        bits = np.minimum(bits[0::2], bits[1::2])
        bits = np.minimum(bits[:, 0::2], bits[:, 1::2])
        k //= 2
    return (bits + np.uint32(1)).view(np.float32)


@dataclass(frozen=True)
class _Geometry:
    """Per-pixel quantities of one (intrinsics, decimation, mount), computed once."""

    shape: tuple[int, int]
    rays: np.ndarray  # (3, N) float32 rays rotated into the target frame
    origin: np.ndarray  # (3,) the camera's position in the target frame
    watch: np.ndarray  # (M,) pixel indices whose ray should meet the floor inside the watched area
    watch_ground: np.ndarray  # (M, 3) where those rays meet the floor (z = 0)
    watch_rz: np.ndarray  # (M,) the rays' vertical components


def _rotation_only(transform: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = transform[:3, :3]
    return t


@lru_cache(maxsize=16)
def _base_rays(intr: Intrinsics, k: int) -> np.ndarray:
    """Unit-depth rays (N, 3) float32 of the k x k pooled image, in the optical frame."""
    h, w = intr.height // k, intr.width // k
    pooled = intr.scaled(w, h) if k > 1 else intr
    rays = pixel_rays(pooled).reshape(-1, 3).astype(np.float32)
    rays.setflags(write=False)
    return rays


def _make_geometry(
    intr: Intrinsics, k: int, transform: np.ndarray, params: Params, s: PerceptionSettings, body_front: float
) -> _Geometry:
    h, w = intr.height // k, intr.width // k
    rays = apply_transform(_base_rays(intr, k), _rotation_only(transform))
    origin = transform[:3, 3].astype(np.float64)
    rz = rays[:, 2]
    sensor = params.sensor
    # depth along the optical axis at which each ray meets the floor z = 0 (inf above the horizon)
    with np.errstate(divide="ignore", invalid="ignore"):
        z_floor = np.where(rz < -1e-6, np.float32(-origin[2]) / rz, np.float32(np.inf))
    cand = np.flatnonzero((z_floor >= sensor.min_range) & (z_floor <= sensor.max_range))
    zc = z_floor[cand]
    gx = np.float32(origin[0]) + zc * rays[cand, 0]
    gy = np.float32(origin[1]) + zc * rays[cand, 1]
    inside = (gx >= body_front) & (gx <= s.dropoff_range_m) & (np.abs(gy) <= s.dropoff_half_width_m)
    idx = cand[inside]
    g = np.zeros((idx.size, 3), dtype=np.float32)
    g[:, 0], g[:, 1] = gx[inside], gy[inside]
    return _Geometry(
        shape=(h, w),
        rays=np.ascontiguousarray(rays.T, dtype=np.float32),
        origin=origin,
        watch=idx,
        watch_ground=g,
        watch_rz=rz[idx].astype(np.float32),
    )


def binary_open(mask: np.ndarray, n: int) -> np.ndarray:
    """Morphological opening of a 2-D mask by an n x n square (n odd), outside the image = False.

    Separable shifted ANDs then ORs: ~20x faster than ``ndimage.binary_opening`` on a 160x120 mask.
    """
    r = n // 2
    out = mask
    for op in (np.logical_and, np.logical_or):
        for axis in (0, 1):
            pad = np.pad(out, [(r, r) if a == axis else (0, 0) for a in range(2)], constant_values=False)
            size = out.shape[axis]
            acc = np.take(pad, range(0, size), axis=axis)
            for k in range(1, n):
                acc = op(acc, np.take(pad, range(k, k + size), axis=axis))
            out = acc
    return out


def apply_transform(points: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """points (N, 3) float32 through a 4x4 transform, by columns (no threaded BLAS, see floor.dot3)."""
    r, t = transform[:3, :3], transform[:3, 3]
    out = np.empty_like(points)
    for i in range(3):
        out[:, i] = dot3(points, r[i].astype(points.dtype)) + points.dtype.type(t[i])
    return out


def voxel_indices(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """Indices of one point per occupied voxel (the last one written), in input order, without a sort.

    Every point scatters its index into a dense grid spanning the cloud's bounds; a point is kept when
    the grid still holds its own index. The grid is never cleared: only cells written this call are read.
    """
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    # per-column reductions: numpy's axis-0 reduction of an (N, 3) array is ~10x slower
    q = np.empty(points.shape, dtype=np.int64)
    dims = []
    for i in range(3):
        col = points[:, i]
        q[:, i] = ((col - col.min()) * np.float32(1.0 / voxel_m)).astype(np.int64)
        dims.append(int(q[:, i].max()) + 1)
    keys = (q[:, 0] * dims[1] + q[:, 1]) * dims[2] + q[:, 2]
    size = int(dims[0] * dims[1] * dims[2])
    if size > 50_000_000:  # absurd bounds (outliers): fall back to the sort
        _, first = np.unique(keys, return_index=True)
        return np.sort(first)
    grid = np.empty(size, dtype=np.int32)
    idx = np.arange(points.shape[0], dtype=np.int32)
    grid[keys] = idx
    return np.flatnonzero(grid[keys] == idx)


class Perception:
    """The perception pipeline of one sensor (DESIGN.md, "The loop").

    ``mount_known``: the sensor mount in ``params.sensor`` is trusted (live, simulated, or given by a
    profile); otherwise the floor plane seen in the frames defines a floor-aligned frame.
    """

    def __init__(self, params: Params, mount_known: bool = True, settings: PerceptionSettings | None = None) -> None:
        self.params = params
        self.mount_known = mount_known
        self.settings = settings or PerceptionSettings()
        self.tracker = Tracker(self.settings.tracker)
        self._rng = np.random.default_rng(self.settings.seed)
        self._geometry_cache: dict[tuple, _Geometry] = {}
        self._chair_transform = camera_to_wheelchair(params.sensor)
        self._mount: MountEstimate | None = None
        self._frames_since_calibration = 0
        self._zone_top = zone_top(params)

    # ------------------------------------------------------------------ helpers
    def _geometry(self, intr: Intrinsics, k: int, transform: np.ndarray, body_front: float) -> _Geometry:
        key = (intr, k, transform.tobytes(), body_front)
        g = self._geometry_cache.get(key)
        if g is None:
            if len(self._geometry_cache) > 8:
                self._geometry_cache.clear()
            g = _make_geometry(intr, k, transform, self.params, self.settings, body_front)
            self._geometry_cache[key] = g
        return g

    def _k(self, frame: DepthFrame, k: int) -> int:
        """The pooling factor for this frame: ``k``, but the pooled image stays at least
        ``min_pooled_width_px`` across (the preview's 160x120 frame is pooled 2x2, not 4x4); a power of two."""
        k = max(1, min(k, frame.depth.shape[1] // self.settings.min_pooled_width_px))
        return 1 << (k.bit_length() - 1)

    def _body_front(self) -> float:
        return self.params.wheelchair.front if self.mount_known else 0.0

    def _cloud(self, frame: DepthFrame, k: int, transform: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, _Geometry]:
        """Pooled depth (flat), the valid mask, and the valid points in the transform's frame."""
        g = self._geometry(frame.intrinsics, k, transform, self._body_front())
        d = pool_min(frame.depth, k).ravel()
        sensor = self.params.sensor
        valid = (d >= sensor.min_range) & (d <= sensor.max_range)
        z = d[valid]
        pts = np.empty((z.shape[0], 3), dtype=np.float32)
        for i in range(3):
            np.multiply(z, g.rays[i][valid], out=pts[:, i])
            pts[:, i] += np.float32(g.origin[i])
        return d, valid, pts, g

    def _triplets(self, pts: np.ndarray, valid: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        grid = np.full((valid.size, 3), np.nan, dtype=np.float32)
        grid[valid] = pts
        fs = self.settings.floor
        return local_triplets(grid.reshape(*shape, 3), self._rng, fs.hypotheses, fs.triplet_steps_px)

    def _valid_fraction(self, frame: DepthFrame) -> float:
        return float(np.count_nonzero(frame.depth > 0)) / max(frame.depth.size, 1)

    def _obstacle_mask(self, pts: np.ndarray, depth: np.ndarray, heights: np.ndarray, body: bool) -> np.ndarray:
        s = self.settings
        keep = heights > np.float32(s.floor_band_m) + np.float32(s.guard_sigmas) * self.params.sensor.depth_sigma(depth)
        keep &= heights <= np.float32(self._zone_top)
        if body:
            wc = self.params.wheelchair
            m = s.body_margin_m
            inside = (
                (pts[:, 0] >= -wc.axle_from_rear - m)
                & (pts[:, 0] <= wc.front + m)
                & (np.abs(pts[:, 1]) <= wc.width / 2 + m)
                & (pts[:, 2] <= wc.height + m)
            )
            keep &= ~inside
        return keep

    def _dropoffs(self, d: np.ndarray, g: _Geometry) -> np.ndarray:
        """Markers on the floor where it should be seen and is not: no return, or a return below it."""
        s = self.settings
        if g.watch.size == 0 or not s.dropoff_markers:
            return np.zeros((0, 3), dtype=np.float32)
        dw = d[g.watch]
        zw = np.float32(g.origin[2]) + dw * g.watch_rz  # height of what the watched pixel sees
        below = zw < -(np.float32(s.dropoff_step_m) + np.float32(s.guard_sigmas) * self.params.sensor.depth_sigma(dw))
        # no return (NaN, 0), a return beyond the range (no floor where the floor should be), or below it;
        # a return nearer than min_range is something close, not a hole
        hole = ~(dw > 0) | (dw > self.params.sensor.max_range) | below
        if not np.any(hole):
            return np.zeros((0, 3), dtype=np.float32)
        # A column or row with (almost) no return at all is the sensor's border (Kinect v1 images and
        # registered depth have dead bands at the edges), not the scene: a real hole in the floor leaves
        # the wall or objects above it visible in the same column.
        none = ~(d > 0).reshape(g.shape)
        dead_cols = np.count_nonzero(none, axis=0) >= s.dead_band_fraction * g.shape[0]
        dead_rows = np.count_nonzero(none, axis=1) >= s.dead_band_fraction * g.shape[1]
        if np.any(dead_cols) or np.any(dead_rows):
            rows, cols = np.divmod(g.watch, g.shape[1])
            hole &= ~(dead_cols[cols] | dead_rows[rows])
        if s.dropoff_min_px > 1:
            img = np.zeros(g.shape[0] * g.shape[1], dtype=bool)
            img[g.watch[hole]] = True
            img = binary_open(img.reshape(g.shape), s.dropoff_min_px | 1).ravel()
            hole = img[g.watch]
        return g.watch_ground[hole]

    def _transform_for_fast(self, frame: DepthFrame) -> np.ndarray | None:
        if self.mount_known:
            return self._chair_transform
        s = self.settings
        if self._mount is None or self._frames_since_calibration >= s.recalibrate_every:
            self._frames_since_calibration = 0
            _, valid, pts, g = self._cloud(frame, self._k(frame, s.decimation), np.eye(4))
            triplets = self._triplets(pts, valid, g.shape)
            plane = find_floor(pts, _CAMERA_UP, self._rng, s.floor, mount_known=False, triplets=triplets)
            self._mount = estimate_mount(plane) if plane is not None else self._mount
        self._frames_since_calibration += 1
        return None if self._mount is None else self._mount.camera_to_floor

    # ------------------------------------------------------------------ the command path
    def fast(self, frame: DepthFrame, pose: Pose | None = None) -> Observation:
        """Obstacle points for the DVZ, in the wheelchair frame (or the floor frame, mount unknown).

        Drop-off markers are points at z = 0 (every real obstacle point lies above the floor cut).
        With a ``pose``, obstacles are clustered and tracked too (``tracks``, ``labels``).
        """
        t0 = time.perf_counter()
        vf = self._valid_fraction(frame)
        if vf < self.params.sensor.min_valid_fraction:
            obs = Observation.empty(frame.stamp)
            obs.blind, obs.valid_fraction = True, vf
            obs.timings_ms["total"] = (time.perf_counter() - t0) * 1e3
            return obs
        transform = self._transform_for_fast(frame)
        if transform is None:  # mount unknown and no floor seen yet: no safe way to cut the floor
            obs = Observation.empty(frame.stamp)
            obs.blind, obs.valid_fraction = True, vf
            obs.timings_ms["total"] = (time.perf_counter() - t0) * 1e3
            return obs
        d, valid, pts, g = self._cloud(frame, self._k(frame, self.settings.decimation), transform)
        keep = self._obstacle_mask(pts, d[valid], pts[:, 2], body=self.mount_known)
        obstacles = pts[keep]
        markers = self._dropoffs(d, g)
        points = np.concatenate([obstacles, markers]) if len(markers) else obstacles
        obs = Observation(points=points, stamp=frame.stamp, valid_fraction=vf)
        if pose is not None:
            # Only obstacles are clustered and tracked (as in :meth:`full`): a drop-off is no object. Tracked, a
            # hole's markers made flat clusters that slid as the view changed, were taken for walkers, and their
            # cells for a walker's trail, which left the gate's guard: a front corner went over the edge.
            labels, obs.tracks = self._track(obstacles, pose, frame.stamp, np.flatnonzero(valid)[keep] % g.shape[1],
                                             g.shape[1])
            obs.labels = np.concatenate([labels, np.full(len(markers), -1, dtype=labels.dtype)]) if len(markers) else labels
        obs.timings_ms["total"] = (time.perf_counter() - t0) * 1e3
        return obs

    def _track(self, points: np.ndarray, pose: Pose, stamp: float, cols: np.ndarray, width: int
               ) -> tuple[np.ndarray, tuple[Track, ...]]:
        labels, clusters = cluster_points(points, self.settings.clusters)
        return self._track_clusters(labels, clusters, pose, stamp, cut_by_side(labels, cols, width, len(clusters)))

    def _track_clusters(
        self, labels: np.ndarray, clusters: list[Cluster], pose: Pose, stamp: float, cut: np.ndarray | None = None
    ) -> tuple[np.ndarray, tuple[Track, ...]]:
        cents = np.array([c.centroid for c in clusters], dtype=np.float64).reshape(-1, 3)
        sizes = np.array([c.size for c in clusters], dtype=np.float64).reshape(-1, 3)
        tracks, per_cluster = self.tracker.update(cents, sizes, pose, stamp, cut)
        point_labels = np.full(labels.shape, -1, dtype=np.int32)
        ok = labels >= 0
        if len(per_cluster):
            point_labels[ok] = per_cluster[labels[ok]]
        return point_labels, tracks

    # ------------------------------------------------------------------ the full path
    def full(self, frame: DepthFrame, pose: Pose | None = None) -> PerceptionResult:
        """Voxel grid, floor plane, clusters, tracks and calibration for one frame, timed per stage.

        ``pose`` (odometry) lets the tracker compensate the chair's own motion; without it the chair is
        taken as standing still at the origin (right for one file, wrong for a moving chair).
        """
        s = self.settings
        timings: dict[str, float] = {}
        t_start = tick = time.perf_counter()

        def lap(name: str) -> None:
            nonlocal tick
            now = time.perf_counter()
            timings[name] = (now - tick) * 1e3
            tick = now

        vf = self._valid_fraction(frame)
        blind = vf < self.params.sensor.min_valid_fraction
        transform = self._chair_transform if self.mount_known else np.eye(4)
        k_full, k_fast = self._k(frame, s.full_decimation), self._k(frame, s.decimation)
        d, valid, pts, g = self._cloud(frame, k_full, transform)
        depth_valid = d[valid]
        valid_points = int(np.count_nonzero(frame.depth > 0))
        lap("cloud")
        # the range crop is the valid mask (min_range..max_range) applied in _cloud; the body cut below
        order = voxel_indices(pts, s.voxel_m)
        vox = pts[order]
        lap("voxel")
        up = _CHAIR_UP if self.mount_known else _CAMERA_UP
        plane = None
        if not blind:
            plane = find_floor(
                vox, up, self._rng, s.floor, self.mount_known, triplets=self._triplets(pts, valid, g.shape)
            )
        frame_name = "wheelchair" if self.mount_known else ("floor" if plane is not None else "camera")
        warnings: list[str] = []
        mount_check = None
        cam_h = pitch = roll = None
        if plane is not None and not self.mount_known:
            est = estimate_mount(plane)
            self._mount = est
            pts = apply_transform(pts, est.camera_to_floor)
            vox = pts[order]
            plane = transform_plane(plane, est.camera_to_floor)
            cam_h, pitch, roll = est.camera_height_m, est.pitch_deg, est.roll_deg
        elif plane is not None:
            mount_check = check_mount(plane, self.params.sensor, s.mount_tolerance_m, s.mount_tolerance_deg)
            warnings.extend(mount_check.warnings)
            cam_h = self.params.sensor.mount_z + mount_check.height_error_m
            pitch = self.params.sensor.pitch_deg + mount_check.pitch_error_deg
        elif blind:
            warnings.append("blind: too few valid pixels (the watchdog counts this frame as none)")
        elif self.mount_known:
            warnings.append("no floor plane found: the floor is cut by the configured mount")
        lap("floor")
        if frame_name == "camera":  # no floor, no mount: everything seen is reported, nothing is cut
            keep = np.ones(len(pts), dtype=bool)
            markers = np.zeros((0, 3), dtype=np.float32)
        else:
            heights = plane.height(pts) if plane is not None else pts[:, 2]
            keep = self._obstacle_mask(pts, depth_valid, heights, body=self.mount_known)
            final = self._chair_transform if self.mount_known else est.camera_to_floor
            gd = self._geometry(frame.intrinsics, k_fast, final, self._body_front())
            d_drop = d if k_full == k_fast else pool_min(frame.depth, k_fast).ravel()
            markers = self._dropoffs(d_drop, gd)
        lap("obstacles")
        # cluster on the organized image (all obstacle pixels), count and bound on the voxel points
        valid_idx = np.flatnonzero(valid)
        mask = np.zeros(d.size, dtype=bool)
        mask[valid_idx[keep]] = True
        heights_img = None
        if frame_name != "camera":
            heights_img = np.zeros(d.size, dtype=np.float32)
            heights_img[valid_idx] = heights
            heights_img = heights_img.reshape(g.shape)
        pixel_labels, count = cluster_organized(d.reshape(g.shape), mask.reshape(g.shape), s.organized, heights_img)
        # groups that touch in 3D are one obstacle: merged on all obstacle pixels (denser than voxels)
        merged, count = merge_touching(pts[keep], pixel_labels.ravel()[valid_idx[keep]], count, s.organized.touch_m)
        label_of_valid = np.full(len(pts), -1, dtype=np.int32)
        label_of_valid[keep] = merged
        keep_vox = keep[order]
        obstacles_pts = vox[keep_vox]
        raw = label_of_valid[order[keep_vox]]
        labels, clusters = clusters_from_labels(obstacles_pts, raw, count, s.clusters.min_points)
        lap("clusters")
        if frame_name != "camera":
            cut = cut_by_side(labels, valid_idx[order[keep_vox]] % g.shape[1], g.shape[1], len(clusters))
            point_labels, tracks = self._track_clusters(labels, clusters, pose or Pose(0.0, 0.0, 0.0), frame.stamp, cut)
        else:
            point_labels, tracks = np.full(len(obstacles_pts), -1, dtype=np.int32), ()
        lap("tracks")
        timings["total"] = (time.perf_counter() - t_start) * 1e3
        points = np.concatenate([obstacles_pts, markers]) if len(markers) else obstacles_pts
        all_labels = np.concatenate([point_labels, np.full(len(markers), -1, dtype=np.int32)])
        obs = Observation(
            points=points, stamp=frame.stamp, tracks=tracks, labels=all_labels, blind=blind, valid_fraction=vf,
            timings_ms=dict(timings),
        )
        return PerceptionResult(
            frame=frame_name,
            valid_points=valid_points,
            valid_fraction=vf,
            blind=blind,
            points=obstacles_pts,
            floor=plane,
            camera_height_m=cam_h,
            pitch_deg=pitch,
            roll_deg=roll,
            obstacles=clusters,
            tracks=tracks,
            dropoff_points=markers,
            observation=obs,
            warnings=tuple(warnings),
            mount_check=mount_check,
            timings_ms=timings,
        )


def cut_by_side(labels: np.ndarray, cols: np.ndarray, width: int, n_clusters: int) -> np.ndarray:
    """Which of ``n_clusters`` clusters reach the image's left or right column (``cols``: each point's column in
    an image ``width`` wide; ``labels``: each point's cluster, -1 none): what is seen of them is cut by the side
    of the view, and their centroid is not the obstacle's."""
    out = np.zeros(n_clusters, dtype=bool)
    at_side = (labels >= 0) & ((cols <= 0) | (cols >= width - 1))
    if at_side.any():
        out[np.unique(labels[at_side])] = True
    return out


def expected_floor_depth(intr: Intrinsics, transform: np.ndarray) -> np.ndarray:
    """Depth image [m] a flat floor at z = 0 would give a camera at ``transform`` (inf above the horizon).

    Used to synthesize test frames (a step down, a missing patch) with the same geometry as the pipeline.
    """
    rays = pixel_rays(intr) @ transform[:3, :3].T
    rz = rays[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(rz < -1e-9, -transform[2, 3] / rz, math.inf).astype(np.float32)
