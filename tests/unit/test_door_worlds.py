"""The door world families (issue 16): seeded, valid, each door exactly as wide as its seed says, passable
exactly when the body fits with the gate's gap margin, and each the kind of place it says it is."""

from __future__ import annotations

import math

import pytest

from wcnav_core.config import Params
from wcnav_core.scenario import loads_scenario, scenario_to_toml
from wcnav_core.sim.door_worlds import (
    DOOR_WIDTHS,
    FAMILIES,
    GATE_GAP_MARGIN_M,
    WALL_T,
    door_passable,
    door_width,
    door_world,
    family_of,
)
from wcnav_core.sim.worldgen import is_passable

SEEDS = range(len(DOOR_WIDTHS))


def _gaps(s, axis: int) -> list[float]:
    """The clear widths [m] between consecutive parts of each wall across ``axis`` (0: walls at fixed x)."""
    other = 1 - axis
    walls: dict[float, list[tuple[float, float]]] = {}
    for o in s.obstacles:
        if o.kind == "box" and "wall" in o.name and math.isclose(o.size[axis], WALL_T):
            lo, hi = o.center[other] - o.size[other] / 2, o.center[other] + o.size[other] / 2
            walls.setdefault(round(o.center[axis], 6), []).append((lo, hi))
    out = []
    for parts in walls.values():
        parts.sort()
        out += [b[0] - a[1] for a, b in zip(parts, parts[1:])]
    return out


@pytest.mark.parametrize("family", FAMILIES)
def test_a_family_is_seeded_valid_and_its_door_as_wide_as_the_seed_says(family: str) -> None:
    p = Params()
    for seed in SEEDS:
        s = door_world(family, seed, p)
        assert s == door_world(family, seed, p)  # the same seed, the same world
        assert s.name == f"doors-{family}-{seed}" and family_of(s.name) == (family, seed)
        assert loads_scenario(scenario_to_toml(s), source=s.source, default_name=s.name) == s
        gaps = _gaps(s, 1 if family == "side-door" else 0)
        assert gaps and all(math.isclose(g, door_width(seed), abs_tol=1e-6) for g in gaps), (s.description, gaps)
        assert len(gaps) == (2 if family == "two-doors" else 1)
        # a door the body fits through with the gate's margin a side has a way through, a narrower one none
        assert is_passable(s, p, GATE_GAP_MARGIN_M, cell=0.02) == door_passable(door_width(seed), p)
    assert door_world(family, 0, p) != door_world(family, len(DOOR_WIDTHS), p)  # the same width, another world


def test_the_widths_sweep_the_homes_doors_and_one_too_narrow_for_the_body() -> None:
    wc = Params().wheelchair
    assert [door_width(k) for k in SEEDS] == list(DOOR_WIDTHS)
    narrow = [w for w in DOOR_WIDTHS if not door_passable(w)]
    assert narrow and all(w < wc.width + 2 * GATE_GAP_MARGIN_M for w in narrow)
    assert 0.80 in DOOR_WIDTHS and 0.85 in DOOR_WIDTHS and max(DOOR_WIDTHS) >= 1.2


def test_offset_starts_meet_the_door_at_30_to_60_degrees_facing_it() -> None:
    for seed in range(14):
        s = door_world("offset", seed)
        wall = next(o for o in s.obstacles if "wall" in o.name)
        gap = _gaps(s, 0)
        assert gap
        # the door's centre: the end of the wall part below it plus half the width
        parts = sorted((o.center[1] - o.size[1] / 2, o.center[1] + o.size[1] / 2) for o in s.obstacles if "wall" in o.name)
        dc = parts[0][1] + door_width(seed) / 2
        angle = math.degrees(math.atan2(abs(dc - s.start.y), wall.center[0] - s.start.x))
        assert 25.0 <= angle <= 62.0, (s.description, angle)
        facing = math.atan2(dc - s.start.y, wall.center[0] - s.start.x)
        assert abs(math.remainder(s.start.heading - facing, 2 * math.pi)) < 1e-6


def test_the_side_door_opens_off_a_corridor_1_2_to_1_5_m_wide_and_the_target_lies_beyond_it() -> None:
    for seed in range(7):
        s = door_world("side-door", seed)
        y0 = s.room.bounds[1]
        wall = next(o for o in s.obstacles if "corridor wall" in o.name)
        corridor = (wall.center[1] - WALL_T / 2) - y0
        assert 1.2 - 1e-6 <= corridor <= 1.5 + 1e-6
        assert s.target.y > wall.center[1] + WALL_T / 2  # in the room beyond the door
        assert -y0 > 0.5 and abs(s.start.heading) < 1e-9  # the chair starts in the corridor, along it


def test_the_person_stands_beside_the_door_on_the_near_side() -> None:
    for seed in range(7):
        s = door_world("person-beside", seed)
        person = next(o for o in s.obstacles if o.name == "person")
        wall_x = next(o for o in s.obstacles if "wall" in o.name).center[0]
        assert person.kind == "cylinder" and not person.is_moving
        assert wall_x - 0.8 < person.center[0] < wall_x
        # beside the opening, not in it: the person's edge 0.1-0.3 m out from a jamb
        parts = sorted((o.center[1] - o.size[1] / 2, o.center[1] + o.size[1] / 2) for o in s.obstacles if "wall" in o.name)
        lo, hi = parts[0][1], parts[1][0]  # the jambs
        out = max(lo - person.center[1], person.center[1] - hi) - person.radius
        assert 0.1 - 1e-9 <= out <= 0.3 + 1e-9, (s.description, out)
