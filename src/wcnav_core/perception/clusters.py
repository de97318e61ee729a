"""Euclidean clustering of obstacle points on an occupancy grid (``scipy.ndimage.label``).

The paper clusters with PCL's Euclidean extraction (a k-d tree search per point). On a grid the same
"points closer than the cell size belong together" rule is one connected-component labelling of the
occupied cells, which is 10-100x faster than a tree search or DBSCAN on a Kinect frame. Points are
projected on the floor (x, y): obstacles stacked above one another (a table and a box under it) form
one obstacle, which is what a chair moving on the floor has to avoid anyway.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class Cluster:
    """One obstacle: centroid, bounds [m] and the number of (voxel) points."""

    centroid: tuple[float, float, float]
    min: tuple[float, float, float]
    max: tuple[float, float, float]
    points: int

    @property
    def size(self) -> tuple[float, float, float]:
        return (self.max[0] - self.min[0], self.max[1] - self.min[1], self.max[2] - self.min[2])

    def to_json(self) -> dict[str, object]:
        r = lambda v: [round(float(x), 3) for x in v]  # noqa: E731 - a local formatter
        return {"centroid": r(self.centroid), "min": r(self.min), "max": r(self.max), "points": int(self.points)}


@dataclass(frozen=True)
class ClusterSettings:
    cell_m: float = 0.06  # grid cell: points closer than about this are joined
    min_points: int = 15  # smaller groups are noise (speckle, edge "flying pixels")
    axes: tuple[int, int] = (0, 1)  # the two coordinates spanning the grid (x, y on the floor)


_EIGHT = np.ones((3, 3), dtype=bool)


def cluster_points(points: np.ndarray, settings: ClusterSettings) -> tuple[np.ndarray, list[Cluster]]:
    """Label points (N, 3) into clusters: (labels (N,) with -1 for noise, clusters in label order)."""
    n = points.shape[0]
    labels = np.full(n, -1, dtype=np.int32)
    if n == 0:
        return labels, []
    a, b = settings.axes
    pa, pb = points[:, a], points[:, b]
    amin, bmin = float(pa.min()), float(pb.min())
    ia = ((pa - amin) / settings.cell_m).astype(np.int32)
    ib = ((pb - bmin) / settings.cell_m).astype(np.int32)
    shape = (int(ia.max()) + 1, int(ib.max()) + 1)
    occupied = np.zeros(shape, dtype=bool)
    occupied[ia, ib] = True
    grid_labels, count = ndimage.label(occupied, structure=_EIGHT)
    if count == 0:  # pragma: no cover - an occupied cell always yields a label
        return labels, []
    raw = grid_labels[ia, ib] - 1  # 0..count-1 per point
    sizes = np.bincount(raw, minlength=count)
    keep = sizes >= settings.min_points
    remap = np.full(count, -1, dtype=np.int32)
    remap[keep] = np.arange(int(np.count_nonzero(keep)), dtype=np.int32)
    labels = remap[raw]
    m = int(np.count_nonzero(keep))
    if m == 0:
        return labels, []
    sel = labels >= 0
    lab, pts = labels[sel], points[sel].astype(np.float64)
    cnt = np.bincount(lab, minlength=m).astype(np.float64)
    cent = np.stack([np.bincount(lab, weights=pts[:, k], minlength=m) for k in range(3)], axis=1) / cnt[:, None]
    order = np.argsort(lab, kind="stable")
    starts = np.r_[0, np.cumsum(cnt.astype(np.int64))[:-1]]
    sorted_pts = pts[order]
    mins = np.minimum.reduceat(sorted_pts, starts, axis=0)
    maxs = np.maximum.reduceat(sorted_pts, starts, axis=0)
    clusters = [
        Cluster(tuple(cent[i].tolist()), tuple(mins[i].tolist()), tuple(maxs[i].tolist()), int(cnt[i])) for i in range(m)
    ]
    return labels, clusters
