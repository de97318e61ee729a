"""The speed suite: each figure of DESIGN.md's performance targets beside a naive reference run in the
same process, with ``ratio`` > 1 meaning wcnav is faster (for times: reference / ours; for the real-time
factor: ours / reference).

Entries (``{"benchmarks": [{"name", "unit", "median", "p90", "reference", "reference_median",
"ratio"}, ...]}``):

- ``flc_call_us`` and ``navigator_step_ms`` come from :mod:`wcnav_core.bench.controllers`,
  ``perception_full_ms`` from :mod:`wcnav_core.bench.perception` (their helpers' own references).
- ``frame_to_grid_ms``: one 640x480 depth frame -> the DVZ range grid: ``Perception.fast`` then
  ``dvz.bin_points`` about the zone origin O. Reference: the paper's PCL order in Open3D (the perception
  benchmark's chain: cloud, 1 cm VoxelGrid, PassThrough at the sensor's range, RANSAC plane removal),
  into the wheelchair frame, and the same ``bin_points``.
- ``frame_to_command_ms``: one 640x480 frame -> a wheel command: ``Perception.fast`` then
  ``Navigator.step``. Reference: the Open3D chain above, then ``Navigator.step``.
- ``gate_ms_500``, ``gate_ms_3k``, ``gate_ms_10k``: one tick of the safety gate with that many obstacle
  points (a wall ahead refusing the first proposals, clutter, a walker): six proposals limited, rolled out
  and checked. Reference: the same checks per candidate on every point (no cut to the tick's reach).
- ``preview_realtime_factor`` (160x120 at 10 Hz, the preview's simulated Kinect) and
  ``preview_realtime_factor_640x480``: simulated seconds per wall-clock second of a 20 s run of
  ``paper-static``. Reference: the same run with the simulator's fast paths off (every pixel's ray
  tested against every solid, no range or image-window culling), on the run's first 5 s at 640x480.
  ``p90`` for a factor is the slow end (the factor of the 90th-percentile wall time).

The frames are the simulated Kinect's (noise on, seed 0) at the start of ``paper-static``.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import sys
import textwrap
import time
from collections.abc import Callable
from typing import Any, TextIO

import numpy as np

from ..config import Params
from ..types import DepthFrame, Observation, Pose

SPEED_SCENARIO = "paper-static"
PREVIEW_DURATION_S = 20.0


def _p90(values: list[float]) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, math.ceil(0.9 * len(s)) - 1)]


def time_entry(
    name: str, unit: str, scale: float, ours_s: list[float], reference: str, ref_s: list[float]
) -> dict[str, Any]:
    """A benchmark entry from per-call wall times [s] (``scale`` converts to ``unit``); ratio = reference / ours."""
    med = statistics.median(ours_s) * scale
    ref_med = statistics.median(ref_s) * scale
    return {
        "name": name,
        "unit": unit,
        "median": med,
        "p90": _p90(ours_s) * scale,
        "reference": reference,
        "reference_median": ref_med,
        "ratio": ref_med / med if med > 0 else None,
    }


def _timed(fn: Callable[[], object], repeat: int, warmup: int = 2) -> list[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


# ----------------------------------------------------------------------------- frames and the naive chain


def speed_frame(params: Params, width: int = 640, height: int = 480) -> tuple[DepthFrame, Pose, tuple[float, float]]:
    """A simulated Kinect frame of the speed scenario at its start pose, with that pose and the target."""
    from ..scenario import load_scenario
    from ..sim.kinect import SimulatedKinect
    from ..sim.world import World

    sc = load_scenario(SPEED_SCENARIO)
    p = sc.params(params)
    kinect = SimulatedKinect(World(sc), p.sensor, width, height, np.random.default_rng(0))
    return kinect.render(sc.start, 0.0), sc.start, (sc.target.x, sc.target.y)


def naive_points(frame: DepthFrame, params: Params) -> np.ndarray:
    """Obstacle points (N, 3) in the wheelchair frame by the paper's PCL order, in Open3D (the reference).

    The perception benchmark's chain (:func:`wcnav_core.bench.perception.open3d_paper_chain`: cloud,
    VoxelGrid 1 cm, PassThrough to the sensor's range, RANSAC plane removal), then into the wheelchair
    frame and cropped at the zone's top, as the DVZ needs them.
    """
    from ..geometry import camera_to_wheelchair
    from ..geometry import zone_top as zone_height
    from .perception import open3d_paper_chain

    pts_cam, _ = open3d_paper_chain(frame, params, cluster=False)
    tf = camera_to_wheelchair(params.sensor)
    pts = pts_cam.astype(np.float64) @ tf[:3, :3].T + tf[:3, 3]
    return pts[pts[:, 2] <= zone_height(params)].astype(np.float32)


# ----------------------------------------------------------------------------- our entries


def bench_frame_to_grid_ms(params: Params, repeat: int = 30) -> dict[str, Any]:
    """640x480 depth frame -> range grid [ms]: Perception.fast + dvz.bin_points, vs the Open3D chain + bin_points."""
    import open3d as o3d

    from ..dvz import RangeGrid, bin_points, zone_geometry
    from ..perception.pipeline import Perception

    frame, _, _ = speed_frame(params)
    perception = Perception(params)
    origin = zone_geometry(params).origin.astype(np.float32)
    grid = RangeGrid.default(params.dvz)

    def ours() -> None:
        obs = perception.fast(frame)
        bin_points(obs.points - origin, grid)

    def ref() -> None:
        bin_points(naive_points(frame, params) - origin, grid)

    o3d.utility.random.seed(0)
    t_ours = _timed(ours, repeat)
    t_ref = _timed(ref, max(3, repeat // 5), warmup=1)
    return time_entry(
        "frame_to_grid_ms", "ms", 1e3, t_ours, "Open3D: cloud, VoxelGrid 1 cm, PassThrough, RANSAC floor; bin_points", t_ref
    )


def bench_frame_to_command_ms(params: Params, repeat: int = 30) -> dict[str, Any]:
    """640x480 depth frame -> wheel command [ms]: Perception.fast + Navigator.step, vs the Open3D chain + step."""
    from ..navigator import Navigator
    from ..perception.pipeline import Perception

    frame, pose, target = speed_frame(params)
    perception = Perception(params)
    nav = Navigator(params)
    ref_nav = Navigator(params)
    clock = [0.0]

    def ours() -> None:
        clock[0] += 0.05
        obs = perception.fast(frame)
        obs = dataclasses.replace(obs, stamp=clock[0])
        nav.step(obs, pose, target, clock[0])

    def ref() -> None:
        clock[0] += 0.05
        obs = Observation(points=naive_points(frame, params), stamp=clock[0])
        ref_nav.step(obs, pose, target, clock[0])

    t_ours = _timed(ours, repeat)
    t_ref = _timed(ref, max(3, repeat // 5), warmup=1)
    return time_entry(
        "frame_to_command_ms", "ms", 1e3, t_ours, "Open3D paper-order perception + Navigator.step", t_ref
    )


def _gate_case(params: Params, n_points: int, seed: int = 0) -> tuple[Any, Any, list[Any]]:
    """A gate, a scene of ``n_points`` obstacle points within 4 m (a wall 0.9 m ahead and clutter), a walker,
    and the navigator's usual six proposals, the first ones refused."""
    from ..control.gate import GateScene, MovingObstacle, Proposal, SafetyGate, gate_points

    rng = np.random.default_rng(seed)
    n_wall = n_points // 5
    wall = np.column_stack([np.full(n_wall, params.wheelchair.front + 0.9), rng.uniform(-1.5, 1.5, n_wall),
                            rng.uniform(0.0, 1.2, n_wall)])
    clutter = np.column_stack([rng.uniform(-4.0, 4.0, (n_points - n_wall, 2)), rng.uniform(0.0, 1.4, n_points - n_wall)])
    ring = np.column_stack([2.0 + 0.25 * np.cos(np.linspace(0, 6.28, 16)), 1.0 + 0.25 * np.sin(np.linspace(0, 6.28, 16))])
    scene = GateScene(gate_points(np.concatenate([wall, clutter]), params.wheelchair),
                      moving=(MovingObstacle(ring, (0.0, -0.5)),))
    gate = SafetyGate(params)
    empty = GateScene(np.zeros((0, 3)))
    for _ in range(15):  # at speed: the first proposals are refused by the wall
        gate.decide([Proposal(0.6, 0.0, "spin up")], empty, 0.05)
    props = [Proposal(0.7, 0.0, "command"), Proposal(0.55, 0.0, "braking"), Proposal(0.0, 0.3, "turn"),
             Proposal(0.15, 0.1, "creep"), Proposal(0.0, 0.6, "turn towards"), Proposal(0.0, -0.6, "turn away")]
    return gate, scene, props


def bench_gate_ms(params: Params, n_points: int, repeat: int = 40) -> dict[str, Any]:
    """One tick of the safety gate [ms] with ``n_points`` obstacle points: six proposals limited, rolled out and
    checked (the sweep, the turn room, the walker's prediction), vs the same checks on every point for every
    candidate (no cut to the tick's reach)."""
    # each timed tick gets a gate of its own, brought to speed beforehand (a gate's last command is its own)
    cases = [_gate_case(params, n_points) for _ in range(repeat + 2)]
    _, scene, props = cases[0]
    ref_gate = _gate_case(params, n_points)[0]

    def ours() -> None:
        gate, _, _ = cases.pop()
        gate.decide(props, scene, 0.05)

    def ref() -> None:
        for q in props:  # the checks per candidate on every point, as before the per-tick cut
            v, w = ref_gate.limited(q.v, q.w, 0.05)
            if ref_gate.is_safe(v, w, scene, 0.05):
                break

    t_ours = _timed(ours, repeat)
    t_ref = _timed(ref, repeat)
    label = f"{n_points // 1000}k" if n_points >= 1000 else str(n_points)
    return time_entry(f"gate_ms_{label}", "ms", 1e3, t_ours, "per-candidate checks on every point", t_ref)


def _naive_kinect_class() -> type:
    from ..sim.kinect import SimulatedKinect

    class NaiveKinect(SimulatedKinect):
        """The simulated Kinect without its fast paths: every pixel's ray against every solid."""

        def true_depth(self, pose: Pose, t: float) -> np.ndarray:
            origin, _ = self.camera_pose(pose)
            c, s = math.cos(pose.heading), math.sin(pose.heading)
            dx = c * self._dx - s * self._dy
            dy = s * self._dx + c * self._dy
            dirs = np.stack([dx.ravel(), dy.ravel(), self._dz.ravel()], axis=1).astype(float)
            depth = self.world.raycast(origin, dirs, t)
            return depth.reshape(self._dz.shape).astype(np.float32)

    return NaiveKinect


def _preview_run(
    params: Params, resolution: tuple[int, int], naive: bool, duration_s: float = PREVIEW_DURATION_S
) -> tuple[float, float]:
    """(simulated time [s], wall time [s]) of one preview run of the speed scenario, ``duration_s`` at most."""
    from ..scenario import load_scenario
    from ..sim.loop import SimSession

    sc = dataclasses.replace(load_scenario(SPEED_SCENARIO), duration_s=duration_s)
    p = sc.params(params)
    t0 = time.perf_counter()
    session = SimSession(sc, p, seed=0, resolution=resolution, sensor_hz=10.0)
    if naive:
        k = session.kinect
        session.kinect = _naive_kinect_class()(session.world, p.sensor, resolution[0], resolution[1], np.random.default_rng(0))
        del k
    while not session.finished:
        session.step()
    return session.t, time.perf_counter() - t0


def bench_preview_realtime_factor(params: Params, resolution: tuple[int, int] = (160, 120), repeat: int = 3) -> dict[str, Any]:
    """Simulated / wall time of a 20 s preview (the loop with the simulated Kinect), vs the naive simulator."""
    ours = [_preview_run(params, resolution, naive=False) for _ in range(repeat)]
    # The naive simulator is slow at 640x480: its factor is measured on the run's first 5 s there.
    ref_s = PREVIEW_DURATION_S if resolution[0] * resolution[1] <= 160 * 120 else 5.0
    ref = [_preview_run(params, resolution, naive=True, duration_s=ref_s)]
    factors = [sim / wall for sim, wall in ours]
    p90 = 1.0 / _p90([wall / sim for sim, wall in ours])  # the slow end: 90th percentile of wall per simulated s
    ref_factor = statistics.median([sim / wall for sim, wall in ref])
    med = statistics.median(factors)
    name = "preview_realtime_factor" if resolution == (160, 120) else f"preview_realtime_factor_{resolution[0]}x{resolution[1]}"
    return {
        "name": name,
        "unit": "x real time",
        "median": med,
        "p90": p90,
        "reference": "the simulator without its fast paths (every ray against every solid)",
        "reference_median": ref_factor,
        "ratio": med / ref_factor if ref_factor > 0 else None,
        "resolution": list(resolution),
        "simulated_s": statistics.median([s for s, _ in ours]),
    }


# ----------------------------------------------------------------------------- the suite


def _helper_entry(module: str, func: str, params: Params) -> dict[str, Any]:
    import importlib

    mod = importlib.import_module(f"wcnav_core.bench.{module}")
    return getattr(mod, func)(params)


def speed_benchmarks(params: Params) -> list[tuple[str, Callable[[], dict[str, Any]]]]:
    """The suite's entries in order: (name, a function that measures it)."""
    return [
        ("flc_call_us", lambda: _helper_entry("controllers", "bench_flc_call_us", params)),
        ("navigator_step_ms", lambda: _helper_entry("controllers", "bench_navigator_step_ms", params)),
        ("perception_full_ms", lambda: _helper_entry("perception", "bench_perception_full", params)),
        ("frame_to_grid_ms", lambda: bench_frame_to_grid_ms(params)),
        ("frame_to_command_ms", lambda: bench_frame_to_command_ms(params)),
        ("gate_ms_500", lambda: bench_gate_ms(params, 500)),
        ("gate_ms_3k", lambda: bench_gate_ms(params, 3000)),
        ("gate_ms_10k", lambda: bench_gate_ms(params, 10000)),
        ("preview_realtime_factor", lambda: bench_preview_realtime_factor(params, (160, 120))),
        ("preview_realtime_factor_640x480", lambda: bench_preview_realtime_factor(params, (640, 480), repeat=1)),
    ]


SPEED_LEGEND = (
    "reference: the same figure measured, in this process, for the naive implementation named below; "
    "ratio: how many times wcnav does better than that reference (> 1: wcnav is faster; for the "
    "real-time factor, ours / the reference's)"
)


def format_speed_table(entries: list[dict[str, Any]]) -> str:
    from .navigation import text_table

    headers = ("benchmark", "median", "p90", "unit", "reference", "ratio")
    rows = []
    failed = []
    notes = []
    for e in entries:
        if "error" in e:
            failed.append(f"{e['name']}: failed: {e['error']}")
            continue
        ratio = "-" if e.get("ratio") is None else f"{e['ratio']:.1f}"
        rows.append((e["name"], f"{e['median']:.3g}", f"{e['p90']:.3g}", e["unit"], f"{e['reference_median']:.3g}",
                     ratio))
        if e.get("reference"):
            notes.append(f"  {e['name']}: reference = {e['reference']}")
    lines = ["suite speed", *text_table(headers, rows, left=(0, 3)), *failed,
             *textwrap.wrap(SPEED_LEGEND + ":", 110), *notes]
    return "\n".join(lines)


def run_speed(params: Params, stream: TextIO | None = None, only: list[str] | None = None) -> dict[str, Any]:
    """Measure every entry (progress on ``stream``, default stderr); a failing entry is reported, not fatal."""
    err = sys.stderr if stream is None else stream
    entries: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for name, fn in speed_benchmarks(params):
        if only is not None and name not in only:
            continue
        err.write(f"[speed {time.perf_counter() - t0:6.1f} s] {name} ...\n")
        err.flush()
        try:
            entry = fn()
        except Exception as e:  # one missing piece must not hide the other figures
            entry = {"name": name, "error": f"{type(e).__name__}: {e}"}
        entries.append(entry)
    return {"benchmarks": entries, "wall_s": time.perf_counter() - t0}
