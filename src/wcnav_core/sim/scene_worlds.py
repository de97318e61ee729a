"""Generated scenario families for the safety gate's benchmarks (issue 13): people who do not give way,
boxes hanging at every height around the body's top, and dead ends.

Every family is drawn from a seeded generator through the scenario file format (so a saved copy loads as the
same world) and named ``FAMILY-SEED``. The chair starts at the origin facing +x; the room's walls are real.

* ``crossing``: a person crosses the chair's way from the left or the right at 0.2-0.6 m/s, timed to reach
  the line about when the chair does, and walks on (and back: a waypoint walker turns at its ends).
* ``behind-box``: a person steps out from behind a box beside the way, into it, at 0.3-0.5 m/s.
* ``head-on``: a person walks along the way towards the chair, a little off its line, at 0.3-0.6 m/s.
* ``overtaking``: a person comes from behind, faster than the chair, and passes beside it.
* ``two-crossing``: two people cross the way in opposite directions at different distances.
* ``suspended``: boxes hanging over the way with their underside 0.4-1.5 m above the floor: under the body's
  top (1.40 m by default) they must be avoided, above it they may be passed beneath.
* ``dead-end``: a corridor closed at its end, the target beyond its end wall: there is no way (the run must
  end as ``no_route`` or ``blocked``, never run to the time limit).
"""

from __future__ import annotations

import math

import numpy as np

from ..config import Params
from ..scenario import Obstacle, Room, Scenario, ScenarioError, Target, loads_scenario, scenario_to_toml
from ..types import Pose
from .worldgen import PASSABLE_MARGIN_M, PERSON_HEIGHT_M, PERSON_RADIUS_M, family_and_seed, is_passable

PEOPLE_FAMILIES = ("crossing", "behind-box", "head-on", "overtaking", "two-crossing")
FAMILIES = (*PEOPLE_FAMILIES, "suspended", "dead-end")
UNREACHABLE = ("dead-end",)
ROOM_HEIGHT = 2.5
_MAX_ATTEMPTS = 100
_CHAIR_SPEED_GUESS = 0.4  # [m/s] about how fast the chair crosses a room: walkers are timed to meet it


def _person(name: str, start: tuple[float, float], end: tuple[float, float], speed: float) -> Obstacle:
    return Obstacle("cylinder", (start[0], start[1], PERSON_HEIGHT_M / 2), radius=PERSON_RADIUS_M,
                    height=PERSON_HEIGHT_M, waypoints=(start, end), speed=speed, name=name)


def _room(length: float, half_w: float) -> Room:
    return Room((-1.5, -half_w, length, half_w), ROOM_HEIGHT)


def _crossing(rng: np.random.Generator, p: Params) -> tuple[Scenario, str]:
    half_w, length = rng.uniform(2.5, 3.5), 8.0
    xc = rng.uniform(2.0, 4.5)
    speed = rng.uniform(0.2, 0.6)
    side = 1.0 if rng.random() < 0.5 else -1.0
    # it reaches the line about when the chair does (give or take a second or two)
    t_meet = xc / _CHAIR_SPEED_GUESS + rng.uniform(-2.0, 2.0)
    y0 = side * min(half_w - 0.4, max(1.0, speed * t_meet))
    walker = _person("walker", (xc, y0), (xc, -side * (half_w - 0.4)), speed)
    target = Target(length - 1.5, float(rng.uniform(-0.5, 0.5)))
    what = f"a person crossing from the {'left' if side > 0 else 'right'} at {speed:.2f} m/s, {xc:.1f} m ahead"
    return _scenario(Pose(0.0, 0.0, 0.0), target, _room(length, half_w), (walker,)), what


def _behind_box(rng: np.random.Generator, p: Params) -> tuple[Scenario, str]:
    half_w, length = rng.uniform(2.5, 3.0), 8.0
    side = 1.0 if rng.random() < 0.5 else -1.0
    bx, by = rng.uniform(2.5, 4.0), side * rng.uniform(1.1, 1.5)
    box = Obstacle("box", (bx, by, 0.6), (0.8, 0.8, 1.2), name="box")
    speed = rng.uniform(0.3, 0.5)
    hidden = (bx + rng.uniform(-0.1, 0.2), by + side * 0.75)  # behind the box, out of the chair's view
    walker = _person("walker", hidden, (hidden[0], -side * (half_w - 0.4)), speed)
    target = Target(length - 1.5, float(rng.uniform(-0.4, 0.4)))
    what = f"a person stepping out from behind a box {bx:.1f} m ahead at {speed:.2f} m/s"
    return _scenario(Pose(0.0, 0.0, 0.0), target, _room(length, half_w), (box, walker)), what


def _head_on(rng: np.random.Generator, p: Params) -> tuple[Scenario, str]:
    half_w, length = rng.uniform(2.0, 3.0), 9.0
    speed = rng.uniform(0.3, 0.6)
    off = rng.uniform(-0.3, 0.3)
    walker = _person("walker", (length - 0.6, off), (-1.0, off), speed)
    target = Target(length - 2.0, float(rng.uniform(-0.4, 0.4)))
    what = f"a person walking head-on at {speed:.2f} m/s, {off:+.2f} m off the line"
    return _scenario(Pose(0.0, 0.0, 0.0), target, _room(length, half_w), (walker,)), what


def _overtaking(rng: np.random.Generator, p: Params) -> tuple[Scenario, str]:
    half_w, length = rng.uniform(2.2, 3.0), 9.0
    speed = rng.uniform(0.7, 1.0)
    side = 1.0 if rng.random() < 0.5 else -1.0
    off = side * rng.uniform(0.8, 1.1)  # passes beside the chair's way, not through it
    walker = _person("walker", (-1.2, off), (length - 0.5, off), speed)
    target = Target(length - 2.0, float(rng.uniform(-0.3, 0.3)))
    what = f"a person overtaking on the {'left' if side > 0 else 'right'} at {speed:.2f} m/s"
    return _scenario(Pose(0.0, 0.0, 0.0), target, _room(length, half_w), (walker,)), what


def _two_crossing(rng: np.random.Generator, p: Params) -> tuple[Scenario, str]:
    half_w, length = rng.uniform(2.8, 3.5), 9.0
    people = []
    for k, (xc, side) in enumerate(((rng.uniform(2.0, 3.5), 1.0), (rng.uniform(4.0, 5.5), -1.0))):
        speed = rng.uniform(0.2, 0.6)
        t_meet = xc / _CHAIR_SPEED_GUESS + rng.uniform(-2.0, 2.0)
        y0 = side * min(half_w - 0.4, max(1.0, speed * t_meet))
        people.append(_person(f"walker {k + 1}", (xc, y0), (xc, -side * (half_w - 0.4)), speed))
    target = Target(length - 2.0, float(rng.uniform(-0.5, 0.5)))
    return _scenario(Pose(0.0, 0.0, 0.0), target, _room(length, half_w), tuple(people)), "two people crossing"


def _suspended(rng: np.random.Generator, p: Params) -> tuple[Scenario, str]:
    half_w, length = rng.uniform(2.0, 3.0), 8.0
    boxes = []
    for k in range(int(rng.integers(1, 4))):
        under = rng.uniform(0.4, 1.5)
        sz = (rng.uniform(0.4, 1.0), rng.uniform(0.4, 1.2), rng.uniform(0.2, 0.5))
        c = (rng.uniform(1.8, length - 2.5), rng.uniform(-1.0, 1.0), under + sz[2] / 2)
        boxes.append(Obstacle("box", c, sz, yaw_deg=float(rng.uniform(-30, 30)), name=f"hanging box {k + 1} ({under:.2f} m up)"))
    target = Target(length - 1.5, float(rng.uniform(-0.5, 0.5)))
    what = ", ".join(o.name for o in boxes)
    return _scenario(Pose(0.0, 0.0, 0.0), target, _room(length, half_w), tuple(boxes)), what


def _dead_end(rng: np.random.Generator, p: Params) -> tuple[Scenario, str]:
    wide = rng.uniform(1.2, 1.6)
    depth = rng.uniform(3.0, 5.0)
    length = depth + 2.0
    room = Room((-1.0, -2.5, length, 2.5), ROOM_HEIGHT)
    t = 0.1
    # the corridor from x = 0.6 to its closed end; the room beyond its side walls is walled off too
    walls = (
        Obstacle("box", (0.6 + depth / 2, wide / 2 + t / 2, 1.0), (depth, t, 2.0), name="corridor wall"),
        Obstacle("box", (0.6 + depth / 2, -wide / 2 - t / 2, 1.0), (depth, t, 2.0), name="corridor wall"),
        Obstacle("box", (0.6 + depth + t / 2, 0.0, 1.0), (t, wide + 2 * t, 2.0), name="end wall"),
        Obstacle("box", (0.6 - t / 2, (wide / 2 + 2.5) / 2 + t / 2, 1.0), (t, 2.5 - wide / 2, 2.0), name="wall"),
        Obstacle("box", (0.6 - t / 2, -(wide / 2 + 2.5) / 2 - t / 2, 1.0), (t, 2.5 - wide / 2, 2.0), name="wall"),
    )
    target = Target(length - 0.6, float(rng.uniform(-0.5, 0.5)))
    return _scenario(Pose(0.0, 0.0, 0.0), target, room, walls), f"a {wide:.2f} m corridor closed {depth:.1f} m on"


def _scenario(start: Pose, target: Target, room: Room, obstacles: tuple[Obstacle, ...]) -> Scenario:
    return Scenario("", "", 90.0, start, target, room, obstacles)


_DRAW = {
    "crossing": _crossing,
    "behind-box": _behind_box,
    "head-on": _head_on,
    "overtaking": _overtaking,
    "two-crossing": _two_crossing,
    "suspended": _suspended,
    "dead-end": _dead_end,
}


def scene_world(family: str, seed: int, params: Params | None = None) -> Scenario:
    """World ``seed`` of a family (see the module's doc), named ``FAMILY-SEED``: drawn with sub-seeds until the
    file format accepts it (start and target clear of still solids) and it is passable for the body of
    ``params`` with the people left out (``dead-end``: until it is not)."""
    if family not in _DRAW:
        raise ValueError(f"unknown family {family!r} (known: {', '.join(FAMILIES)})")
    p = params or Params()
    code = FAMILIES.index(family)
    for attempt in range(_MAX_ATTEMPTS):
        rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, code, attempt, 13])
        draft, what = _DRAW[family](rng, p)
        name = f"{family}-{seed}"
        s = Scenario(name, f"{family} world {seed}: {what}", draft.duration_s, draft.start, draft.target, draft.room,
                     draft.obstacles, source=f"scene:{family}:{seed}")
        try:  # through the file format: its placement rules, and exactly what a saved copy loads as
            s = loads_scenario(scenario_to_toml(s), source=s.source, default_name=name)
        except ScenarioError:
            continue
        still = Scenario(s.name, s.description, s.duration_s, s.start, s.target, s.room,
                         tuple(o for o in s.obstacles if not o.is_moving))
        if is_passable(still, p, PASSABLE_MARGIN_M) == (family not in UNREACHABLE):
            return s
    raise RuntimeError(f"no {family} world for seed {seed} in {_MAX_ATTEMPTS} attempts")  # pragma: no cover


def family_of(name: str) -> tuple[str, int]:
    """(family, seed) of a world named ``FAMILY-SEED``."""
    return family_and_seed(name, tuple(_DRAW))


def min_walker_gap(s: Scenario) -> float:
    """The smallest distance [m] between the start pose's axle and a walker's path (a check that no walker
    starts on the chair)."""
    out = math.inf
    for o in s.obstacles:
        if o.waypoints:
            a, b = np.array(o.waypoints[0]), np.array(o.waypoints[-1])
            ab = b - a
            f = 0.0 if not ab.any() else float(np.clip(np.dot(np.array([s.start.x, s.start.y]) - a, ab) / np.dot(ab, ab), 0, 1))
            out = min(out, float(np.hypot(*(a + f * ab - np.array([s.start.x, s.start.y])))))
    return out
