"""Cheapest route on a weighted occupancy grid (issue 9): inflation by the body, unknown at a cost.

Why not an unweighted search: the route should keep away from walls where there is room (a soft cost that
falls off from the body's half width to its circumscribed radius) and prefer floor it has seen to floor it
has not (unknown costs extra but stays passable, so the chair explores instead of giving up). The search is
Dijkstra's algorithm on the 8-connected grid, run by ``scipy.sparse.csgraph`` (C speed: about 10 ms on a
200 x 200 grid), and the raw cell path is then shortened by line-of-sight over cells no costlier than the
stretch it replaces.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

_SQRT2 = math.sqrt(2.0)
_SHORTCUT_MISSES = 15  # cells: how far past a failed shortcut the scan still looks
# the 8 neighbours: (drow, dcol, step length in cells)
_MOVES = ((0, 1, 1.0), (1, 0, 1.0), (1, 1, _SQRT2), (1, -1, _SQRT2))  # the other 4 are their reverses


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
    """The 8-connected graph of the passable cells; an edge costs its length [cells] x the mean cell cost."""
    ny, nx = cost.shape
    idx = np.arange(ny * nx).reshape(ny, nx)
    src, dst, w = [], [], []
    for dr, dc, length in _MOVES:
        r0, r1 = max(0, -dr), ny - max(0, dr)
        c0, c1 = max(0, -dc), nx - max(0, dc)
        a = cost[r0:r1, c0:c1]
        b = cost[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        ok = np.isfinite(a) & np.isfinite(b)
        weight = (length * 0.5 * (a + b))[ok]
        ia = idx[r0:r1, c0:c1][ok]
        ib = idx[r0 + dr : r1 + dr, c0 + dc : c1 + dc][ok]
        src += [ia, ib]
        dst += [ib, ia]
        w += [weight, weight]
    n = ny * nx
    return csr_matrix((np.concatenate(w), (np.concatenate(src), np.concatenate(dst))), shape=(n, n))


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
    s = start[0] * nx + start[1]
    dist, pred = dijkstra(grid_graph(cost), directed=True, indices=s, return_predecessors=True)
    gflat = np.array([g[0] * nx + g[1] for g in goals])
    best = gflat[np.argmin(dist[gflat])]
    if not np.isfinite(dist[best]):
        return None
    path = [int(best)]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    path.reverse()
    return [(p // nx, p % nx) for p in path]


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
    path_cost = np.array([cost[p] for p in path])

    def visible(i: int, j: int) -> bool:
        rows, cols = segment_cells(path[i], path[j])
        cells = cost[rows, cols]
        return bool(np.all(np.isfinite(cells)) and cells.max() <= max(path_cost[i], path_cost[j]) + 1e-9)

    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        # extend the segment as far as it stays valid; visibility along a grid path is not monotonic (a
        # segment to a nearer cell may clip a costlier corner that a farther one misses), so a few misses
        # in a row are tolerated before the scan stops (linear in the path length)
        j, misses = i + 1, 0
        for k in range(i + 2, len(path)):
            if visible(i, k):
                j, misses = k, 0
            else:
                misses += 1
                if misses > _SHORTCUT_MISSES:
                    break
        out.append(path[j])
        i = j
    return out
