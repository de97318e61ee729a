"""The drop-off world families (issue 15): seeded, valid, passable when they should be, and each one the
kind of place it says it is."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wcnav_core.config import Params
from wcnav_core.scenario import Scenario, loads_scenario, scenario_to_toml
from wcnav_core.sim.collision import dropoff_distances
from wcnav_core.sim.dropoff_worlds import FAMILIES, dropoff_world, family_of
from wcnav_core.sim.kinect import SimulatedKinect
from wcnav_core.sim.world import World
from wcnav_core.sim.worldgen import PASSABLE_MARGIN_M, is_passable, route
from wcnav_core.types import Pose

SEEDS = range(8)


@pytest.mark.parametrize("family", FAMILIES)
def test_a_family_is_seeded_valid_and_passable_only_when_it_should_be(family: str) -> None:
    p = Params()
    for seed in SEEDS:
        s = dropoff_world(family, seed, p)
        assert s == dropoff_world(family, seed, p)  # the same seed, the same world
        assert s.name == f"dropoffs-{family}-{seed}" and family_of(s.name) == (family, seed)
        assert s.dropoffs and s.room is not None
        assert loads_scenario(scenario_to_toml(s), source=s.source, default_name=s.name) == s
        assert is_passable(s, p, PASSABLE_MARGIN_M) == (family != "no-way"), s.description
    assert dropoff_world(family, 0, p) != dropoff_world(family, 1, p)


def test_the_reference_route_keeps_the_body_off_every_region() -> None:
    wc = Params().wheelchair
    for family in FAMILIES[:-1]:
        for seed in range(3):
            s = dropoff_world(family, seed)
            length, pts = route(s, margin=0.0)
            assert math.isfinite(length)
            w = World(s)
            for a, b in zip(pts[1:-2], pts[2:-1]):
                # the route holds the axle width / 2 from every region: a body turned along it is clear
                heading = math.atan2(b[1] - a[1], b[0] - a[0])
                d = dropoff_distances(Pose(a[0], a[1], heading), w, wc)
                assert np.all(d > -1e-9)


def test_no_way_has_no_route() -> None:
    for seed in SEEDS:
        assert not math.isfinite(route(dropoff_world("no-way", seed), margin=0.0)[0])


def test_kerb_gap_has_one_gap_across_the_way() -> None:
    wc = Params().wheelchair
    for seed in SEEDS:
        s = dropoff_world("kerb-gap", seed)
        _x0, y0, _x1, y1 = s.room.bounds
        spans = sorted((d.center[1] - d.size[1] / 2, d.center[1] + d.size[1] / 2) for d in s.dropoffs)
        covered_lo, covered_hi = spans[0][0], spans[-1][1]
        gaps = [b[0] - a[1] for a, b in zip(spans, spans[1:])]
        if covered_lo > y0:
            gaps.append(covered_lo - y0)
        if covered_hi < y1:
            gaps.append(y1 - covered_hi)
        assert len(gaps) == 1 and wc.width + 0.3 <= gaps[0] <= 1.45
        assert all(0.1 <= d.depth <= 0.2 for d in s.dropoffs)


def test_a_stair_landing_is_beside_the_route_not_on_it() -> None:
    for seed in SEEDS:
        s = dropoff_world("stair-landing", seed)
        (d,) = s.dropoffs
        near_edge = abs(d.center[1]) - d.size[1] / 2
        assert 0.45 <= near_edge <= 0.8 and d.depth >= 1.0


def test_the_blind_band_edge_behind_is_never_seen_from_the_start() -> None:
    p = Params()
    wc = p.wheelchair
    for seed in SEEDS:
        s = dropoff_world("blind-band", seed)
        (d,) = s.dropoffs
        rear_gap = s.start.x - (d.center[0] + d.size[0] / 2)  # from the axle back to the edge
        assert wc.axle_from_rear + 0.1 < rear_gap <= wc.axle_from_rear + 0.5  # in the 0.5 m band behind the rear
        assert abs(math.atan2(s.target.y - s.start.y, s.target.x - s.start.x)) < math.pi / 2  # less than a quarter turn
        without = Scenario(s.name, "", s.duration_s, s.start, s.target, s.room, s.obstacles)
        seen = SimulatedKinect(World(s), p.sensor, 160, 120).true_depth(s.start, 0.0)
        unseen = SimulatedKinect(World(without), p.sensor, 160, 120).true_depth(s.start, 0.0)
        np.testing.assert_array_equal(seen, unseen)  # nothing of the drop is in view at the start


def test_an_unknown_family_and_name() -> None:
    with pytest.raises(ValueError, match="unknown drop-off family"):
        dropoff_world("cliff", 0)
    with pytest.raises(ValueError, match="not a drop-off world name"):
        family_of("random-12")
