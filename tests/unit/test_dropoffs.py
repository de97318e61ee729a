"""Drop-offs (issue 15): the [[dropoffs]] format, the simulated Kinect seeing into a pit, the fall
judged on the body's footprint, and perception marking the edge of a simulated kerb and stair."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wcnav_core.config import Params, SensorParams
from wcnav_core.geometry import body_corners
from wcnav_core.perception.pipeline import Perception, PerceptionSettings
from wcnav_core.scenario import Dropoff, Room, Scenario, ScenarioError, Target, loads_scenario, scenario_to_toml
from wcnav_core.sim.collision import dropoff_distances, swept_fall
from wcnav_core.sim.kinect import SimulatedKinect
from wcnav_core.sim.world import World
from wcnav_core.types import Pose

BASE = """\
[start]
x = 0.0
y = 0.0
heading_deg = 0

[target]
x = 4.0
y = 0.0
"""

KERB = """
[[dropoffs]]
kind = "box"
center = [2.0, 0.5]
size = [1.2, 3.0]
yaw_deg = 0
depth = 0.18
"""


def world_with(*dropoffs: Dropoff, room: Room | None = None) -> World:
    return World(Scenario("t", "", 60.0, Pose(-10.0, -10.0, 0.0), Target(10.0, 10.0), room, (), dropoffs=dropoffs))


# --------------------------------------------------------------------------- the format


def test_the_issues_example_parses_and_round_trips() -> None:
    s = loads_scenario(BASE + KERB + '\n[[dropoffs]]\nkind = "cylinder"\ncenter = [3.0, -1.5]\nradius = 0.4\ndepth = 1.5\n')
    box, cyl = s.dropoffs
    assert box == Dropoff("box", (2.0, 0.5), 0.18, size=(1.2, 3.0))
    assert cyl == Dropoff("cylinder", (3.0, -1.5), 1.5, radius=0.4)
    assert loads_scenario(scenario_to_toml(s)) == s
    assert "0.18 m drop-off" in box.describe()


@pytest.mark.parametrize(
    "block, key, words",
    [
        ('kind = "sphere"\ncenter = [2.0, 0.5]\nradius = 0.3\ndepth = 0.2', "dropoffs[0].kind", "unknown kind"),
        ('kind = "box"\ncenter = [2.0, 0.5]\nsize = [1.0, 1.0]', "dropoffs[0].depth", "missing"),
        ('kind = "box"\ncenter = [2.0, 0.5]\nsize = [1.0, 1.0]\ndepth = -0.1', "dropoffs[0].depth", "greater than 0"),
        ('kind = "box"\ncenter = [2.0, 0.5]\nsize = [1.0, 1.0, 1.0]\ndepth = 0.1', "dropoffs[0].size", "2 numbers"),
        ('kind = "box"\ncenter = [2.0, 0.5, 0.0]\nsize = [1.0, 1.0]\ndepth = 0.1', "dropoffs[0].center", "2 numbers"),
        ('kind = "cylinder"\ncenter = [2.0, 0.5]\nradius = 0.3\nyaw_deg = 10\ndepth = 0.1', "dropoffs[0].yaw_deg", "unknown key"),
        ('kind = "cylinder"\ncenter = [2.0, 0.5]\nsize = [1.0, 1.0]\ndepth = 0.1', "dropoffs[0].size", "unknown key"),
        ('kind = "box"\ncenter = [2.0, 0.5]\nsize = [0.0, 1.0]\ndepth = 0.1', "dropoffs[0].size[0]", "greater than 0"),
        ('center = [2.0, 0.5]\nsize = [1.0, 1.0]\ndepth = 0.1', "dropoffs[0].kind", "missing"),
    ],
)
def test_a_bad_region_is_one_line_naming_the_key(block: str, key: str, words: str) -> None:
    with pytest.raises(ScenarioError) as e:
        loads_scenario(BASE + "\n[[dropoffs]]\n" + block + "\n", source="w.toml")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"w.toml: {key}: ") and words in msg


def test_dropoffs_must_be_an_array_of_tables() -> None:
    with pytest.raises(ScenarioError, match=r"^w.toml: dropoffs: expected an array of tables"):
        loads_scenario("dropoffs = 3\n" + BASE, source="w.toml")


def test_the_start_body_must_be_over_the_floor() -> None:
    # the axle point is on the floor, but the footrest (0.5 m ahead of the axle) is over the hole
    hole = '\n[[dropoffs]]\nkind = "box"\ncenter = [0.8, 0.0]\nsize = [0.4, 2.0]\ndepth = 0.2\n'
    with pytest.raises(ScenarioError, match=r"^w.toml: start: the chair's body at the start pose is over dropoffs\[0\]"):
        loads_scenario(BASE + hole, source="w.toml")
    # the same hole behind a chair facing away is fine: nothing of the body is over it
    loads_scenario(BASE.replace("heading_deg = 0", "heading_deg = 180").replace("x = 4.0", "x = -3.0") + hole)


def test_the_target_must_be_clear_of_a_region_by_the_bodys_inner_disc() -> None:
    near = '\n[[dropoffs]]\nkind = "cylinder"\ncenter = [4.0, 0.4]\nradius = 0.3\ndepth = 0.2\n'
    with pytest.raises(ScenarioError, match=r"^w.toml: target: lies inside or within 0.\d+ m of dropoffs\[0\]"):
        loads_scenario(BASE + near, source="w.toml")
    loads_scenario(BASE + near.replace("[4.0, 0.4]", "[4.0, 1.2]"))  # 0.9 m off: reachable


def test_a_region_may_touch_the_room_walls() -> None:
    s = loads_scenario(BASE + "[room]\nbounds = [-1.0, -2.0, 5.0, 2.0]\n" + KERB.replace("[2.0, 0.5]", "[2.0, 1.0]").replace("[1.2, 3.0]", "[1.2, 2.0]"))
    assert s.dropoffs[0].center == (2.0, 1.0)


# --------------------------------------------------------------------------- the world's rays


def test_a_ray_into_a_pit_hits_its_lower_floor_or_its_side() -> None:
    w = world_with(Dropoff("box", (2.0, 0.0), 0.5, size=(1.0, 2.0)))  # x 1.5..2.5, y -1..1, 0.5 m deep
    down = np.array([[0.0, 0.0, -1.0]])
    assert w.raycast(np.array([2.0, 0.0, 1.0]), down)[0] == pytest.approx(1.5)  # 1 m to the rim + 0.5 m
    assert w.raycast(np.array([0.0, 0.0, 1.0]), down)[0] == pytest.approx(1.0)  # beside it: the floor
    # 45 degrees down: through the opening at x = 1.6, on to the lower floor at x = 2.1 (s = 1.5)
    assert w.raycast(np.array([0.6, 0.0, 1.0]), np.array([[1.0, 0.0, -1.0]]))[0] == pytest.approx(1.5)
    # flatter: through the opening at x = 1.6 (s = 1), the far side x = 2.5 at s = 3.5 / 2.6 (z = -0.35)
    s = w.raycast(np.array([-1.0, 0.0, 1.0]), np.array([[2.6, 0.0, -1.0]]))[0]
    assert s == pytest.approx(3.5 / 2.6)
    # flatter still: the floor crossing (x = 3.5) lies beyond the pit, which the ray passed over
    assert w.raycast(np.array([-0.5, 0.0, 2.0]), np.array([[2.0, 0.0, -1.0]]))[0] == pytest.approx(2.0)
    # one origin per ray, as for a batch of sensors
    both = w.raycast(np.array([[2.0, 0.0, 1.0], [0.0, 0.0, 1.0]]), np.array([[0.0, 0.0, -1.0]] * 2))
    np.testing.assert_allclose(both, [1.5, 1.0])
    # out of range: nothing
    assert w.raycast(np.array([2.0, 0.0, 1.0]), down, max_range=1.2)[0] == math.inf


def test_a_cylinder_pit_and_a_turned_box() -> None:
    w = world_with(Dropoff("cylinder", (0.0, 0.0), 1.0, radius=0.5), Dropoff("box", (3.0, 0.0), 0.3, size=(2.0, 0.4), yaw_deg=90.0))
    assert w.raycast(np.array([0.2, 0.2, 0.5]), np.array([[0.0, 0.0, -1.0]]))[0] == pytest.approx(1.5)
    # 45 degrees down along +x: in at x = 0.2 (s = 0.5), the side (r 0.5) at s = 0.8, z = -0.3 (above -1)
    assert w.raycast(np.array([-0.3, 0.0, 0.5]), np.array([[1.0, 0.0, -1.0]]))[0] == pytest.approx(0.8)
    # the turned box is 0.4 m along x and 2 m along y: (3, 0.9) is over it, (3.4, 0) is not
    assert w.raycast(np.array([3.0, 0.9, 1.0]), np.array([[0.0, 0.0, -1.0]]))[0] == pytest.approx(1.3)
    assert w.raycast(np.array([3.4, 0.0, 1.0]), np.array([[0.0, 0.0, -1.0]]))[0] == pytest.approx(1.0)


@pytest.mark.parametrize("heading", [0.0, 0.6, -2.0])
def test_the_kinect_agrees_with_the_worlds_raycast_into_pits(heading: float) -> None:
    sensor = SensorParams(noise=False)
    pits = (
        Dropoff("box", (1.8, 0.3), 0.18, size=(0.9, 2.5), yaw_deg=20.0),
        Dropoff("cylinder", (2.6, -0.9), 1.2, radius=0.5),
        Dropoff("box", (-1.5, 1.0), 2.0, size=(1.0, 1.0)),
    )
    w = world_with(*pits, room=Room((-3.0, -3.0, 4.0, 3.0)))
    k = SimulatedKinect(w, sensor, 160, 120)
    pose = Pose(0.1, -0.2, heading)
    fast = k.true_depth(pose, 0.0)
    origin, _ = k.camera_pose(pose)
    c, s = math.cos(heading), math.sin(heading)
    dirs = np.stack([c * k._dx - s * k._dy, s * k._dx + c * k._dy, k._dz], -1).reshape(-1, 3).astype(float)
    ref = w.raycast(origin, dirs).reshape(fast.shape)
    in_range = ref <= sensor.max_range
    np.testing.assert_allclose(fast[in_range], ref[in_range], rtol=1e-4, atol=1e-4)
    assert np.all(fast[~in_range] > sensor.max_range)


def test_the_kinect_sees_the_lower_floor_and_drops_pixels_at_the_edge() -> None:
    pose = Pose(0.0, 0.0, 0.0)
    pit = world_with(Dropoff("box", (2.5, 0.0), 1.0, size=(1.0, 4.0)))
    flat_depth = SimulatedKinect(world_with(), SensorParams(noise=False), 160, 120).true_depth(pose, 0.0)
    pit_depth = SimulatedKinect(pit, SensorParams(noise=False), 160, 120).true_depth(pose, 0.0)
    assert np.count_nonzero(pit_depth > flat_depth + 1e-3) > 100  # the pit's pixels see past the floor
    assert np.all(pit_depth >= flat_depth - 1e-6)
    # the near rim is a depth edge: with noise on, pixels beyond it drop out; a flat floor loses none
    lost = []
    for world in (world_with(), pit):
        f = SimulatedKinect(world, SensorParams(), 160, 120, np.random.default_rng(3)).render(pose, 0.0)
        seen = (flat_depth >= 0.6) & (flat_depth <= 3.5) & (pit_depth <= 3.5)
        lost.append(int(np.count_nonzero(np.isnan(f.depth) & seen)))
    assert lost[0] == 0 and lost[1] > 5


# --------------------------------------------------------------------------- the fall


def test_any_part_of_the_footprint_over_a_region_is_a_fall() -> None:
    wc = Params().wheelchair
    w = world_with(Dropoff("box", (2.0, 0.0), 0.2, size=(1.0, 2.0)))
    # the front edge of the body is wc.front ahead of the axle
    assert dropoff_distances(Pose(1.5 - wc.front - 0.05, 0.0, 0.0), w, wc)[0] == pytest.approx(0.05, abs=1e-5)
    assert dropoff_distances(Pose(1.5 - wc.front + 0.01, 0.0, 0.0), w, wc)[0] == 0.0
    # beside the region, turned: only a corner over it
    pose = Pose(1.2, 1.0 + wc.width / 2 + 0.1, math.radians(-30))
    corners = body_corners(pose, wc)
    over = (np.abs(corners[:, 0] - 2.0) < 0.5) & (np.abs(corners[:, 1]) < 1.0)
    assert over.any() and dropoff_distances(pose, w, wc)[0] == 0.0


def test_a_swept_fall_finds_the_moment_the_front_crosses_the_rim() -> None:
    wc = Params().wheelchair
    w = world_with(Dropoff("cylinder", (5.0, 5.0), 0.3, radius=0.2), Dropoff("box", (2.0, 0.0), 0.2, size=(1.0, 2.0)))
    rim = 1.5 - wc.front  # the axle's x when the front reaches the rim
    a, b = Pose(rim - 0.04, 0.0, 0.0), Pose(rim + 0.04, 0.0, 0.0)
    hit = swept_fall(a, b, w, 10.0, 11.0, wc)
    assert hit is not None and hit[1] == 1
    assert hit[0] == pytest.approx(10.5, abs=0.02)
    assert swept_fall(Pose(rim - 0.3, 0.0, 0.0), Pose(rim - 0.01, 0.0, 0.0), w, 0.0, 1.0, wc) is None
    assert swept_fall(a, b, world_with(), 0.0, 1.0, wc) is None  # no drop-offs: never a fall


# --------------------------------------------------------------------------- perception on simulated pits


def _markers(world: World, settings: PerceptionSettings | None = None, seed: int = 0) -> np.ndarray:
    p = Params()
    k = SimulatedKinect(world, p.sensor, 160, 120, np.random.default_rng(seed))
    obs = Perception(p, settings=settings).fast(k.render(Pose(0.0, 0.0, 0.0), 0.0))
    return obs.points[obs.points[:, 2] == 0.0]


@pytest.mark.parametrize(
    "depth, length, width",
    # a kerb across the whole view; a stair flight's well, 1.2 m wide (a deep pit filling the whole view
    # leaves too few returns: the frame is blind, which stops the chair by the watchdog instead)
    [(0.15, 3.0, 6.0), (1.5, 1.4, 1.2)],
    ids=["kerb", "stair"],
)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_perception_marks_the_edge_of_a_simulated_kerb_and_stair(depth: float, length: float, width: float, seed: int) -> None:
    edge = 1.6  # the near rim, ahead of the chair
    world = world_with(Dropoff("box", (edge + length / 2, 0.0), depth, size=(length, width)))
    m = _markers(world, seed=seed)
    assert len(m) > 20
    assert m[:, 0].min() >= edge - 0.05, "a marker on the solid floor before the edge"
    assert np.all(np.abs(m[:, 1]) <= width / 2 + 0.05), "a marker on the solid floor beside the region"
    # along the edge: the nearest markers lie just past the rim, across the region's width in view
    first = m[m[:, 0] < edge + 0.2]
    assert len(first) > 5 and np.ptp(first[:, 1]) > min(width, 2.0) * 0.6


def test_no_markers_on_a_flat_floor_and_none_when_switched_off() -> None:
    for seed in range(3):
        assert len(_markers(world_with(), seed=seed)) == 0
    world = world_with(Dropoff("box", (3.1, 0.0), 0.5, size=(3.0, 6.0)))
    assert len(_markers(world)) > 20
    assert len(_markers(world, PerceptionSettings(dropoff_markers=False))) == 0


def test_a_hole_beside_the_way_leaves_the_floor_before_it_unmarked() -> None:
    world = world_with(Dropoff("cylinder", (2.0, 0.6), 0.4, radius=0.35))
    m = _markers(world)
    assert len(m) > 3
    assert np.all(np.hypot(m[:, 0] - 2.0, m[:, 1] - 0.6) <= 0.35 + 0.06)


def test_scenario_file_in_the_readme_parses(tmp_path: Path) -> None:
    readme = Path(__file__).resolve().parents[2] / "README.md"
    text = readme.read_text(encoding="utf-8")
    block = text[text.index("[[dropoffs]]") :]
    block = block[: block.index("```")]
    s = loads_scenario(BASE + block)
    assert s.dropoffs[0].kind in ("box", "cylinder")


# --------------------------------------------------------------------------- the simulator's verdict


def Straight():  # reads as the controller it makes
    """A controller that drives straight ahead at 0.4 m/s whatever it sees (to test the simulator's judge): a
    bare step function in its own gate, which limits it and knows no world."""
    from wcnav_core.control.contract import FunctionController
    from wcnav_core.types import Mode, WheelCommand

    return FunctionController(lambda observation, pose, target, t: WheelCommand(0.4, 0.4, Mode.FLC), Params())


def test_the_simulator_ends_a_run_over_a_drop_off_with_fell() -> None:
    from wcnav_core.sim.loop import simulate

    s = loads_scenario(BASE + '[room]\nbounds = [-1.0, -2.0, 5.0, 2.0]\n' + KERB.replace("[2.0, 0.5]", "[2.4, 0.0]"))
    wc = Params().wheelchair
    r = simulate(s, s.params(Params()), controller_factory=lambda p: Straight())
    assert r.outcome == "fell" and r.fell and r.collided
    assert r.reason.startswith("the body went over dropoffs[0], a 0.18 m drop-off") and "FELL" in r.verdict()
    rim = 2.4 - 0.6  # the region's near side
    before, last = r.samples[-2], r.samples[-1]
    assert before.x + wc.front <= rim + 1e-6 < last.x + wc.front  # it ended on the tick the front went over
    assert r.samples[0].t <= r.collision_t <= last.t
    assert r.to_json_dict()["fell"] is True and r.to_json_dict()["collided"] is True


def test_a_wall_met_before_the_edge_is_a_collision_not_a_fall() -> None:
    from wcnav_core.sim.loop import simulate

    wall = '\n[[obstacles]]\nkind = "box"\ncenter = [1.6, 0.0, 0.5]\nsize = [0.1, 3.0, 1.0]\n'
    s = loads_scenario(BASE + KERB.replace("[2.0, 0.5]", "[2.4, 0.0]") + wall)
    r = simulate(s, s.params(Params()), controller_factory=lambda p: Straight())
    assert r.outcome == "collision" and not r.fell


@pytest.mark.parametrize("seed", range(4))
def test_a_holes_markers_are_never_clustered_or_tracked(seed: int) -> None:
    # A drop-off is no object: tracked, a hole's markers made flat clusters that slid as the view changed, were
    # taken for walkers, and their cells for a walker's trail, which left the gate's guard (a front corner went
    # over the edge). Frames of a chair driving and turning beside holes of every shape and place.
    rng = np.random.default_rng(seed)
    holes = []
    for _ in range(2):
        c = (float(rng.uniform(1.5, 3.0)), float(rng.uniform(-1.0, 1.0)))
        if rng.random() < 0.5:
            holes.append(Dropoff("box", c, float(rng.uniform(0.1, 1.0)), size=(float(rng.uniform(0.4, 1.5)),
                                 float(rng.uniform(0.4, 3.0))), yaw_deg=float(rng.uniform(-40, 40))))
        else:
            holes.append(Dropoff("cylinder", c, float(rng.uniform(0.1, 1.0)), radius=float(rng.uniform(0.2, 0.6))))
    world = world_with(*holes)
    p = Params()
    k = SimulatedKinect(world, p.sensor, 160, 120, np.random.default_rng(seed))
    perception = Perception(p)
    markers = 0
    for i in range(20):
        pose = Pose(0.03 * i, 0.0, math.radians(float(rng.uniform(-35, 35))) * min(i, 10) / 10)
        obs = perception.fast(k.render(pose, 0.1 * i), pose)
        floor = obs.points[:, 2] <= 0.0
        markers += int(floor.sum())
        assert obs.labels is not None and len(obs.labels) == len(obs.points)
        assert np.all(obs.labels[floor] == -1)
        assert all(tr.centroid[2] > 0.0 for tr in obs.tracks)
    assert markers > 50
