"""The floor plane by RANSAC, vectorized in numpy (the paper's "RANSAC plane removal", §3.2).

The floor is not simply the largest plane: a wall or a desk top can hold more points. It is a large
plane whose normal is near the expected "up" and that supports the scene: almost nothing lies below it
(a desk top has the floor below it). Among such planes the choice is the one nearest the configured
floor when the mount is known, and otherwise the largest, looked for first within 30° of the camera's
up and only then up to 60° (a wall seen by a steeply pitched camera can also face "up" within 60°).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def dot3(points: np.ndarray, v: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """points (N, 3) . v, by columns. Per-frame products avoid BLAS on purpose: OpenBLAS's threads
    spin against the other processes of a 2-core machine and turn 0.1 ms into 50 ms (measured)."""
    return points[:, 0] * v[0] + points[:, 1] * v[1] + points[:, 2] * v[2]


@dataclass(frozen=True)
class FloorPlane:
    """The plane ``normal . p + offset = 0`` [m], normal a unit vector pointing up, in the cloud's frame."""

    normal: tuple[float, float, float]
    offset: float
    inliers: int

    def height(self, points: np.ndarray) -> np.ndarray:
        """Signed height [m] of points (N, 3) above the plane."""
        n = np.asarray(self.normal, dtype=points.dtype)
        return dot3(points, n) + n.dtype.type(self.offset)


@dataclass(frozen=True)
class FloorSettings:
    """RANSAC settings; distances in metres, angles in degrees."""

    inlier_band_m: float = 0.03  # a floor point lies within this of the plane (Kinect noise at 3 m ~ 2 cm)
    max_tilt_deg: float = 20.0  # the floor's normal lies within this of the expected up (mount known)
    level_tilt_deg: float = 30.0  # mount unknown: a floor within this of the camera's up is preferred ...
    max_tilt_unknown_deg: float = 60.0  # ... then one up to this (a camera looking down at a desk)
    hypotheses: int = 800  # most are cheap: they are pre-screened on prescreen_points
    prescreen_points: int = 250
    prescreen_keep: int = 32  # hypotheses scored on the whole sample
    triplet_steps_px: tuple[int, ...] = (5, 10)  # pixel spacings of local triplets (pooled image)
    min_camera_height_m: float = 0.1  # mount unknown: the floor lies at least this far below the camera
    refine_best: int = 6  # the best hypotheses of a stage are refined by least squares, then compared
    sample_points: int = 1500  # points scored per hypothesis
    min_inlier_fraction: float = 0.02  # of the scored points (a floor seen past a desk can be this small)
    near_best_fraction: float = 0.3  # mount known: supporting planes with this share of the best compete
    max_below_fraction: float = 0.03  # a supporting plane has at most this share of the points below it


def local_triplets(grid: np.ndarray, rng: np.random.Generator, count: int, steps_px: tuple[int, ...]) -> np.ndarray:
    """Point triplets (K, 3, 3) from an organized cloud (H, W, 3), NaN = none: a random pixel and the
    pixels a step below and to the right of it (steps drawn from ``steps_px``: short ones stay on small
    surfaces, long ones give a normal less disturbed by the Kinect's depth steps).

    A triplet of nearby pixels lies on one surface with the probability of a single pixel doing so,
    not its cube: a floor that fills 5 % of the image gets a hypothesis from 1 in 20 triplets, instead
    of 1 in 8000 from three random points.
    """
    h, w = grid.shape[:2]
    top = max(steps_px)
    if h <= top or w <= top:
        return np.zeros((0, 3, 3), dtype=grid.dtype)
    step = np.asarray(steps_px)[rng.integers(0, len(steps_px), count)]
    r = rng.integers(0, h - top, count)
    c = rng.integers(0, w - top, count)
    tri = np.stack([grid[r, c], grid[r + step, c], grid[r, c + step]], axis=1)
    return tri[np.isfinite(tri).all(axis=(1, 2))]


def _plane_hypotheses(
    pts: np.ndarray, rng: np.random.Generator, count: int, triplets: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    if triplets is not None and len(triplets):
        a, b, c = (triplets[:, i].astype(np.float64) for i in range(3))
    else:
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
    c = np.array([points[:, i].mean() for i in range(3)])  # per column: faster than axis=0
    x = [points[:, i] - c[i] for i in range(3)]
    cov = np.array([[float(x[i] @ x[j]) for j in range(3)] for i in range(3)])
    _, vecs = np.linalg.eigh(cov)  # 3x3: no threaded BLAS
    n = vecs[:, 0]  # the direction of least spread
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
    triplets: np.ndarray | None = None,
) -> FloorPlane | None:
    """The floor plane of a cloud (N, 3) [m], or None when no large plane faces ``up``.

    ``up`` is the expected up direction in the cloud's frame (wheelchair z, or the camera's -y when the
    mount is unknown); ``expected_offset`` is the expected plane offset when the mount is known (0 in the
    wheelchair frame). ``triplets`` (K, 3, 3) seeds the hypotheses (see :func:`local_triplets`; random
    point triplets otherwise). All hypotheses are scored at once on a random subset of the points.
    """
    n_pts = points.shape[0]
    if n_pts < 50:
        return None
    pts = points.astype(np.float64, copy=False)
    up = np.asarray(up, dtype=np.float64)
    sample = pts if n_pts <= settings.sample_points else pts[rng.integers(0, n_pts, settings.sample_points)]
    normals, offsets = _plane_hypotheses(sample, rng, settings.hypotheses, triplets)
    flip = normals @ up < 0
    normals[flip] *= -1.0
    offsets[flip] *= -1.0
    # mount unknown: look for a level-ish floor first (most mounts), then up to the steep tolerance
    tilts = (settings.max_tilt_deg,) if mount_known else (settings.level_tilt_deg, settings.max_tilt_unknown_deg)
    s32 = sample.astype(np.float32)
    pick = None
    for tilt in tilts:
        facing = normals @ up >= math.cos(math.radians(tilt))
        if not mount_known:
            facing &= offsets >= settings.min_camera_height_m  # below the camera: not the ceiling
        if not np.any(facing):
            continue
        cand = np.flatnonzero(facing)
        if cand.size > settings.prescreen_keep:
            # score every hypothesis on a few points first, then the best few on the whole sample
            few = s32[: settings.prescreen_points]
            n32, o32 = normals[cand].astype(np.float32), offsets[cand].astype(np.float32)
            h = few[:, 0:1] * n32[:, 0] + few[:, 1:2] * n32[:, 1] + few[:, 2:3] * n32[:, 2] + o32
            rough = np.count_nonzero(np.abs(h) < settings.inlier_band_m, axis=0)
            cand = cand[np.argsort(-rough, kind="stable")[: settings.prescreen_keep]]
        n32, o32 = normals[cand].astype(np.float32), offsets[cand].astype(np.float32)
        # (S, K) heights of the sample over each plane, by columns in float32 (see dot3)
        signed = s32[:, 0:1] * n32[:, 0] + s32[:, 1:2] * n32[:, 1] + s32[:, 2:3] * n32[:, 2] + o32
        counts = np.count_nonzero(np.abs(signed) < settings.inlier_band_m, axis=0)
        below = np.count_nonzero(signed < -3.0 * settings.inlier_band_m, axis=0)
        supporting = below <= settings.max_below_fraction * sample.shape[0]
        if not np.any(supporting):
            continue
        best = int(counts[supporting].max())
        if best < settings.min_inlier_fraction * sample.shape[0] or best < 30:
            continue
        if mount_known:
            # nearest the configured floor among the large ones: a table top or a step cannot pass for it
            large = supporting & (counts >= settings.near_best_fraction * best)
            key = np.abs(offsets[cand] - expected_offset)
            pick = cand[np.flatnonzero(large)[np.argmin(key[large])]]
        else:
            # the largest supporting plane, after a least-squares step on the few best (noisy triplets
            # from nearby pixels give tilted hypotheses that undercount a true floor)
            order = np.flatnonzero(supporting)[np.argsort(-counts[supporting])][: settings.refine_best]
            best_count = -1
            for j in order:
                near = np.abs(signed[:, j]) < settings.inlier_band_m
                if np.count_nonzero(near) < 3:
                    continue
                n1, d1 = fit_plane_lsq(sample[near], up)
                if n1 @ up < math.cos(math.radians(tilt)) or d1 < settings.min_camera_height_m:
                    continue
                h1 = dot3(sample, n1) + d1
                c1 = int(np.count_nonzero(np.abs(h1) < settings.inlier_band_m))
                if c1 > best_count and np.count_nonzero(h1 < -3.0 * settings.inlier_band_m) <= (
                    settings.max_below_fraction * sample.shape[0]
                ):
                    best_count = c1
                    normals[cand[j]], offsets[cand[j]] = n1, d1
                    pick = cand[j]
            if pick is None:
                continue
        break
    if pick is None:
        return None
    n0, d0 = normals[pick], offsets[pick]
    # refine on all the points near the chosen plane (twice: the first fit may have tilted)
    for _ in range(2):
        near = np.abs(dot3(pts, n0) + d0) < settings.inlier_band_m
        if np.count_nonzero(near) < 3:
            return None
        n0, d0 = fit_plane_lsq(pts[near], up)
    inliers = int(np.count_nonzero(np.abs(dot3(pts, n0) + d0) < settings.inlier_band_m))
    return FloorPlane(normal=(float(n0[0]), float(n0[1]), float(n0[2])), offset=float(d0), inliers=inliers)
