"""Obstacle tracking across frames, with velocities for the DVZ's moving-obstacle term.

Clusters are associated in the world (odometry) frame, so the chair's own motion does not look like
obstacle motion: a cluster's centroid is moved from the wheelchair frame to the world by the pose
passed with the frame. Association is one optimal assignment (``scipy.optimize.linear_sum_assignment``)
of the clusters to the tracks' predicted positions, gated by distance. The velocity is the slope of a
least-squares line through the track's world positions over the last ``velocity_window_s``: with
centroid noise σ over n frames spread over T seconds its error is about σ·√12 / (T·√n), i.e. 2 cm/s for
σ = 3 cm over a second at 30 Hz, well inside the 0.2 m/s asked for a walking person.

A cluster cut by the side of the image is only the part of the obstacle still in view: its centroid slides
along the view's edge as the obstacle (or the chair's turn) carries it out, a motion the obstacle does not
make (a person walking straight at the chair, leaving the view as it turns, got a sideways velocity of
0.2 m/s, was coasted the wrong way once out of view, and was driven into). Such a cluster still keeps its
track alive and gives its position, but not its velocity while the track has frames where it was whole: the
fit uses those (a track only ever seen cut has nothing better than its cut frames).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..types import Pose, Track


@dataclass(frozen=True)
class TrackerSettings:
    gate_m: float = 0.6  # a cluster farther than this from a track's prediction starts a new track
    max_missing_s: float = 0.5  # a track unseen for longer is dropped
    velocity_window_s: float = 1.0  # history used by the velocity fit
    min_history_s: float = 0.15  # velocity is reported as 0 until the track is this old
    max_speed: float = 3.0  # [m/s] a faster fit is a mis-association: velocity clipped to this
    still_speed: float = 0.1  # [m/s] a cut track whose positions fit slower than this stands still


@dataclass
class _TrackState:
    track_id: int
    history: deque  # of (t, x, y, z, whole) world positions; whole: the cluster was not cut by the view's edge
    size: tuple[float, float, float]
    first_seen: float
    last_seen: float
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    whole_fit: bool = False  # the velocity was fitted to frames where the cluster was whole

    def predict(self, t: float) -> np.ndarray:
        last = np.asarray(self.history[-1][1:4])
        return last + self.velocity * (t - self.last_seen)


def chair_to_world(points: np.ndarray, pose: Pose) -> np.ndarray:
    """Points (N, 3) in the wheelchair frame to the world frame (z unchanged)."""
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    out = np.empty_like(points, dtype=np.float64)
    out[:, 0] = pose.x + c * points[:, 0] - s * points[:, 1]
    out[:, 1] = pose.y + s * points[:, 0] + c * points[:, 1]
    out[:, 2] = points[:, 2]
    return out


def _fit_velocity(history: deque) -> np.ndarray:
    """The least-squares velocity through the history's (t, x, y, z) rows."""
    h = np.asarray(history, dtype=np.float64)[:, :4]
    t = h[:, 0] - h[:, 0].mean()
    denom = float(t @ t)
    if denom <= 0.0:
        return np.zeros(3)
    return (t @ (h[:, 1:] - h[:, 1:].mean(axis=0))) / denom


class Tracker:
    """Associates obstacle clusters across frames and estimates their velocities (world frame)."""

    def __init__(self, settings: TrackerSettings | None = None) -> None:
        self.settings = settings or TrackerSettings()
        self._tracks: list[_TrackState] = []
        self._next_id = 1

    def reset(self) -> None:
        self._tracks.clear()

    def update(
        self, centroids: np.ndarray, sizes: np.ndarray, pose: Pose, stamp: float, cut: np.ndarray | None = None
    ) -> tuple[tuple[Track, ...], np.ndarray]:
        """One frame's clusters: centroids and sizes (M, 3) [m] in the wheelchair frame at ``pose``; ``cut`` (M,)
        marks clusters cut by the side of the image (their position counts, their motion does not).

        Returns the tracks (in the wheelchair frame, velocities in the world frame expressed along the
        chair's axes) and, per cluster, its index into those tracks. A repeated stamp returns the
        same frame again (the fast and the full path may both report it) re-associates without adding
        history: the matched tracks' last positions are replaced.
        """
        s = self.settings
        centroids = np.asarray(centroids, dtype=np.float64).reshape(-1, 3)
        sizes = np.asarray(sizes, dtype=np.float64).reshape(-1, 3)
        world = chair_to_world(centroids, pose) if len(centroids) else np.zeros((0, 3))
        cut = np.zeros(len(world), dtype=bool) if cut is None else np.asarray(cut, dtype=bool).reshape(-1)
        self._tracks = [tr for tr in self._tracks if stamp - tr.last_seen <= s.max_missing_s]
        assigned = np.full(len(world), -1, dtype=np.int64)
        if self._tracks and len(world):
            pred = np.stack([tr.predict(stamp) for tr in self._tracks])
            cost = np.linalg.norm(pred[:, None, :2] - world[None, :, :2], axis=2)
            rows, cols = linear_sum_assignment(cost)
            for r, c in zip(rows, cols):
                if cost[r, c] <= s.gate_m:
                    assigned[c] = r
        for c in range(len(world)):
            r = int(assigned[c])
            if r < 0:
                tr = _TrackState(self._next_id, deque(), tuple(sizes[c]), stamp, stamp)
                self._next_id += 1
                self._tracks.append(tr)
                assigned[c] = len(self._tracks) - 1
            else:
                tr = self._tracks[r]
            whole = not bool(cut[c])
            entry = (stamp, *world[c], whole)
            if tr.history and tr.history[-1][0] >= stamp:
                tr.history[-1] = entry
            else:
                tr.history.append(entry)
            while tr.history and stamp - tr.history[0][0] > s.velocity_window_s:
                tr.history.popleft()
            tr.last_seen = stamp
            new_size = tuple(float(v) for v in sizes[c])
            # a cut cluster is smaller than the obstacle: the size seen whole stands
            tr.size = new_size if whole else tuple(max(a, b) for a, b in zip(tr.size, new_size))
            rows = [h for h in tr.history if h[4]]
            if len(rows) < 3 and not whole and tr.whole_fit:
                # cut now, its whole frames left the window: the velocity they gave stands, unless the cut frames
                # over half a window show the obstacle standing still (a cut centroid slides, it does not stop:
                # a box beside a chair that stopped kept a walker's speed from its last whole frames for as long
                # as the chair stood, and the gate would let it neither turn nor go on). Standing, it stands until
                # seen whole again: its cut frames' slide is still no motion of its own
                span = tr.history[-1][0] - tr.history[0][0]
                if (len(tr.history) >= 3 and span >= 0.5 * s.velocity_window_s
                        and float(np.linalg.norm(_fit_velocity(tr.history)[:2])) < s.still_speed):
                    tr.velocity = np.zeros(3)
            elif stamp - tr.first_seen >= s.min_history_s and len(tr.history) >= 3:
                # the whole frames where there are enough of them; a track never seen whole has only its cut ones
                tr.whole_fit = len(rows) >= 3
                v = _fit_velocity(deque(rows) if tr.whole_fit else tr.history)
                speed = float(np.linalg.norm(v[:2]))
                tr.velocity = v * (s.max_speed / speed) if speed > s.max_speed else v
            else:
                tr.velocity = np.zeros(3)
        seen = sorted({int(a) for a in assigned})
        index_of = {r: i for i, r in enumerate(seen)}
        c, sn = math.cos(pose.heading), math.sin(pose.heading)
        tracks = []
        for r in seen:
            tr = self._tracks[r]
            ci = int(np.flatnonzero(assigned == r)[0])
            vx, vy, vz = tr.velocity
            tracks.append(
                Track(
                    track_id=tr.track_id,
                    centroid=(float(centroids[ci, 0]), float(centroids[ci, 1]), float(centroids[ci, 2])),
                    velocity=(c * vx + sn * vy, -sn * vx + c * vy, float(vz)),
                    size=tr.size,  # type: ignore[arg-type]
                    age_s=stamp - tr.first_seen,
                )
            )
        per_cluster = np.array([index_of[int(a)] for a in assigned], dtype=np.int32)
        return tuple(tracks), per_cluster
