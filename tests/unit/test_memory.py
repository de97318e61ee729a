"""Obstacle memory: points leaving the view are kept (ego-motion compensated), what the view sees
gone is cleared, expiry does not forget what the chair is next to."""

from __future__ import annotations

import math

import numpy as np

from wcnav_core.config import DvzParams, SensorParams, WheelchairParams
from wcnav_core.memory import ObstacleMemory, sensor_view
from wcnav_core.types import Pose

DV = DvzParams()
VIEW = sensor_view(SensorParams())


def test_points_leaving_the_view_are_kept_in_the_world_frame():
    m = ObstacleMemory(DV)
    pole = np.array([[2.0, 0.0, 0.5]])
    m.update(pole, Pose(0.0, 0.0, 0.0), 0.0, VIEW)
    # the chair turned 90° left: the pole is now on its right, out of the 57° view
    p = m.points_in_body_frame(Pose(0.0, 0.0, math.pi / 2), 1.0)
    assert len(p) == 1
    assert np.allclose(p[0, :2], [0.0, -2.0], atol=DV.memory_voxel)
    m.update(np.zeros((0, 3)), Pose(0.0, 0.0, math.pi / 2), 1.0, VIEW)
    assert len(m.points_in_body_frame(Pose(0.0, 0.0, math.pi / 2), 1.0)) == 1


def test_seen_gone_inside_the_view_is_cleared_and_blind_zone_is_kept():
    m = ObstacleMemory(DV)
    m.update(np.array([[2.0, 0.0, 0.5], [0.6, 0.0, 0.4]]), Pose(0.0, 0.0, 0.0), 0.0, VIEW)
    # the chair moved 0.3 m: the near point (now 0.3 m ahead) is in the blind zone, the far one in view
    pose = Pose(0.3, 0.0, 0.0)
    m.update(np.zeros((0, 3)), pose, 0.1, VIEW)
    left = m.points_in_body_frame(pose, 0.1)
    assert len(left) == 1 and left[0, 0] < 0.5


def test_expiry_forgets_far_points_but_not_the_door_post_beside_a_stopped_chair():
    m = ObstacleMemory(DV, WheelchairParams())
    post = np.array([[0.2, 0.45, 0.5]])  # 0.125 m beside the body
    far_side = np.array([[0.0, 2.0, 0.5]])  # beside, out of view, far from the body
    pose = Pose(0.0, 0.0, 0.0)
    m.update(np.concatenate([post, far_side]), pose, 0.0, VIEW)
    for k in range(1, 200):  # 10 s stopped, nothing seen
        m.update(np.zeros((0, 3)), pose, 0.05 * k, VIEW)
    kept = m.points_in_body_frame(pose, 10.0)
    assert len(kept) == 1 and abs(kept[0, 1] - 0.45) < DV.memory_voxel
    # what expiry forgot is known to be forgotten (the points left are not the whole of what stood there) ...
    (fx, fy), = m.forgotten_xy()
    assert abs(fx - 0.0) < DV.memory_voxel and abs(fy - 2.0) < DV.memory_voxel
    # ... until a frame sees that place: turned to face it, nothing there
    m.update(np.zeros((0, 3)), Pose(0.0, 0.0, math.pi / 2), 10.1, VIEW)
    assert len(m.forgotten_xy()) == 0


def test_a_forgotten_place_hidden_behind_a_nearer_return_stays_forgotten():
    from wcnav_core.memory import sensor_occlusion

    s = SensorParams()
    m = ObstacleMemory(DV, WheelchairParams())
    m.update(np.array([[0.0, 2.5, 0.6]]), Pose(0.0, 0.0, 0.0), 0.0, VIEW)  # beside, out of view
    m.update(np.zeros((0, 3)), Pose(0.0, 0.0, 0.0), DV.memory_s + 0.5, VIEW)
    assert len(m.forgotten_xy()) == 1
    facing = Pose(0.0, 0.0, math.pi / 2)  # turned to it: a person 1 m ahead stands in front of that place
    person = np.column_stack([np.full(40, 1.0), np.linspace(-0.2, 0.2, 40), np.linspace(0.2, 1.4, 40)])
    m.update(person, facing, DV.memory_s + 0.6, sensor_view(s), None, sensor_occlusion(s))
    assert len(m.forgotten_xy()) == 1
    m.update(np.zeros((0, 3)), facing, DV.memory_s + 0.7, sensor_view(s), None, sensor_occlusion(s))
    assert len(m.forgotten_xy()) == 0


def test_voxels_deduplicate_and_refresh():
    m = ObstacleMemory(DV)
    pts = np.array([[1.0, 2.0, 0.5]]) + np.random.default_rng(0).uniform(0, 0.01, (50, 3))
    m.update(pts, Pose(0.0, 0.0, 0.0), 0.0, None)
    m.update(pts, Pose(0.0, 0.0, 0.0), 1.0, None)
    assert len(m) <= 8 and m.stamps.min() == 1.0


def test_each_voxel_keeps_the_point_nearest_the_chair():
    m = ObstacleMemory(DV)
    # two points in one 5 cm voxel, 2 cm apart along the line of sight
    m.update(np.array([[1.04, 0.01, 0.51], [1.01, 0.01, 0.51]]), Pose(0.0, 0.0, 0.0), 0.0, None)
    assert len(m) == 1 and np.isclose(m.points[0, 0], 1.01)


def test_seen_area_knows_the_view_and_the_body_but_not_the_sides():
    from wcnav_core.memory import SeenArea

    wc = WheelchairParams()
    seen = SeenArea(SensorParams(), wc)
    seen.update(Pose(0.0, 0.0, 0.0), new_frame=True)
    assert seen.all_known(np.array([[2.5, 0.0], [3.5, 0.5], [0.0, 0.0]]))  # the view, the body
    assert not seen.all_known(np.array([[0.5, 2.0]]))  # beside the chair, never in view
    assert not seen.all_known(np.array([[-2.0, 0.0]]))  # behind it
    # after turning 90° left and a new frame, the side is known too; it stays known
    seen.update(Pose(0.0, 0.0, math.pi / 2), new_frame=True)
    seen.update(Pose(0.0, 0.0, 0.0), new_frame=False)
    assert seen.all_known(np.array([[0.5, 2.0], [2.5, 0.0]]))


def test_a_small_body_under_a_high_kinect_may_drive_off_from_its_start():
    # A Jackal-sized body (front 0.25 m ahead of the axle) under the default 0.9 m mount: the floor
    # between its front and the nearest floor in view is never seen from the start pose; the start
    # is clear, so straight ahead must be known ground, or the chair could never move.
    from wcnav_core.config import Params
    from wcnav_core.memory import SeenArea
    from wcnav_core.types import Pose

    p = Params().with_sections({"wheelchair": {"length": 0.508, "width": 0.43, "height": 0.5,
                                               "axle_from_rear": 0.254, "wheelbase": 0.376}})
    area = SeenArea(p.sensor, p.wheelchair)
    area.update(Pose(0.0, 0.0, 0.0), new_frame=True)
    xs = np.arange(p.wheelchair.front, 1.5, 0.02)
    ahead = np.column_stack([xs, np.zeros_like(xs)])
    assert area.all_known(ahead)
    # what lies beside the body, out of the view and outside its turning circle, is still unknown
    assert not area.all_known(np.array([[0.2, 1.2]]))


def test_a_small_body_may_drive_off_in_any_heading_it_turns_to_at_its_start_but_back_over_its_start():
    # The Jackal's blind band (front 0.25 m .. nearest floor in view ~0.7 m) is unseen in every heading,
    # not only the start's: turning on the spot at the start and then driving off must find it known, except
    # where the band lies behind the start's rear edge (floor no frame saw: a drop may lie there).
    from wcnav_core.config import Params
    from wcnav_core.memory import SeenArea

    p = Params().with_sections({"wheelchair": {"length": 0.508, "width": 0.43, "height": 0.5,
                                               "axle_from_rear": 0.254, "wheelbase": 0.376}})
    wc = p.wheelchair
    area = SeenArea(p.sensor, wc)
    area.update(Pose(0.0, 0.0, 0.0), new_frame=True)
    for heading in np.radians([40.0, 90.0, -90.0]):
        xs = np.arange(wc.front, 0.7, 0.02)
        c, s = math.cos(heading), math.sin(heading)
        for y in (-0.5 * wc.width, 0.0, 0.5 * wc.width):  # the body's width along that heading
            assert area.all_known(np.column_stack([c * xs - s * y, s * xs + c * y]))
    assert not area.all_known(np.array([[0.0, 1.2]]))  # farther off beside the start: still unknown
    # turned round, the band ahead lies behind the start's rear edge: unknown (one cell of rounding aside)
    xs = np.arange(wc.front, 0.7, 0.02)
    behind = np.column_stack([-xs, np.zeros_like(xs)])
    assert not area.all_known(behind[xs > wc.axle_from_rear + area.cell])


def test_the_floor_behind_the_start_is_not_known_but_the_turning_circle_ahead_of_it_is():
    # Issue 15's blind band: a chair set down with its back to a drop has never seen the floor behind its rear
    # edge; backing off there, or turning round and driving off, must find it unknown. The circle a turn on the
    # spot sweeps ahead of the rear edge is the start's (a turn towards a target beside the chair is possible).
    from wcnav_core.memory import SeenArea

    wc = WheelchairParams()
    for heading in (0.0, 1.0, -2.5):
        area = SeenArea(SensorParams(), wc)
        c, s = math.cos(heading), math.sin(heading)

        def world(x: float, y: float, c: float = c, s: float = s) -> np.ndarray:
            return np.array([[x * c - y * s, x * s + y * c]])

        area.update(Pose(0.0, 0.0, heading), new_frame=False)
        for x in (wc.axle_from_rear + area.cell + 0.01, 0.6, 0.85):  # behind the rear edge: unknown
            assert not area.all_known(world(-x, 0.0))
            assert not area.all_known(world(-x, 0.3))
            # and doubted (a turn on the spot must not sweep it either), unlike the unknown floor farther out
            assert area.any_doubted(world(-x, 0.0)) and area.any_doubted(world(-x, 0.3))
        assert not area.any_doubted(world(-2.0, 0.0)) and not area.any_doubted(world(0.0, 1.5))
        # beside the chair and ahead of its rear edge, within the turning circle: known
        r = math.hypot(wc.front, 0.5 * wc.width)
        for a in np.radians([30.0, 60.0, 90.0, 100.0, -90.0]):
            if r * math.cos(a) >= -wc.axle_from_rear:
                assert area.all_known(world(r * math.cos(a), r * math.sin(a)))
                assert not area.any_doubted(world(r * math.cos(a), r * math.sin(a)))


def test_the_start_disc_of_a_chair_whose_front_reaches_the_seen_floor_is_its_turning_circle():
    from wcnav_core.config import Params
    from wcnav_core.memory import SeenArea

    p = Params()
    wc = p.wheelchair
    area = SeenArea(p.sensor, wc)
    r_turn = math.hypot(max(wc.front, wc.axle_from_rear), 0.5 * wc.width) + 0.1
    assert np.hypot(area._disc[:, 0], area._disc[:, 1]).max() <= r_turn + 1e-9


def test_the_blind_cone_is_what_stands_in_front_of_the_sensor_nearer_than_its_minimum_range():
    from wcnav_core.memory import sensor_blind_cone

    s = SensorParams()
    cone = sensor_blind_cone(s, beyond_m=0.25)
    mx = s.mount_x
    pts = np.array([
        [mx + 0.3, 0.0, 0.4],  # 0.3 m straight ahead: in
        [mx + 0.6, 0.1, 0.2],  # 0.61 m ahead, within min range + 0.25: in
        [mx + 1.0, 0.0, 0.4],  # 1 m ahead: measurable, out
        [mx + 0.05, 0.3, 0.4],  # near but beside (80° off the axis): out of the view, out
        [mx - 0.3, 0.0, 0.4],  # behind the sensor: out
    ])
    assert cone(pts).tolist() == [True, True, False, False, False]
    assert sensor_blind_cone(s)(pts[1:2]).tolist() == [False]  # without the extra reach, 0.61 m is measurable


def test_world_frame_points_are_the_body_frame_ones_moved_back():
    """points_in_world_frame keeps the same points as points_in_body_frame (expired ones only next to the
    body), in the world frame: with some fresh, some expired next to the body and some expired far away."""
    from wcnav_core.memory import body_to_world

    m = ObstacleMemory(DV, WheelchairParams())
    pose0 = Pose(0.0, 0.0, 0.0)
    m.update(np.array([[0.2, 0.45, 0.5], [0.0, 2.0, 0.5], [2.5, -1.0, 0.3]]), pose0, 0.0, None)
    m.update(np.array([[1.5, 0.3, 0.6]]), pose0, DV.memory_s, None)
    pose = Pose(0.05, 0.02, 0.1)
    for t in (0.5, DV.memory_s + 0.5):
        body = m.points_in_body_frame(pose, t)
        world = m.points_in_world_frame(pose, t)
        assert len(world) == len(body) == (4 if t < DV.memory_s else 2)
        assert np.allclose(np.sort(world, axis=0), np.sort(body_to_world(body, pose), axis=0))


def _box_face(x: float, y0: float, y1: float, z0: float = 0.3, z1: float = 1.0, step: float = 0.04) -> np.ndarray:
    """Points of a face across the view at ``x`` [m] (wheelchair frame) from ``y0`` to ``y1``."""
    ys, zs = np.meshgrid(np.arange(y0, y1 + 1e-9, step), np.arange(z0, z1 + 1e-9, step))
    return np.column_stack([np.full(ys.size, x), ys.ravel(), zs.ravel()])


def test_a_person_stepping_in_front_of_a_remembered_box_does_not_erase_it():
    # Issue 13: "seen free" needs a return from beyond the remembered point. A box 3 m ahead is remembered;
    # then a frame shows only a person 1.5 m ahead, in front of it: the box is hidden, not seen gone.
    from wcnav_core.memory import sensor_occlusion

    s = SensorParams()
    visible, occluded = sensor_view(s), sensor_occlusion(s)
    box = _box_face(3.0, -0.3, 0.3)
    pose = Pose(0.0, 0.0, 0.0)
    m = ObstacleMemory(DV)
    m.update(box, pose, 0.0, visible, None, occluded)
    n_box = len(m)
    assert n_box > 0
    person = _box_face(1.5, -0.25, 0.25, z0=0.2, z1=1.4)  # wider in the image than the box behind it
    m.update(person, pose, 0.1, visible, None, occluded)
    behind = m.points[m.points[:, 0] > 2.5]
    assert len(behind) >= 0.9 * n_box  # the box is all still there (a block at the person's edge may see past)
    # without the occlusion test (the old rule) the person's frame erased the box
    m2 = ObstacleMemory(DV)
    m2.update(box, pose, 0.0, visible)
    m2.update(person, pose, 0.1, visible)
    assert not np.any(m2.points[:, 0] > 2.5)


def test_a_box_seen_gone_with_nothing_in_front_is_cleared_and_a_person_beside_it_hides_only_their_part():
    from wcnav_core.memory import sensor_occlusion

    s = SensorParams()
    visible, occluded = sensor_view(s), sensor_occlusion(s)
    pose = Pose(0.0, 0.0, 0.0)
    box = _box_face(3.0, -0.6, 0.6)
    m = ObstacleMemory(DV)
    m.update(box, pose, 0.0, visible, None, occluded)
    m.update(np.zeros((0, 3)), pose, 0.1, visible, None, occluded)  # nothing there any more: seen free
    assert len(m) == 0
    # a person 1.5 m ahead on the left covers the box's left end only: the rest, seen free, goes
    m.update(box, pose, 0.2, visible, None, occluded)
    person = _box_face(1.5, 0.25, 0.55, z0=0.2, z1=1.4)
    m.update(person, pose, 0.3, visible, None, occluded)
    behind = m.points[m.points[:, 0] > 2.5]
    assert len(behind) > 0 and behind[:, 1].min() > 0.2  # only the part behind the person is kept
    # drop-off markers (z = 0) are no returns: they hide nothing
    m.update(box, pose, 0.4, visible, None, occluded)
    markers = np.column_stack([np.full(50, 1.8), np.linspace(-0.6, 0.6, 50), np.zeros(50)])
    m.update(markers, pose, 0.5, visible, None, occluded)
    assert not np.any(m.points[:, 0] > 2.5)


def test_the_doubt_behind_the_start_is_lifted_where_a_frame_sees_that_floor():
    # Once the chair has turned round at a distance and its view covers the floor behind the start, a turn
    # there is judged like any other; before that frame it stays doubted.
    from wcnav_core.memory import SeenArea

    wc = WheelchairParams()
    area = SeenArea(SensorParams(), wc)
    area.update(Pose(0.0, 0.0, 0.0), new_frame=True)
    behind = np.array([[-wc.axle_from_rear - 0.25, 0.0]])
    assert area.any_doubted(behind)
    area.update(Pose(1.5, 0.0, math.pi), new_frame=False)  # turned round 1.5 m on, no frame yet
    assert area.any_doubted(behind)
    area.update(Pose(1.5, 0.0, math.pi), new_frame=True)
    assert not area.any_doubted(behind) and area.all_known(behind)
def _floor_view_near_edge(sensor: SensorParams, y: float = 0.0) -> float:
    """The nearest distance ahead of the axle [m] at which the sensor sees the floor itself (z = 0) at ``y``."""
    xs = np.arange(0.0, 4.0, 0.01)
    seen = sensor_view(sensor)(np.column_stack([xs, np.full_like(xs, y), np.zeros_like(xs)]))
    return float(xs[np.argmax(seen)])


def test_the_floor_behind_the_start_is_doubted_until_the_floor_itself_is_seen_there():
    # Doubted, not only unknown: a turn on the spot must not sweep it either. A frame that sees only the columns
    # above that floor (nearer than the floor's own view) does not lift the doubt; one that sees the floor does.
    from wcnav_core.memory import SeenArea

    s, wc = SensorParams(), WheelchairParams()
    area = SeenArea(s, wc)
    area.update(Pose(0.0, 0.0, 0.0), new_frame=True)
    behind = np.array([[-wc.axle_from_rear - 0.25, 0.0]])
    assert area.any_doubted(behind) and not area.all_known(behind)
    assert not area.any_doubted(np.array([[0.3, 0.0], [1.5, 0.0], [0.2, 0.6]]))  # the body, the view, the side
    # turned round at a distance where that floor is in view only at column height (0.3 m up)
    near = _floor_view_near_edge(s)
    col = sensor_view(s)
    d = next(d for d in np.arange(0.3, near, 0.01) if col(np.array([[d, 0.0, 0.3]]))[0])
    x = behind[0, 0] + d
    area.update(Pose(x, 0.0, math.pi), new_frame=True)
    assert area.any_doubted(behind)
    area.update(Pose(behind[0, 0] + near + 0.3, 0.0, math.pi), new_frame=True)  # the floor itself in view
    assert not area.any_doubted(behind) and area.all_known(behind)


def test_a_drop_off_first_seen_at_the_near_edge_of_the_floor_view_doubts_the_floor_towards_the_chair():
    # The sensor sees the floor only from about a metre out: a hole whose first markers lie at that edge may
    # reach nearer, over floor seen only at column height. The body's footprint is never doubted; a marker
    # with floor in view just before it casts no doubt.
    from wcnav_core.memory import SeenArea

    s, wc = SensorParams(), WheelchairParams()
    edge = _floor_view_near_edge(s)
    area = SeenArea(s, wc)
    area.update(Pose(0.0, 0.0, 0.0), new_frame=True)
    between = np.array([[0.5 * (wc.front + edge), 0.0]])
    assert area.all_known(between) and not area.any_doubted(between)
    far = SeenArea(s, wc)
    far.update(Pose(0.0, 0.0, 0.0), new_frame=True, dropoffs=np.array([[edge + 0.8, 0.0, 0.0]]))
    assert far.all_known(between) and not far.any_doubted(between)
    area.update(Pose(0.0, 0.0, 0.0), new_frame=True, dropoffs=np.array([[edge + 0.03, 0.0, 0.0]]))
    assert area.any_doubted(between) and not area.all_known(between)
    assert not area.any_doubted(np.array([[0.3, 0.0], [wc.front - 0.12, 0.0]]))  # under the body
    # the floor beyond the marker is not the marker's business
    assert not area.any_doubted(np.array([[edge + 0.5, 0.0]]))


def test_a_drop_off_met_head_on_casts_no_doubt_on_the_floor_seen_at_floor_level_before_it():
    # Driving straight at a kerb, the floor before its edge was in the floor's own view from farther back: it
    # is proved there, and the edge's markers, now at the near edge of the view, doubt none of it.
    from wcnav_core.memory import SeenArea

    s, wc = SensorParams(), WheelchairParams()
    edge = _floor_view_near_edge(s)
    between = np.array([[0.5 * (wc.front + edge), 0.0]])
    area = SeenArea(s, wc)
    for k in range(11):  # from 1 m back, a frame every 10 cm, the floor ahead clear
        area.update(Pose(-1.0 + 0.1 * k, 0.0, 0.0), new_frame=True, dropoffs=np.zeros((0, 3)))
    area.update(Pose(0.0, 0.0, 0.0), new_frame=True, dropoffs=np.array([[edge + 0.03, 0.0, 0.0]]))
    assert area.all_known(between) and not area.any_doubted(between)


def test_floor_behind_what_a_frame_saw_is_hidden_until_a_frame_shows_it_or_the_body_stands_on_it():
    from wcnav_core.config import Params
    from wcnav_core.memory import SEEN_OCCLUSION_GAP_M, SeenArea, sensor_occlusion

    p = Params()
    area = SeenArea(p.sensor, p.wheelchair)
    hides = sensor_occlusion(p.sensor, SEEN_OCCLUSION_GAP_M)
    # a box face 2.5 m ahead, 0.6 m wide, 1 m high (its points as a frame gives them, wheelchair frame)
    ys, zs = np.meshgrid(np.linspace(-0.3, 0.3, 25), np.linspace(0.05, 1.0, 30))
    face = np.column_stack([np.full(ys.size, 2.5), ys.ravel(), zs.ravel()])
    start = Pose(0.0, 0.0, 0.0)
    area.update(start, True, None, face, hides)

    def hidden_at(x: float, y: float) -> bool:
        i, j, _ = area._index(np.array([[x, y]]))
        return bool(area.hidden[i[0], j[0]])

    assert hidden_at(3.0, 0.0) and hidden_at(3.4, 0.05)  # behind the face
    assert not hidden_at(2.0, 0.0) and not hidden_at(3.0, 1.0)  # before it, and beside its shadow
    assert area.any_doubted(np.array([[3.0, 0.0]]))  # a turn on the spot may not sweep it
    # a frame from elsewhere that shows the place (nothing in front of it now) lifts it
    area.update(Pose(3.0, -2.0, math.pi / 2), True, None, np.zeros((0, 3)), hides)
    assert not hidden_at(3.0, 0.0)
    # ... and so does the body standing there
    area.update(start, True, None, face, hides)
    assert hidden_at(3.2, 0.0)
    area.update(Pose(3.2, 0.0, 0.0), False)
    assert not hidden_at(3.2, 0.0)
