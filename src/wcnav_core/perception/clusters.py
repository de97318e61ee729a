"""Euclidean clustering of obstacle points by connected-component labelling (``scipy.ndimage.label``).

The paper clusters with PCL's Euclidean extraction (a k-d tree search per point). Two faster forms of
the same "points closer than a tolerance belong together" rule, 10-100x faster than a tree search or
DBSCAN on a Kinect frame:

* :func:`cluster_points` (any cloud): on an occupancy grid of the floor plane (x, y), one labelling of
  the occupied cells. Obstacles stacked above one another (a table and a box under it) form one
  obstacle, which is what a chair moving on the floor has to avoid anyway.
* :func:`cluster_organized` (the organized depth image, as PCL's organized connected-component
  segmentation): neighbouring pixels belong together when their depths differ by less than a
  tolerance. It separates people walking side by side whose outlines touch in the image but who stand
  15 cm apart in depth, which a floor grid coarse enough to bridge the Kinect's sampling cannot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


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
    return clusters_from_labels(points, grid_labels[ia, ib] - 1, count, settings.min_points)


def clusters_from_labels(
    points: np.ndarray, raw: np.ndarray, count: int, min_points: int
) -> tuple[np.ndarray, list[Cluster]]:
    """Bounds and centroids of labelled points (raw labels 0..count-1, -1 = none); groups smaller
    than ``min_points`` become noise (-1) and the rest are renumbered 0..m-1."""
    labels = np.full(points.shape[0], -1, dtype=np.int32)
    if count == 0 or points.shape[0] == 0:
        return labels, []
    has = raw >= 0
    sizes = np.bincount(raw[has], minlength=count)
    keep = sizes >= min_points
    remap = np.full(count + 1, -1, dtype=np.int32)
    remap[:count][keep] = np.arange(int(np.count_nonzero(keep)), dtype=np.int32)
    labels = remap[raw]  # raw -1 reads remap[-1] = -1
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


@dataclass(frozen=True)
class OrganizedSettings:
    tolerance_m: float = 0.04  # neighbouring pixels closer in depth than tolerance_m + tolerance_per_m * z ...
    tolerance_per_m: float = 0.05  # ... belong together (the Kinect's depth step grows with z)
    touch_m: float = 0.04  # groups with points in one voxel this size touch in 3D: merged
    flat_height_m: float = 0.02  # vertical neighbours this close in height lie on one horizontal surface ...
    flat_gap_m: float = 0.3  # ... if they are at most this far apart in depth


def cluster_organized(
    depth: np.ndarray, mask: np.ndarray, settings: OrganizedSettings, heights: np.ndarray | None = None
) -> tuple[np.ndarray, int]:
    """Connected components of the obstacle pixels ``mask`` (H, W) of a depth image [m] (H, W).

    Returns (labels (H, W) int32, 0..count-1 and -1 outside, count). Pixels at a depth discontinuity
    (a 4-neighbour in the mask farther than the tolerance) are first left out so that labelling plain
    pixels cannot jump the gap; each is then given the label of its nearest-in-depth neighbour within
    the tolerance, and any still left (a thin pole is all edge) are labelled among themselves.

    ``heights`` (H, W) [m over the floor], when given, joins vertically neighbouring pixels at the same
    height up to ``flat_gap_m`` apart in depth: the top of a box or a table seen at a grazing angle is
    sampled sparsely along the view but stays one surface.
    """
    dd = np.where(mask, depth, np.float32(np.nan))
    tol = np.float32(settings.tolerance_m) + np.float32(settings.tolerance_per_m) * np.nan_to_num(dd)
    edge = np.zeros(mask.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        gap = np.abs(dd[:, 1:] - dd[:, :-1]) > np.minimum(tol[:, 1:], tol[:, :-1])  # NaN compares False
        edge[:, 1:] |= gap
        edge[:, :-1] |= gap
        step = np.abs(dd[1:] - dd[:-1])
        gap = step > np.minimum(tol[1:], tol[:-1])
        if heights is not None:
            flat = (np.abs(heights[1:] - heights[:-1]) < settings.flat_height_m) & (step < settings.flat_gap_m)
            gap &= ~flat
        edge[1:] |= gap
        edge[:-1] |= gap
    plain = mask & ~edge
    lab, count = ndimage.label(plain)
    lab = lab.astype(np.int32) - 1
    left = mask & edge
    if np.any(left):
        best = np.full(mask.shape, np.inf, dtype=np.float32)
        take = np.full(mask.shape, -1, dtype=np.int32)
        # one pass over the four neighbours: adopt the closest-in-depth labelled one within tolerance
        for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            nl = np.full(mask.shape, -1, dtype=np.int32)
            nd = np.full(mask.shape, np.nan, dtype=np.float32)
            src = (slice(max(dy, 0), mask.shape[0] + min(dy, 0)), slice(max(dx, 0), mask.shape[1] + min(dx, 0)))
            dst = (slice(max(-dy, 0), mask.shape[0] + min(-dy, 0)), slice(max(-dx, 0), mask.shape[1] + min(-dx, 0)))
            nl[dst], nd[dst] = lab[src], dd[src]
            with np.errstate(invalid="ignore"):
                diff = np.abs(nd - dd)
                better = left & (nl >= 0) & (diff < tol) & (diff < best)
            best[better] = diff[better]
            take[better] = nl[better]
        lab[left] = take[left]
        rest = left & (take < 0)
        if np.any(rest):
            extra, n_extra = ndimage.label(rest, structure=_EIGHT)
            lab[rest] = extra[rest] - 1 + count
            count += n_extra
    return lab, count


def merge_touching(points: np.ndarray, raw: np.ndarray, count: int, cell_m: float) -> tuple[np.ndarray, int]:
    """Merge labelled groups whose points share a ``cell_m`` voxel (they touch in 3D).

    The organized labelling splits one object where the image steps along a surface seen at a
    grazing angle (a box's top face from its front face); in 3D the two faces meet at the edge. Each
    point's label is joined to the label last written into its voxel, so every label present in a
    voxel ends up in one component; a second grid shifted by half a cell catches pairs that straddle
    a cell face. Returns (labels 0..m-1, -1 kept, m).
    """
    has = raw >= 0
    if count <= 1 or not np.any(has):
        return raw, count
    p, lab = points[has], raw[has]
    rows, cols = [], []
    for shift in (0.0, 0.5):  # a second grid shifted by half a cell: pairs across a cell face
        dims, q = [], []
        for i in range(3):
            col = p[:, i]
            qi = ((col - col.min()) * np.float32(1.0 / cell_m) + np.float32(shift)).astype(np.int64)
            q.append(qi)
            dims.append(int(qi.max()) + 1)
        keys = (q[0] * dims[1] + q[1]) * dims[2] + q[2]
        size = dims[0] * dims[1] * dims[2]
        if size > 50_000_000:  # absurd bounds: leave the labels as they are
            return raw, count
        grid = np.empty(size, dtype=np.int32)  # never cleared: only cells written now are read
        grid[keys] = lab
        rep = grid[keys]
        edge = rep != lab
        rows.append(lab[edge])
        cols.append(rep[edge])
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(r.size), (r, c)), shape=(count, count))
    m, comp = connected_components(graph, directed=False)
    out = raw.copy()
    out[has] = comp[lab]
    return out.astype(np.int32), int(m)
