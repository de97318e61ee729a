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
from .memory import SEEN_OCCLUSION_GAP_M, ObstacleMemory, SeenArea, sensor_blind_cone, sensor_occlusion, sensor_view
from .types import Observation, Pose, Track

_OUTLINE_STEP_M = 0.05  # spacing of the body's outline points checked against the known floor
_WALKING_MS = 0.15  # [m/s] a track faster than this is walking (the gate predicts it)
# A person's footprint is under a metre across; a cluster wider than this that "moves" is a still obstacle seen in
# part: a long wall's visible stretch slides along with a chair driving beside it, and its centroid with it
WALKER_MAX_SIZE_M = 1.0
_WALKER_SEEN_AT_M = 1.0  # [m] the height at which a walker's predicted place is looked for in the view (a torso)
WALKER_MIN_TRAVEL_M = 0.75  # [m] how far a track must have gone from where it was first seen to be a walker


def could_be_walker(track: Track) -> bool:
    """Whether a track is the size of a person (its horizontal extents within WALKER_MAX_SIZE_M): only those
    may count as walking, be predicted, or have their cells taken for a walker's trail."""
    return max(track.size[0], track.size[1]) <= WALKER_MAX_SIZE_M


class WorldModel:
    """Obstacle memory + known floor + tracks. ``update`` merges a new frame; every query reads the model
    as it stands, moved to the pose asked about."""

    def __init__(self, params: Params) -> None:
        self.params = params
        self.memory = ObstacleMemory(params.dvz, params.wheelchair)
        self.visible = sensor_view(params.sensor)
        self._occluded = sensor_occlusion(params.sensor)
        self._hides_floor = sensor_occlusion(params.sensor, SEEN_OCCLUSION_GAP_M)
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
        # walkers that left the view: track id -> (last seen [s], world x, y [m], world vx, vy [m/s], size [m])
        self._coasting: dict[int, tuple[float, float, float, float, float, tuple[float, float, float]]] = {}
        self._first_seen: dict[int, tuple[float, float, float]] = {}  # track id -> world (x, y) first seen, last [s]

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
                self.memory.update(observation.points, pose, t, self.visible, labels, self._occluded)
                self._tracks = observation.tracks if labels is not None else ()
                self._note_walkers(pose, t)
        fresh = new_frame and not observation.blind
        marks = observation.points[observation.points[:, 2] <= 0.0] if fresh and len(observation.points) else None
        self.seen.update(pose, fresh, marks, observation.points if fresh else None, self._hides_floor)
        return new_frame

    def clear_tracks(self) -> None:
        """Forget the tracks (their labels refer to frames of a run that ended)."""
        self._tracks = ()
        self._coasting.clear()
        self._first_seen.clear()

    def _note_walkers(self, pose: Pose, t: float) -> None:
        """Keep each moving track's last state in the world frame: a person who walks out of the 57° view
        beside the chair is still there, walking on (the perception's tracker drops it within half a second)."""
        c, s = math.cos(pose.heading), math.sin(pose.heading)
        spv = self.params.supervisor
        for tr in self._tracks:
            vx, vy = tr.velocity[0], tr.velocity[1]
            cx, cy = tr.centroid[0], tr.centroid[1]
            wx, wy = pose.x + c * cx - s * cy, pose.y + s * cx + c * cy
            x0, y0, _ = self._first_seen.get(tr.track_id, (wx, wy, t))
            self._first_seen[tr.track_id] = (x0, y0, t)
            # a walker has walked: the centroid of a still box coming into view, or of two poles merged, jumps
            # and gives it a speed for a moment, but goes nowhere (the planner's trail rule, the same distance)
            walked = math.hypot(wx - x0, wy - y0) >= WALKER_MIN_TRAVEL_M
            if math.hypot(vx, vy) <= _WALKING_MS or not could_be_walker(tr) or not walked:
                self._coasting.pop(tr.track_id, None)
                continue
            self._coasting[tr.track_id] = (t, wx, wy, c * vx - s * vy, s * vx + c * vy, tr.size)
        for tid in [k for k, v in self._first_seen.items() if t - v[2] > 30.0]:
            del self._first_seen[tid]
        current = {tr.track_id for tr in self._tracks}
        gone = [k for k, v in self._coasting.items() if t - v[0] > spv.track_coast_s]
        # A walker out of view is forgotten when the view takes in its predicted place and it is not there
        # (it stopped, turned away, or is in view under a new track), not while it may be beside the chair.
        # Occlusion is not modelled: one hidden behind a nearer obstacle there is forgotten too.
        for tid, (t0, x, y, vx, vy, _size) in self._coasting.items():
            if tid in current or tid in gone:
                continue
            px, py = x + vx * (t - t0) - pose.x, y + vy * (t - t0) - pose.y
            body = np.array([[c * px + s * py, -s * px + c * py, _WALKER_SEEN_AT_M]])
            if bool(self.visible(body)[0]):
                gone.append(tid)
        for tid in gone:
            del self._coasting[tid]

    # -- readers ------------------------------------------------------------------------------------------
    @property
    def tracks(self) -> tuple[Track, ...]:
        """The moving obstacles of the newest merged frame (their labels are in the memory)."""
        return self._tracks

    @property
    def last_stamp(self) -> float:
        """The stamp [s] of the newest frame merged (or seen blind)."""
        return self._last_stamp

    def walkers(self, t: float) -> list[tuple[float, float, float, float, float]]:
        """Every walker the model knows (in view or coasting), predicted to ``t``: world (x, y) [m], velocity
        (vx, vy) [m/s] and footprint radius [m]."""
        current = {tr.track_id for tr in self._tracks}
        out = []
        for tid, (t0, x, y, vx, vy, size) in self._coasting.items():
            dt = max(t - t0, 0.0)
            out.append((x + vx * dt, y + vy * dt, vx, vy, self._walker_radius(size, 0.0 if tid in current else dt)))
        return out

    def _walker_radius(self, size: tuple[float, float, float], unseen_s: float) -> float:
        """A walker's footprint radius [m]: its size, grown by ``supervisor.track_uncertainty`` for every second
        it has been out of view (it may have slowed, turned or sped up since: where it is is known less and less)."""
        return max(0.5 * max(size[0], size[1]), 0.2) + self.params.supervisor.track_uncertainty * unseen_s

    def coasting_walkers(self, pose: Pose, t: float) -> list[tuple[np.ndarray, tuple[float, float]]]:
        """Walkers not in the newest frame, predicted to now at their last velocity: for each, its footprint's
        outline (M, 2) in the wheelchair frame at ``pose`` and its velocity along the chair's axes [m/s]."""
        current = {tr.track_id for tr in self._tracks}
        c, s = math.cos(pose.heading), math.sin(pose.heading)
        out = []
        for tid, (t0, x, y, vx, vy, size) in self._coasting.items():
            if tid in current:
                continue
            dt = max(t - t0, 0.0)
            px, py = x + vx * dt - pose.x, y + vy * dt - pose.y
            bx, by = c * px + s * py, -s * px + c * py
            r = self._walker_radius(size, dt)
            a = np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False)
            ring = np.column_stack([bx + r * np.cos(a), by + r * np.sin(a)])
            out.append((ring, (c * vx + s * vy, -s * vx + c * vy)))
        return out

    def points_and_labels(self, pose: Pose, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Remembered points (N, 3) in the wheelchair frame at ``pose`` and their track labels (-1: still)."""
        return self.memory.points_and_labels(pose, t)

    def points_in_body_frame(self, pose: Pose, t: float) -> np.ndarray:
        return self.memory.points_in_body_frame(pose, t)

    def points_in_world_frame(self, pose: Pose, t: float) -> np.ndarray:
        return self.memory.points_in_world_frame(pose, t)

    def forgotten_xy(self) -> np.ndarray:
        """World (x, y) [m] where the obstacle memory forgot points by age and no frame has looked since
        (:meth:`ObstacleMemory.forgotten_xy`): its remaining points there are not the whole obstacle."""
        return self.memory.forgotten_xy()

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
        return self.seen.all_known(self._outline_along(pose, v, w, duration_s, n_steps))

    def floor_doubted_along(self, pose: Pose, v: float, w: float, duration_s: float, n_steps: int = 5) -> bool:
        """Whether the body's outline would pass over doubted floor (:meth:`SeenArea.any_doubted`: behind the
        chair where it was set down, or before a drop-off seen where the floor's view begins, and not seen at
        floor level since; or hidden behind what a frame saw, and not shown since) while moving at (V, w) from
        ``pose`` for ``duration_s``. A turn on the spot is checked against this, not against known floor: its
        front corners sweep floor beside the chair that the 57° view cannot show."""
        return self.seen.any_doubted(self._outline_along(pose, v, w, duration_s, n_steps))

    def turn_doubted(self, pose: Pose, n_steps: int = 24) -> bool:
        """Whether turning a full circle on the spot at ``pose`` would sweep the body over doubted floor: the
        chair must first move away from it (ahead, over the floor in view) before it can turn round there."""
        return self.floor_doubted_along(pose, 0.0, 2.0 * math.pi, 1.0, n_steps)

    def _outline_along(self, pose: Pose, v: float, w: float, duration_s: float, n_steps: int) -> np.ndarray:
        """The body's outline points (N, 2, world frame) at ``n_steps`` poses along the (V, w) arc from ``pose``."""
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
        return np.column_stack([wx.ravel(), wy.ravel()])
