"""The planning navigator (issue 9): same interface as Navigator, a route on the local map, "no route"."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wcnav_core.config import Params
from wcnav_core.navigator import Navigator
from wcnav_core.planner import NO_ROUTE_REASON, FloorPlanError, PlanningNavigator
from wcnav_core.planner.planning_navigator import RECOVERY_REASON, hard_radius
from wcnav_core.types import Mode, Observation, Pose, WheelCommand

PARAMS = Params().with_sections({"wheelchair": {"height": 1.0}, "dvz": {"zone_height": 1.0}})
DT = 1.0 / PARAMS.supervisor.control_hz


def wall(x: float, y0: float, y1: float) -> np.ndarray:
    ys = np.arange(y0, y1 + 1e-9, 0.03)
    zs = np.arange(0.1, 0.9, 0.1)
    yy, zz = np.meshgrid(ys, zs)
    return np.stack([np.full(yy.size, x), yy.ravel(), zz.ravel()], -1)


def pen_plan(tmp: Path) -> Path:
    """A 10 x 10 m floor plan (0.1 m cells, origin (-5, -5)) with a closed pen around (3, 0)."""
    img = np.full((100, 100), 254, np.uint8)
    # pen walls: x in [2, 4], y in [-1, 1]; image row 0 is y = +5
    def cells(x0: float, x1: float, y0: float, y1: float) -> tuple[slice, slice]:
        return slice(int((5 - y1) * 10), int((5 - y0) * 10)), slice(int((x0 + 5) * 10), int((x1 + 5) * 10))
    for box in ((2.0, 2.1, -1.0, 1.0), (3.9, 4.0, -1.0, 1.0), (2.0, 4.0, 0.9, 1.0), (2.0, 4.0, -1.0, -0.9)):
        img[cells(*box)] = 0
    (tmp / "pen.pgm").write_bytes(b"P5\n100 100\n255\n" + img.tobytes())
    (tmp / "pen.yaml").write_text("image: pen.pgm\nresolution: 0.1\norigin: [-5.0, -5.0, 0.0]\nnegate: 0\n"
                                  "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return tmp / "pen.yaml"


def test_plans_around_a_seen_wall_and_feeds_the_inner_navigator() -> None:
    nav = PlanningNavigator(PARAMS)
    obs = Observation(points=wall(2.0, -1.0, 1.0), stamp=0.0)
    cmd = nav.step(obs, Pose(0.0, 0.0, 0.0), (4.0, 0.0), 0.0).command
    assert cmd.is_finite() and not nav.no_route
    route = nav.route
    assert route[0] == (0.0, 0.0) and route[-1] == (4.0, 0.0) and len(route) >= 3
    # the route keeps the axle at least half the body width from the wall (x = 2, |y| <= 1)
    r = hard_radius(PARAMS, nav.planner)
    for (ax, ay), (bx, by) in zip(route, route[1:]):
        for s in np.linspace(0.0, 1.0, 50):
            x, y = ax + s * (bx - ax), ay + s * (by - ay)
            d = math.hypot(max(abs(x - 2.0) - 0.0, 0.0), max(abs(y) - 1.0, 0.0))
            assert d >= r - nav.planner.resolution_m
    assert isinstance(nav.inner, Navigator)
    assert nav.inner.route == [(float(x), float(y)) for x, y in route[1:]]
    assert nav.last is nav.inner.last


def test_goes_straight_when_nothing_is_in_the_way() -> None:
    """An empty frame: the floor ahead is seen free from ~1.2 m on (below the view it stays unknown, so the
    route may keep a vertex where it leaves that strip), and the route runs along the straight line."""
    nav = PlanningNavigator(PARAMS)
    nav.step(Observation.empty(0.0), Pose(0.0, 0.0, 0.0), (3.0, 0.0), 0.0)
    route = nav.route
    assert route[0] == (0.0, 0.0) and route[-1] == (3.0, 0.0) and len(route) <= 3
    assert all(abs(y) <= nav.planner.resolution_m for _, y in route)
    assert all(b[0] > a[0] for a, b in zip(route, route[1:]))  # never backwards


def test_walled_in_target_from_a_floor_plan_stops_with_no_route(tmp_path: Path) -> None:
    nav = PlanningNavigator(PARAMS, floor_plan=pen_plan(tmp_path))
    pose, target = Pose(-2.0, 0.0, 0.0), (3.0, 0.0)
    t, cmd = 0.0, None
    while t < nav.planner.no_route_confirm_s + 1.0:
        cmd = nav.step(Observation.empty(t), pose, target, t).command
        t += DT
        if nav.no_route:
            break
    assert nav.no_route and cmd is not None
    assert t >= nav.planner.no_route_confirm_s  # it waited for the map to agree with itself
    assert cmd.is_stop and cmd.mode == Mode.STOP and cmd.reason == NO_ROUTE_REASON
    again = nav.step(Observation.empty(t), pose, target, t).command  # latched
    assert again.is_stop and again.reason == NO_ROUTE_REASON
    # a reachable target clears it at once
    nav.step(Observation.empty(t + DT), pose, (-2.0, 3.0), t + DT)
    assert not nav.no_route and nav.route[-1] == (-2.0, 3.0)


def test_rearm_clears_no_route_and_the_search_runs_again(tmp_path: Path) -> None:
    nav = PlanningNavigator(PARAMS, floor_plan=str(pen_plan(tmp_path)))
    pose, target, t = Pose(-2.0, 0.0, 0.0), (3.0, 0.0), 0.0
    while not nav.no_route and t < 5.0:
        nav.step(Observation.empty(t), pose, target, t)
        t += DT
    assert nav.no_route
    nav.rearm()
    assert not nav.no_route
    cmd = nav.step(Observation.empty(t), pose, target, t).command
    assert not nav.no_route and cmd.reason != NO_ROUTE_REASON  # confirmation starts afresh


def test_a_blockage_shorter_than_the_confirmation_does_not_end_the_run() -> None:
    """A person standing in the only passage for a moment: the search fails, then the floor is seen again."""
    nav = PlanningNavigator(PARAMS)
    pose, target = Pose(0.0, 0.0, 0.0), (4.0, 0.0)
    # a wall across the view with a 1.4 m gap, then the gap filled for 0.5 s, then open again
    walls = np.vstack([wall(2.5, -3.0, -0.7), wall(2.5, 0.7, 3.0)])
    person = wall(2.5, -0.7, 0.7)
    t = 0.0
    for k in range(60):
        pts = np.vstack([walls, person]) if 10 <= k < 20 else walls
        nav.step(Observation(points=pts, stamp=t), pose, target, t)
        t += DT
    assert not nav.no_route
    assert nav.route[-1] == target


def test_fault_latches_through_the_inner_navigator() -> None:
    nav = PlanningNavigator(PARAMS)
    nav.fault("drive link silent")
    cmd = nav.step(Observation.empty(0.0), Pose(0.0, 0.0, 0.0), (2.0, 0.0), 0.0).command
    assert cmd.is_stop and nav.last.fault == "drive link silent"
    nav.rearm()
    cmd = nav.step(Observation.empty(DT), Pose(0.0, 0.0, 0.0), (2.0, 0.0), DT).command
    assert nav.last.fault == ""


def test_bad_floor_plan_path_is_one_line_error(tmp_path: Path) -> None:
    with pytest.raises(FloorPlanError, match="no such file"):
        PlanningNavigator(PARAMS, floor_plan=tmp_path / "nope.yaml")


class StalledNavigator(Navigator):
    """The real Navigator (memory, supervisor, limits) whose command is always a stop: the reactive layer
    held still by its zone, as in a dead end."""

    def step(self, observation, pose, target, t, *, first=(), guard_points=None):  # type: ignore[no-untyped-def]
        res = super().step(observation, pose, target, t, first=first, guard_points=guard_points)
        if res.info.source in ("recovery", "backoff"):  # a layer above's proposal, through the same gate
            return res
        return self.hold(t, "no free way: the zone leaves no motion")


def run_stalled(points: np.ndarray, target: tuple[float, float], seconds: float) -> list[WheelCommand]:
    nav = PlanningNavigator(PARAMS, inner=StalledNavigator(PARAMS))
    pose = Pose(0.0, 0.0, 0.0)
    out, t = [], 0.0
    while t < seconds:
        out.append(nav.step(Observation(points=points, stamp=round(t, 1)), pose, target, t).command)
        t += DT
    return out


def test_stuck_with_the_route_off_to_the_side_turns_on_the_spot_towards_it() -> None:
    cmds = run_stalled(wall(1.2, -1.5, 1.5), (0.5, 3.0), 5.0)  # a wall ahead, the target 80° to the left
    stuck_ticks = int(PlanningNavigator(PARAMS).planner.stuck_s / DT)
    assert all(c.is_stop for c in cmds[: stuck_ticks - 1])  # the inner navigator's stop, untouched at first
    turns = [c for c in cmds if c.reason == RECOVERY_REASON]
    assert turns, "no recovery turn"
    assert all(c.v_right > 0 > c.v_left and math.isclose(c.v_right, -c.v_left) for c in turns)  # on the spot, left
    wc = PARAMS.wheelchair
    for a, b in zip(turns, turns[1:]):  # within the acceleration limit
        assert abs(b.v_right - a.v_right) <= wc.max_accel * DT + 1e-9


def test_route_behind_turns_on_the_spot_at_once() -> None:
    """The route's next point more than turn_back_deg behind: no waiting for stuck_s (the FLC's forward arc
    towards it would take the chair deeper into a dead end)."""
    cmds = run_stalled(wall(1.2, -1.5, 1.5), (-3.0, 1.0), 1.0)  # a wall ahead, the target behind on the left
    turns = [i for i, c in enumerate(cmds) if c.reason == RECOVERY_REASON]
    assert turns and turns[0] <= 2
    assert all(cmds[i].v_right > 0 > cmds[i].v_left for i in turns)


def test_no_recovery_turn_when_the_turn_would_touch_something() -> None:
    """A wall 0.1 m beside the body on each side: turning on the spot would swing the corners into it."""
    hw = PARAMS.wheelchair.width / 2
    pts = np.vstack([
        np.stack([np.linspace(-0.6, 1.0, 40), np.full(40, hw + 0.1), np.full(40, 0.5)], -1),
        np.stack([np.linspace(-0.6, 1.0, 40), np.full(40, -hw - 0.1), np.full(40, 0.5)], -1),
    ])
    cmds = run_stalled(pts, (-3.0, 0.5), 5.0)
    assert all(c.reason != RECOVERY_REASON and c.is_stop for c in cmds)


def test_route_blocked_is_any_occupied_cell_within_the_hard_radius_of_the_rest_of_the_route() -> None:
    from wcnav_core.planner.grid_search import segment_cells
    from wcnav_core.planner.local_map import LocalMap

    nav = PlanningNavigator(Params())
    r = hard_radius(nav.params, nav.planner)
    rng = np.random.default_rng(4)
    answers = []
    for trial in range(300):
        if trial % 30 == 0:  # a new map and route now and then; the map changes on every trial
            lm = LocalMap(nav.planner, (-1.0, -1.0, 9.0, 9.0))
            nav.local_map = lm
            nav._route = [tuple(rng.uniform(0.0, 8.0, 2)) for _ in range(int(rng.integers(2, 6)))]
        for _ in range(int(rng.integers(0, 3))):
            lm.log_odds[rng.integers(0, lm.shape[0]), rng.integers(0, lm.shape[1])] = rng.choice([10.0, -10.0])
        pose = Pose(*rng.uniform(0.0, 8.0, 2), 0.0)
        # the definition, by brute force over every occupied cell and every cell the segments cross
        pts = np.array([(pose.x, pose.y), *nav._remaining_waypoints(pose)])
        rows, cols = lm.cell_of(pts)
        crossed = [segment_cells((int(a), int(b)), (int(c), int(d)))
                   for a, b, c, d in zip(rows, cols, rows[1:], cols[1:])]
        occ_r, occ_c = np.nonzero(lm.occupied)
        expected = any(
            len(occ_r) and (((occ_r[None] - sr[:, None]) ** 2 + (occ_c[None] - sc[:, None]) ** 2).min()
                            * lm.resolution**2 < r * r)
            for sr, sc in crossed
        )
        answers.append(expected)
        assert nav._route_blocked(pose) == expected
    assert 30 < sum(answers) < 270  # both answers were exercised


JACKAL = Params().with_sections({"wheelchair": {"length": 0.508, "width": 0.43, "height": 0.5,
                                                "axle_from_rear": 0.254, "wheelbase": 0.376}})


def test_standing_before_unseen_floor_it_backs_off_over_its_trail_then_drives_on() -> None:
    """A small body under a high Kinect whose floor just ahead is unknown (the blind band between its front
    and the nearest floor in view: here the chair's odometry puts it 2 m on from where the last view
    covered, as after a turn on the spot): it cannot drive on, so after stuck_s it backs straight off, slowly
    and at most backoff_m, until the band has come into view; then it drives forward again."""
    from wcnav_core.kinematics import wheels_to_body
    from wcnav_core.planner.planning_navigator import BACKOFF_REASON

    nav = PlanningNavigator(JACKAL)
    wb = JACKAL.wheelchair.wheelbase
    pose = Pose(0.0, 0.0, 0.0)
    nav.step(Observation.empty(0.0), pose, None, 0.0)  # the start: its disc and view are known
    # now 2 m to the left, facing the target 3 m ahead; the band ahead of the body was never in view
    pose = Pose(0.0, 2.0, 0.0)
    target = (3.0, 2.0)
    nav.world.seen.update(Pose(-0.6, 2.0, 0.0), new_frame=False)  # the trail it came along (the body was there)
    nav.world.seen.update(Pose(-0.3, 2.0, 0.0), new_frame=False)
    t, speeds, reasons = 0.0, [], []
    for _ in range(int(12.0 / DT)):
        t += DT
        cmd = nav.step(Observation.empty(round(t, 2)), pose, target, t).command
        v, w = wheels_to_body(cmd.v_left, cmd.v_right, wb)
        speeds.append(v)
        reasons.append(cmd.reason)
        pose = Pose(pose.x + v * DT * math.cos(pose.heading), pose.y + v * DT * math.sin(pose.heading),
                    pose.heading + w * DT)
    first_back = reasons.index(BACKOFF_REASON)
    stuck_ticks = int(nav.planner.stuck_s / DT)
    assert first_back >= stuck_ticks - 1  # only after standing still for stuck_s
    assert sum(speeds[:first_back]) * DT < 0.05  # it could not drive on before (a first tick's start at most)
    backing = [s for s, r in zip(speeds, reasons) if r == BACKOFF_REASON]
    assert min(backing) >= -nav.planner.backoff_speed - 1e-9 and min(backing) < 0.0
    back_m = -sum(s for s in backing if s < 0) * DT
    assert back_m <= nav.planner.backoff_m + 0.05
    assert max(speeds[first_back + len(backing):]) > 0.1  # the band seen, it drives on


def test_map_cells_guard_only_where_the_memory_holds_nothing_and_no_walking_track_passed() -> None:
    from wcnav_core.types import Track

    nav = PlanningNavigator(PARAMS)
    pose = Pose(0.0, 0.0, 0.0)
    nav.step(Observation.empty(0.0), pose, (4.0, 0.0), 0.0)
    lm = nav.local_map
    cells = np.array([[0.8, 0.55], [0.8, -0.55], [-0.3, 0.6], [-1.2, 0.6]])  # four occupied cells near the chair
    r, c = lm.cell_of(cells)
    lm.log_odds[r, c] = lm.planner.l_max

    def guarded(exclude: np.ndarray | None, forgotten: np.ndarray | None = None) -> set[int]:
        pts = nav._map_points_near(pose, 1.5, exclude, forgotten)
        return {i for i, (x, y) in enumerate(cells) if np.any(np.hypot(pts[:, 0] - x, pts[:, 1] - y) < 0.08)}

    assert guarded(None) == {0, 1, 2, 3}
    assert guarded(np.array([[0.82, 0.52]])) == {1, 2, 3}  # a remembered point there: the memory's exact one guards
    # ... unless the memory forgot points there by age: what it still holds is not the whole obstacle
    forgot = np.array([[0.78, 0.57]])  # in the first cell, away from its centre and corners
    pts = nav._map_points_near(pose, 1.5, np.array([[0.82, 0.52]]), forgot)
    assert np.hypot(*(pts[:, :2] - forgot[0]).T).min() < 1e-9  # the forgotten point itself guards
    assert guarded(np.array([[0.82, 0.52]]), forgotten=cells[1:2]) == {1, 2, 3}  # forgotten elsewhere: no matter
    # a still obstacle whose centroid jumped (a speed, but it went nowhere) leaves its cell guarding
    jump = Track(1, (-0.3, 0.6, 0.8), (0.9, 0.0, 0.0), (0.4, 0.4, 1.6))
    for k in range(5):
        nav._note_moving(Observation(points=np.array([[-0.3, 0.6, 0.8]]), stamp=0.1 * k, tracks=(jump,),
                                     labels=np.array([0])), pose, 0.1 * k)
    assert guarded(np.array([[0.82, 0.52]])) == {1, 2, 3}
    # a person walking by (from 1 m away) left the third and the fourth cell behind: the fourth where it was
    # first seen, before it had gone far enough to count as walking
    for k in range(11):
        x = -1.3 + 0.1 * k
        track = Track(0, (x, 0.6, 0.8), (0.4, 0.0, 0.0), (0.4, 0.4, 1.6))
        walker = Observation(points=np.array([[x, 0.6, 0.8]]), stamp=1.0 + 0.1 * k, tracks=(track,), labels=np.array([0]))
        nav._note_moving(walker, pose, 1.0 + 0.1 * k)
    assert guarded(np.array([[0.82, 0.52]])) == {1}
    # a point the memory forgot guards whatever the map made of its cell (a wall met at a grazing angle is
    # carved free by the rays that hit it farther on) - but not on a walker's trail
    wall, trail = np.array([[0.35, -0.75]]), cells[2:3]
    pts = nav._map_points_near(pose, 1.5, np.array([[0.82, 0.52]]), np.concatenate([wall, trail]))
    assert np.hypot(*(pts[:, :2] - wall[0]).T).min() < 1e-9
    assert np.hypot(*(pts[:, :2] - trail[0]).T).min() > 0.08


def test_map_guard_points_are_the_occupied_cells_no_remembered_point_is_in_or_next_to() -> None:
    """Against the rule written out cell by cell: random occupied cells and remembered points (some just
    outside the reach window), a cell guards when it is occupied, within reach, and no remembered point
    lies in it or in one of its 8 neighbours."""
    rng = np.random.default_rng(3)
    for trial in range(6):
        nav = PlanningNavigator(PARAMS)
        pose = Pose(float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-3, 3)))
        nav.step(Observation.empty(0.0), pose, (4.0, 0.0), 0.0)
        lm = nav.local_map
        lm.log_odds[:] = 0.0
        cells = rng.uniform(-1.6, 1.6, (40, 2)) + np.array([pose.x, pose.y])
        r, c = lm.cell_of(cells)
        lm.log_odds[r, c] = lm.planner.l_max
        exclude = rng.uniform(-1.8, 1.8, (25, 2)) + np.array([pose.x, pose.y])
        pts = nav._map_points_near(pose, 1.5, exclude)
        er, ec = lm.cell_of(exclude)
        cc, ss = math.cos(pose.heading), math.sin(pose.heading)
        world = np.stack([pose.x + cc * pts[:, 0] - ss * pts[:, 1], pose.y + ss * pts[:, 0] + cc * pts[:, 1]], -1)
        got, want = set(), set()
        for rr, col in set(zip(r.tolist(), c.tolist())):
            centre = lm.cell_center(np.array([rr]), np.array([col]))[0]
            if np.any(np.hypot(*(world - centre).T) < 1e-6):  # its centre is among the guard points
                got.add((rr, col))
            if math.dist(centre, (pose.x, pose.y)) > 1.5:
                continue
            if any(abs(rr - a) <= 1 and abs(col - b) <= 1 for a, b in zip(er.tolist(), ec.tolist())):
                continue
            want.add((rr, col))
        assert len(want) > 3  # the draw leaves some cells guarding
        assert got == want, trial


def test_guard_points_kept_between_frames_are_those_a_fresh_search_finds() -> None:
    """The guard cells found at one pose are reused while the chair moves a little and nothing else
    changes: at every pose along a drive (across the reuse margin) the points equal a fresh search's, in order."""
    rng = np.random.default_rng(8)
    nav = PlanningNavigator(PARAMS)
    pose = Pose(0.0, 0.0, 0.0)
    nav.step(Observation.empty(0.0), pose, (4.0, 0.0), 0.0)
    lm = nav.local_map
    r, c = lm.cell_of(rng.uniform(-2.5, 2.5, (60, 2)))
    lm.log_odds[r, c] = lm.planner.l_max
    lm.version += 1
    exclude = rng.uniform(-2.0, 2.0, (30, 2))
    reused = 0
    for k in range(40):
        pose = Pose(0.03 * k, 0.01 * k, 0.05 * k)
        before = nav._guard_memo
        got = nav._map_points_near(pose, 1.5, exclude)
        reused += nav._guard_memo is before
        nav._guard_memo = None
        assert np.array_equal(got, nav._map_points_near(pose, 1.5, exclude)), k
    assert 20 < reused < 40  # the memo was used, and renewed as the chair moved on
