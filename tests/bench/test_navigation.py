"""Navigation suites: worlds, per-run records, the summary's JSON, the table and ``bench_main``."""

from __future__ import annotations

import io
import json

import pytest

from wcnav_core.bench.barn import barn_score
from wcnav_core.bench.navigation import (
    CONTROLLERS,
    BenchError,
    WorldSpec,
    check_controllers,
    format_table,
    run_suite,
    suite_worlds,
    summarize,
)
from wcnav_core.bench.runner import bench_main
from wcnav_core.config import ConfigError, Params

KEYS = {"runs", "success", "collisions", "timeouts", "mean_time_s", "mean_path_ratio", "score"}


def test_suites_list_their_worlds() -> None:
    assert [w.key for w in suite_worlds("paper")] == [
        "paper-dynamic",
        "paper-real-static",
        "paper-static",
        "paper-suspended",
        "paper-suspended-sim",
    ]
    assert len(suite_worlds("random")) == 100 and len(suite_worlds("random", runs=3)) == 3
    assert len(suite_worlds("barn")) == 50 and len(suite_worlds("barn", all_worlds=True)) == 300
    with pytest.raises(BenchError, match="unknown suite"):
        suite_worlds("nope")


def test_controller_names_are_checked() -> None:
    assert check_controllers(None) == CONTROLLERS
    assert check_controllers(["dwa", " apf"]) == ("dwa", "apf")
    with pytest.raises(BenchError, match="unknown controller 'pid'"):
        check_controllers(["dwa", "pid"])


def test_summary_counts_and_means_over_successes() -> None:
    def rec(outcome: str, t: float, ratio: float | None, score: float) -> dict:
        return {"controller": "dwa", "outcome": outcome, "success": outcome == "reached", "time_s": t,
                "path_ratio": ratio, "score": score}

    records = [rec("reached", 10.0, 1.1, 0.4), rec("reached", 20.0, 1.3, 0.2), rec("collision", 3.0, None, 0.0),
               rec("timeout", 60.0, None, 0.0)]
    s = summarize(records, ["dwa"])["dwa"]
    assert KEYS <= set(s)
    assert (s["runs"], s["success"], s["collisions"], s["timeouts"]) == (4, 0.5, 1, 1)
    assert s["mean_time_s"] == pytest.approx(15.0) and s["mean_path_ratio"] == pytest.approx(1.2)
    assert s["score"] == pytest.approx(0.15)
    assert "dwa" in format_table("x", summarize(records, ["dwa"]))


def test_the_ride_summary_takes_medians_and_the_roughest_run() -> None:
    def rec(speed: float, a_w: float) -> dict:
        ride = {"mean_speed_ms": speed, "turn_reversals_per_s": 2 * speed, "jerk_p95_ms3": 10 * speed,
                "wheel_reversed_s": speed, "wheel_commanded_back_s": speed, "a_w_ms2": a_w}
        return {"controller": "wcnav", "outcome": "reached", "success": True, "time_s": 10.0, "path_ratio": 1.0,
                "score": 0.1, "ride": ride}

    records = [rec(0.2, 0.1), rec(0.6, 0.5), rec(0.4, 0.2), {**rec(9.0, 9.0), "ride": None}]  # an errored run
    ride = summarize(records, ["wcnav"])["wcnav"]["ride"]
    assert ride["median_mean_speed_ms"] == pytest.approx(0.4)
    assert ride["median_turn_reversals_per_s"] == pytest.approx(0.8)
    assert ride["median_jerk_p95_ms3"] == pytest.approx(4.0)
    assert ride["median_wheel_reversed_s"] == pytest.approx(0.4)
    assert ride["median_a_w_ms2"] == pytest.approx(0.2) and ride["max_a_w_ms2"] == pytest.approx(0.5)
    row = next(ln for ln in format_table("x", summarize(records, ["wcnav"])).splitlines() if ln.startswith("wcnav"))
    assert row.split()[-6:] == ["0.40", "0.80", "4.0", "0.40", "0.200", "0.500"]
    # no ride at all (old records, every run errored): dashes, not a crash
    empty = summarize([{**rec(0.1, 0.1), "ride": None}], ["wcnav"])
    assert empty["wcnav"]["ride"]["max_a_w_ms2"] is None and "wcnav" in format_table("x", empty)


def test_a_suite_runs_every_controller_on_every_world() -> None:
    out = io.StringIO()
    worlds = [WorldSpec("paper", "paper-static"), WorldSpec("paper", "paper-suspended")]
    res = run_suite("paper", Params(), controllers=["dwa"], worlds=worlds, jobs=2, stream=out)
    assert res["suite"] == "paper" and set(res["controllers"]) == {"dwa"}
    assert KEYS <= set(res["controllers"]["dwa"]) and res["controllers"]["dwa"]["runs"] == 2
    assert "[paper 2/2" in out.getvalue()  # progress on the stream
    for r in res["runs"]:
        assert r["outcome"] in ("reached", "collision", "timeout", "stopped", "no_route", "error")
        assert r["shortest_m"] is not None and r["shortest_m"] > 0
        if r["success"]:
            assert r["path_ratio"] >= 0.97  # no run is much shorter than the shortest grid path
            ref = r["shortest_m"]
            assert r["score"] == pytest.approx(barn_score(True, r["time_s"], ref, Params().wheelchair.max_wheel_speed))
        assert r["ride"] is not None and r["ride"]["mean_speed_ms"] >= 0.0
    assert res["controllers"]["dwa"]["ride"]["max_a_w_ms2"] >= res["controllers"]["dwa"]["ride"]["median_a_w_ms2"]
    json.dumps(res, allow_nan=False)


def test_bench_main_writes_one_suite_object(tmp_path, capsys) -> None:
    path = tmp_path / "random.json"
    rc = bench_main(["random"], str(path), Params(), all_worlds=False, runs=1, jobs=1, controllers=["dwa"])
    assert rc == 0
    data = json.loads(path.read_text())
    assert data["suite"] == "random" and data["controllers"]["dwa"]["runs"] == 1
    assert "suite random" in capsys.readouterr().out


def test_bench_main_refuses_bad_requests_before_running(tmp_path) -> None:
    with pytest.raises(ConfigError, match="unknown controller"):
        bench_main(["paper"], None, Params(), False, None, None, ["nope"])
    with pytest.raises(ConfigError, match="no such folder"):
        bench_main(["paper"], str(tmp_path / "missing" / "x.json"), Params(), False, None, None, None)


def test_the_dropoffs_suite_lists_every_family_and_counts_a_fall_as_a_collision() -> None:
    from wcnav_core.sim.dropoff_worlds import FAMILIES

    specs = suite_worlds("dropoffs")
    assert len(specs) == 4 * len(FAMILIES) and len(suite_worlds("dropoffs", runs=1)) == len(FAMILIES)
    s = specs[5].scenario(Params())
    assert s.name == f"dropoffs-{specs[5].key}" and s.dropoffs

    def rec(outcome: str) -> dict:
        return {"controller": "wcnav", "outcome": outcome, "success": outcome == "reached", "time_s": 1.0,
                "path_ratio": None, "score": 0.0}

    summary = summarize([rec("fell"), rec("collision"), rec("reached"), rec("no_route")], ["wcnav"])["wcnav"]
    assert (summary["collisions"], summary["falls"], summary["stopped"]) == (2, 1, 1)
    row = next(ln for ln in format_table("dropoffs", {"wcnav": summary}).splitlines() if ln.startswith("wcnav"))
    assert " 2 " in row


def test_the_doors_suite_sweeps_each_width_per_approach_and_its_table_names_the_narrowest_reached() -> None:
    from wcnav_core.bench.navigation import door_table
    from wcnav_core.sim.door_worlds import DOOR_WIDTHS, FAMILIES

    specs = suite_worlds("doors")
    assert len(specs) == len(DOOR_WIDTHS) * len(FAMILIES) and len(suite_worlds("doors", runs=2)) == 2 * len(FAMILIES)
    s = specs[3].scenario(Params())
    assert s.name == f"doors-{specs[3].key}" and "door" in s.description

    def rec(world: str, outcome: str) -> dict:
        return {"controller": "wcnav", "world": world, "outcome": outcome}

    # head-on: 0.85 m (seed 3) and 1.20 m (seed 6) reached, 0.80 m (seed 2) blocked; offset: a collision only
    table = door_table([rec("doors-head-on-3", "reached"), rec("doors-head-on-6", "reached"),
                        rec("doors-head-on-2", "blocked"), rec("doors-offset-4", "collision")])
    head = next(ln for ln in table.splitlines() if ln.startswith("head-on"))
    offset = next(ln for ln in table.splitlines() if ln.startswith("offset"))
    assert head.split()[1:] == ["-", "-", "b", "r", "-", "-", "r", "0.85", "m"]
    assert offset.split()[-1] == "none" and " C " in offset
    assert "0.70 m (narrow)" in table.splitlines()[0]


def test_the_table_stays_aligned_with_long_names_and_ranks_by_success_first():
    base = dict(runs=50, collisions=1, timeouts=2, stopped=0, errors=0, mean_time_s=20.0, mean_path_ratio=1.2)
    summary = {
        "dwa": dict(base, success=0.8, score=0.30),  # faster, so a higher score, but fails a fifth of the worlds
        "wcnav-a-rather-long-controller-name": dict(base, success=1.0, score=0.20, mean_time_s=None),
    }
    text = format_table("barn", summary)
    lines = text.splitlines()
    head, rule, first, second = lines[1:5]
    assert head.split()[:2] == ["controller", "success"]
    assert len(first) == len(second) == len(head) == len(rule)
    # every column's right edge is the same on every row
    for word in ("success", "runs", "score"):
        edge = head.index(word) + len(word)
        assert first[edge - 1] != " " and second[edge - 1] != " " and first[edge:edge + 1] in (" ", "")
    assert first.startswith("wcnav-a-rather-long-controller-name") and second.startswith("dwa")
    assert "score" in text.split("\n", 5)[-1] and "BARN" in text  # the legend says what the score is
