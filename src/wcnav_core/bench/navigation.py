"""Navigation suites: every controller through every world of a suite, in the same simulator.

Suites (issue 8):

- ``paper``: the five built-in paper scenarios;
- ``random``: ``runs`` (default 100) worlds of :func:`wcnav_core.sim.worldgen.random_world`, seeds
  ``RANDOM_SEED0``, ``RANDOM_SEED0 + 1``, ...;
- ``barn``: the BARN worlds (:mod:`wcnav_core.bench.barn`), the 50 test worlds or all 300;
- ``dropoffs``: ``runs`` (default 4) worlds of each drop-off family of
  :mod:`wcnav_core.sim.dropoff_worlds` (a stair landing beside the route, a kerb across the way with a gap,
  a hole in a corridor, a drop-off behind the chair in its blind band, and a world whose only way crosses
  a drop-off, where "no route" or blocked is the right answer and the run counts as stopped), seeds 0, 1, ...
- ``doors``: ``runs`` (default 7: each clear width of ``DOOR_WIDTHS`` once) worlds of each door family of
  :mod:`wcnav_core.sim.door_worlds` (head-on, from an offset start, a side door off a corridor, two doors in a
  row, a person beside the door); :func:`door_table` gives, per approach, the narrowest width reached and the
  time through the door.

A run succeeds when the target is reached in time with no collision. Per controller the suite reports
``runs``, ``success`` (a rate in [0, 1]), ``collisions`` (counts; a fall over a drop-off is one, and
``falls`` counts those apart in the JSON) and ``timeouts``, ``stopped`` (runs
that ended blocked or without a route), ``mean_time_s`` and ``mean_path_ratio`` (means over the
successful runs; ``null`` when there are none) and ``score``, the mean over all runs of the BARN score
(:func:`wcnav_core.bench.barn.barn_score`). The reference of the score: for ``barn`` the official one
(the world's ``path_files`` length at 2 m/s); for the other suites the shortest collision-free grid
path (:func:`wcnav_core.sim.worldgen.shortest_path_length`, 5 cm cells, the body's half width, no
extra margin) at the chair's top speed (``wheelchair.max_wheel_speed`` of the world's parameters).
The path ratio is a run's path length over that same shortest grid path less the target's tolerance
(a run ends on entering the tolerance disc: 1 m in BARN), on every suite. ``ride`` (issue 17) holds the
medians over all runs (failed ones too) of each run's ride figures (:mod:`wcnav_core.sim.ride`), as
``median_<figure>``, and ``max_a_w_ms2``, the roughest run's ISO 2631-1 weighted acceleration.

Worlds run in a process pool (one task per world, all controllers in it), progress on stderr.
"""

from __future__ import annotations

import math
import os
import statistics
import sys
import textwrap
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, TextIO

from ..config import ConfigError, Params
from ..scenario import Scenario, builtin_scenarios, load_scenario
from .barn import barn_scenario, barn_score, barn_worlds, official_path_length
from .baselines import BASELINES, BaselineFactory

SUITES = ("paper", "random", "barn", "dropoffs", "people", "suspended", "deadends", "doors")
# "wcnav" is the product's default (route planner over the reactive FLC + DVZ); "wcnav-reactive" the
# paper's reactive system alone, so the planner's contribution shows in the same table.
CONTROLLERS = ("wcnav", "wcnav-reactive", *BASELINES)
RANDOM_SEED0 = 1000  # first seed of the random suite
RANDOM_RUNS = 100
DROPOFF_RUNS = 4  # worlds per drop-off family
PEOPLE_RUNS = 8  # worlds per people family (five families)
SCENE_RUNS = 10  # suspended boxes and dead ends: worlds per suite
SIM_SEED = 0  # the simulated Kinect's noise seed of every run


class BenchError(ConfigError):
    """A benchmark request that cannot run (unknown controller or suite); one line for the user."""


@dataclass(frozen=True)
class WorldSpec:
    """One world of a suite, cheap to send to a worker: the worker builds the scenario itself."""

    suite: str
    key: str  # paper: the scenario name; random: the seed; barn: the world index; dropoffs: FAMILY-SEED

    def scenario(self, params: Params) -> Scenario:
        if self.suite == "paper":
            return load_scenario(self.key)
        if self.suite == "random":
            from ..sim.worldgen import random_world

            return random_world(int(self.key), params)
        if self.suite == "barn":
            return barn_scenario(int(self.key))
        if self.suite == "dropoffs":
            from ..sim.dropoff_worlds import dropoff_world, family_of

            return dropoff_world(*family_of(f"dropoffs-{self.key}"), params)
        if self.suite == "doors":
            from ..sim.door_worlds import door_world
            from ..sim.door_worlds import family_of as door_family_of

            return door_world(*door_family_of(f"doors-{self.key}"), params)
        if self.suite in ("people", "suspended", "deadends"):
            from ..sim import scene_worlds

            return scene_worlds.scene_world(*scene_worlds.family_of(self.key), params)
        raise BenchError(f"unknown suite {self.suite!r}")


def suite_worlds(suite: str, *, runs: int | None = None, all_worlds: bool = False) -> list[WorldSpec]:
    """The worlds of a suite, in a fixed order."""
    if suite == "paper":
        return [WorldSpec("paper", name) for name in sorted(n for n in builtin_scenarios() if n.startswith("paper"))]
    if suite == "random":
        n = RANDOM_RUNS if runs is None else runs
        return [WorldSpec("random", str(RANDOM_SEED0 + i)) for i in range(n)]
    if suite == "barn":
        worlds = barn_worlds(all_worlds)
        if runs is not None:
            worlds = worlds[:runs]
        return [WorldSpec("barn", str(i)) for i in worlds]
    if suite == "dropoffs":
        from ..sim.dropoff_worlds import FAMILIES

        n = DROPOFF_RUNS if runs is None else runs
        return [WorldSpec("dropoffs", f"{family}-{seed}") for family in FAMILIES for seed in range(n)]
    if suite == "doors":
        from ..sim.door_worlds import DOOR_WIDTHS
        from ..sim.door_worlds import FAMILIES as DOOR_FAMILIES

        n = len(DOOR_WIDTHS) if runs is None else runs
        return [WorldSpec("doors", f"{family}-{seed}") for family in DOOR_FAMILIES for seed in range(n)]
    if suite == "people":
        from ..sim.scene_worlds import PEOPLE_FAMILIES

        n = PEOPLE_RUNS if runs is None else runs
        return [WorldSpec("people", f"{family}-{seed}") for family in PEOPLE_FAMILIES for seed in range(n)]
    if suite in ("suspended", "deadends"):
        n = SCENE_RUNS if runs is None else runs
        family = "suspended" if suite == "suspended" else "dead-end"
        return [WorldSpec(suite, f"{family}-{seed}") for seed in range(n)]
    raise BenchError(f"unknown suite {suite!r} (known: {', '.join(SUITES)})")


def check_controllers(names: Sequence[str] | None) -> tuple[str, ...]:
    """The controllers to run (default: all); an unknown name is a one-line error."""
    if not names:
        return CONTROLLERS
    out = tuple(n.strip() for n in names if n.strip())
    for n in out:
        if n not in CONTROLLERS:
            raise BenchError(f"--controllers: unknown controller {n!r} (known: {', '.join(CONTROLLERS)})")
    if not out:
        raise BenchError("--controllers: no controller named")
    return out


def _factory(name: str) -> Callable[[Params], Any] | None:
    if name == "wcnav":
        return None  # the simulator's default controller
    if name == "wcnav-reactive":
        from ..sim.loop import reactive_controller

        return reactive_controller
    return BaselineFactory(name)


def _reference(spec: WorldSpec, scenario: Scenario, params: Params) -> tuple[float, float, float]:
    """(shortest grid path [m], score reference path [m], score reference speed [m/s]) of a world."""
    from ..sim.worldgen import shortest_path_length

    shortest = shortest_path_length(scenario, params, cell=0.05, margin=0.0)
    if spec.suite == "barn":
        from .barn import OFFICIAL_SPEED_MS

        return shortest, official_path_length(int(spec.key)), OFFICIAL_SPEED_MS
    return shortest, shortest, params.wheelchair.max_wheel_speed


def run_world(spec: WorldSpec, controllers: Sequence[str], base: Params, seed: int = SIM_SEED) -> list[dict[str, Any]]:
    """Every controller through one world; one record per run (JSON-ready)."""
    from ..sim.loop import simulate

    scenario = spec.scenario(base)
    params = scenario.params(base)
    shortest, ref_path, ref_speed = _reference(spec, scenario, params)
    # A run ends on entering the target's tolerance disc, so it is compared with the shortest path to
    # that disc: the shortest path to the target less the tolerance (exact when its last stretch is straight).
    to_disc = shortest - scenario.target.tolerance_m
    out = []
    for name in controllers:
        t0 = time.perf_counter()
        try:
            res = simulate(scenario, params, seed=seed, controller_factory=_factory(name))
            outcome, time_s, path_m = res.outcome, res.time_s, res.path_length_m
            clearance = res.min_clearance_m if math.isfinite(res.min_clearance_m) else None
            reason = res.reason
            contact = res.contacts[0].kind if res.contacts else ""
            ride = res.ride.to_dict() if res.ride is not None else None
        except Exception as e:  # a controller that raises fails its run; the suite goes on and says why
            outcome, time_s, path_m, clearance, reason = "error", math.nan, math.nan, None, f"{type(e).__name__}: {e}"
            contact, ride = "", None
        success = outcome == "reached"
        out.append(
            {
                "world": scenario.name,
                "controller": name,
                "outcome": outcome,
                "reason": reason,
                "contact": contact,  # the first contact's kind: driven_into | struck_while_standing | ""
                "success": success,
                "time_s": time_s if math.isfinite(time_s) else None,
                "path_length_m": path_m if math.isfinite(path_m) else None,
                "shortest_m": shortest if math.isfinite(shortest) else None,
                "path_ratio": path_m / to_disc if success and math.isfinite(to_disc) and to_disc > 0 else None,
                "min_clearance_m": clearance,
                "score": barn_score(success, time_s, ref_path, ref_speed),
                "ride": ride,  # the run's ride figures (sim/ride.py), null for a run that raised
                "wall_s": time.perf_counter() - t0,
            }
        )
    return out


def _mean(values: list[float]) -> float | None:
    return sum(values) / len(values) if values else None


RIDE_MEDIANS = ("mean_speed_ms", "turn_reversals_per_s", "jerk_p95_ms3", "wheel_reversed_s", "wheel_commanded_back_s",
                "a_w_ms2")


def _median(values: list[float]) -> float | None:
    return float(statistics.median(values)) if values else None


def summarize_ride(records: list[dict[str, Any]]) -> dict[str, float | None]:
    """The ride figures of a controller's runs (every run that has them, failed ones too: a run that stalls
    is a slow ride): ``median_<figure>`` of each figure of :data:`RIDE_MEDIANS`, and ``max_a_w_ms2``, the
    roughest run (issue 17 asks a_w below 0.315 m/s² on every run)."""
    rides = [r["ride"] for r in records if r.get("ride")]
    out: dict[str, float | None] = {f"median_{k}": _median([x[k] for x in rides]) for k in RIDE_MEDIANS}
    out["max_a_w_ms2"] = max((x["a_w_ms2"] for x in rides), default=None)
    return out


def summarize(records: list[dict[str, Any]], controllers: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Per-controller figures of a suite (the issue's JSON keys, plus ``stopped`` and ``errors``)."""
    out: dict[str, dict[str, Any]] = {}
    for name in controllers:
        rs = [r for r in records if r["controller"] == name]
        ok = [r for r in rs if r["success"]]
        out[name] = {
            "runs": len(rs),
            "success": len(ok) / len(rs) if rs else 0.0,
            # a fall over a drop-off is a collision with the world in every table (issue 15)
            "collisions": sum(r["outcome"] in ("collision", "fell") for r in rs),
            "falls": sum(r["outcome"] == "fell" for r in rs),
            # who moved: the chair into something, or something into a chair that stood still (issue 13)
            "driven_into": sum(r.get("contact") == "driven_into" for r in rs),
            "struck_while_standing": sum(r.get("contact") == "struck_while_standing" for r in rs),
            "blocked": sum(r["outcome"] == "blocked" for r in rs),
            "timeouts": sum(r["outcome"] == "timeout" for r in rs),
            "stopped": sum(r["outcome"] in ("stopped", "no_route", "blocked") for r in rs),
            "errors": sum(r["outcome"] == "error" for r in rs),
            "mean_time_s": _mean([r["time_s"] for r in ok]),
            "mean_path_ratio": _mean([r["path_ratio"] for r in ok if r["path_ratio"] is not None]),
            "score": _mean([r["score"] for r in rs]) or 0.0,
            "ride": summarize_ride(rs),
        }
    return out


def _fmt(v: Any, spec: str) -> str:
    width = int(spec.split(".")[0])
    return f"{'-':>{width}}" if v is None else format(v, spec)


def text_table(headers: Sequence[str], rows: Sequence[Sequence[str]], left: Sequence[int] = (0,)) -> list[str]:
    """Rows of already formatted cells as aligned columns, each as wide as its widest cell (a long name
    never pushes the others out of line): the columns in ``left`` (names, units) aligned left, figures right."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)]

    def line(cells: Sequence[str]) -> str:
        return "  ".join(c.ljust(w) if i in left else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))

    head = line(headers)
    return [head, "-" * len(head), *(line(r) for r in rows)]


NAVIGATION_LEGEND = (
    "success: the share of runs that reached the target in time without a collision (the table is ranked by "
    "it); collisions (falls over a drop-off included), timeouts, stopped (blocked or no route): counts of runs; "
    "driven_into / struck: of the collisions, those where the chair moved in the second before the contact / "
    "where something moved into a chair that stood still; mean_time_s and path_ratio: "
    "over the successful runs, path_ratio = path length / the shortest collision-free path; score: the mean "
    "BARN score over all runs, 1[success] x t_opt / clip(time, 2 t_opt, 8 t_opt) with t_opt the shortest "
    "path at the reference speed (BARN: the official path at 2 m/s; other suites: the chair's top speed), "
    "0 for a failed run, at most 0.5: it rewards speed, so rank by success first. Ride (medians over all "
    "runs, failed ones too): speed_ms, the mean speed; rev_per_s, turn-command reversals per second (sign "
    "changes of the step in the commanded w, steps above 0.05 rad/s); jerk_p95, the 95th percentile of "
    "|d2v/dt2| [m/s3]; wheel_back_s, seconds with a wheel turning backwards while the chair moves forward "
    "(v > 0.02 m/s); a_w / a_w_max: the median / largest ISO 2631-1 overall weighted acceleration (Wd, "
    "fore-aft dv/dt and lateral v*w) [m/s2], below 0.315 'not uncomfortable'"
)


def format_table(suite: str, summary: dict[str, dict[str, Any]]) -> str:
    """The suite's figures as a plain-text table: success first, the controllers ranked by it."""
    headers = ("controller", "success", "runs", "collisions", "driven_into", "struck", "timeouts", "stopped",
               "mean_time_s", "path_ratio", "score", "speed_ms", "rev_per_s", "jerk_p95", "wheel_back_s", "a_w",
               "a_w_max")
    ranked = sorted(summary.items(), key=lambda kv: (-kv[1]["success"], -kv[1]["score"]))
    rows = [
        (name, f"{s['success'] * 100:.0f} %", f"{s['runs']:d}", f"{s['collisions']:d}",
         f"{s.get('driven_into', 0):d}", f"{s.get('struck_while_standing', 0):d}", f"{s['timeouts']:d}",
         f"{s['stopped'] + s['errors']:d}", _fmt(s["mean_time_s"], "1.1f").strip(),
         _fmt(s["mean_path_ratio"], "1.2f").strip(), f"{s['score']:.3f}", *_ride_cells(s.get("ride") or {}))
        for name, s in ranked
    ]
    return "\n".join([f"suite {suite}", *text_table(headers, rows), *textwrap.wrap(NAVIGATION_LEGEND, 110)])


_OUTCOME_LETTER = {"reached": "r", "collision": "C", "fell": "F", "timeout": "t", "no_route": "n", "blocked": "b",
                   "stopped": "s", "error": "E"}


def door_table(records: list[dict[str, Any]]) -> str:
    """The doors suite per controller and approach (family): each clear width's outcomes (r reached, n no route,
    b blocked, s stopped, t timeout, C collision, F fell; one letter a run) and the narrowest width reached."""
    from ..sim.door_worlds import DOOR_WIDTHS, FAMILIES, door_passable, door_width, family_of

    lines = []
    for ctrl in dict.fromkeys(r["controller"] for r in records):
        cells: dict[tuple[str, float], str] = {}
        for r in records:
            if r["controller"] != ctrl:
                continue
            fam, seed = family_of(r["world"])
            key = (fam, door_width(seed))
            cells[key] = cells.get(key, "") + _OUTCOME_LETTER.get(r["outcome"], "?")
        headers = (f"{ctrl}: approach", *(f"{w:.2f} m" + ("" if door_passable(w) else " (narrow)") for w in DOOR_WIDTHS),
                   "narrowest reached")
        rows = []
        for fam in FAMILIES:
            reached = [w for w in DOOR_WIDTHS if "r" in cells.get((fam, w), "")]
            rows.append((fam, *(cells.get((fam, w), "-") for w in DOOR_WIDTHS),
                         f"{min(reached):.2f} m" if reached else "none"))
        lines += text_table(headers, rows)
    lines.append("one letter a run: r reached, n no route, b blocked, s stopped, t timeout, C collision, F fell; "
                 "(narrow): narrower than the body plus 2 x 0.03 m, expected to end without a route or blocked")
    return "\n".join(lines)


def _ride_cells(ride: dict[str, Any]) -> tuple[str, ...]:
    keys = (("median_mean_speed_ms", "1.2f"), ("median_turn_reversals_per_s", "1.2f"), ("median_jerk_p95_ms3", "1.1f"),
            ("median_wheel_reversed_s", "1.2f"), ("median_a_w_ms2", "1.3f"), ("max_a_w_ms2", "1.3f"))
    return tuple(_fmt(ride.get(k), spec).strip() for k, spec in keys)


def default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def run_suite(
    suite: str,
    params: Params,
    *,
    controllers: Sequence[str] | None = None,
    runs: int | None = None,
    all_worlds: bool = False,
    jobs: int | None = None,
    stream: TextIO | None = None,
    worlds: Sequence[WorldSpec] | None = None,
) -> dict[str, Any]:
    """Run a suite; print progress and the table on ``stream`` (stderr / stdout); return its JSON object.

    The object is ``{"suite", "controllers": {name: figures}, "worlds", "runs": [records], "wall_s"}``.
    """
    names = check_controllers(controllers)
    specs = list(worlds) if worlds is not None else suite_worlds(suite, runs=runs, all_worlds=all_worlds)
    err = sys.stderr if stream is None else stream
    n_jobs = min(jobs or default_jobs(), max(1, len(specs)))
    t0 = time.perf_counter()
    records: list[dict[str, Any]] = []
    done = 0

    def report(recs: list[dict[str, Any]]) -> None:
        nonlocal done
        done += 1
        brief = ", ".join(f"{r['controller']} {r['outcome']}" for r in recs)
        world = recs[0]["world"] if recs else "?"
        err.write(f"[{suite} {done}/{len(specs)} {time.perf_counter() - t0:6.1f} s] {world}: {brief}\n")
        err.flush()

    if n_jobs <= 1:
        for spec in specs:
            recs = run_world(spec, names, params)
            records += recs
            report(recs)
    else:
        with ProcessPoolExecutor(max_workers=n_jobs) as pool:
            futures = {pool.submit(run_world, spec, names, params): spec for spec in specs}
            for fut in as_completed(futures):
                recs = fut.result()
                records += recs
                report(recs)
    order = {s.key: i for i, s in enumerate(specs)}
    records.sort(key=lambda r: (order.get(_key_of(r["world"]), 0), names.index(r["controller"])))
    summary = summarize(records, names)
    return {
        "suite": suite,
        "controllers": summary,
        "worlds": len(specs),
        "wall_s": time.perf_counter() - t0,
        "runs": records,
    }


def _key_of(world_name: str) -> str:
    """The WorldSpec key of a record's world name (for ordering): 'barn-12' -> '12', 'random-1003' -> '1003',
    'dropoffs-kerb-gap-2' -> 'kerb-gap-2'."""
    for prefix in ("barn-", "random-", "dropoffs-", "doors-"):
        if world_name.startswith(prefix):
            return world_name[len(prefix) :]
    return world_name
