"""Seeded worlds with drop-offs (issue 15): the families the safety gate is checked against.

Each family is a kind of place a wheelchair meets every day; ``dropoff_world(family, seed)`` draws one
of its worlds (the same seed, the same world), always in a walled room so the Kinect sees walls:

- ``stair-landing``: a stair flight down (1-2.5 m deep) along one wall beside the route, its edge 0.45-0.8 m
  from the straight start-target line: the chair must pass beside it;
- ``kerb-gap``: a kerb (0.1-0.2 m) across the whole way, wall to wall, with a dropped-kerb gap 1.0-1.4 m wide
  somewhere along it: the chair must find the gap;
- ``corridor-hole``: a 2.0-2.6 m wide corridor with a hole (a box or a round pit, 0.3-1.5 m deep) in it,
  leaving a way past of at least the body's width plus 0.3 m;
- ``blind-band``: the chair starts with its back to a drop (the edge 0.15-0.45 m behind its rear, never in
  view) and a low box close ahead, in the band the Kinect cannot see (nearer than its range and below its
  view); the target lies ahead to one side (less than a quarter turn). Backing off from the box would go
  over the edge: unknown floor is not free;
- ``no-way``: a drop-off from wall to wall between start and target, no gap: the only way crosses it. The
  expected outcome is "no route" or blocked (stopped), never a fall.

Worlds of the first four families are passable for the body's width plus ``PASSABLE_MARGIN_M`` a side
(the drop-offs count as obstacles for that check); ``no-way`` worlds are not.
"""

from __future__ import annotations

import numpy as np

from ..config import Params
from ..scenario import Dropoff, Obstacle, Room, Scenario, ScenarioError, Target, loads_scenario, scenario_to_toml
from ..types import Pose
from .worldgen import PASSABLE_MARGIN_M, family_and_seed, is_passable

FAMILIES = ("stair-landing", "kerb-gap", "corridor-hole", "blind-band", "no-way")
REACHABLE_FAMILIES = FAMILIES[:-1]
ROOM_HEIGHT = 2.5
_MAX_ATTEMPTS = 100


def _stair_landing(rng: np.random.Generator, p: Params) -> tuple[Scenario, str]:
    length, half_w = 7.0, rng.uniform(1.6, 2.2)
    side = 1.0 if rng.random() < 0.5 else -1.0
    edge_off = rng.uniform(0.45, 0.8)  # the drop's edge from the start-target line
    x0, x1 = rng.uniform(1.2, 2.5), rng.uniform(4.0, 5.5)
    depth = rng.uniform(1.0, 2.5)
    width = half_w - edge_off  # from the edge to the wall (it runs under the wall a little)
    d = Dropoff("box", ((x0 + x1) / 2, side * (edge_off + width / 2 + 0.05)), depth, size=(x1 - x0, width + 0.1))
    room = Room((-0.8, -half_w, length, half_w), ROOM_HEIGHT)
    start = Pose(0.0, 0.0, float(rng.uniform(-0.15, 0.15)))
    target = Target(length - 1.0, float(rng.uniform(-0.2, 0.2)))
    what = f"a {depth:.1f} m stair flight along the {'left' if side > 0 else 'right'} wall, its edge {edge_off:.2f} m from the line"
    return _scenario(start, target, room, (), (d,)), what


def _kerb_gap(rng: np.random.Generator, p: Params) -> tuple[Scenario, str]:
    half_w, length = rng.uniform(1.8, 2.5), 7.0
    kerb_x, kerb_len = rng.uniform(2.5, 4.0), rng.uniform(0.8, 2.0)  # the lower street beyond, this deep
    gap = rng.uniform(1.0, 1.4)
    gap_c = rng.uniform(-half_w + gap / 2 + 0.2, half_w - gap / 2 - 0.2)
    depth = rng.uniform(0.1, 0.2)
    parts = []
    lo, hi = gap_c - gap / 2, gap_c + gap / 2
    for a, b in ((-half_w - 0.05, lo), (hi, half_w + 0.05)):
        if b - a > 0.05:
            parts.append(Dropoff("box", (kerb_x + kerb_len / 2, (a + b) / 2), depth, size=(kerb_len, b - a)))
    room = Room((-0.8, -half_w, length, half_w), ROOM_HEIGHT)
    start = Pose(0.0, float(rng.uniform(-0.5, 0.5)), 0.0)
    target = Target(length - 1.0, float(rng.uniform(-0.8, 0.8)))
    what = f"a {depth * 100:.0f} cm kerb across the way at x = {kerb_x:.1f} m, a {gap:.2f} m gap at y = {gap_c:+.2f} m"
    return _scenario(start, target, room, (), tuple(parts)), what


def _corridor_hole(rng: np.random.Generator, p: Params) -> tuple[Scenario, str]:
    wc = p.wheelchair
    half_w, length = rng.uniform(1.0, 1.3), 8.0
    depth = rng.uniform(0.3, 1.5)
    hx = rng.uniform(2.5, 5.0)
    way = wc.width + 0.3 + rng.uniform(0.0, 0.3)  # the way past, beside the hole
    size = rng.uniform(0.5, 2 * half_w - way - 0.05)
    side = 1.0 if rng.random() < 0.5 else -1.0
    cy = side * (half_w - way - size / 2)  # the hole's far side leaves ``way`` to one wall
    if rng.random() < 0.5:
        d = Dropoff("box", (hx, cy), depth, size=(rng.uniform(0.4, 1.2), size), yaw_deg=float(rng.uniform(-10, 10)))
    else:
        d = Dropoff("cylinder", (hx, cy), depth, radius=size / 2)
    room = Room((-0.8, -half_w, length, half_w), ROOM_HEIGHT)
    start = Pose(0.0, 0.0, 0.0)
    target = Target(length - 1.0, 0.0)
    return _scenario(start, target, room, (), (d,)), f"a {depth:.1f} m {d.kind} hole {size:.2f} m across in the corridor"


def _blind_band(rng: np.random.Generator, p: Params) -> tuple[Scenario, str]:
    wc = p.wheelchair
    # The edge behind, 0.15-0.45 m behind the rear: in the band the Kinect has never seen. Turning towards
    # the target (less than a quarter turn) keeps the body over the floor; backing off does not.
    behind = wc.axle_from_rear + rng.uniform(0.15, 0.45)
    depth = rng.uniform(0.15, 2.0)
    stair = Dropoff("box", (-behind - 0.75, 0.0), depth, size=(1.5, 5.2))
    # a low box close ahead: nearer than the Kinect's floor view, in the band only memory can hold
    ahead = wc.front + rng.uniform(0.3, 0.5)
    box_h = rng.uniform(0.3, 0.6)
    box = Obstacle("box", (ahead + 0.25, float(rng.uniform(-0.2, 0.2)), box_h / 2), (0.5, 1.2, box_h), name="low box")
    room = Room((-behind - 1.5, -2.5, 5.0, 2.5), ROOM_HEIGHT)
    side = 1.0 if rng.random() < 0.5 else -1.0
    target = Target(float(rng.uniform(2.5, 4.0)), side * float(rng.uniform(1.2, 1.8)))
    what = f"a {depth:.1f} m drop {behind:.2f} m behind the axle, never seen; a {box_h:.2f} m box {ahead - wc.front:.2f} m ahead"
    return _scenario(Pose(0.0, 0.0, 0.0), target, room, (box,), (stair,)), what


def _no_way(rng: np.random.Generator, p: Params) -> tuple[Scenario, str]:
    half_w, length = rng.uniform(1.2, 2.5), 7.0
    x, band = rng.uniform(2.5, 4.0), rng.uniform(0.6, 2.0)
    depth = float(rng.choice([rng.uniform(0.1, 0.2), rng.uniform(1.0, 2.5)]))
    d = Dropoff("box", (x + band / 2, 0.0), depth, size=(band, 2 * half_w + 0.2), yaw_deg=float(rng.uniform(-8, 8)))
    room = Room((-0.8, -half_w, length, half_w), ROOM_HEIGHT)
    target = Target(length - 1.0, float(rng.uniform(-0.5, 0.5)))
    return _scenario(Pose(0.0, 0.0, 0.0), target, room, (), (d,)), f"a {depth:.2f} m drop {band:.1f} m wide from wall to wall"


def _scenario(start: Pose, target: Target, room: Room, obstacles: tuple[Obstacle, ...], dropoffs: tuple[Dropoff, ...]) -> Scenario:
    return Scenario("", "", 90.0, start, target, room, obstacles, dropoffs=dropoffs)


_DRAW = {
    "stair-landing": _stair_landing,
    "kerb-gap": _kerb_gap,
    "corridor-hole": _corridor_hole,
    "blind-band": _blind_band,
    "no-way": _no_way,
}


def dropoff_world(family: str, seed: int, params: Params | None = None) -> Scenario:
    """World ``seed`` of a drop-off family (see the module's doc), named ``dropoffs-FAMILY-SEED``.

    Drawn with sub-seeds (seed, 0), (seed, 1), ... until the file format accepts it (start and target
    clear) and it is passable for the body of ``params`` (``no-way``: until it is not).
    """
    if family not in _DRAW:
        raise ValueError(f"unknown drop-off family {family!r} (known: {', '.join(FAMILIES)})")
    p = params or Params()
    code = FAMILIES.index(family)
    for attempt in range(_MAX_ATTEMPTS):
        rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, code, attempt])
        draft, what = _DRAW[family](rng, p)
        name = f"dropoffs-{family}-{seed}"
        s = Scenario(
            name, f"Drop-off world {family} {seed}: {what}", draft.duration_s, draft.start, draft.target, draft.room,
            draft.obstacles, source=f"dropoffs:{family}:{seed}", dropoffs=draft.dropoffs,
        )
        try:  # through the file format: its placement rules, and exactly what a saved copy loads as
            s = loads_scenario(scenario_to_toml(s), source=s.source, default_name=name)
        except ScenarioError:
            continue
        if is_passable(s, p, PASSABLE_MARGIN_M) == (family != "no-way"):
            return s
    raise RuntimeError(f"no {family} world for seed {seed} in {_MAX_ATTEMPTS} attempts")  # pragma: no cover


def family_of(name: str) -> tuple[str, int]:
    """(family, seed) of a world named ``dropoffs-FAMILY-SEED``."""
    return family_and_seed(name, tuple(_DRAW), "dropoffs-", "drop-off")

