"""Scenario files: parsing, every malformed case a user can make, round trip, the built-in paper worlds."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from wcnav_core.config import ConfigError, Params
from wcnav_core.scenario import (
    Obstacle,
    ScenarioError,
    builtin_scenarios,
    load_scenario,
    loads_scenario,
    point_on_shuttle,
    scenario_to_toml,
)
from wcnav_core.sim.collision import body_solid_distances

GOOD = """\
version = 1
name = "demo"
description = "a demo"
duration_s = 30

[start]
x = -2.5
y = 2.5
heading_deg = -45

[target]
x = 2.5
y = -2.5
tolerance_m = 0.2

[room]
bounds = [-4.0, -4.0, 4.0, 4.0]
height = 2.5

[[obstacles]]
kind = "box"
center = [0.0, 0.2, 0.4]
size = [0.6, 0.6, 0.8]
yaw_deg = 30

[[obstacles]]
kind = "cylinder"
center = [1.0, -1.2, 0.5]
radius = 0.25
height = 1.0

[[obstacles]]
kind = "sphere"
center = [-1.0, 0.5, 0.15]
radius = 0.15
velocity = [0.0, -0.3, 0.0]

[[obstacles]]
kind = "box"
center = [0.0, 1.0, 1.45]
size = [0.5, 0.5, 0.5]
waypoints = [[0.0, 1.0], [0.0, -1.0]]
speed = 0.4
yields = true

[wheelchair]
width = 0.70
"""


def write(tmp_path: Path, text: str, name: str = "world.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_good_file_parses_into_typed_objects(tmp_path: Path) -> None:
    s = load_scenario(write(tmp_path, GOOD))
    assert s.name == "demo" and s.description == "a demo" and s.duration_s == 30.0
    assert (s.start.x, s.start.y) == (-2.5, 2.5)
    assert s.start.heading == pytest.approx(math.radians(-45))
    assert (s.target.x, s.target.y, s.target.tolerance_m) == (2.5, -2.5, 0.2)
    assert s.room is not None and s.room.bounds == (-4.0, -4.0, 4.0, 4.0)
    assert [o.kind for o in s.obstacles] == ["box", "cylinder", "sphere", "box"]
    assert s.obstacles[0].yaw_deg == 30.0
    assert s.obstacles[2].velocity == (0.0, -0.3, 0.0)
    assert s.obstacles[3].waypoints == ((0.0, 1.0), (0.0, -1.0)) and s.obstacles[3].speed == 0.4
    assert s.obstacles[3].yields and not s.obstacles[2].yields
    assert s.overrides == {"wheelchair": {"width": 0.70}}
    assert s.params().wheelchair.width == 0.70
    assert s.params(Params().with_value("wheelchair.length", 1.2)).wheelchair.length == 1.2
    assert s.source.endswith("world.toml")


def test_defaults_and_name_from_the_file_stem(tmp_path: Path) -> None:
    text = "[start]\nx = 0\ny = 0\n[target]\nx = 3\ny = 4\n"
    s = load_scenario(write(tmp_path, text, "my-room.toml"))
    assert s.name == "my-room"
    assert s.duration_s == 120.0 and s.target.tolerance_m == 0.15
    assert s.room is None and s.obstacles == ()
    assert s.start.heading == pytest.approx(math.atan2(4, 3))  # facing the target when left out


def test_walls_inner_faces_are_the_bounds() -> None:
    s = loads_scenario(GOOD)
    walls = s.room.walls()
    assert len(walls) == 4
    south, north, west, east = walls
    assert south.center[1] + south.size[1] / 2 == pytest.approx(-4.0)
    assert north.center[1] - north.size[1] / 2 == pytest.approx(4.0)
    assert west.center[0] + west.size[0] / 2 == pytest.approx(-4.0)
    assert east.center[0] - east.size[0] / 2 == pytest.approx(4.0)
    assert all(w.size[2] == 2.5 and w.z_min == 0.0 for w in walls)
    assert min(w.size[0] if i < 2 else w.size[1] for i, w in enumerate(walls)) == pytest.approx(8.0)


def test_constant_velocity_motion() -> None:
    o = loads_scenario(GOOD).obstacles[2]
    assert o.center_at(0.0) == (-1.0, 0.5, 0.15)
    assert o.center_at(2.0) == pytest.approx((-1.0, -0.1, 0.15))
    moved = o.at(2.0)
    assert not moved.is_moving and moved.center == pytest.approx((-1.0, -0.1, 0.15))


def test_waypoint_motion_goes_back_and_forth() -> None:
    o = loads_scenario(GOOD).obstacles[3]  # 2 m polyline at 0.4 m/s: 5 s a leg
    assert o.center_at(0.0)[:2] == pytest.approx((0.0, 1.0))
    assert o.center_at(2.5)[:2] == pytest.approx((0.0, 0.0))
    assert o.center_at(5.0)[:2] == pytest.approx((0.0, -1.0))
    assert o.center_at(7.5)[:2] == pytest.approx((0.0, 0.0))  # on the way back
    assert o.center_at(10.0)[:2] == pytest.approx((0.0, 1.0))
    assert o.center_at(12.5)[:2] == pytest.approx((0.0, 0.0))
    assert o.center_at(3.0)[2] == 1.45


def test_shuttle_on_a_polyline_with_a_corner() -> None:
    wps = ((0.0, 0.0), (1.0, 0.0), (1.0, 2.0))  # 3 m long
    assert point_on_shuttle(wps, 1.0, 0.5) == pytest.approx((0.5, 0.0))
    assert point_on_shuttle(wps, 1.0, 2.0) == pytest.approx((1.0, 1.0))
    assert point_on_shuttle(wps, 1.0, 3.0) == pytest.approx((1.0, 2.0))
    assert point_on_shuttle(wps, 1.0, 4.5) == pytest.approx((1.0, 0.5))
    assert point_on_shuttle(wps, 1.0, 5.5) == pytest.approx((0.5, 0.0))


def test_round_trip_keeps_everything(tmp_path: Path) -> None:
    s = load_scenario(write(tmp_path, GOOD))
    text = scenario_to_toml(s)
    again = loads_scenario(text, source=s.source)
    assert again == s
    # and the written text is a file the loader accepts by path
    assert load_scenario(write(tmp_path, text, "copy.toml")).obstacles == s.obstacles


@pytest.mark.parametrize("name", sorted(builtin_scenarios()))
def test_builtin_round_trip(name: str) -> None:
    s = load_scenario(name)
    assert loads_scenario(scenario_to_toml(s), source=s.source) == s


# (what to replace in GOOD, with what) -> (the key the message must name, a word of the problem)
BAD_CASES = [
    pytest.param(("version = 1", "version = 2"), "version", "unsupported", id="bad-version"),
    pytest.param(("version = 1", 'version = "1"'), "version", "unsupported", id="version-string"),
    pytest.param(('name = "demo"', 'colour = "red"'), "colour", "unknown key", id="unknown-top-key"),
    pytest.param(("duration_s = 30", 'duration_s = "long"'), "duration_s", "expected a number", id="duration-type"),
    pytest.param(("duration_s = 30", "duration_s = -1"), "duration_s", "greater than 0", id="duration-negative"),
    pytest.param(("duration_s = 30", "duration_s = nan"), "duration_s", "finite", id="duration-nan"),
    pytest.param(("duration_s = 30", "duration_s = inf"), "duration_s", "finite", id="duration-inf"),
    pytest.param(('name = "demo"', "name = 3"), "name", "string", id="name-type"),
    pytest.param(("[start]\nx = -2.5\n", "[start]\n"), "start.x", "missing", id="start-x-missing"),
    pytest.param(
        ("x = -2.5\ny = 2.5\nheading_deg = -45", "x = -2.5\ny = 2.5\nheading = -45"),
        "start.heading",
        "unknown key",
        id="start-unknown-key",
    ),
    pytest.param(("heading_deg = -45", "heading_deg = true"), "start.heading_deg", "number", id="heading-bool"),
    pytest.param(
        ("x = 2.5\ny = -2.5\ntolerance_m = 0.2", "x = 2.5\ntolerance_m = 0.2"),
        "target.y",
        "missing",
        id="target-y-missing",
    ),
    pytest.param(("tolerance_m = 0.2", "tolerance_m = 0"), "target.tolerance_m", "greater than 0", id="tolerance-0"),
    pytest.param(
        ("bounds = [-4.0, -4.0, 4.0, 4.0]", "bounds = [-4.0, -4.0, 4.0]"),
        "room.bounds",
        "4 numbers",
        id="bounds-length",
    ),
    pytest.param(
        ("bounds = [-4.0, -4.0, 4.0, 4.0]", "bounds = [4.0, -4.0, -4.0, 4.0]"),
        "room.bounds",
        "xmin < xmax",
        id="bounds-order",
    ),
    pytest.param(("height = 2.5", "height = -2.5"), "room.height", "greater than 0", id="room-height-negative"),
    pytest.param(('kind = "sphere"', 'kind = "cone"'), "obstacles[2].kind", "unknown kind", id="unknown-kind"),
    pytest.param(('kind = "sphere"\n', ""), "obstacles[2].kind", "missing", id="kind-missing"),
    pytest.param(
        ("size = [0.6, 0.6, 0.8]", "size = [0.6, -0.6, 0.8]"),
        "obstacles[0].size[1]",
        "greater than 0",
        id="negative-size",
    ),
    pytest.param(("size = [0.6, 0.6, 0.8]", "size = [0.6, 0.6]"), "obstacles[0].size", "3 numbers", id="size-length"),
    pytest.param(
        ("size = [0.6, 0.6, 0.8]", 'size = [0.6, "a", 0.8]'), "obstacles[0].size[1]", "number", id="size-type"
    ),
    pytest.param(("size = [0.6, 0.6, 0.8]\n", ""), "obstacles[0].size", "missing", id="size-missing"),
    pytest.param(("radius = 0.25", "radius = -0.25"), "obstacles[1].radius", "greater than 0", id="negative-radius"),
    pytest.param(
        ("radius = 0.25\nheight = 1.0", "radius = 0.25"), "obstacles[1].height", "missing", id="cylinder-height-missing"
    ),
    pytest.param(
        ("yaw_deg = 30", "yaw_deg = 30\nradius = 1"), "obstacles[0].radius", "unknown key", id="key-of-another-kind"
    ),
    pytest.param(
        ("center = [1.0, -1.2, 0.5]", "center = [1.0, -1.2, 0.1]"),
        "obstacles[1].center",
        "below the floor",
        id="below-floor",
    ),
    pytest.param(
        ("center = [1.0, -1.2, 0.5]", "center = [1.0, -1.2, nan]"), "obstacles[1].center[2]", "finite", id="center-nan"
    ),
    pytest.param(
        ("velocity = [0.0, -0.3, 0.0]", "velocity = [0.0]"), "obstacles[2].velocity", "numbers", id="velocity-length"
    ),
    pytest.param(
        ("velocity = [0.0, -0.3, 0.0]", "velocity = [0.0, -0.3, 0.0]\nwaypoints = [[-1.0, 0.5], [0, 0]]"),
        "obstacles[2].waypoints",
        "not both",
        id="velocity-and-waypoints",
    ),
    pytest.param(
        ("waypoints = [[0.0, 1.0], [0.0, -1.0]]", "waypoints = [[0.5, 1.0], [0.0, -1.0]]"),
        "obstacles[3].waypoints[0]",
        "centre",
        id="first-waypoint-not-centre",
    ),
    pytest.param(
        ("waypoints = [[0.0, 1.0], [0.0, -1.0]]", "waypoints = [[0.0, 1.0]]"),
        "obstacles[3].waypoints",
        "at least 2",
        id="one-waypoint",
    ),
    pytest.param(("speed = 0.4", "speed = 0"), "obstacles[3].speed", "greater than 0", id="speed-zero"),
    pytest.param(("speed = 0.4\n", ""), "obstacles[3].speed", "missing", id="speed-missing"),
    pytest.param(
        ("velocity = [0.0, -0.3, 0.0]", "speed = 0.3"),
        "obstacles[2].speed",
        "needs waypoints",
        id="speed-without-waypoints",
    ),
    pytest.param(("yields = true", 'yields = "yes"'), "obstacles[3].yields", "true or false", id="yields-type"),
    pytest.param(
        ("yaw_deg = 30", "yaw_deg = 30\nyields = true"),
        "obstacles[0].yields",
        "only a moving obstacle",
        id="static-yields",
    ),
    pytest.param(("width = 0.70", "width = -0.70"), "wheelchair.width", "at least", id="override-negative"),
    pytest.param(("width = 0.70", "wingspan = 2"), "wheelchair.wingspan", "unknown key", id="override-unknown"),
    pytest.param(("width = 0.70", 'width = "wide"'), "wheelchair.width", "expected a number", id="override-type"),
    pytest.param(
        ("width = 0.70", "max_wheel_speed = 3.0"), "wheelchair.max_wheel_speed", "at most", id="override-past-hard-cap"
    ),
    pytest.param(
        (
            '[[obstacles]]\nkind = "box"\ncenter = [0.0, 0.2, 0.4]',
            '[[obstacles]]\nkind = "box"\ncenter = [-2.3, 2.3, 0.4]',
        ),
        "start",
        "touches",
        id="start-footprint-in-obstacle",
    ),
    pytest.param(("x = 2.5\ny = -2.5", "x = 1.0\ny = -1.2"), "target", "obstacles[1]", id="target-in-obstacle"),
    pytest.param(("x = 2.5\ny = -2.5", "x = 1.2\ny = -1.2"), "target", "within", id="target-too-close"),
    pytest.param(("x = 2.5\ny = -2.5", "x = 5.0\ny = -2.5"), "target", "outside the room", id="target-outside-room"),
    pytest.param(("x = -2.5\ny = 2.5", "x = -3.9\ny = 2.5"), "start", "wall", id="start-in-wall"),
    # every coordinate finite and within the ±100 m the planner's local map is sized for
    pytest.param(("x = 2.5\ny = -2.5", "x = 1e308\ny = -2.5"), "target.x", "within ±100 m", id="target-1e308"),
    pytest.param(("x = 2.5\ny = -2.5", "x = 2.5\ny = -inf"), "target.y", "finite", id="target-inf"),
    pytest.param(("x = -2.5\ny = 2.5", "x = -2.5\ny = nan"), "start.y", "finite", id="start-nan"),
    pytest.param(("x = -2.5\ny = 2.5", "x = -150.0\ny = 2.5"), "start.x", "within ±100 m", id="start-far"),
    pytest.param(
        ("bounds = [-4.0, -4.0, 4.0, 4.0]", "bounds = [-4.0, -4.0, 4.0, 1e9]"),
        "room.bounds[3]",
        "within ±100 m",
        id="bounds-far",
    ),
    pytest.param(
        ("center = [1.0, -1.2, 0.5]", "center = [-1e200, -1.2, 0.5]"),
        "obstacles[1].center[0]",
        "within ±100 m",
        id="center-far",
    ),
    pytest.param(
        ("waypoints = [[0.0, 1.0], [0.0, -1.0]]", "waypoints = [[0.0, 1.0], [0.0, 1e6]]"),
        "obstacles[3].waypoints[1][1]",
        "within ±100 m",
        id="waypoint-far",
    ),
    pytest.param(
        ("size = [0.6, 0.6, 0.8]", "size = [0.6, 1e300, 0.8]"), "obstacles[0].size[1]", "at most 200 m", id="size-huge"
    ),
    pytest.param(("radius = 0.25", "radius = inf"), "obstacles[1].radius", "finite", id="radius-inf"),
    pytest.param(
        ("velocity = [0.0, -0.3, 0.0]", "velocity = [0.0, -3e8, 0.0]"),
        "obstacles[2].velocity[1]",
        "m/s",
        id="velocity-huge",
    ),
    pytest.param(("speed = 0.4", "speed = 1e20"), "obstacles[3].speed", "at most 10 m/s", id="speed-huge"),
    pytest.param(("duration_s = 30", "duration_s = 1e308"), "duration_s", "at most 3600 s", id="duration-huge"),
    pytest.param(
        ("center = [1.0, -1.2, 0.5]", "center = [1.0, -1.2, 0.498]"),
        "obstacles[1].center",
        "below the floor",
        id="below-floor-by-2mm",
    ),
]


@pytest.mark.parametrize(("edit", "key", "problem"), BAD_CASES)
def test_every_malformed_case_is_one_line_naming_file_and_key(
    tmp_path: Path, edit: tuple[str, str], key: str, problem: str
) -> None:
    old, new = edit
    assert old in GOOD, f"test edit does not apply: {old!r}"
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: "), msg
    assert f" {key}" in msg or f"{key}:" in msg, msg
    assert problem in msg, msg
    assert isinstance(info.value, ConfigError)  # the CLI maps ConfigError to exit 2


def test_obstacles_not_an_array(tmp_path: Path) -> None:
    path = write(tmp_path, "obstacles = 3\n[start]\nx = 0\ny = 0\n[target]\nx = 1\ny = 1\n")
    with pytest.raises(ScenarioError, match=r"obstacles: expected an array"):
        load_scenario(path)


def test_section_not_a_table(tmp_path: Path) -> None:
    path = write(tmp_path, "start = 3\n[target]\nx = 1\ny = 1\n")
    with pytest.raises(ScenarioError, match=r"world.toml: start: expected a table"):
        load_scenario(path)


def test_bad_toml_names_the_file(tmp_path: Path) -> None:
    path = write(tmp_path, "[start\nx = ")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: not valid TOML")
    assert "\n" not in str(info.value)


def test_missing_file_and_unknown_name() -> None:
    with pytest.raises(ScenarioError, match=r"no such built-in scenario or file \(built-ins: .*paper-static"):
        load_scenario("no-such-world")
    with pytest.raises(ScenarioError, match=r"nothere\.toml: no such file"):
        load_scenario("/tmp/definitely/nothere.toml")


def test_not_utf8(tmp_path: Path) -> None:
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00junk")
    with pytest.raises(ScenarioError, match="not a text file"):
        load_scenario(p)


def test_suspended_obstacle_over_the_start_is_allowed(tmp_path: Path) -> None:
    """An obstacle entirely above the body is not in the way: the chair may start under it."""
    text = GOOD.replace("center = [0.0, 1.0, 1.45]", "center = [0.0, 1.0, 1.45]") + ""
    text = text.replace(
        "[wheelchair]",
        '[[obstacles]]\nkind = "box"\ncenter = [-2.5, 2.5, 2.0]\nsize = [1.0, 1.0, 0.2]\n\n[wheelchair]',
    )
    s = load_scenario(write(tmp_path, text))
    assert s.obstacles[-1].z_min == pytest.approx(1.9)


PAPER = ("paper-static", "paper-suspended-sim", "paper-real-static", "paper-dynamic", "paper-suspended")


def test_the_five_paper_scenarios_are_built_in() -> None:
    names = builtin_scenarios()
    assert set(PAPER) <= set(names)
    assert all(names[n] for n in PAPER), "each has a description"


@pytest.mark.parametrize("name", PAPER)
def test_paper_scenario_sets_the_papers_heights(name: str) -> None:
    s = load_scenario(name)
    assert s.name == name and s.source == f"builtin:{name}"
    p = s.params()
    assert p.wheelchair.height == 1.0 and p.dvz.zone_height == 1.0
    assert s.room is not None and s.obstacles
    # the body at the start touches nothing
    assert (body_solid_distances(s.start, s.solids(0.0), p.wheelchair) > 0.05).all()


def test_paper_geometry_from_the_text() -> None:
    s = load_scenario("paper-static")
    assert (s.start.x, s.start.y, s.target.x, s.target.y) == (-2.5, 2.5, 2.5, -2.5)
    assert len(s.obstacles) == 3 and not any(o.is_moving for o in s.obstacles)

    real = load_scenario("paper-real-static")
    assert (real.start.x, real.start.y, real.target.x, real.target.y) == (0.0, -2.2, 0.0, 2.2)
    assert real.start.heading == pytest.approx(math.pi / 2)
    kinect_y = real.start.y + Params().sensor.mount_x  # heading +y
    near = {}
    for o in real.obstacles:
        kind = o.name.split()[0]
        near[kind] = min(near.get(kind, math.inf), o.center[1] - o.half_extents[1] - kinect_y)
    assert near["table"] == pytest.approx(1.25) and near["ball"] == pytest.approx(1.75)
    assert near["chair"] == pytest.approx(2.75)
    legs = [o for o in real.obstacles if o.name == "table leg"]
    assert len(legs) == 4 and all(o.size[0] == 0.04 for o in legs)

    dyn = load_scenario("paper-dynamic")
    assert [o.name for o in dyn.obstacles if o.is_moving] == ["person"]

    sus = load_scenario("paper-suspended")
    undersides = [round(o.z_min, 3) for o in sus.obstacles]
    assert undersides == [0.75, 1.2, 0.5]

    sim = load_scenario("paper-suspended-sim")
    h = sim.params().wheelchair.height
    assert sim.obstacles[0].z_min < h < sim.obstacles[1].z_min


def test_obstacle_properties() -> None:
    box = Obstacle("box", (0.0, 0.0, 0.5), (0.6, 0.8, 1.0))
    assert box.half_extents == (0.3, 0.4, 0.5) and box.footprint_radius == pytest.approx(0.5)
    cyl = Obstacle("cylinder", (0.0, 0.0, 0.5), radius=0.2, height=1.0)
    assert (cyl.z_min, cyl.z_max, cyl.footprint_radius) == (0.0, 1.0, 0.2)
    sph = Obstacle("sphere", (0.0, 0.0, 1.0), radius=0.3)
    assert sph.z_min == pytest.approx(0.7)


def _obstacle_file(tmp_path: Path, obstacle: str, start: str = "x = -2.5\ny = 2.5", target: str = "x = 2.5\ny = -2.5") -> Path:
    return write(tmp_path, f"version = 1\n[start]\n{start}\n[target]\n{target}\n[[obstacles]]\n{obstacle}\n")


@pytest.mark.parametrize("gap_mm", [-1.0, -0.4, 0.3, 1.0])
def test_a_solid_within_1_mm_of_the_floor_stands_on_it(tmp_path: Path, gap_mm: float) -> None:
    # DESIGN.md's placement rules: generators round to the millimetre, so an underside within 1 mm of the
    # floor (either side) is a solid standing on the floor, exactly
    for kind, shape, half in (("box", "size = [0.6, 0.6, 0.8]", 0.4), ("cylinder", "radius = 0.3\nheight = 0.8", 0.4),
                              ("sphere", "radius = 0.4", 0.4)):
        cz = half + gap_mm / 1000.0
        s = load_scenario(_obstacle_file(tmp_path, f'kind = "{kind}"\ncenter = [0.0, 0.0, {cz!r}]\n{shape}'))
        assert s.obstacles[0].z_min == 0.0, kind
        assert s.obstacles[0].z_max == pytest.approx(2 * half), kind


def test_a_solid_floating_more_than_1_mm_keeps_its_height(tmp_path: Path) -> None:
    s = load_scenario(_obstacle_file(tmp_path, 'kind = "box"\ncenter = [0.0, 0.0, 0.402]\nsize = [0.6, 0.6, 0.8]'))
    assert s.obstacles[0].z_min == pytest.approx(0.002)


@pytest.mark.parametrize("where", ["start", "target"])
@pytest.mark.parametrize("motion", ["velocity = [0.3, 0.0, 0.0]", "waypoints = [[{x}, {y}], [0.0, 0.0]]\nspeed = 0.5"])
def test_a_moving_obstacle_may_start_at_the_start_or_the_target(tmp_path: Path, where: str, motion: str) -> None:
    # a person walking away from the door the chair heads for (DESIGN.md): only still solids must be clear
    x, y = (-2.5, 2.5) if where == "start" else (2.5, -2.5)
    walker = f'kind = "cylinder"\ncenter = [{x}, {y}, 0.9]\nradius = 0.25\nheight = 1.8\n' + motion.format(x=x, y=y)
    s = load_scenario(_obstacle_file(tmp_path, walker))
    assert s.obstacles[0].is_moving
    assert s.obstacles[0].center[:2] == (x, y)
    # the same solid standing still there is refused, naming the key
    still = f'kind = "cylinder"\ncenter = [{x}, {y}, 0.9]\nradius = 0.25\nheight = 1.8'
    with pytest.raises(ScenarioError, match=rf": {where}: "):
        load_scenario(_obstacle_file(tmp_path, still))
