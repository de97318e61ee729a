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

_OFF = 1 << 20  # voxel index offset so packed keys stay positive (+-1M voxels per axis)


def sensor_view(sensor: SensorParams) -> VisibleFn:
    """A function telling which wheelchair-frame points (N, 3) the sensor would see now: inside the
    pinhole frustum (width_px x height_px with fx..cy) and between min_range and max_range in depth
    (occlusion is not modelled: a remembered point hidden behind a seen one counts as seen)."""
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
    """World-frame voxel memory of obstacle points with the time each voxel was last seen."""

    def __init__(self, params: DvzParams, wheelchair: WheelchairParams | None = None) -> None:
        self.params = params
        self.wheelchair = wheelchair or WheelchairParams()
        self.voxel = params.memory_voxel
        self.keys = np.zeros(0, dtype=np.int64)
        self.points = np.zeros((0, 3))  # world frame [m]: voxel centres
        self.stamps = np.zeros(0)

    def __len__(self) -> int:
        return int(self.keys.size)

    def clear(self) -> None:
        self.keys = np.zeros(0, dtype=np.int64)
        self.points = np.zeros((0, 3))
        self.stamps = np.zeros(0)

    def _keys(self, idx: np.ndarray) -> np.ndarray:
        i = idx.astype(np.int64) + _OFF
        return (i[:, 0] << 42) | (i[:, 1] << 21) | i[:, 2]

    def update(self, points_wheelchair: np.ndarray, pose: Pose, t: float, visible: VisibleFn | None = None) -> None:
        """Merge one frame's obstacle points (N, 3, wheelchair frame, at ``pose``, time ``t`` [s]).

        ``visible`` tells which wheelchair-frame points the sensor sees now (see :func:`sensor_view`);
        remembered voxels inside it that this frame did not see again are cleared. ``None`` clears
        nothing (an all-around source that always re-observes)."""
        p = self.params
        pts = np.asarray(points_wheelchair, dtype=float).reshape(-1, 3)
        pts = pts[np.isfinite(pts).all(axis=1)]
        # old voxels: drop seen-through, expired (unless next to the body) and far ones
        if self.keys.size:
            body = world_to_body(self.points, pose)
            keep = np.hypot(body[:, 0], body[:, 1]) <= p.memory_radius
            if visible is not None:
                keep &= ~visible(body)
            old = (t - self.stamps) > p.memory_s
            if old.any():
                near = box_distance(body, self.wheelchair) <= p.memory_keep_near
                keep &= ~old | near
            self.keys, self.points, self.stamps = self.keys[keep], self.points[keep], self.stamps[keep]
        if pts.size:
            world = body_to_world(pts, pose)
            idx = np.floor(world / self.voxel)
            keys = self._keys(idx)
            keys, first = unique_first(keys)
            centres = (idx[first] + 0.5) * self.voxel
            allk = np.concatenate([keys, self.keys])
            allp = np.concatenate([centres, self.points])
            alls = np.concatenate([np.full(keys.size, float(t)), self.stamps])
            # new entries come first, so the first occurrence of a key is the newest
            allk, first = unique_first(allk)
            self.keys, self.points, self.stamps = allk, allp[first], alls[first]

    def points_in_body_frame(self, pose: Pose, t: float) -> np.ndarray:
        """The remembered voxels (M, 3) in the wheelchair frame of ``pose`` [m] (the ones still
        valid at time ``t``: not yet expired, or next to the body)."""
        if not self.keys.size:
            return np.zeros((0, 3))
        body = world_to_body(self.points, pose)
        alive = (t - self.stamps) <= self.params.memory_s
        if not alive.all():
            alive |= box_distance(body, self.wheelchair) <= self.params.memory_keep_near
        return body[alive]
