"""BARN worlds as scenarios: geometry, the maps' corridor walls, the Jackal body and the official score."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wcnav_core.bench import barn
from wcnav_core.config import ConfigError, Params
from wcnav_core.sim.collision import body_solid_distances

pytestmark = pytest.mark.skipif(not barn.default_barn_dir().is_dir(), reason="BARN data not present")


def test_cylinders_stand_on_the_grid_cells() -> None:
    grid = barn.load_grid(0)
    s = barn.barn_scenario(0)
    cylinders = [o for o in s.obstacles if o.kind == "cylinder"]
    assert len(cylinders) == int(grid.sum())
    centres = {(round(o.center[0], 4), round(o.center[1], 4)) for o in cylinders}
    for r, c in zip(*np.nonzero(grid)):
        assert (round(-4.425 + 0.15 * r, 4), round(5.175 + 0.15 * c, 4)) in centres
    assert all(o.radius == 0.075 and o.height == 1.0 and o.z_min == 0.0 for o in cylinders)


def test_start_goal_time_and_jackal_body() -> None:
    s = barn.barn_scenario(6)
    assert (s.start.x, s.start.y, s.start.heading) == (-2.25, 3.0, 1.57)
    assert (s.target.x, s.target.y, s.target.tolerance_m) == (-2.25, 13.0, 1.0)
    assert s.duration_s == 100.0
    assert s.room is None  # sensor only: no floor plan, nothing but the solids
    wc = s.params(Params()).wheelchair
    assert (wc.length, wc.width) == (0.508, 0.430)
    assert wc.max_wheel_speed <= 1.8


def test_the_maps_show_corridor_walls_and_an_open_exit() -> None:
    # What the corridor boxes stand for: every map has them (checked on a spread of worlds).
    for i in (0, 51, 150, 299):
        assert barn.map_corridor_walls(i) == {
            "side_walls": True,
            "corridor_free": True,
            "back_wall": True,
            "exit_open": True,
        }
        assert (barn.map_field(i) == barn.load_grid(i)).all()


def test_corridor_walls_line_the_field_and_leave_the_start_free() -> None:
    s = barn.barn_scenario(0)
    walls = barn.corridor_walls()
    assert len(walls) == 3
    west, east, back = walls
    assert west.center[0] == pytest.approx(-4.425) and east.center[0] == pytest.approx(-0.075)
    assert back.center[1] < s.start.y < west.center[1] + west.size[1] / 2 <= 5.175
    d = body_solid_distances(s.start, s.solids(0.0), s.params(Params()).wheelchair)
    assert d.min() > 1.0  # the start pose is in the open corridor


def test_official_path_length_follows_the_challenge_formula() -> None:
    cells = barn.load_path_cells(0)
    pts = [(-2.25, 3.0)] + [(-4.575 + 0.15 * r, 5.075 + 0.15 * c) for r, c in cells] + [(-2.25, 13.0)]
    expected = sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))
    assert barn.official_path_length(0) == pytest.approx(expected)
    assert barn.official_path_length(0) >= 10.0  # never shorter than the straight line start -> goal


def test_score_is_the_barn_formula() -> None:
    # t_opt = 10 m / 2 m/s = 5 s: the score is 5 / clip(time, 10, 40)
    assert barn.barn_score(True, 8.0, 10.0) == pytest.approx(0.5)
    assert barn.barn_score(True, 20.0, 10.0) == pytest.approx(0.25)
    assert barn.barn_score(True, 100.0, 10.0) == pytest.approx(0.125)
    assert barn.barn_score(False, 20.0, 10.0) == 0.0
    assert barn.barn_score(True, 20.0, 10.0, speed_ref_ms=1.0) == pytest.approx(0.5)


def test_test_worlds_and_bad_indices() -> None:
    assert barn.barn_worlds() == tuple(range(0, 300, 6)) and len(barn.barn_worlds()) == 50
    assert len(barn.barn_worlds(all_worlds=True)) == 300
    with pytest.raises(ConfigError, match="no such world"):
        barn.barn_scenario(300)


def test_missing_data_is_one_line(tmp_path) -> None:
    with pytest.raises(barn.BarnDataError, match="no such file") as e:
        barn.load_grid(0, tmp_path)
    assert "\n" not in str(e.value)
