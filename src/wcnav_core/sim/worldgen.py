"""Random 3D worlds from a seed, and the grid planner that proves each one passable.

``random_world(seed)`` draws an 8 x 8 m walled room with boxes, cylinders, spheres, low suspended
boxes (to go around), high suspended boxes (to pass under) and sometimes a person walking across the
start-target line. A world is kept only when a route exists for the body's footprint, inflated by a
margin, between the static solids that reach below the body's top; otherwise the next sub-seed is
drawn. The grid code (``occupancy_grid``, ``inflate``, ``grid_shortest_path``) is reusable: the
benchmarks use ``shortest_path_length`` for path ratios, and a route planner can build on it.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from ..config import Params, WheelchairParams
from ..geometry import circumscribed_radius
from ..scenario import Obstacle, Room, Scenario, Target, loads_scenario, scenario_to_toml
from ..types import Pose
from .collision import body_solid_distances, footprint_radius_below
from .world import BOX, SolidSet

ROOM_BOUNDS = (-4.0, -4.0, 4.0, 4.0)
ROOM_HEIGHT = 2.5
PASSABLE_MARGIN_M = 0.15  # extra clearance on each side of the body's width for "passable"
PERSON_RADIUS_M = 0.25
PERSON_HEIGHT_M = 1.7
_MAX_ATTEMPTS = 200

# 16-connected moves (di, dj) and the cells each one sweeps through besides its end: diagonals may not
# cut a corner, knight moves need both cells they cross. Knight moves bring the grid path's length
# within ~3 % of the true shortest length (8-connected paths can be ~8 % long).
_MOVES: tuple[tuple[int, int, tuple[tuple[int, int], ...]], ...] = (
    (0, 1, ()),
    (1, 0, ()),
    (1, 1, ((0, 1), (1, 0))),
    (1, -1, ((0, -1), (1, 0))),
    (1, 2, ((0, 1), (1, 1))),
    (2, 1, ((1, 0), (1, 1))),
    (1, -2, ((0, -1), (1, -1))),
    (2, -1, ((1, 0), (1, -1))),
)


# --------------------------------------------------------------------------- grids


def grid_shape(bounds: tuple[float, float, float, float], cell: float) -> tuple[int, int]:
    """(rows along y, columns along x) of a grid of ``cell`` [m] covering ``bounds``."""
    x0, y0, x1, y1 = bounds
    return max(1, math.ceil((y1 - y0) / cell - 1e-9)), max(1, math.ceil((x1 - x0) / cell - 1e-9))


def world_to_cell(xy: tuple[float, float], bounds: tuple[float, float, float, float], cell: float) -> tuple[int, int]:
    """(row, column) of the cell holding the floor point ``xy``, clipped to the grid."""
    ny, nx = grid_shape(bounds, cell)
    j = min(max(int((xy[0] - bounds[0]) / cell), 0), nx - 1)
    i = min(max(int((xy[1] - bounds[1]) / cell), 0), ny - 1)
    return i, j


def occupancy_grid(
    solids: SolidSet | tuple[Obstacle, ...] | list[Obstacle],
    bounds: tuple[float, float, float, float],
    cell: float,
    z_max: float,
) -> np.ndarray:
    """Cells (rows along y, columns along x) that may hold part of the footprint of a solid's part
    below ``z_max`` [m] (a solid entirely above, e.g. a table top over the body, leaves no mark).

    Conservative: a cell is marked when its centre lies within half a cell diagonal of a footprint,
    so every cell the footprint touches is marked and a leg thinner than a cell is never lost.
    """
    ss = solids if isinstance(solids, SolidSet) else SolidSet.from_obstacles(tuple(solids))
    ny, nx = grid_shape(bounds, cell)
    xs = bounds[0] + (np.arange(nx) + 0.5) * cell
    ys = bounds[1] + (np.arange(ny) + 0.5) * cell
    grid = np.zeros((ny, nx), dtype=bool)
    pad = cell * math.sqrt(0.5)
    for j in range(len(ss)):
        r = footprint_radius_below(ss, j, z_max)
        if r is None:
            continue
        r += pad
        cx, cy = ss.center[j, 0], ss.center[j, 1]
        # only the cells of the solid's bounding square
        c0, c1 = np.searchsorted(xs, [cx - r, cx + r])
        r0, r1 = np.searchsorted(ys, [cy - r, cy + r])
        if c0 >= c1 or r0 >= r1:
            continue
        gx, gy = np.meshgrid(xs[c0:c1] - cx, ys[r0:r1] - cy)
        if ss.kind[j] == BOX:
            c, s = math.cos(ss.yaw[j]), math.sin(ss.yaw[j])
            inside = (np.abs(c * gx + s * gy) <= ss.half[j, 0] + pad) & (
                np.abs(-s * gx + c * gy) <= ss.half[j, 1] + pad
            )
        else:
            inside = gx * gx + gy * gy <= r * r
        grid[r0:r1, c0:c1] |= inside
    return grid


def inflate(grid: np.ndarray, radius: float, cell: float, border_occupied: bool = True) -> np.ndarray:
    """Cells within ``radius`` [m] of an occupied cell (the configuration space of a disc of that
    radius). With ``border_occupied`` the outside of the grid counts as occupied (the room's walls)."""
    occupied = np.pad(grid, 1, constant_values=True) if border_occupied else grid
    if not occupied.any():
        return np.zeros_like(grid)
    dist = ndimage.distance_transform_edt(~occupied) * cell
    out = dist <= radius + 1e-9  # a centre exactly at the radius counts (6 cells x 0.05 m is 0.30000000000000004)
    return out[1:-1, 1:-1] if border_occupied else out


def grid_shortest_path(
    free: np.ndarray, start: tuple[int, int], goal: tuple[int, int], cell: float
) -> tuple[float, list[tuple[int, int]]]:
    """Shortest 16-connected path between two free cells: (length [m], cells from start to goal), or
    (inf, []) when the goal cannot be reached."""
    ny, nx = free.shape
    if not (free[start] and free[goal]):
        return math.inf, []
    if start == goal:
        return 0.0, [start]
    idx = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, costs = [], [], []
    for di, dj, via in _MOVES:
        i0, i1 = 0, ny - di
        j0, j1 = max(0, -dj), nx - max(0, dj)
        if i1 <= i0 or j1 <= j0:
            continue
        ok = free[i0:i1, j0:j1] & free[i0 + di : i1 + di, j0 + dj : j1 + dj]
        for vi, vj in via:
            ok &= free[i0 + vi : i1 + vi, j0 + vj : j1 + vj]
        a = idx[i0:i1, j0:j1][ok]
        rows.append(a)
        cols.append(a + di * nx + dj)
        costs.append(np.full(a.shape, math.hypot(di, dj) * cell))
    graph = sparse.coo_matrix(
        (np.concatenate(costs), (np.concatenate(rows), np.concatenate(cols))), shape=(ny * nx, ny * nx)
    ).tocsr()
    s, g = int(idx[start]), int(idx[goal])
    dist, pred = csgraph.dijkstra(graph, directed=False, indices=s, return_predecessors=True)
    if not math.isfinite(dist[g]):
        return math.inf, []
    path = [g]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    return float(dist[g]), [(p // nx, p % nx) for p in reversed(path)]


def _nearest_free(free: np.ndarray, cell_ij: tuple[int, int], max_cells: int) -> tuple[tuple[int, int], float] | None:
    """The free cell nearest ``cell_ij`` within ``max_cells`` and its distance in cells."""
    if free[cell_ij]:
        return cell_ij, 0.0
    i, j = cell_ij
    i0, i1 = max(0, i - max_cells), min(free.shape[0], i + max_cells + 1)
    j0, j1 = max(0, j - max_cells), min(free.shape[1], j + max_cells + 1)
    fi, fj = np.nonzero(free[i0:i1, j0:j1])
    if fi.size == 0:
        return None
    d = np.hypot(fi + i0 - i, fj + j0 - j)
    k = int(np.argmin(d))
    return (int(fi[k] + i0), int(fj[k] + j0)), float(d[k])


def _plan_bounds(scenario: Scenario) -> tuple[float, float, float, float]:
    if scenario.room is not None:
        return scenario.room.bounds
    xs = [scenario.start.x, scenario.target.x] + [o.center[0] for o in scenario.obstacles]
    ys = [scenario.start.y, scenario.target.y] + [o.center[1] for o in scenario.obstacles]
    return (min(xs) - 2.0, min(ys) - 2.0, max(xs) + 2.0, max(ys) + 2.0)


def route(
    scenario: Scenario, params: Params | None = None, cell: float = 0.05, margin: float | None = None
) -> tuple[float, list[tuple[float, float]]]:
    """Shortest route of the axle midpoint between the static solids reaching below the body's top
    and the drop-off regions,
    for the body's width inflated by ``margin`` [m] a side (default ``supervisor.safety_margin``):
    every point of the route is at least ``width / 2 + margin`` from every such footprint and wall.

    Returns (length [m], floor points from start to target), or (inf, []) when there is none. A start
    or target whose own cell is blocked in the inflated grid (the body fits there, but not with the
    margin) is joined to the nearest free cell within 0.5 m, adding that straight segment.
    """
    p = scenario.params(params)
    wc = p.wheelchair
    margin = p.supervisor.safety_margin if margin is None else margin
    bounds = _plan_bounds(scenario)
    # drop-off regions are as impassable as a wall: their prisms below the floor mark their footprints
    static = tuple(o for o in scenario.obstacles if not o.is_moving) + tuple(d.as_prism() for d in scenario.dropoffs)
    grid = occupancy_grid(static, bounds, cell, wc.height)
    # Every footprint point lies within half a cell diagonal of a marked centre: inflating by that much
    # more guarantees each free centre is at least width/2 + margin from every footprint.
    radius = wc.width / 2.0 + margin + cell * math.sqrt(0.5)
    free = ~inflate(grid, radius, cell, border_occupied=scenario.room is not None)
    ends = []
    for xy in ((scenario.start.x, scenario.start.y), (scenario.target.x, scenario.target.y)):
        found = _nearest_free(free, world_to_cell(xy, bounds, cell), max(1, round(0.5 / cell)))
        if found is None:
            return math.inf, []
        ends.append(found)
    (s_ij, s_off), (g_ij, g_off) = ends
    length, cells = grid_shortest_path(free, s_ij, g_ij, cell)
    if not math.isfinite(length):
        return math.inf, []
    pts = [(bounds[0] + (j + 0.5) * cell, bounds[1] + (i + 0.5) * cell) for i, j in cells]
    pts = [(scenario.start.x, scenario.start.y), *pts, (scenario.target.x, scenario.target.y)]
    return length + (s_off + g_off) * cell, pts


def shortest_path_length(
    scenario: Scenario, params: Params | None = None, cell: float = 0.05, margin: float | None = None
) -> float:
    """Length [m] of the shortest grid route of the inflated footprint (inf when there is none); see
    :func:`route`. Benchmarks divide a run's path length by this for the path ratio."""
    return route(scenario, params, cell, margin)[0]


def is_passable(
    scenario: Scenario, params: Params | None = None, margin: float = PASSABLE_MARGIN_M, cell: float = 0.05
) -> bool:
    """Whether a route exists for the body's width plus ``margin`` [m] a side (static solids only)."""
    return math.isfinite(route(scenario, params, cell, margin)[0])


# --------------------------------------------------------------------------- random worlds


def family_and_seed(name: str, families: tuple[str, ...] | list[str], prefix: str = "", kind: str = "generated") -> tuple[str, int]:
    """(family, seed) of a generated world named ``PREFIXFAMILY-SEED`` (a family name may hold dashes);
    ``kind`` names the worlds in the one-line error."""
    family, _, seed = name.removeprefix(prefix).rpartition("-")
    if family not in families or not seed.isdigit():
        raise ValueError(f"not a {kind} world name: {name!r}")
    return family, int(seed)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    f = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + f * ab)))


def _draw_obstacle(
    rng: np.random.Generator, kind: str, xy: np.ndarray, wc: WheelchairParams, sensor_z: float
) -> Obstacle:
    x, y = float(xy[0]), float(xy[1])
    if kind == "box":
        sx, sy, sz = rng.uniform(0.3, 1.0), rng.uniform(0.3, 1.0), rng.uniform(0.4, 1.5)
        return Obstacle("box", (x, y, sz / 2), (sx, sy, sz), yaw_deg=float(rng.uniform(0, 90)), name="box")
    if kind == "cylinder":
        r, h = rng.uniform(0.1, 0.4), rng.uniform(0.5, 1.8)
        return Obstacle("cylinder", (x, y, h / 2), radius=r, height=h, name="cylinder")
    if kind == "sphere":
        r = rng.uniform(0.15, 0.45)
        return Obstacle("sphere", (x, y, r), radius=r, name="ball")
    if kind == "low":  # a suspended box the body cannot pass under
        # It hangs no higher than the Kinect: near the chair the mount sees only a little above its
        # own height (the view's top edge rises 0.12 m a metre), so a box hung higher, at head height,
        # could come into view too late for any controller on this sensor.
        under = rng.uniform(0.3, max(0.35, min(wc.height - 0.3, sensor_z)))
        th = rng.uniform(0.1, 0.4)
        sx, sy = rng.uniform(0.4, 1.0), rng.uniform(0.4, 1.0)
        return Obstacle(
            "box", (x, y, under + th / 2), (sx, sy, th), yaw_deg=float(rng.uniform(0, 90)), name="low suspended box"
        )
    # "high": a suspended box the body passes under (its underside well above the body's top)
    under = min(wc.height + rng.uniform(0.15, 0.6), ROOM_HEIGHT - 0.4)
    th = rng.uniform(0.1, 0.3)
    sx, sy = rng.uniform(0.5, 1.5), rng.uniform(0.5, 1.5)
    return Obstacle(
        "box", (x, y, under + th / 2), (sx, sy, th), yaw_deg=float(rng.uniform(0, 90)), name="high suspended box"
    )


def _draw_world(rng: np.random.Generator, seed: int, wc: WheelchairParams, sensor_z: float) -> Scenario:
    x0, y0, x1, y1 = ROOM_BOUNDS
    a = rng.uniform(-math.pi, math.pi)
    start = np.array([3.0 * math.cos(a), 3.0 * math.sin(a)])
    b = a + math.pi + rng.uniform(-0.4, 0.4)
    goal = np.array([3.0 * math.cos(b), 3.0 * math.sin(b)])
    line = goal - start
    unit = line / np.linalg.norm(line)
    normal = np.array([-unit[1], unit[0]])
    heading = math.atan2(line[1], line[0]) + rng.uniform(-math.radians(30), math.radians(30))
    keep_off = circumscribed_radius(wc) + 0.25  # room to turn on the spot at the start and the target

    obstacles: list[Obstacle] = []
    n = int(rng.integers(4, 10))
    kinds = ("box", "cylinder", "sphere", "low", "high")
    weights = np.array([0.3, 0.22, 0.16, 0.16, 0.16])
    tries = 0
    while len(obstacles) < n and tries < 200:
        tries += 1
        kind = str(rng.choice(kinds, p=weights))
        if rng.random() < 0.6:  # on or near the start-target line: the ones that matter
            xy = start + rng.uniform(0.2, 0.8) * line + rng.normal(0.0, 0.5) * normal
        else:
            xy = rng.uniform([x0 + 0.4, y0 + 0.4], [x1 - 0.4, y1 - 0.4])
        o = _draw_obstacle(rng, kind, xy, wc, sensor_z)
        gap = min(np.linalg.norm(xy - start), np.linalg.norm(xy - goal)) - o.footprint_radius
        if gap < keep_off:
            continue
        x, y = o.center[0], o.center[1]
        r = o.footprint_radius
        if x - r < x0 or x + r > x1 or y - r < y0 or y + r > y1:
            continue
        obstacles.append(o)

    if rng.random() < 0.35:  # a person walking across the line, back and forth
        cross = start + rng.uniform(0.35, 0.65) * line
        half = rng.uniform(1.2, 2.0)
        ends = [cross - half * normal, cross + half * normal]
        if rng.random() < 0.5:
            ends.reverse()
        lo = np.array([x0 + 0.4, y0 + 0.4])
        hi = np.array([x1 - 0.4, y1 - 0.4])
        ends = [np.clip(e, lo, hi) for e in ends]
        clear = min(_segment_distance(p, ends[0], ends[1]) for p in (start, goal))
        if clear >= PERSON_RADIUS_M + keep_off and np.linalg.norm(ends[1] - ends[0]) > 0.5:
            e0 = (float(ends[0][0]), float(ends[0][1]))
            e1 = (float(ends[1][0]), float(ends[1][1]))
            obstacles.append(
                Obstacle(
                    "cylinder",
                    (e0[0], e0[1], PERSON_HEIGHT_M / 2),
                    radius=PERSON_RADIUS_M,
                    height=PERSON_HEIGHT_M,
                    waypoints=(e0, e1),
                    speed=float(rng.uniform(0.3, 0.7)),
                    name="person",
                    yields=True,
                )
            )
    counts = {
        k: sum(1 for o in obstacles if o.name.startswith(k))
        for k in ("box", "cylinder", "ball", "low", "high", "person")
    }
    summary = ", ".join(f"{v} {k}" for k, v in counts.items() if v)
    return Scenario(
        name=f"random-{seed}",
        description=(
            f"Random world {seed}: {summary}; generated for a body {wc.width:.2f} m wide and {wc.height:.2f} m high"
        ),
        duration_s=90.0,
        start=Pose(float(start[0]), float(start[1]), math.atan2(math.sin(heading), math.cos(heading))),
        target=Target(float(goal[0]), float(goal[1])),
        room=Room(ROOM_BOUNDS, ROOM_HEIGHT),
        obstacles=tuple(obstacles),
        source=f"random:{seed}",
    )


def random_world(seed: int, params: Params | None = None, margin: float = PASSABLE_MARGIN_M) -> Scenario:
    """A passable random 3D world for ``seed`` (the same seed, the same world).

    Drawn with sub-seeds (seed, 0), (seed, 1), ... until the world is passable for the body of
    ``params`` (default parameters) with ``margin`` [m] a side, the start pose's body touches nothing
    and no solid is near the target.
    """
    p = params or Params()
    wc = p.wheelchair
    for attempt in range(_MAX_ATTEMPTS):
        rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, attempt])
        s = _draw_world(rng, seed, wc, p.sensor.mount_z)
        if np.any(body_solid_distances(s.start, s.solids(0.0), wc) <= 0.05):
            continue
        if not is_passable(s, p, margin):
            continue
        # Through the file format once: the world is exactly what a saved copy would load as.
        return loads_scenario(scenario_to_toml(s), source=s.source, default_name=s.name)
    raise RuntimeError(f"no passable world for seed {seed} in {_MAX_ATTEMPTS} attempts")  # pragma: no cover
