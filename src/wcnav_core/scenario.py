"""Scenario files (DESIGN.md, "Scenario files (TOML)"): the world a simulation runs in.

A scenario is a start pose, a target, an optional walled room, obstacles (boxes, vertical cylinders,
spheres; static, moving at a constant velocity, or walking back and forth along waypoints), drop-offs
(regions where the floor is missing: a kerb, a stair flight, a hole) and optional parameter overrides. Units: m, s, m/s; angles in degrees only where a key ends in ``_deg``.

Every mistake a user can make in a file is a :class:`ScenarioError` whose message is one line:
``FILE: KEY: problem``.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from .config import SECTIONS, ConfigError, Params, _toml_value
from .types import Pose

SCENARIO_VERSION = 1
DEFAULT_DURATION_S = 120.0
DEFAULT_TOLERANCE_M = 0.15
DEFAULT_ROOM_HEIGHT_M = 2.5
WALL_THICKNESS_M = 0.1  # walls' inner faces are the room bounds (DESIGN.md)
KINDS = ("box", "cylinder", "sphere")
DROPOFF_KINDS = ("box", "cylinder")

_TOP_KEYS = ("version", "name", "description", "duration_s", "start", "target", "room", "obstacles", "dropoffs")
_COMMON_OBSTACLE_KEYS = ("kind", "center", "name", "velocity", "waypoints", "speed", "yields")
_KIND_KEYS = {"box": ("size", "yaw_deg"), "cylinder": ("radius", "height"), "sphere": ("radius",)}
_DROPOFF_KIND_KEYS = {"box": ("size", "yaw_deg"), "cylinder": ("radius",)}
_WAYPOINT_TOLERANCE_M = 1e-6
# Every coordinate lies within this of the origin [m]: the planner's local map covers the start-target box in
# 0.1 m cells, and 2 x 100 m is the most it is sized for (a coordinate of 1e308 overflowed it).
MAX_COORD_M = 100.0
MAX_EXTENT_M = 2 * MAX_COORD_M  # a solid's size, radius or height [m]: no larger than the space it may lie in
MAX_OBSTACLE_SPEED_MPS = 10.0  # a sprinter; faster leaves the mapped area within seconds
MAX_DURATION_S = 3600.0  # one hour of simulated time; a longer run is a typo, not a test
# Files written by hand or rounded to the millimetre: an underside this close to the floor stands on it (DESIGN.md)
FLOOR_SNAP_M = 1e-3


class ScenarioError(ConfigError):
    """A scenario file is not acceptable; the message is one line: ``FILE: KEY: problem``."""


@dataclass(frozen=True)
class Target:
    """The goal: reached when the axle midpoint is within ``tolerance_m`` of (x, y) [m]."""

    x: float
    y: float
    tolerance_m: float = DEFAULT_TOLERANCE_M


@dataclass(frozen=True)
class Obstacle:
    """One solid of the world, in the world frame.

    ``center`` is the centre of the solid [m] at t = 0. Box: ``size`` is its full extents along its own
    axes, turned by ``yaw_deg`` about z. Cylinder: vertical axis, ``radius`` and ``height``. Sphere:
    ``radius``. Motion: a constant ``velocity`` [m/s], or ``waypoints`` (x, y) walked at ``speed`` [m/s]
    from the first (the centre's x, y) to the last, then back, and so on. A moving obstacle that
    ``yields`` behaves like a pedestrian in the simulator: it turns back (or waits) rather than walk
    into the chair (:meth:`wcnav_core.sim.world.World.observe_chair`); ``center_at`` is its path
    when nothing is in its way.
    """

    kind: str
    center: tuple[float, float, float]
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    radius: float = 0.0
    height: float = 0.0
    velocity: tuple[float, float, float] | None = None
    waypoints: tuple[tuple[float, float], ...] | None = None
    speed: float = 0.0
    name: str = ""
    yields: bool = False

    @property
    def is_moving(self) -> bool:
        return self.velocity is not None or self.waypoints is not None

    @property
    def half_extents(self) -> tuple[float, float, float]:
        """Half extents along the solid's own axes [m] (for a cylinder or sphere: its bounding box)."""
        if self.kind == "box":
            return (self.size[0] / 2, self.size[1] / 2, self.size[2] / 2)
        if self.kind == "cylinder":
            return (self.radius, self.radius, self.height / 2)
        return (self.radius, self.radius, self.radius)

    @property
    def z_min(self) -> float:
        """Height of the solid's underside [m] (constant: motion is horizontal unless velocity has z)."""
        return self.center[2] - self.half_extents[2]

    @property
    def z_max(self) -> float:
        return self.center[2] + self.half_extents[2]

    @property
    def footprint_radius(self) -> float:
        """Radius of the smallest vertical cylinder about the centre that holds the solid [m]."""
        if self.kind == "box":
            return math.hypot(self.size[0], self.size[1]) / 2
        return self.radius

    def center_at(self, t: float) -> tuple[float, float, float]:
        """The solid's centre at time t [s]."""
        cx, cy, cz = self.center
        if self.velocity is not None:
            vx, vy, vz = self.velocity
            return (cx + vx * t, cy + vy * t, cz + vz * t)
        if self.waypoints is not None:
            x, y = point_on_shuttle(self.waypoints, self.speed, t)
            return (x, y, cz)
        return self.center

    def at(self, t: float) -> Obstacle:
        """This solid as it stands at time t: a static obstacle at its centre then."""
        if not self.is_moving:
            return self
        return replace(self, center=self.center_at(t), velocity=None, waypoints=None, speed=0.0, yields=False)


def point_on_shuttle(waypoints: tuple[tuple[float, float], ...], speed: float, t: float) -> tuple[float, float]:
    """Where a walker is at time t [s] going back and forth along a polyline at ``speed`` [m/s]."""
    lengths = [math.dist(a, b) for a, b in itertools.pairwise(waypoints)]
    total = sum(lengths)
    if total <= 0.0 or speed <= 0.0:
        return waypoints[0]
    s = math.fmod(speed * max(t, 0.0), 2.0 * total)
    if s > total:  # on the way back
        s = 2.0 * total - s
    for (a, b), seg in zip(itertools.pairwise(waypoints), lengths):
        if s <= seg and seg > 0.0:
            f = s / seg
            return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
        s -= seg
    return waypoints[-1]


@dataclass(frozen=True)
class Dropoff:
    """A region where the floor is missing (a kerb, a stair flight down, a hole), in the world frame.

    The floor inside the region lies ``depth`` [m] below z = 0; the region's sides are vertical walls
    from the lower floor up to z = 0. Box: ``size`` is its full extents (x, y) along its own axes, turned
    by ``yaw_deg`` about z; cylinder: ``radius``. Any part of the body's footprint over the region is a
    fall (:mod:`wcnav_core.sim.collision`).
    """

    kind: str
    center: tuple[float, float]
    depth: float
    size: tuple[float, float] = (0.0, 0.0)
    yaw_deg: float = 0.0
    radius: float = 0.0

    def describe(self) -> str:
        """The region in a few words for the user: ``a 0.18 m drop-off (box 1.2 x 3 m at (2, 0.5))``."""
        x, y = self.center
        if self.kind == "box":
            shape = f"box {self.size[0]:g} x {self.size[1]:g} m"
        else:
            shape = f"cylinder r {self.radius:g} m"
        return f"a {self.depth:g} m drop-off ({shape} at ({x:g}, {y:g}))"

    def as_prism(self) -> Obstacle:
        """The missing floor as a solid: the prism from the lower floor up to z = 0 (the space the body
        falls into). Collision and grid code take it like an obstacle's footprint."""
        c = (self.center[0], self.center[1], -self.depth / 2.0)
        if self.kind == "box":
            return Obstacle("box", c, (self.size[0], self.size[1], self.depth), yaw_deg=self.yaw_deg, name="drop-off")
        return Obstacle("cylinder", c, radius=self.radius, height=self.depth, name="drop-off")


@dataclass(frozen=True)
class Room:
    """A walled room: the walls are 0.1 m thick and their inner faces are ``bounds`` (xmin, ymin, xmax, ymax)."""

    bounds: tuple[float, float, float, float]
    height: float = DEFAULT_ROOM_HEIGHT_M

    def walls(self) -> tuple[Obstacle, ...]:
        """The four walls as boxes; the x walls run past the corners so the room is closed."""
        x0, y0, x1, y1 = self.bounds
        t, h = WALL_THICKNESS_M, self.height
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        long_x, long_y = x1 - x0 + 2 * t, y1 - y0
        return (
            Obstacle("box", (cx, y0 - t / 2, h / 2), (long_x, t, h), name="wall south"),
            Obstacle("box", (cx, y1 + t / 2, h / 2), (long_x, t, h), name="wall north"),
            Obstacle("box", (x0 - t / 2, cy, h / 2), (t, long_y, h), name="wall west"),
            Obstacle("box", (x1 + t / 2, cy, h / 2), (t, long_y, h), name="wall east"),
        )

    def contains(self, x: float, y: float) -> bool:
        x0, y0, x1, y1 = self.bounds
        return x0 < x < x1 and y0 < y < y1


@dataclass(frozen=True)
class Scenario:
    """A world to simulate (DESIGN.md's scenario file, parsed and validated)."""

    name: str
    description: str
    duration_s: float
    start: Pose
    target: Target
    room: Room | None = None
    obstacles: tuple[Obstacle, ...] = ()
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict, hash=False)
    source: str = "<string>"
    dropoffs: tuple[Dropoff, ...] = ()

    def params(self, base: Params | None = None) -> Params:
        """``base`` (default: the defaults) with this scenario's parameter overrides applied."""
        try:
            return (base or Params()).with_sections(self.overrides)
        except ConfigError as e:
            raise ScenarioError(f"{self.source}: {e}") from None

    def solids(self, t: float = 0.0, walls: bool = True) -> tuple[Obstacle, ...]:
        """Every solid at time t [s]: the obstacles (in file order) then the room's walls."""
        out = tuple(o.at(t) for o in self.obstacles)
        if walls and self.room is not None:
            out += self.room.walls()
        return out


# --------------------------------------------------------------------------- parsing


class _Checker:
    """Turns a problem with one key into the one-line error ``FILE: KEY: problem``."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {key}: {problem}" if key else f"{self.source}: {problem}")

    def table(self, value: Any, key: str) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(key, f"expected a table, got {value!r}")
        return value

    def keys(self, data: Mapping[str, Any], allowed: tuple[str, ...], key: str, what: str = "") -> None:
        for k in data:
            if k not in allowed:
                where = f"{key}.{k}" if key else k
                hint = f" ({what})" if what else f" (expected one of {', '.join(allowed)})"
                raise self.fail(where, f"unknown key{hint}")

    def required(self, data: Mapping[str, Any], name: str, key: str) -> Any:
        if name not in data:
            raise self.fail(f"{key}.{name}" if key else name, "missing (required)")
        return data[name]

    def number(
        self, value: Any, key: str, *, positive: bool = False, nonneg: bool = False, limit: float | None = None,
        unit: str = "m",
    ) -> float:
        """A finite number; with ``limit``, within [-limit, limit] (``unit`` names the limit's unit)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"expected a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(key, f"must be a finite number, got {value!r}")
        if positive and v <= 0.0:
            raise self.fail(key, f"must be greater than 0, got {value!r}")
        if nonneg and v < 0.0:
            raise self.fail(key, f"must not be negative, got {value!r}")
        if limit is not None and abs(v) > limit:
            bound = f"at most {limit:g} {unit}" if positive or nonneg else f"within ±{limit:g} {unit}"
            raise self.fail(key, f"must be {bound}, got {value!r}")
        return v

    def coord(self, value: Any, key: str) -> float:
        """A coordinate [m]: finite and within ``MAX_COORD_M`` of the origin."""
        return self.number(value, key, limit=MAX_COORD_M)

    def vector(
        self, value: Any, key: str, n: int | tuple[int, ...], *, positive: bool = False, limit: float = MAX_COORD_M,
        unit: str = "m",
    ) -> tuple[float, ...]:
        ns = (n,) if isinstance(n, int) else n
        if not isinstance(value, list) or len(value) not in ns:
            want = " or ".join(str(k) for k in ns)
            raise self.fail(key, f"expected a list of {want} numbers, got {value!r}")
        return tuple(
            self.number(v, f"{key}[{i}]", positive=positive, limit=limit, unit=unit) for i, v in enumerate(value)
        )

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"expected a string, got {value!r}")
        return value


def _parse_obstacle(c: _Checker, raw: Any, i: int) -> Obstacle:
    key = f"obstacles[{i}]"
    data = c.table(raw, key)
    kind = c.string(c.required(data, "kind", key), f"{key}.kind")
    if kind not in KINDS:
        raise c.fail(f"{key}.kind", f"unknown kind {kind!r} (expected one of {', '.join(KINDS)})")
    allowed = _COMMON_OBSTACLE_KEYS + _KIND_KEYS[kind]
    c.keys(data, allowed, key, f"a {kind} takes {', '.join(allowed)}")
    center = c.vector(c.required(data, "center", key), f"{key}.center", 3)
    kw: dict[str, Any] = {"kind": kind, "center": center}
    if "name" in data:
        kw["name"] = c.string(data["name"], f"{key}.name")
    if kind == "box":
        kw["size"] = c.vector(c.required(data, "size", key), f"{key}.size", 3, positive=True, limit=MAX_EXTENT_M)
        if "yaw_deg" in data:
            kw["yaw_deg"] = c.number(data["yaw_deg"], f"{key}.yaw_deg", limit=360.0, unit="degrees")
    else:
        kw["radius"] = c.number(c.required(data, "radius", key), f"{key}.radius", positive=True, limit=MAX_EXTENT_M)
        if kind == "cylinder":
            kw["height"] = c.number(
                c.required(data, "height", key), f"{key}.height", positive=True, limit=MAX_EXTENT_M
            )
    if "velocity" in data and "waypoints" in data:
        raise c.fail(f"{key}.waypoints", "give either velocity or waypoints, not both")
    if "velocity" in data:
        v = c.vector(data["velocity"], f"{key}.velocity", (2, 3), limit=MAX_OBSTACLE_SPEED_MPS, unit="m/s")
        kw["velocity"] = v if len(v) == 3 else (v[0], v[1], 0.0)
    if "speed" in data and "waypoints" not in data:
        raise c.fail(f"{key}.speed", "speed needs waypoints")
    if "waypoints" in data:
        wps = data["waypoints"]
        if not isinstance(wps, list) or len(wps) < 2:
            raise c.fail(f"{key}.waypoints", f"expected a list of at least 2 [x, y] points, got {wps!r}")
        points = tuple(c.vector(p, f"{key}.waypoints[{j}]", 2) for j, p in enumerate(wps))
        first = points[0]
        if math.dist(first, center[:2]) > _WAYPOINT_TOLERANCE_M:
            raise c.fail(
                f"{key}.waypoints[0]",
                f"the first waypoint {list(first)} must be the centre's x, y {list(center[:2])}",
            )
        kw["waypoints"] = points
        kw["speed"] = c.number(
            c.required(data, "speed", key), f"{key}.speed", positive=True, limit=MAX_OBSTACLE_SPEED_MPS, unit="m/s"
        )
    if "yields" in data:
        if not isinstance(data["yields"], bool):
            raise c.fail(f"{key}.yields", f"expected true or false, got {data['yields']!r}")
        if "velocity" not in data and "waypoints" not in data:
            raise c.fail(f"{key}.yields", "only a moving obstacle (velocity or waypoints) can yield")
        kw["yields"] = data["yields"]
    obstacle = Obstacle(**kw)
    if abs(obstacle.z_min) <= FLOOR_SNAP_M + 1e-9 and obstacle.z_min != 0.0:  # 1e-9: 0.4 - 0.001 - 0.4
        # stands on the floor (DESIGN.md's placement rules): exactly, so that the collision and perception
        # code never see a sliver of floor under it or a solid reaching into the floor
        cx, cy, cz = obstacle.center
        obstacle = replace(obstacle, center=(cx, cy, cz - obstacle.z_min))
    if obstacle.z_min < 0.0:
        raise c.fail(
            f"{key}.center",
            f"the solid reaches below the floor (underside at z = {obstacle.z_min:.3g} m, more than "
            f"{FLOOR_SNAP_M * 1000:g} mm below; center is the solid's centre, so a solid standing on the floor "
            "has z = height / 2)",
        )
    return obstacle


def _parse_dropoff(c: _Checker, raw: Any, i: int) -> Dropoff:
    key = f"dropoffs[{i}]"
    data = c.table(raw, key)
    kind = c.string(c.required(data, "kind", key), f"{key}.kind")
    if kind not in DROPOFF_KINDS:
        raise c.fail(f"{key}.kind", f"unknown kind {kind!r} (expected one of {', '.join(DROPOFF_KINDS)})")
    allowed = ("kind", "center", "depth") + _DROPOFF_KIND_KEYS[kind]
    c.keys(data, allowed, key, f"a {kind} drop-off takes {', '.join(allowed)}")
    center = c.vector(c.required(data, "center", key), f"{key}.center", 2)
    depth = c.number(c.required(data, "depth", key), f"{key}.depth", positive=True)
    if kind == "box":
        size = c.vector(c.required(data, "size", key), f"{key}.size", 2, positive=True)
        yaw = c.number(data["yaw_deg"], f"{key}.yaw_deg") if "yaw_deg" in data else 0.0
        return Dropoff("box", (center[0], center[1]), depth, size=(size[0], size[1]), yaw_deg=yaw)
    radius = c.number(c.required(data, "radius", key), f"{key}.radius", positive=True)
    return Dropoff("cylinder", (center[0], center[1]), depth, radius=radius)


def parse_scenario(data: Mapping[str, Any], source: str, default_name: str = "scenario") -> Scenario:
    """Validate a scenario's TOML table (already parsed) and build the :class:`Scenario`."""
    c = _Checker(source)
    sections = tuple(SECTIONS)
    c.keys(data, _TOP_KEYS + sections, "", f"expected one of {', '.join(_TOP_KEYS + sections)}")
    if "version" in data:
        v = data["version"]
        if isinstance(v, bool) or v != SCENARIO_VERSION:
            raise c.fail("version", f"unsupported version {v!r} (this wcnav reads version {SCENARIO_VERSION})")
    name = c.string(data.get("name", default_name), "name")
    if not name.strip():
        raise c.fail("name", "must not be empty")
    description = c.string(data.get("description", ""), "description")
    duration = c.number(
        data.get("duration_s", DEFAULT_DURATION_S), "duration_s", positive=True, limit=MAX_DURATION_S, unit="s"
    )

    start_t = c.table(c.required(data, "start", ""), "start")
    c.keys(start_t, ("x", "y", "heading_deg"), "start")
    sx = c.coord(c.required(start_t, "x", "start"), "start.x")
    sy = c.coord(c.required(start_t, "y", "start"), "start.y")

    target_t = c.table(c.required(data, "target", ""), "target")
    c.keys(target_t, ("x", "y", "tolerance_m"), "target")
    target = Target(
        c.coord(c.required(target_t, "x", "target"), "target.x"),
        c.coord(c.required(target_t, "y", "target"), "target.y"),
        c.number(
            target_t.get("tolerance_m", DEFAULT_TOLERANCE_M), "target.tolerance_m", positive=True, limit=MAX_COORD_M
        ),
    )
    if "heading_deg" in start_t:
        heading = math.radians(c.number(start_t["heading_deg"], "start.heading_deg", limit=360.0, unit="degrees"))
    else:  # facing the target: what a user who leaves it out expects
        heading = math.atan2(target.y - sy, target.x - sx)
    start = Pose(sx, sy, heading)

    room = None
    if "room" in data:
        room_t = c.table(data["room"], "room")
        c.keys(room_t, ("bounds", "height"), "room")
        b = c.vector(c.required(room_t, "bounds", "room"), "room.bounds", 4)
        if not (b[0] < b[2] and b[1] < b[3]):
            raise c.fail("room.bounds", f"expected xmin < xmax and ymin < ymax, got {list(b)}")
        room = Room(
            (b[0], b[1], b[2], b[3]),
            c.number(room_t.get("height", DEFAULT_ROOM_HEIGHT_M), "room.height", positive=True, limit=MAX_EXTENT_M),
        )

    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise c.fail("obstacles", "expected an array of tables ([[obstacles]])")
    obstacles = tuple(_parse_obstacle(c, o, i) for i, o in enumerate(raw_obstacles))
    raw_dropoffs = data.get("dropoffs", [])
    if not isinstance(raw_dropoffs, list):
        raise c.fail("dropoffs", "expected an array of tables ([[dropoffs]])")
    dropoffs = tuple(_parse_dropoff(c, d, i) for i, d in enumerate(raw_dropoffs))

    overrides: dict[str, dict[str, Any]] = {}
    for sec in sections:
        if sec in data:
            overrides[sec] = dict(c.table(data[sec], sec))
    scenario = Scenario(name, description, duration, start, target, room, obstacles, overrides, source, dropoffs)
    params = scenario.params()  # validates the overrides, naming the file
    _check_placement(c, scenario, params)
    return scenario


def _check_placement(c: _Checker, s: Scenario, params: Params) -> None:
    """Refuse a start or target the chair cannot be at: outside the room, or inside a still obstacle."""
    # Imported here: the collision module builds on these types.
    from .geometry import inscribed_radius
    from .sim.collision import body_solid_distances, point_solid_distances

    wc = params.wheelchair
    if s.room is not None:
        for key, (x, y) in (("start", (s.start.x, s.start.y)), ("target", (s.target.x, s.target.y))):
            if not s.room.contains(x, y):
                raise c.fail(key, f"({x:g}, {y:g}) lies outside the room's bounds {list(s.room.bounds)}")
    r = inscribed_radius(wc)
    if s.dropoffs:
        # The whole body at the start, and the disc the body always covers about the target's axle point,
        # must be over the floor: a start over a drop-off has fallen already, and a target that near
        # one can only be reached by driving over it, whatever the heading.
        prisms = tuple(d.as_prism() for d in s.dropoffs)
        d_start = body_solid_distances(s.start, prisms, wc)
        d_target = point_solid_distances((s.target.x, s.target.y), prisms, wc.height)
        for i in range(len(prisms)):
            if d_start[i] <= 0.0:
                raise c.fail("start", f"the chair's body at the start pose is over dropoffs[{i}] (the floor is missing there)")
            if d_target[i] < r:
                raise c.fail(
                    "target",
                    f"lies inside or within {r:.2f} m of dropoffs[{i}] (the chair's body would be over the drop-off)",
                )
    # Only still solids: a moving obstacle may start or pass at the start or the target (DESIGN.md: a person
    # walking away from the door the chair heads for); the simulator's contact rules judge what it does then.
    still = [(f"obstacles[{i}]", o) for i, o in enumerate(s.obstacles) if not o.is_moving]
    if s.room is not None:
        still += [(w.name, w) for w in s.room.walls()]
    if not still:
        return
    names = [n for n, _ in still]
    solids = tuple(o for _, o in still)
    d = body_solid_distances(s.start, solids, wc)
    for i in range(len(solids)):
        if d[i] <= 0.0:
            raise c.fail("start", f"the chair's body at the start pose touches {names[i]}")
    # The body always covers a disc of this radius about the axle midpoint, whatever its heading, so a
    # target closer than that to a solid (below the body's top) can never be reached.
    dt = point_solid_distances((s.target.x, s.target.y), solids, wc.height)
    for i in range(len(solids)):
        if dt[i] < r:
            raise c.fail(
                "target",
                f"lies inside or within {r:.2f} m of {names[i]} (the chair cannot put its axle there)",
            )


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name (``paper-static``) or a scenario file by path."""
    text = str(name_or_path)
    builtin = _builtin_dir() / f"{text}.toml"
    if "/" not in text and "\\" not in text and not text.endswith(".toml") and builtin.is_file():
        data = tomllib.loads(builtin.read_text(encoding="utf-8"))
        return parse_scenario(data, f"builtin:{text}", default_name=text)
    path = Path(name_or_path)
    looks_like_path = "/" in text or "\\" in text or text.endswith(".toml")
    if not path.exists() and looks_like_path:
        raise ScenarioError(f"{text}: no such file")
    if not path.exists():
        names = ", ".join(sorted(builtin_scenarios()))
        raise ScenarioError(f"{text}: no such built-in scenario or file (built-ins: {names})")
    try:
        data = _read_toml(path)
    except ConfigError as e:
        raise ScenarioError(str(e)) from None
    return parse_scenario(data, str(path), default_name=path.stem)


def loads_scenario(text: str, source: str = "<string>", default_name: str = "scenario") -> Scenario:
    """Parse scenario TOML text (for the GUI's editor and the random worlds)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{source}: not valid TOML ({e})") from None
    return parse_scenario(data, source, default_name)


def _read_toml(path: Path) -> dict[str, Any]:
    from .config import read_toml

    return read_toml(path)


def _builtin_dir() -> Any:
    return resources.files("wcnav_core") / "scenarios"


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario names -> their one-line descriptions, sorted by name."""
    out: dict[str, str] = {}
    for entry in sorted(_builtin_dir().iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text(encoding="utf-8"))
            out[entry.name[: -len(".toml")]] = str(data.get("description", ""))
    return out


# --------------------------------------------------------------------------- writing


def _vec(v: tuple[float, ...] | list[float]) -> str:
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


def _degrees_exact(rad: float) -> float:
    """A value in degrees that reads back (``math.radians``) as exactly ``rad``, when one is near."""
    d = math.degrees(rad)
    for direction in (math.inf, -math.inf):
        c = d
        for _ in range(4):
            if math.radians(c) == rad:
                return c
            c = math.nextafter(c, direction)
    return d


def scenario_to_toml(s: Scenario) -> str:
    """The scenario as a version-1 TOML file; :func:`loads_scenario` reads it back to an equal scenario."""
    lines = [
        f"version = {SCENARIO_VERSION}",
        f"name = {_toml_value(s.name)}",
        f"description = {_toml_value(s.description)}",
        f"duration_s = {float(s.duration_s)!r}",
        "",
        "[start]",
        f"x = {float(s.start.x)!r}",
        f"y = {float(s.start.y)!r}",
        f"heading_deg = {_degrees_exact(s.start.heading)!r}",
        "",
        "[target]",
        f"x = {float(s.target.x)!r}",
        f"y = {float(s.target.y)!r}",
        f"tolerance_m = {float(s.target.tolerance_m)!r}",
    ]
    if s.room is not None:
        lines += ["", "[room]", f"bounds = {_vec(s.room.bounds)}", f"height = {float(s.room.height)!r}"]
    for o in s.obstacles:
        lines += ["", "[[obstacles]]", f'kind = "{o.kind}"']
        if o.name:
            lines.append(f"name = {_toml_value(o.name)}")
        lines.append(f"center = {_vec(o.center)}")
        if o.kind == "box":
            lines.append(f"size = {_vec(o.size)}")
            if o.yaw_deg:
                lines.append(f"yaw_deg = {float(o.yaw_deg)!r}")
        else:
            lines.append(f"radius = {float(o.radius)!r}")
            if o.kind == "cylinder":
                lines.append(f"height = {float(o.height)!r}")
        if o.velocity is not None:
            lines.append(f"velocity = {_vec(o.velocity)}")
        if o.waypoints is not None:
            lines.append("waypoints = [" + ", ".join(_vec(p) for p in o.waypoints) + "]")
            lines.append(f"speed = {float(o.speed)!r}")
        if o.yields:
            lines.append("yields = true")
    for d in s.dropoffs:
        lines += ["", "[[dropoffs]]", f'kind = "{d.kind}"', f"center = {_vec(d.center)}"]
        if d.kind == "box":
            lines.append(f"size = {_vec(d.size)}")
            if d.yaw_deg:
                lines.append(f"yaw_deg = {float(d.yaw_deg)!r}")
        else:
            lines.append(f"radius = {float(d.radius)!r}")
        lines.append(f"depth = {float(d.depth)!r}")
    for sec, values in s.overrides.items():
        lines += ["", f"[{sec}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in values.items()]
    return "\n".join(lines) + "\n"
