"""Cheapest route on a weighted occupancy grid (issue 9): inflation by the body, unknown at a cost.

Why not an unweighted search: the route should keep away from walls where there is room (a soft cost that
falls off from the body's half width to its circumscribed radius) and prefer floor it has seen to floor it
has not (unknown costs extra but stays passable, so the chair explores instead of giving up). The search is
Dijkstra's algorithm on the 8-connected grid, run by ``scipy.sparse.csgraph`` (C speed: about 10 ms on a
200 x 200 grid), and the raw cell path is then shortened by line-of-sight over cells no costlier than the
stretch it replaces.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

_SHORTCUT_MISSES = 15  # cells: how far past a failed shortcut the scan still looks
_SHORTCUT_BATCH = 24  # candidate segment ends tested in one numpy pass
# the 8 neighbours: (drow, dcol, step length in cells)
_ALL_MOVES = tuple(sorted((dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc))


def clearance_grid(occupied: np.ndarray, resolution: float) -> np.ndarray:
    """Distance [m] from each cell centre to the nearest occupied cell centre (inf with none at all)."""
    if not occupied.any():
        return np.full(occupied.shape, np.inf)
    return ndimage.distance_transform_edt(~occupied) * resolution


def cost_grid(
    occupied: np.ndarray,
    unknown: np.ndarray,
    resolution: float,
    *,
    hard_radius: float,
    soft_radius: float,
    soft_cost: float,
    unknown_cost: float,
) -> np.ndarray:
    """Cost per metre of crossing each cell (1 on open known floor); ``inf`` where the axle midpoint may not be.

    Lethal: nearer than ``hard_radius`` [m] to an occupied cell. From there the extra cost falls linearly
    from ``soft_cost`` to 0 at ``soft_radius`` [m]. Unknown cells cost ``unknown_cost`` extra.
    """
    dist = clearance_grid(occupied, resolution)
    cost = np.ones(occupied.shape)
    if soft_radius > hard_radius:
        frac = np.clip((soft_radius - dist) / (soft_radius - hard_radius), 0.0, 1.0)
        cost += soft_cost * frac
    cost += unknown_cost * unknown
    cost[dist < hard_radius] = np.inf
    return cost


def grid_graph(cost: np.ndarray) -> csr_matrix:
    """The 8-connected graph of the grid with one lethal (inf) cell of border all round: node ``(r+1)·(nx+2)
    + (c+1)`` is cell (r, c). An edge costs its length [cells] x the mean cell cost; an edge to or from a
    lethal cell costs inf, which Dijkstra's algorithm never takes (the same as no edge).

    Every node has its 8 neighbours in the same order, so the CSR arrays are written directly: no
    coordinate list to sort and deduplicate, which cost more than the search itself on a preview's grid."""
    ny, nx = cost.shape
    padded = np.full((ny + 2, nx + 2), np.inf)
    padded[1:-1, 1:-1] = cost
    flat = padded.ravel()
    nbr, indptr = _grid_topology(ny, nx)
    weight = flat[nbr]  # in place from here: three passes over 8 values per node, no temporaries
    weight += flat[:, None]
    weight *= _HALF_LENGTHS
    n = flat.size
    return csr_matrix((weight.ravel(), nbr.ravel(), indptr), shape=(n, n))


_HALF_LENGTHS = np.array([0.5 * length for _, _, length in _ALL_MOVES])


@functools.lru_cache(maxsize=8)
def _grid_topology(ny: int, nx: int) -> tuple[np.ndarray, np.ndarray]:
    """Each padded node's 8 neighbours (n, 8) and the CSR row pointers, int32 as scipy keeps them (a
    replan usually searches a window of the same size as the last one: built once, read-only)."""
    w = nx + 2
    n = (ny + 2) * w
    offsets = np.array([dr * w + dc for dr, dc, _ in _ALL_MOVES], dtype=np.int64)  # ascending: sorted rows
    # the border's neighbours fall off the grid: clipped onto some node, at an inf cost (the border's own)
    nbr = np.clip(np.arange(n, dtype=np.int64)[:, None] + offsets[None, :], 0, n - 1).astype(np.int32)
    indptr = np.arange(0, 8 * n + 1, 8, dtype=np.int32)
    nbr.setflags(write=False)
    indptr.setflags(write=False)
    return nbr, indptr


def cheapest_path(
    cost: np.ndarray, start: tuple[int, int], goals: list[tuple[int, int]]
) -> list[tuple[int, int]] | None:
    """Cheapest 8-connected cell path (row, col) from ``start`` to the cheapest reachable of ``goals``,
    or None when none is reachable. ``start`` must be passable (finite cost)."""
    ny, nx = cost.shape
    if not np.isfinite(cost[start]):
        return None
    goals = [g for g in goals if 0 <= g[0] < ny and 0 <= g[1] < nx and np.isfinite(cost[g])]
    if not goals:
        return None
    w = nx + 2

    def node(rc: tuple[int, int]) -> int:
        return (rc[0] + 1) * w + rc[1] + 1

    s = node(start)
    dist, pred = dijkstra(grid_graph(cost), directed=True, indices=s, return_predecessors=True)
    gflat = np.array([node(g) for g in goals])
    best = gflat[np.argmin(dist[gflat])]
    if not np.isfinite(dist[best]):
        return None
    path = [int(best)]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    path.reverse()
    return [(p // w - 1, p % w - 1) for p in path]


def segment_cells(a: tuple[int, int], b: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Cells a straight segment between two cell centres passes, sampled every quarter cell."""
    n = max(2, math.ceil(4 * math.hypot(b[0] - a[0], b[1] - a[1])) + 1)
    t = np.arange(n) / (n - 1.0)  # linspace's checks cost more than the arithmetic at this size
    rows = np.rint(a[0] + (b[0] - a[0]) * t).astype(np.int64)
    cols = np.rint(a[1] + (b[1] - a[1]) * t).astype(np.int64)
    return rows, cols


def shorten_path(path: list[tuple[int, int]], cost: np.ndarray) -> list[tuple[int, int]]:
    """Drop cells the route can skip: a straight segment replaces a stretch when every cell it crosses is
    passable and no costlier than the costlier of its two ends. So a segment never cuts closer to a wall or
    deeper into unknown floor than where it starts or ends: a route through a door keeps a vertex in the
    door and leaves it straight, instead of turning while the body is still between the posts.
    """
    if len(path) <= 2:
        return list(path)
    pts = np.asarray(path, dtype=np.int64)
    path_cost = cost[pts[:, 0], pts[:, 1]]
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        # extend the segment as far as it stays valid; visibility along a grid path is not monotonic (a
        # segment to a nearer cell may clip a costlier corner that a farther one misses), so a few misses
        # in a row are tolerated before the scan stops (linear in the path length). The candidate ends
        # are tested a batch at a time: one numpy pass per batch instead of one per segment.
        j, misses, k0 = i + 1, 0, i + 2
        while k0 < len(path) and misses <= _SHORTCUT_MISSES:
            ks = np.arange(k0, min(k0 + _SHORTCUT_BATCH, len(path)))
            for k, ok in zip(ks.tolist(), _visible_from(pts, path_cost, cost, i, ks).tolist()):
                if ok:
                    j, misses = k, 0
                else:
                    misses += 1
                    if misses > _SHORTCUT_MISSES:
                        break
            k0 = int(ks[-1]) + 1
        out.append(path[j])
        i = j
    return out


def _visible_from(pts: np.ndarray, path_cost: np.ndarray, cost: np.ndarray, i: int, ks: np.ndarray) -> np.ndarray:
    """For each k of ``ks``: whether the straight segment from path cell i to path cell k crosses only cells
    no costlier than the costlier of its two ends (inf never is), sampled as :func:`segment_cells` does."""
    a = pts[i]
    b = pts[ks]
    d = (b - a).astype(float)
    n = np.maximum(2, np.ceil(4 * np.hypot(d[:, 0], d[:, 1])).astype(np.int64) + 1)  # samples per segment
    starts = np.concatenate(([0], np.cumsum(n)[:-1]))
    seg = np.repeat(np.arange(len(ks)), n)
    t = (np.arange(int(n.sum())) - starts[seg]) / (n[seg] - 1.0)
    rows = np.rint(a[0] + d[seg, 0] * t).astype(np.int64)
    cols = np.rint(a[1] + d[seg, 1] * t).astype(np.int64)
    worst = np.maximum.reduceat(cost[rows, cols], starts)
    return worst <= np.maximum(path_cost[i], path_cost[ks]) + 1e-9
