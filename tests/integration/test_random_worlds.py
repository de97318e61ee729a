"""The navigator in 50 random passable worlds (issue 3): wcnav_core.sim.worldgen.random_world(seed)
for seeds 0..49, simulated with the preview's 160x120 @ 10 Hz Kinect. At least 95 % reach the
target and none collides. Two worker processes (the suite runs on 2 cores)."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

from wcnav_core.bench.controllers import run_random_world

SEEDS = range(50)


def test_random_worlds_success_at_least_95_percent_and_no_collision():
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as pool:
        results = list(pool.map(run_random_world, SEEDS))
    collisions = [r["verdict"] for r in results if r["outcome"] == "collision"]
    failed = [r["verdict"] for r in results if r["outcome"] != "reached"]
    assert not collisions, collisions
    assert len(results) - len(failed) >= 0.95 * len(results), failed
