"""Seeded door worlds (issue 16): doors and narrow passages of a flat, from every approach.

A home's doors are 0.76-0.90 m clear (0.815 m, 32 in, is the accessibility minimum of building codes); the
default body is 0.65 m wide. ``door_world(family, seed)`` draws one world, named ``doors-FAMILY-SEED``; the
door's clear width is ``DOOR_WIDTHS[seed % len(DOOR_WIDTHS)]`` (so seeds 0..6 of a family sweep the widths
once), the rest of the geometry from the seed. Walls are 0.1 m thick and 2.0 m high, their ends the jambs.

- ``head-on``: a wall across the room with the door a little off the start's line; start 2.5-3.5 m before it,
  facing it; the target 1.5-2.5 m beyond;
- ``offset``: the same wall, the start off to one side so that the line to the door meets the wall at 30-60°
  from its normal, the chair facing the door;
- ``side-door``: a corridor 1.2-1.5 m wide, the door in its left wall, the target in the room beyond to the
  right of the door: a quarter turn left into the door, a quarter turn right after it;
- ``two-doors``: two walls 1.8-2.5 m apart, each with a door of the same width, 0.3-1.0 m apart sideways;
- ``person-beside``: a head-on door with a person standing still beside it on the near side.

A door narrower than the body plus twice ``GATE_GAP_MARGIN_M`` cannot be passed: those worlds are expected to end
without a route or blocked, never in a contact (:func:`door_passable`).
"""

from __future__ import annotations

import math

import numpy as np

from ..config import Params
from ..scenario import Obstacle, Room, Scenario, ScenarioError, Target, loads_scenario, scenario_to_toml
from ..types import Pose
from .worldgen import PERSON_HEIGHT_M, PERSON_RADIUS_M, family_and_seed, is_passable

FAMILIES = ("head-on", "offset", "side-door", "two-doors", "person-beside")
DOOR_WIDTHS = (0.70, 0.75, 0.80, 0.85, 0.90, 1.00, 1.20)  # [m] clear width, by seed
GATE_GAP_MARGIN_M = 0.03  # [m] a side: the clearance issue 16 gives the gate inside a measured gap
WALL_T = 0.1  # [m] wall thickness
WALL_H = 2.0  # [m] wall height
ROOM_HEIGHT = 2.5
_MAX_ATTEMPTS = 50


def door_width(seed: int) -> float:
    """The clear width [m] of world ``seed``'s door(s)."""
    return DOOR_WIDTHS[int(seed) % len(DOOR_WIDTHS)]


def door_passable(width: float, params: Params | None = None) -> bool:
    """Whether a door ``width`` [m] clear lets the body through with ``GATE_GAP_MARGIN_M`` a side."""
    wc = (params or Params()).wheelchair
    return width >= wc.width + 2.0 * GATE_GAP_MARGIN_M


def _wall(axis: int, at: float, lo: float, hi: float, door_c: float, width: float, name: str) -> tuple[Obstacle, ...]:
    """A wall at ``at`` [m] on ``axis`` (0: across the room, at fixed x; 1: along it, at fixed y), running from
    ``lo`` to ``hi`` on the other axis, with a door ``width`` clear centred at ``door_c``: its parts either side."""
    parts = []
    for a, b in ((lo, door_c - width / 2), (door_c + width / 2, hi)):
        if b - a > 0.02:
            mid, run = (a + b) / 2, b - a
            center = (at, mid, WALL_H / 2) if axis == 0 else (mid, at, WALL_H / 2)
            size = (WALL_T, run, WALL_H) if axis == 0 else (run, WALL_T, WALL_H)
            parts.append(Obstacle("box", center, size, name=name))
    return tuple(parts)


def _head_on_door(rng: np.random.Generator, width: float) -> tuple[Scenario, float, float]:
    """A head-on door world and its wall's x and door centre's y [m]."""
    half = rng.uniform(2.0, 2.8)
    xw = rng.uniform(2.5, 3.5)
    dc = rng.uniform(-0.3, 0.3)
    beyond = rng.uniform(1.5, 2.5)
    room = Room((-1.5, -half, xw + beyond + 1.2, half), ROOM_HEIGHT)
    walls = _wall(0, xw, -half - 0.05, half + 0.05, dc, width, "door wall")
    start = Pose(0.0, float(dc + rng.uniform(-0.15, 0.15)), 0.0)
    target = Target(xw + beyond, float(dc + rng.uniform(-0.5, 0.5)))
    return _scenario(start, target, room, walls), xw, dc


def _head_on(rng: np.random.Generator, width: float) -> tuple[Scenario, str]:
    s, xw, _ = _head_on_door(rng, width)
    return s, f"a {width:.2f} m door {xw:.1f} m ahead, met head-on"


def _offset(rng: np.random.Generator, width: float) -> tuple[Scenario, str]:
    half = 4.5
    xw = rng.uniform(3.0, 3.8)
    angle = math.radians(rng.uniform(30.0, 60.0))
    side = 1.0 if rng.random() < 0.5 else -1.0
    dc = rng.uniform(-0.3, 0.3)
    y0 = dc - side * xw * math.tan(angle)  # the line from the start to the door meets the wall at ``angle``
    y0 = float(np.clip(y0, -half + 0.8, half - 0.8))
    beyond = rng.uniform(1.5, 2.5)
    room = Room((-1.5, -half, xw + beyond + 1.2, half), ROOM_HEIGHT)
    walls = _wall(0, xw, -half - 0.05, half + 0.05, dc, width, "door wall")
    start = Pose(0.0, y0, math.atan2(dc - y0, xw))
    target = Target(xw + beyond, float(dc + rng.uniform(-0.5, 0.5)))
    real = math.degrees(math.atan2(abs(dc - y0), xw))
    return _scenario(start, target, room, walls), f"a {width:.2f} m door approached at {real:.0f}° from an offset start"


def _side_door(rng: np.random.Generator, width: float) -> tuple[Scenario, str]:
    hc = rng.uniform(0.6, 0.75)  # the corridor's half width: 1.2-1.5 m wide
    xd = rng.uniform(2.5, 3.5)  # the door's centre along the corridor
    depth = rng.uniform(3.0, 3.5)  # the room beyond the corridor's left wall
    length = xd + 4.0
    y_wall = hc + WALL_T / 2
    room = Room((-1.5, -hc, length, y_wall + WALL_T / 2 + depth), ROOM_HEIGHT)
    walls = _wall(1, y_wall, -1.55, length + 0.05, xd, width, "corridor wall")
    start = Pose(0.0, float(rng.uniform(-0.1, 0.1)), 0.0)
    target = Target(xd + rng.uniform(1.8, 2.8), y_wall + rng.uniform(1.0, 1.6))
    return (_scenario(start, target, room, walls),
            f"a {width:.2f} m side door in a {2 * hc:.2f} m corridor, {xd:.1f} m on, then right")


def _two_doors(rng: np.random.Generator, width: float) -> tuple[Scenario, str]:
    half = rng.uniform(2.0, 2.8)
    x1 = rng.uniform(2.0, 2.5)
    x2 = x1 + rng.uniform(1.8, 2.5)
    d1 = rng.uniform(-0.4, 0.4)
    shift = rng.uniform(0.3, 1.0) * (1.0 if rng.random() < 0.5 else -1.0)
    d2 = float(np.clip(d1 + shift, -half + width, half - width))
    beyond = rng.uniform(1.5, 2.2)
    room = Room((-1.5, -half, x2 + beyond + 1.2, half), ROOM_HEIGHT)
    walls = (_wall(0, x1, -half - 0.05, half + 0.05, d1, width, "first door wall")
             + _wall(0, x2, -half - 0.05, half + 0.05, d2, width, "second door wall"))
    start = Pose(0.0, float(d1 + rng.uniform(-0.15, 0.15)), 0.0)
    target = Target(x2 + beyond, float(d2 + rng.uniform(-0.4, 0.4)))
    return (_scenario(start, target, room, walls),
            f"two {width:.2f} m doors {x2 - x1:.1f} m apart, {abs(d2 - d1):.2f} m apart sideways")


def _person_beside(rng: np.random.Generator, width: float) -> tuple[Scenario, str]:
    draft, xw, dc = _head_on_door(rng, width)
    side = 1.0 if rng.random() < 0.5 else -1.0
    px = xw - WALL_T / 2 - rng.uniform(0.3, 0.6)
    py = dc + side * (width / 2 + PERSON_RADIUS_M + rng.uniform(0.1, 0.3))
    person = Obstacle("cylinder", (px, py, PERSON_HEIGHT_M / 2), radius=PERSON_RADIUS_M, height=PERSON_HEIGHT_M,
                      name="person")
    return (_scenario(draft.start, draft.target, draft.room, (*draft.obstacles, person)),
            f"a {width:.2f} m door met head-on, a person standing beside it")


def _scenario(start: Pose, target: Target, room: Room, obstacles: tuple[Obstacle, ...]) -> Scenario:
    return Scenario("", "", 90.0, start, target, room, obstacles)


_DRAW = {
    "head-on": _head_on,
    "offset": _offset,
    "side-door": _side_door,
    "two-doors": _two_doors,
    "person-beside": _person_beside,
}


def door_world(family: str, seed: int, params: Params | None = None) -> Scenario:
    """World ``seed`` of a door family (see the module's doc), named ``doors-FAMILY-SEED``.

    Drawn with sub-seeds until the file format accepts it (start and target clear) and a grid route exists for
    the body's width plus ``GATE_GAP_MARGIN_M`` a side exactly when the door is that wide (a door too narrow
    has no way through, and the room no way round it)."""
    if family not in _DRAW:
        raise ValueError(f"unknown door family {family!r} (known: {', '.join(FAMILIES)})")
    p = params or Params()
    width = door_width(seed)
    code = FAMILIES.index(family)
    want = door_passable(width, p)
    for attempt in range(_MAX_ATTEMPTS):
        rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, code, attempt, 16])
        draft, what = _DRAW[family](rng, width)
        name = f"doors-{family}-{seed}"
        s = Scenario(name, f"Door world {family} {seed}: {what}", draft.duration_s, draft.start, draft.target,
                     draft.room, draft.obstacles, source=f"doors:{family}:{seed}")
        try:  # through the file format: its placement rules, and exactly what a saved copy loads as
            s = loads_scenario(scenario_to_toml(s), source=s.source, default_name=name)
        except ScenarioError:
            continue
        if is_passable(s, p, GATE_GAP_MARGIN_M, cell=0.02) == want:
            return s
    raise RuntimeError(f"no {family} door world for seed {seed} in {_MAX_ATTEMPTS} attempts")  # pragma: no cover


def family_of(name: str) -> tuple[str, int]:
    """(family, seed) of a world named ``doors-FAMILY-SEED``."""
    return family_and_seed(name, tuple(_DRAW), "doors-", "door")
