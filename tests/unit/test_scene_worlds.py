"""The gate's benchmark families (issue 13): many worlds of each kind are valid, seeded and what they say."""

from __future__ import annotations

import math

import pytest

from wcnav_core.config import Params
from wcnav_core.scenario import loads_scenario, scenario_to_toml
from wcnav_core.sim.scene_worlds import FAMILIES, PEOPLE_FAMILIES, family_of, min_walker_gap, scene_world
from wcnav_core.sim.worldgen import is_passable

PARAMS = Params()


@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_draws_valid_seeded_worlds_of_its_kind(family: str) -> None:
    for seed in range(12):
        s = scene_world(family, seed, PARAMS)
        assert s.name == f"{family}-{seed}" and family_of(s.name) == (family, seed)
        assert scenario_to_toml(loads_scenario(scenario_to_toml(s), default_name=s.name)) == scenario_to_toml(s)
        assert scene_world(family, seed, PARAMS) == s  # the same seed, the same world
        walkers = [o for o in s.obstacles if o.is_moving]
        if family in PEOPLE_FAMILIES:
            assert walkers and all(not o.yields for o in walkers)  # people who do not give way
            assert min_walker_gap(s) > 0.5 or family == "head-on"  # nobody starts on the chair
            assert all(0.2 <= o.speed <= 1.0 for o in walkers)
        else:
            assert not walkers
        if family == "suspended":
            unders = [o.center[2] - o.size[2] / 2 for o in s.obstacles]
            assert unders and all(0.4 - 1e-6 <= u <= 1.5 + 1e-6 for u in unders)
        if family == "dead-end":
            assert not is_passable(s, PARAMS)


def test_crossing_people_come_from_both_sides_at_the_speeds_asked() -> None:
    sides, speeds = set(), []
    for seed in range(30):
        w = next(o for o in scene_world("crossing", seed, PARAMS).obstacles if o.is_moving)
        sides.add(math.copysign(1.0, w.waypoints[0][1]))
        speeds.append(w.speed)
    assert sides == {-1.0, 1.0}
    assert min(speeds) < 0.3 and max(speeds) > 0.5 and all(0.2 <= v <= 0.6 for v in speeds)
