"""The floor plane by RANSAC, vectorized in numpy (the paper's "RANSAC plane removal", §3.2).

The floor is not simply the largest plane: a wall or a desk top can hold more points. It is the large
plane whose normal is near the expected "up" and, among such planes, the one nearest the expected floor
(the lowest one when the mount is unknown): a table top is above the floor, never below it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FloorPlane:
    """The plane ``normal . p + offset = 0`` [m], normal a unit vector pointing up, in the cloud's frame."""

    normal: tuple[float, float, float]
    offset: float
    inliers: int

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed height [m] of points (N, 3) above the plane."""
        n = np.asarray(self.normal, dtype=np.float32)
        return points @ n + np.float32(self.offset)


@dataclass(frozen=True)
class FloorSettings:
    """RANSAC settings; distances in metres, angles in degrees."""

    inlier_band_m: float = 0.03  # a floor point lies within this of the plane (Kinect noise at 3 m ~ 2 cm)
    max_tilt_deg: float = 20.0  # the floor's normal lies within this of the expected up (mount known)
    max_tilt_unknown_deg: float = 60.0  # ... when the mount is unknown (a camera looking down at a desk)
    hypotheses: int = 256
    sample_points: int = 3000  # points scored per hypothesis
    min_inlier_fraction: float = 0.05  # of the scored points
    near_best_fraction: float = 0.5  # planes with at least this share of the best count compete on height


def _plane_hypotheses(pts: np.ndarray, rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray]:
    idx = rng.integers(0, pts.shape[0], size=(count, 3))
    a, b, c = pts[idx[:, 0]], pts[idx[:, 1]], pts[idx[:, 2]]
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-9
    n = n[ok] / norm[ok, None]
    d = -np.einsum("ij,ij->i", n, a[ok])
    return n, d


def fit_plane_lsq(points: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares plane through points (N, 3): (unit normal oriented along ``up``, offset)."""
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    n = vt[2]
    if n @ up < 0:
        n = -n
    return n, float(-n @ c)


def find_floor(
    points: np.ndarray,
    up: np.ndarray,
    rng: np.random.Generator,
    settings: FloorSettings,
    mount_known: bool,
    expected_offset: float = 0.0,
) -> FloorPlane | None:
    """The floor plane of a cloud (N, 3) [m], or None when no large plane faces ``up``.

    ``up`` is the expected up direction in the cloud's frame (wheelchair z, or the camera's -y when the
    mount is unknown); ``expected_offset`` is the expected plane offset when the mount is known (0 in the
    wheelchair frame). All hypotheses are scored at once on a random subset of the points.
    """
    n_pts = points.shape[0]
    if n_pts < 50:
        return None
    pts = points.astype(np.float64, copy=False)
    up = np.asarray(up, dtype=np.float64)
    sample = pts if n_pts <= settings.sample_points else pts[rng.choice(n_pts, settings.sample_points, replace=False)]
    normals, offsets = _plane_hypotheses(sample, rng, settings.hypotheses)
    flip = normals @ up < 0
    normals[flip] *= -1.0
    offsets[flip] *= -1.0
    tilt = settings.max_tilt_deg if mount_known else settings.max_tilt_unknown_deg
    facing = normals @ up >= math.cos(math.radians(tilt))
    if not np.any(facing):
        return None
    normals, offsets = normals[facing], offsets[facing]
    dist = np.abs(sample @ normals.T + offsets[None, :])  # (S, K)
    counts = np.count_nonzero(dist < settings.inlier_band_m, axis=0)
    best = int(counts.max())
    if best < settings.min_inlier_fraction * sample.shape[0] or best < 30:
        return None
    large = counts >= settings.near_best_fraction * best
    if mount_known:
        # nearest the configured floor: a table top or a step below cannot pass for it
        key = np.abs(offsets - expected_offset)
        pick = np.flatnonzero(large)[np.argmin(key[large])]
    else:
        # the lowest large plane: the camera is above the floor, offset = the camera's height over it
        pick = np.flatnonzero(large)[np.argmax(offsets[large])]
    n0, d0 = normals[pick], offsets[pick]
    # refine on all the points near the chosen plane (twice: the first fit may have tilted)
    for _ in range(2):
        near = np.abs(pts @ n0 + d0) < settings.inlier_band_m
        if np.count_nonzero(near) < 3:
            return None
        n0, d0 = fit_plane_lsq(pts[near], up)
    inliers = int(np.count_nonzero(np.abs(pts @ n0 + d0) < settings.inlier_band_m))
    return FloorPlane(normal=(float(n0[0]), float(n0[1]), float(n0[2])), offset=float(d0), inliers=inliers)
