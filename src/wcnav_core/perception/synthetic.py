"""Synthetic depth frames with known geometry (a floor, steps, boxes, cylinders) for tests and checks.

A small analytic raycaster in the wheelchair frame: every pixel's ray is intersected with the floor
and the solids, and the nearest hit's depth along the optical axis is the pixel's depth. It is not the
simulator's Kinect (that one lives in ``sim``); it exists so perception tests can say exactly where a
step or a box is and check what perception makes of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import pixel_rays
from ..types import DepthFrame, Intrinsics


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the wheelchair frame: lower and upper corners [m]."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder: centre (x, y) [m], radius [m], from z0 to z1 [m]."""

    x: float
    y: float
    radius: float
    z0: float
    z1: float


def _box_hits(o: np.ndarray, d: np.ndarray, box: Box) -> np.ndarray:
    lo, hi = np.asarray(box.lo), np.asarray(box.hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo[:, None] - o[:, None]) / d
        t2 = (hi[:, None] - o[:, None]) / d
    tmin = np.nanmax(np.minimum(t1, t2), axis=0)
    tmax = np.nanmin(np.maximum(t1, t2), axis=0)
    return np.where((tmax >= tmin) & (tmin > 0), tmin, np.inf)


def _cylinder_hits(o: np.ndarray, d: np.ndarray, c: Cylinder) -> np.ndarray:
    ox, oy = o[0] - c.x, o[1] - c.y
    a = d[0] ** 2 + d[1] ** 2
    b = 2 * (ox * d[0] + oy * d[1])
    cc = ox**2 + oy**2 - c.radius**2
    disc = b * b - 4 * a * cc
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-b - np.sqrt(disc)) / (2 * a)
    z = o[2] + t * d[2]
    return np.where((disc >= 0) & (t > 0) & (z >= c.z0) & (z <= c.z1), t, np.inf)


def render_depth(
    intr: Intrinsics,
    camera_to_chair: np.ndarray,
    solids: tuple[Box | Cylinder, ...] = (),
    floor: bool = True,
    step_at_x: float | None = None,
    step_depth: float = 0.3,
    step_normal: tuple[float, float] = (1.0, 0.0),
    max_range: float = 8.0,
    noise_sigma: float = 0.0,
    rng: np.random.Generator | None = None,
    stamp: float = 0.0,
) -> DepthFrame:
    """A depth frame [m] (NaN = no return) of the scene seen by a camera at ``camera_to_chair``.

    ``step_at_x``: the floor drops by ``step_depth`` where ``step_normal · (x, y) >= step_at_x`` (a step
    down, a kerb, stairs; with the default normal, for x beyond it).
    ``noise_sigma``: Gaussian depth noise [m] (needs ``rng``).
    """
    rays_opt = pixel_rays(intr).reshape(-1, 3)  # optical z = 1: the ray parameter is the depth
    d = (camera_to_chair[:3, :3] @ rays_opt.T).astype(np.float64)
    o = camera_to_chair[:3, 3].astype(np.float64)
    t = np.full(d.shape[1], np.inf)
    if floor:
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = np.where(d[2] < 0, -o[2] / d[2], np.inf)
        if step_at_x is not None:
            nx, ny = step_normal
            with np.errstate(divide="ignore", invalid="ignore"):  # rays above the horizon: inf * 0
                x0 = nx * (o[0] + t0 * d[0]) + ny * (o[1] + t0 * d[1])
                t_low = np.where(d[2] < 0, -(o[2] + step_depth) / d[2], np.inf)
                x_low = nx * (o[0] + t_low * d[0]) + ny * (o[1] + t_low * d[1])
            # beyond the edge the ray passes over the upper floor and lands on the lower one
            t0 = np.where(x0 < step_at_x, t0, np.where(x_low >= step_at_x, t_low, np.inf))
        t = np.minimum(t, t0)
    for s in solids:
        hit = _box_hits(o, d, s) if isinstance(s, Box) else _cylinder_hits(o, d, s)
        t = np.minimum(t, hit)
    if noise_sigma > 0:
        if rng is None:
            raise ValueError("noise_sigma needs an rng")
        t = t + rng.normal(0.0, noise_sigma, t.shape)
    t[~np.isfinite(t) | (t > max_range)] = np.nan
    depth = t.reshape(intr.height, intr.width).astype(np.float32)
    return DepthFrame(depth=depth, stamp=stamp, intrinsics=intr)
