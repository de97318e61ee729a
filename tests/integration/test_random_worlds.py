"""The navigator in 50 random passable worlds (issue 3): wcnav_core.sim.worldgen.random_world(seed)
for seeds 0..49, simulated with the preview's 160x120 @ 10 Hz Kinect. At least 95 % reach the
target and none collides; the turn command chatters in few. Two worker processes (the suite runs on 2
cores)."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from wcnav_core.bench.controllers import run_random_world

SEEDS = range(50)


@pytest.fixture(scope="module")
def results() -> list[dict]:
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(run_random_world, SEEDS))


def test_random_worlds_success_at_least_95_percent_and_no_collision(results: list[dict]):
    collisions = [r["verdict"] for r in results if r["outcome"] == "collision"]
    failed = [r["verdict"] for r in results if r["outcome"] != "reached"]
    assert not collisions, collisions
    assert len(results) - len(failed) >= 0.95 * len(results), failed


def test_the_turn_command_chatters_in_few_random_worlds(results: list[dict]):
    # The goal tracker's turn and its fallbacks took turns at the gate's boundary (the wanted turn, then a turn
    # away on the spot, tick after tick), and a free heading flipped between neighbouring directions of its search:
    # 20 of these 50 worlds reversed the turn command more than 1.5 times a second (median 1.05, 90th percentile
    # 3.2; 2026-12-22, stop 23's tree). Still open: a pinch where a turn on the spot each way is blocked after a tick
    # turns back and forth in place (seed 35, 12.6 a second while it stands there; the planner's recovery counts it
    # as standing, and a turn carried on instead kept it from ever backing off).
    rev = {r["seed"]: r["ride"]["turn_reversals_per_s"] for r in results}
    assert float(np.percentile(list(rev.values()), 90)) < 1.5, sorted(rev.items(), key=lambda kv: -kv[1])[:8]
    assert float(np.median(list(rev.values()))) < 0.8, rev
