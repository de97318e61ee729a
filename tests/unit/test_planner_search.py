"""The weighted grid search (issue 9): inflation by the body, unknown passable at a cost, shortcuts."""

from __future__ import annotations

import itertools
import math

import numpy as np

from wcnav_core.planner.grid_search import cheapest_path, clearance_grid, cost_grid, segment_cells, shorten_path

RES = 0.1


def costs(occ: np.ndarray, unknown: np.ndarray | None = None, hard: float = 0.35, soft: float = 0.35) -> np.ndarray:
    unknown = np.zeros_like(occ) if unknown is None else unknown
    return cost_grid(occ, unknown, RES, hard_radius=hard, soft_radius=soft, soft_cost=4.0, unknown_cost=1.0)


def test_clearance_is_the_distance_to_the_nearest_occupied_cell() -> None:
    occ = np.zeros((5, 5), bool)
    occ[2, 2] = True
    d = clearance_grid(occ, RES)
    assert d[2, 2] == 0.0 and math.isclose(d[2, 4], 0.2) and math.isclose(d[0, 0], math.hypot(0.2, 0.2))
    assert np.isinf(clearance_grid(np.zeros((3, 3), bool), RES)).all()


def test_inflation_makes_cells_near_obstacles_lethal_and_soft_cost_falls_off() -> None:
    occ = np.zeros((1, 20), bool)
    occ[0, 0] = True
    c = cost_grid(occ, np.zeros_like(occ), RES, hard_radius=0.3, soft_radius=0.8, soft_cost=4.0, unknown_cost=1.0)
    assert np.isinf(c[0, :3]).all()  # 0, 0.1, 0.2 m
    assert c[0, 3] > c[0, 5] > c[0, 7] > 1.0  # falls off with distance
    assert c[0, 8:].tolist() == [1.0] * 12  # open floor beyond the soft radius


def test_path_goes_through_the_gap_of_a_wall() -> None:
    occ = np.zeros((40, 40), bool)
    occ[20, :] = True
    occ[20, 30:39] = False  # a 0.9 m gap near one end
    path = cheapest_path(costs(occ), (5, 5), [(35, 5)])
    assert path is not None and path[0] == (5, 5) and path[-1] == (35, 5)
    crossing = [c for r, c in path if r == 20]
    assert crossing and all(30 + 3 <= c <= 38 - 3 for c in crossing)  # through the gap, kept off its posts


def test_a_gap_narrower_than_the_body_is_not_a_route() -> None:
    occ = np.zeros((40, 40), bool)
    occ[20, :] = True
    occ[20, 18:23] = False  # 0.5 m: narrower than 2 x 0.35 m
    assert cheapest_path(costs(occ), (5, 5), [(35, 5)]) is None


def test_walled_in_goal_has_no_route_even_through_unknown() -> None:
    occ = np.zeros((40, 40), bool)
    occ[25:36, 25] = occ[25:36, 35] = occ[25, 25:36] = occ[35, 25:36] = True
    unknown = np.ones_like(occ)
    assert cheapest_path(costs(occ, unknown), (5, 5), [(30, 30)]) is None


def test_unknown_is_passable_but_known_floor_is_preferred() -> None:
    occ = np.zeros((30, 30), bool)
    unknown = np.zeros_like(occ)
    unknown[:, 10:20] = True  # an unknown band across the straight line...
    unknown[:3, 10:20] = False  # ...with a known-free strip along one edge
    straight = cheapest_path(costs(occ, unknown), (15, 2), [(15, 27)])
    assert straight is not None  # unknown costs, it does not block
    all_unknown = np.ones_like(occ)
    assert cheapest_path(costs(occ, all_unknown), (15, 2), [(15, 27)]) is not None
    # a long way round over known floor wins when the unknown stretch is costly enough
    c = cost_grid(occ, unknown, RES, hard_radius=0.0, soft_radius=0.0, soft_cost=0.0, unknown_cost=5.0)
    detour = cheapest_path(c, (15, 2), [(15, 27)])
    assert detour is not None and all(not unknown[p] for p in detour)


def test_cheapest_of_several_goals_and_blocked_start() -> None:
    occ = np.zeros((20, 20), bool)
    c = costs(occ, hard=0.0, soft=0.0)
    path = cheapest_path(c, (0, 0), [(19, 19), (0, 5)])
    assert path is not None and path[-1] == (0, 5)
    c[0, 0] = np.inf
    assert cheapest_path(c, (0, 0), [(0, 5)]) is None


def test_shortcut_keeps_the_ends_and_never_crosses_lethal_cells() -> None:
    occ = np.zeros((40, 40), bool)
    occ[10:30, 20] = True
    c = costs(occ, hard=0.3, soft=0.3)
    path = cheapest_path(c, (20, 5), [(20, 35)])
    assert path is not None
    short = shorten_path(path, c)
    assert short[0] == path[0] and short[-1] == path[-1]
    assert 2 < len(short) < len(path) / 3
    for a, b in itertools.pairwise(short):
        rows, cols = segment_cells(a, b)
        assert np.isfinite(c[rows, cols]).all()
    length = sum(math.dist(a, b) for a, b in itertools.pairwise(short))
    raw = sum(math.dist(a, b) for a, b in itertools.pairwise(path))
    assert length <= raw + 1e-9


def _path_cost(path: list[tuple[int, int]], c: np.ndarray) -> float:
    return sum(math.dist(a, b) * 0.5 * (c[a] + c[b]) for a, b in zip(path, path[1:]))


def test_cheapest_path_costs_what_an_independent_dijkstra_finds() -> None:
    """The directly written CSR graph (a lethal border round the grid) against networkx's Dijkstra on the
    8-connected graph built cell by cell: the same cheapest cost, reachability and end points, on grids
    with walls of lethal cells, uneven costs and goals at the edges."""
    import networkx as nx

    rng = np.random.default_rng(7)
    for _ in range(12):
        ny, nx_ = int(rng.integers(3, 14)), int(rng.integers(3, 14))
        c = rng.uniform(1.0, 5.0, (ny, nx_))
        c[rng.random((ny, nx_)) < 0.25] = np.inf
        start = (int(rng.integers(ny)), int(rng.integers(nx_)))
        c[start] = 1.0
        goals = [(int(rng.integers(ny)), int(rng.integers(nx_))) for _ in range(3)] + [(ny - 1, nx_ - 1)]
        g = nx.DiGraph()
        for r, col in itertools.product(range(ny), range(nx_)):
            for dr, dc in itertools.product((-1, 0, 1), repeat=2):
                r2, c2 = r + dr, col + dc
                if (dr or dc) and 0 <= r2 < ny and 0 <= c2 < nx_ and np.isfinite(c[r, col]) and np.isfinite(c[r2, c2]):
                    g.add_edge((r, col), (r2, c2), weight=math.hypot(dr, dc) * 0.5 * (c[r, col] + c[r2, c2]))
        reach = nx.single_source_dijkstra_path_length(g, start) if start in g else {start: 0.0}
        best = min((reach[gl] for gl in goals if gl in reach), default=None)
        path = cheapest_path(c, start, goals)
        if best is None:
            assert path is None
            continue
        assert path is not None and path[0] == start and path[-1] in goals
        assert all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1 for a, b in zip(path, path[1:]))
        assert math.isclose(_path_cost(path, c), best, rel_tol=1e-9)


def _shorten_one_by_one(path: list[tuple[int, int]], c: np.ndarray, misses_allowed: int = 15) -> list[tuple[int, int]]:
    """shorten_path's rule with one segment_cells call per candidate segment."""
    def visible(i: int, j: int) -> bool:
        rows, cols = segment_cells(path[i], path[j])
        cells = c[rows, cols]
        return bool(np.all(np.isfinite(cells)) and cells.max() <= max(c[path[i]], c[path[j]]) + 1e-9)

    out, i = [path[0]], 0
    while i < len(path) - 1:
        j, misses = i + 1, 0
        for k in range(i + 2, len(path)):
            if visible(i, k):
                j, misses = k, 0
            else:
                misses += 1
                if misses > misses_allowed:
                    break
        out.append(path[j])
        i = j
    return out


def test_batched_shortcuts_keep_the_vertices_of_one_segment_at_a_time() -> None:
    rng = np.random.default_rng(4)
    for _ in range(10):
        occ = rng.random((60, 60)) < 0.04
        unknown = rng.random((60, 60)) < 0.3
        c = costs(occ, unknown, hard=0.15, soft=0.6)
        free = np.argwhere(np.isfinite(c))
        start, goal = (tuple(int(v) for v in free[k]) for k in rng.choice(len(free), 2, replace=False))
        path = cheapest_path(c, start, [goal])
        if path is None or len(path) < 3:
            continue
        assert shorten_path(path, c) == _shorten_one_by_one(path, c)
