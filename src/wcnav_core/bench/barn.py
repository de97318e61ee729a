"""BARN, the Benchmark for Autonomous Robot Navigation (Perille et al., SSRR 2020), as wcnav scenarios.

Geometry of the challenge's world frame (``../shared/data/README.md``): the 30 x 30 grid of a world has
0.15 m cells; the cell (row r, col c) that is 1 holds a vertical cylinder of radius 0.075 m and height
1 m standing at x = -4.425 + 0.15 r, y = 5.175 + 0.15 c. The robot starts at (-2.25, 3) facing +y and
must come within 1 m of (-2.25, 13) inside 100 s without touching anything.

Walls beside the entry corridor: the grid's first and last rows are full in all 300 worlds (two walls
of cylinders along the field), and the worlds' ROS maps (``map_files``, 30 x 66 px) continue both
walls one cell thick down the whole entry corridor and close it behind the start with a back wall,
while the exit side is open. We model what the maps show: the field's cylinders, plus three boxes
1 m high and one cell (0.15 m) thick for the corridor's side walls and its back wall
(:func:`corridor_walls`; :func:`map_corridor_walls` reads the map to check it).

The robot: a Jackal-sized body (0.508 m x 0.430 m) through scenario overrides (:data:`JACKAL_OVERRIDES`),
with the chair's Kinect mount and drive limits otherwise:

- ``height`` 0.5 m: the Jackal is about 0.25 m tall; the box also covers a payload and the sensor mast's base.
  The cylinders are 1 m high, so any height gives the same collisions.
- ``axle_from_rear`` 0.254 m: a skid-steer Jackal turns about its centre.
- ``wheelbase`` 0.376 m: the Jackal's track width.
- ``max_wheel_speed`` 1.0 m/s (the chair's default), not the Jackal's 2 m/s (the config caps wheels at
  1.8 m/s anyway): the official score takes 2 m/s as the reference speed and clips the time below at twice
  the optimal time, so a run at 1 m/s along the optimal path already earns the maximum score (0.5); a faster
  cap can only cost safety with a 57° sensor that sees 4 m.
- Sensor only, no floor plan: the scenario has no room; the controllers know only what the Kinect saw.

Official score of a run: optimal_time = path_length / 2 m/s, with path_length the polyline start -> the
world's ``path_files`` cells -> goal (cells placed as the challenge's ``run.py`` places them:
x = -4.575 + 0.15 r, y = 5.075 + 0.15 c); score = 1[success] * optimal_time / clip(time, 2 optimal_time,
8 optimal_time), at most 0.5 (:func:`barn_score`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..config import ConfigError
from ..scenario import Obstacle, Scenario, Target
from ..types import Pose

CELL_M = 0.15  # [m] grid cell
CYLINDER_RADIUS_M = 0.075  # [m]
CYLINDER_HEIGHT_M = 1.0  # [m]
GRID_SHAPE = (30, 30)
X0_M = -4.425  # [m] x of row 0's cylinders
Y0_M = 5.175  # [m] y of column 0's cylinders
START = Pose(-2.25, 3.0, 1.57)  # [m, m, rad]: the challenge's yaw 1.57, not exactly pi/2
GOAL = (-2.25, 13.0)  # [m]
GOAL_TOLERANCE_M = 1.0
DURATION_S = 100.0
OFFICIAL_SPEED_MS = 2.0  # [m/s] the reference speed of the official score
# The challenge's run.py places path cells with these shifts (one cell off the cylinders in x, and
# 0.1 m in y); the official optimal path length is defined with them, so we keep them.
PATH_X0_M = -0.075 - 30 * 0.15
PATH_Y0_M = 0.075 + 5.0
TEST_WORLDS = tuple(range(0, 300, 6))  # the 50 test worlds 0, 6, ..., 294
ALL_WORLDS = tuple(range(300))
# Map geometry: the map's column = grid row, image row 3 + 29 - c = grid column c (checked on the
# worlds' maps); rows 3..64 carry the side walls, row 65 the back wall, rows 0..2 are the open exit.
_MAP_SHAPE = (66, 30)
_MAP_FIELD_TOP_ROW = 3
_BACK_WALL_COL = -33  # grid column index of the map's back wall (image row 65)

JACKAL_OVERRIDES: dict[str, dict[str, Any]] = {
    "wheelchair": {
        "length": 0.508,
        "width": 0.430,
        "height": 0.5,
        "axle_from_rear": 0.254,
        "wheelbase": 0.376,
        "max_wheel_speed": 1.0,
    },
}


class BarnDataError(ConfigError):
    """The BARN data folder or one of its files is missing or malformed (one line for the user)."""


def default_barn_dir() -> Path:
    """The BARN folder: ``$WCNAV_BARN_DIR``, else ``../shared/data/barn`` beside the project root or the cwd."""
    env = os.environ.get("WCNAV_BARN_DIR")
    if env:
        return Path(env)
    project_root = Path(__file__).resolve().parents[3]
    for base in (project_root, Path.cwd()):
        cand = base.parent / "shared" / "data" / "barn"
        if cand.is_dir():
            return cand
    return project_root.parent / "shared" / "data" / "barn"


def _load_npy(path: Path) -> np.ndarray:
    try:
        return np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise BarnDataError(f"{path}: no such file (set WCNAV_BARN_DIR to the BARN data folder)") from None
    except (OSError, ValueError) as e:
        raise BarnDataError(f"{path}: not a readable .npy file ({e})") from None


def _check_index(index: int) -> None:
    if not 0 <= index < 300:
        raise BarnDataError(f"BARN world {index}: no such world (0..299)")


def load_grid(index: int, root: Path | None = None) -> np.ndarray:
    """World ``index``'s occupancy grid (30, 30) bool, True = a cylinder."""
    _check_index(index)
    path = (root or default_barn_dir()) / "grid_files" / f"grid_{index}.npy"
    grid = _load_npy(path)
    if grid.shape != GRID_SHAPE:
        raise BarnDataError(f"{path}: expected a 30 x 30 grid, got shape {grid.shape}")
    return grid.astype(bool)


def load_path_cells(index: int, root: Path | None = None) -> np.ndarray:
    """World ``index``'s A* path (n, 2) int, (row, col) cells."""
    _check_index(index)
    path = (root or default_barn_dir()) / "path_files" / f"path_{index}.npy"
    cells = _load_npy(path)
    if cells.ndim != 2 or cells.shape[1] != 2 or len(cells) == 0:
        raise BarnDataError(f"{path}: expected an (n, 2) array of cells, got shape {cells.shape}")
    return cells.astype(int)


def cell_center(row: float, col: float) -> tuple[float, float]:
    """World (x, y) [m] of the cylinder standing on cell (row, col)."""
    return X0_M + CELL_M * row, Y0_M + CELL_M * col


def official_path_length(index: int, root: Path | None = None) -> float:
    """The official optimal path length [m]: start -> the path cells -> goal, as the challenge computes it."""
    cells = load_path_cells(index, root)
    pts = np.empty((len(cells) + 2, 2))
    pts[0] = START.x, START.y
    pts[1:-1, 0] = PATH_X0_M + CELL_M * cells[:, 0]
    pts[1:-1, 1] = PATH_Y0_M + CELL_M * cells[:, 1]
    pts[-1] = GOAL
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))


def barn_score(success: bool, time_s: float, optimal_path_m: float, speed_ref_ms: float = OFFICIAL_SPEED_MS) -> float:
    """The BARN score of one run: 1[success] * t_opt / clip(time, 2 t_opt, 8 t_opt), t_opt = path / speed (≤ 0.5)."""
    if not success or not (optimal_path_m > 0.0 and speed_ref_ms > 0.0) or not math.isfinite(time_s):
        return 0.0
    t_opt = optimal_path_m / speed_ref_ms
    return t_opt / min(max(time_s, 2.0 * t_opt), 8.0 * t_opt)


def corridor_walls() -> tuple[Obstacle, ...]:
    """The entry corridor's side walls and back wall, as the worlds' maps show them (boxes 1 m high)."""
    h = CYLINDER_HEIGHT_M
    y_back = Y0_M + CELL_M * _BACK_WALL_COL  # centre of the back wall's cells
    y_lo, y_hi = y_back + CELL_M / 2, Y0_M - CELL_M / 2  # side walls: from the back wall to the field
    x_lo, x_hi = cell_center(0, 0)[0], cell_center(GRID_SHAPE[0] - 1, 0)[0]
    side_len = y_hi - y_lo
    return (
        Obstacle("box", (x_lo, (y_lo + y_hi) / 2, h / 2), (CELL_M, side_len, h), name="corridor wall west"),
        Obstacle("box", (x_hi, (y_lo + y_hi) / 2, h / 2), (CELL_M, side_len, h), name="corridor wall east"),
        Obstacle(
            "box", ((x_lo + x_hi) / 2, y_back, h / 2), (x_hi - x_lo + CELL_M, CELL_M, h), name="corridor back wall"
        ),
    )


def read_map(index: int, root: Path | None = None) -> np.ndarray:
    """World ``index``'s ROS map (66, 30) bool, True = occupied (image row 0 = the far, exit end)."""
    _check_index(index)
    path = (root or default_barn_dir()) / "map_files" / f"map_pgm_{index}.pgm"
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise BarnDataError(f"{path}: no such file (set WCNAV_BARN_DIR to the BARN data folder)") from None
    parts = data.split(maxsplit=4)
    if len(parts) < 5 or parts[0] != b"P5":
        raise BarnDataError(f"{path}: not a binary PGM (P5) image")
    w, h, maxval = int(parts[1]), int(parts[2]), int(parts[3])
    if (h, w) != _MAP_SHAPE or maxval > 255 or len(parts[4]) < w * h:
        raise BarnDataError(f"{path}: expected a 30 x 66 8-bit map")
    img = np.frombuffer(parts[4][: w * h], dtype=np.uint8).reshape(h, w)
    return img < 128  # ROS map_server, negate 0: dark = occupied


def map_corridor_walls(index: int, root: Path | None = None) -> dict[str, bool]:
    """What the map shows around the field: side walls along the corridor, a back wall, an open exit."""
    occ = read_map(index, root)
    below = occ[_MAP_FIELD_TOP_ROW + GRID_SHAPE[1] : -1]  # the entry corridor's rows
    return {
        "side_walls": bool(below[:, 0].all() and below[:, -1].all()),
        "corridor_free": bool(not below[:, 1:-1].any()),
        "back_wall": bool(occ[-1].all()),
        "exit_open": bool(not occ[:_MAP_FIELD_TOP_ROW].any()),
    }


def map_field(index: int, root: Path | None = None) -> np.ndarray:
    """The map's field part as a (row, col) grid like ``grid_files`` (to check the geometry's mapping)."""
    occ = read_map(index, root)
    return occ[_MAP_FIELD_TOP_ROW : _MAP_FIELD_TOP_ROW + GRID_SHAPE[1]][::-1].T


def barn_scenario(index: int, root: Path | None = None) -> Scenario:
    """BARN world ``index`` as a scenario: its cylinders, the corridor walls, start, goal and the Jackal body."""
    grid = load_grid(index, root)
    rows, cols = np.nonzero(grid)
    obstacles = tuple(
        Obstacle(
            "cylinder",
            (*cell_center(int(r), int(c)), CYLINDER_HEIGHT_M / 2),
            radius=CYLINDER_RADIUS_M,
            height=CYLINDER_HEIGHT_M,
        )
        for r, c in zip(rows, cols)
    ) + corridor_walls()
    return Scenario(
        name=f"barn-{index}",
        description=f"BARN world {index}: {len(rows)} cylinders, Jackal-sized body, sensor only",
        duration_s=DURATION_S,
        start=START,
        target=Target(GOAL[0], GOAL[1], GOAL_TOLERANCE_M),
        room=None,
        obstacles=obstacles,
        overrides={k: dict(v) for k, v in JACKAL_OVERRIDES.items()},
        source=f"barn:{index}",
    )


def barn_worlds(all_worlds: bool = False) -> tuple[int, ...]:
    """The world indices of a run: the 50 test worlds by default, all 300 with ``all_worlds``."""
    return ALL_WORLDS if all_worlds else TEST_WORLDS
