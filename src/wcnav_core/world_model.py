"""The world model (DESIGN.md, "Safety rules"): what the chair knows of its surroundings, updated once per
frame and asked by every layer - the reactive proposers, the planner and the safety gate.

It holds the obstacle memory (ego-motion compensated voxels, drop-off and no-return markers included at
z = 0), the floor the chair knows (:class:`SeenArea`: in view in some frame, or under its own body), and the
tracked moving obstacles of the newest frame. One writer (:meth:`WorldModel.update`), many readers.
"""

from __future__ import annotations

import math

import numpy as np

from .config import Params
from .memory import ObstacleMemory, SeenArea, sensor_blind_cone, sensor_view
from .types import Observation, Pose, Track

_OUTLINE_STEP_M = 0.05  # spacing of the body's outline points checked against the known floor


class WorldModel:
    """Obstacle memory + known floor + tracks. ``update`` merges a new frame; every query reads the model
    as it stands, moved to the pose asked about."""

    def __init__(self, params: Params) -> None:
        self.params = params
        self.memory = ObstacleMemory(params.dvz, params.wheelchair)
        self.visible = sensor_view(params.sensor)
        # An obstacle at the edge of the blind range fills the view: with its nearer part unmeasurable and
        # the floor hidden behind it, the valid pixels fall below sensor.min_valid_fraction (a frame is
        # then blind) while the chair is still 0.1-0.2 m off; remembered points up to 0.25 m beyond the
        # minimum range explain such a frame.
        self._blind_cone = sensor_blind_cone(params.sensor, beyond_m=0.25)
        self.seen = SeenArea(params.sensor, params.wheelchair)
        wc = params.wheelchair
        xs = np.arange(-wc.axle_from_rear, wc.front + 1e-9, _OUTLINE_STEP_M)
        ys = np.arange(-0.5 * wc.width, 0.5 * wc.width + 1e-9, _OUTLINE_STEP_M)
        self._outline = np.concatenate([  # the body's outline (wheelchair frame)
            np.column_stack([xs, np.full_like(xs, ys[0])]), np.column_stack([xs, np.full_like(xs, ys[-1])]),
            np.column_stack([np.full_like(ys, xs[0]), ys]), np.column_stack([np.full_like(ys, xs[-1]), ys])])
        self._last_stamp = -math.inf
        self._tracks: tuple[Track, ...] = ()

    # -- the one writer ---------------------------------------------------------------------------------
    def update(self, observation: Observation, pose: Pose, t: float) -> bool:
        """Merge ``observation`` taken at ``pose`` if it is a new frame (a repeated stamp is not merged again:
        its points were seen from an earlier pose); the chair's footprint is marked known at every call.
        Returns whether a new frame was merged."""
        new_frame = observation.stamp != self._last_stamp
        if new_frame:
            self._last_stamp = observation.stamp
            if not observation.blind:
                labels = observation.labels if (observation.labels is not None and observation.tracks) else None
                self.memory.update(observation.points, pose, t, self.visible, labels)
                self._tracks = observation.tracks if labels is not None else ()
        self.seen.update(pose, new_frame and not observation.blind)
        return new_frame

    def clear_tracks(self) -> None:
        """Forget the tracks (their labels refer to frames of a run that ended)."""
        self._tracks = ()

    # -- readers ------------------------------------------------------------------------------------------
    @property
    def tracks(self) -> tuple[Track, ...]:
        """The moving obstacles of the newest merged frame (their labels are in the memory)."""
        return self._tracks

    @property
    def last_stamp(self) -> float:
        """The stamp [s] of the newest frame merged (or seen blind)."""
        return self._last_stamp

    def points_and_labels(self, pose: Pose, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Remembered points (N, 3) in the wheelchair frame at ``pose`` and their track labels (-1: still)."""
        return self.memory.points_and_labels(pose, t)

    def points_in_body_frame(self, pose: Pose, t: float) -> np.ndarray:
        return self.memory.points_in_body_frame(pose, t)

    def points_in_world_frame(self, pose: Pose, t: float) -> np.ndarray:
        return self.memory.points_in_world_frame(pose, t)

    def blind_explained(self, pose: Pose, t: float, extra_points: np.ndarray | None = None, min_points: int = 3) -> bool:
        """Whether at least ``min_points`` remembered obstacle points (and ``extra_points``, wheelchair frame,
        above the floor) lie in the sensor's view cone nearer than its minimum range: a blind frame is then
        explained by something too near to measure, not a dead sensor."""
        pts = self.memory.points_in_body_frame(pose, t)
        if extra_points is not None and len(extra_points):
            pts = np.concatenate([pts, extra_points])
        pts = pts[pts[:, 2] > 0.0]
        return bool(len(pts) >= min_points and np.count_nonzero(self._blind_cone(pts)) >= min_points)

    def floor_known_along(self, pose: Pose, v: float, w: float, duration_s: float, n_steps: int = 5) -> bool:
        """Whether the body's outline stays over known floor while driving at (V, w) from ``pose`` for
        ``duration_s``: the sensor sees only ahead, so a turn while driving must not sweep the body's side
        over floor never seen, and backing up goes only over the chair's own trail."""
        ts = np.linspace(duration_s / n_steps, duration_s, n_steps)
        a = w * ts
        if abs(w) < 1e-9:
            tx, ty = v * ts, np.zeros_like(ts)
        else:
            tx, ty = v / w * np.sin(a), v / w * (1.0 - np.cos(a))
        h = pose.heading + a
        ch, sh = np.cos(h)[:, None], np.sin(h)[:, None]
        c0, s0 = math.cos(pose.heading), math.sin(pose.heading)
        px = pose.x + c0 * tx - s0 * ty
        py = pose.y + s0 * tx + c0 * ty
        ox, oy = self._outline[:, 0][None, :], self._outline[:, 1][None, :]
        wx = px[:, None] + ch * ox - sh * oy
        wy = py[:, None] + sh * ox + ch * oy
        return self.seen.all_known(np.column_stack([wx.ravel(), wy.ravel()]))
