"""The local map (issue 9): occupied below the zone top, free where the floor is seen, unknown elsewhere."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wcnav_core.config import ConfigError, Params
from wcnav_core.planner import FREE, OCCUPIED, UNKNOWN, LocalMap, PlannerParams, zone_top
from wcnav_core.planner.local_map import floor_visible
from wcnav_core.types import Pose

PARAMS = Params().with_sections({"wheelchair": {"height": 1.0}, "dvz": {"zone_height": 1.0}})
ORIGIN = Pose(0.0, 0.0, 0.0)


def wall_points(x: float, y0: float, y1: float, z0: float = 0.05, z1: float = 0.9, step: float = 0.02) -> np.ndarray:
    """A wall face at x (wheelchair frame) from y0 to y1, sampled like a depth camera would."""
    ys = np.arange(y0, y1 + 1e-9, step)
    zs = np.arange(z0, z1 + 1e-9, 0.05)
    yy, zz = np.meshgrid(ys, zs)
    return np.stack([np.full(yy.size, x), yy.ravel(), zz.ravel()], -1)


def new_map() -> LocalMap:
    return LocalMap(PlannerParams(), (-2.0, -4.0, 6.0, 4.0))


def test_zone_top_defaults_to_body_height_plus_5cm() -> None:
    assert zone_top(Params()) == pytest.approx(1.45)
    assert zone_top(PARAMS) == pytest.approx(1.0)


def test_wall_is_occupied_floor_before_it_free_behind_it_unknown() -> None:
    m = new_map()
    m.integrate(wall_points(2.5, -0.6, 0.6), ORIGIN, PARAMS)
    assert m.state_at(2.51, 0.0) == OCCUPIED
    assert m.state_at(2.0, 0.0) == FREE  # the floor in front of the wall is seen
    assert m.state_at(3.2, 0.0) == UNKNOWN  # in its shadow
    assert m.state_at(0.0, 3.0) == UNKNOWN  # outside the 57° view
    assert m.state_at(0.6, 0.0) == UNKNOWN  # below the view (floor seen from ~1.2 m on)


def test_points_above_the_zone_top_leave_the_floor_free() -> None:
    """An obstacle that can be passed under: perception drops its points above the zone; should any arrive,
    the map ignores them as well, and its cells stay free."""
    m = new_map()
    shelf = wall_points(2.0, -0.5, 0.5, z0=1.2, z1=1.4)
    m.integrate(shelf, ORIGIN, PARAMS)
    assert m.state_at(2.0, 0.0) == FREE
    assert m.state_at(2.8, 0.0) == FREE  # no shadow either: nothing below the zone top was there


def test_one_hit_marks_occupied_and_floor_seen_later_clears_it() -> None:
    m = new_map()
    person = wall_points(2.0, -0.2, 0.2)
    m.integrate(person, ORIGIN, PARAMS)
    assert m.state_at(2.01, 0.0) == OCCUPIED
    frames = 0
    while m.state_at(2.01, 0.0) != FREE and frames < 50:
        m.integrate(np.zeros((0, 3)), ORIGIN, PARAMS)  # the person has gone: only floor is seen
        frames += 1
    assert 2 <= frames <= 12  # forgotten after a few frames, not at once


def test_a_hit_is_not_cleared_by_its_own_frame() -> None:
    m = new_map()
    pts = np.vstack([wall_points(2.0, -0.02, 0.02), wall_points(3.0, -1.0, 1.0)])
    m.integrate(pts, ORIGIN, PARAMS)
    assert m.state_at(2.0, 0.0) == OCCUPIED


def test_map_is_in_the_world_frame() -> None:
    """The same wall seen from a turned, moved chair lands on the same world cells."""
    m = new_map()
    pose = Pose(1.0, 1.0, math.pi / 2)  # facing +y
    m.integrate(wall_points(2.0, -0.5, 0.5), pose, PARAMS)
    assert m.state_at(1.0, 3.01) == OCCUPIED
    assert m.state_at(1.0, 2.5) == FREE
    assert m.state_at(3.0, 1.0) == UNKNOWN


def test_map_grows_to_hold_far_points_and_keeps_old_cells() -> None:
    m = LocalMap(PlannerParams(), (-1.0, -1.0, 1.0, 1.0))
    m.integrate(wall_points(2.5, -0.5, 0.5), ORIGIN, PARAMS)
    assert m.bounds[2] > 2.5
    before = m.states().sum()
    m.integrate(wall_points(2.5, -0.5, 0.5), Pose(-8.0, 0.0, math.pi), PARAMS)  # far the other way
    assert m.bounds[0] < -10.5
    assert m.state_at(2.51, 0.0) == OCCUPIED
    assert m.states().sum() > before


def test_footprint_is_free_and_version_counts_changes() -> None:
    m = new_map()
    v0 = m.version
    assert m.clear_footprint(Pose(0.0, 0.0, 0.0), PARAMS.wheelchair)
    assert m.version == v0 + 1
    assert m.state_at(0.5, 0.0) == FREE and m.state_at(-0.2, 0.2) == FREE
    assert m.state_at(0.9, 0.0) == UNKNOWN  # beyond the 0.75 m front
    assert not m.clear_footprint(Pose(0.0, 0.0, 0.0), PARAMS.wheelchair)  # nothing new
    assert m.version == v0 + 1


def test_floor_visibility_follows_the_camera_model() -> None:
    s = PARAMS.sensor
    pts = np.array([[2.0, 0.0], [0.6, 0.0], [2.0, 2.0], [-2.0, 0.0], [5.0, 0.0]])
    vis = floor_visible(pts, ORIGIN, s)
    assert vis.tolist() == [True, False, False, False, False]


def test_bad_planner_parameters_are_one_line_errors() -> None:
    with pytest.raises(ConfigError, match=r"planner\.resolution_m"):
        PlannerParams(resolution_m=0.0)
    with pytest.raises(ConfigError, match=r"planner\.l_free"):
        PlannerParams(l_free=0.0, l_occupied=0.0)
    with pytest.raises(ConfigError, match=r"planner\.unknown_cost"):
        PlannerParams(unknown_cost=float("nan"))


@pytest.mark.parametrize("heading_deg", [0.0, 30.0, 90.0, 135.0, -160.0])
def test_with_no_returns_every_cell_whose_floor_the_camera_sees_is_seen_free(heading_deg: float) -> None:
    """The search window is cropped to the camera's visible floor: no visible cell may be lost to it."""
    lm = LocalMap(PlannerParams(), (-6.0, -6.0, 6.0, 6.0))
    pose = Pose(0.3, -0.2, math.radians(heading_deg))
    reach = 4.0
    sensor_xy = np.array([pose.x, pose.y]) + 0.2 * np.array([math.cos(pose.heading), math.sin(pose.heading)])
    rows, cols = lm._seen_floor_cells(np.zeros((0, 2)), sensor_xy, pose, PARAMS, reach)
    rr, cc = np.mgrid[0 : lm.shape[0], 0 : lm.shape[1]]
    rr, cc = rr.ravel(), cc.ravel()
    centers = lm.cell_center(rr, cc)
    keep = (np.hypot(*(centers - sensor_xy).T) <= reach) & floor_visible(centers, pose, PARAMS.sensor)
    assert len(rows) > 100
    assert set(zip(rows.tolist(), cols.tolist())) == set(zip(rr[keep].tolist(), cc[keep].tolist()))


def test_the_floor_seen_under_a_still_suspended_obstacle_does_not_clear_it() -> None:
    """A still box with its underside at 0.6 m: its cells stay occupied when later frames see only the floor
    beneath it; a still obstacle standing on the floor (hit low too), or points not marked still, are
    forgotten as before."""
    box = wall_points(2.0, -0.2, 0.2, z0=0.6, z1=1.0)
    m = new_map()
    m.integrate(box, ORIGIN, PARAMS, still=np.ones(len(box), dtype=bool))
    for _ in range(20):
        m.integrate(np.zeros((0, 3)), ORIGIN, PARAMS, still=np.zeros(0, dtype=bool))
    assert m.state_at(2.01, 0.0) == OCCUPIED
    for pts, still in ((wall_points(2.0, -0.2, 0.2), True), (box, False)):
        m = new_map()
        m.integrate(pts, ORIGIN, PARAMS, still=np.full(len(pts), still))
        for _ in range(20):
            m.integrate(np.zeros((0, 3)), ORIGIN, PARAMS, still=np.zeros(0, dtype=bool))
        assert m.state_at(2.01, 0.0) == FREE


@pytest.mark.parametrize("far", [1e308, float("inf"), float("nan")])
def test_a_map_that_cannot_exist_is_a_clear_error_not_an_overflow(far: float) -> None:
    with pytest.raises(ValueError, match="local map: bounds"):
        LocalMap(PlannerParams(), (0.0, 0.0, far, 1.0))
