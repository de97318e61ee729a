"""Controller benchmarks (``flc_call_us``, ``navigator_step_ms``) and the synthetic scenes they and
the controller tests use: vertical cylinders and axis-aligned boxes, ray cast analytically, so a
closed loop needs no simulator.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..config import Params
from ..types import Observation, Pose


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder (world frame) [m]."""

    x: float
    y: float
    radius: float
    z_lo: float = 0.0
    z_hi: float = 1.0


@dataclass(frozen=True)
class Box:
    """An axis-aligned box (world frame) [m]: lower and upper corners."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]


Solid = Cylinder | Box


def _ray_cylinder(o: np.ndarray, e: np.ndarray, c: Cylinder) -> np.ndarray:
    ox, oy = o[..., 0] - c.x, o[..., 1] - c.y
    ex, ey = e[:, 0], e[:, 1]
    a = ex * ex + ey * ey
    b = 2.0 * (ox * ex + oy * ey)
    cc = ox * ox + oy * oy - c.radius**2
    disc = b * b - 4.0 * a * cc
    out = np.full(e.shape[0], np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        t_side = (-b - sq) / (2.0 * a)
        z = o[..., 2] + t_side * e[:, 2]
        side_ok = (disc >= 0.0) & (a > 1e-15) & (t_side > 0.0) & (z >= c.z_lo) & (z <= c.z_hi)
        out = np.where(side_ok, t_side, out)
        for zc in (c.z_lo, c.z_hi):  # caps
            t_cap = (zc - o[..., 2]) / e[:, 2]
            px, py = ox + t_cap * ex, oy + t_cap * ey
            cap_ok = (t_cap > 0.0) & (px * px + py * py <= c.radius**2)
            out = np.where(cap_ok & (t_cap < out), t_cap, out)
    return out


def _ray_box(o: np.ndarray, e: np.ndarray, bx: Box) -> np.ndarray:
    lo, hi = np.asarray(bx.lo), np.asarray(bx.hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / e
        t1 = (lo - o) * inv
        t2 = (hi - o) * inv
    t1 = np.nan_to_num(t1, nan=-np.inf)
    t2 = np.nan_to_num(t2, nan=np.inf)
    tmin = np.minimum(t1, t2).max(axis=1)
    tmax = np.maximum(t1, t2).min(axis=1)
    hit = (tmax >= np.maximum(tmin, 0.0)) & (tmin > 0.0)
    return np.where(hit, tmin, np.inf)


def raycast(origin: np.ndarray, directions: np.ndarray, solids: tuple[Solid, ...] | list[Solid]) -> np.ndarray:
    """Distance [m] along unit ``directions`` (N, 3) from ``origin`` (3,) to the first solid, inf if none."""
    o = np.asarray(origin, dtype=float)
    e = np.asarray(directions, dtype=float)
    out = np.full(e.shape[0], np.inf)
    for s in solids:
        t = _ray_cylinder(o, e, s) if isinstance(s, Cylinder) else _ray_box(o, e, s)
        out = np.minimum(out, t)
    return out


def to_body_frame(solids: tuple[Solid, ...] | list[Solid], pose: Pose) -> list[Solid]:
    """Express world solids in the wheelchair frame of ``pose`` (boxes must stay axis-aligned: the
    pose's heading must be a multiple of 90 degrees for boxes; cylinders work for any heading)."""
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    out: list[Solid] = []
    for sol in solids:
        if isinstance(sol, Cylinder):
            dx, dy = sol.x - pose.x, sol.y - pose.y
            out.append(Cylinder(c * dx + s * dy, -s * dx + c * dy, sol.radius, sol.z_lo, sol.z_hi))
        else:
            corners = np.array([[x, y] for x in (sol.lo[0], sol.hi[0]) for y in (sol.lo[1], sol.hi[1])]) - (pose.x, pose.y)
            bx = corners @ np.array([[c, -s], [s, c]])
            out.append(Box((bx[:, 0].min(), bx[:, 1].min(), sol.lo[2]), (bx[:, 0].max(), bx[:, 1].max(), sol.hi[2])))
    return out


def sensor_points(solids: tuple[Solid, ...] | list[Solid], pose: Pose, *, mount: tuple[float, float, float] = (0.25, 0.0, 0.9),
                  hfov_deg: float = 57.0, vfov_deg: float = 43.0, pitch_deg: float = 15.0, n_h: int = 80, n_v: int = 60,
                  min_range: float = 0.5, max_range: float = 4.0, zone_top: float | None = None) -> np.ndarray:
    """Obstacle points (N, 3) in the wheelchair frame seen by a pinhole-like depth sensor at ``mount``
    (pitched down) from ``pose``: ray cast through an n_h x n_v grid, valid range only, floor hits
    never produced (no floor solid), points above ``zone_top`` dropped. Use hfov_deg=360 for an
    ideal all-around sensor (then pitch is ignored and rays cover elevations in +-vfov/2)."""
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    if hfov_deg >= 360.0:
        az = np.linspace(-math.pi, math.pi, n_h, endpoint=False)
        el = np.radians(np.linspace(-vfov_deg / 2, vfov_deg / 2, n_v))
        azg, elg = np.meshgrid(az, el)
        d_body = np.stack([np.cos(azg) * np.cos(elg), np.sin(azg) * np.cos(elg), np.sin(elg)], -1).reshape(-1, 3)
    else:
        u = np.tan(np.radians(hfov_deg / 2)) * np.linspace(-1, 1, n_h)
        v = np.tan(np.radians(vfov_deg / 2)) * np.linspace(-1, 1, n_v)
        ug, vg = np.meshgrid(u, v)
        d_cam = np.stack([np.ones_like(ug), -ug, -vg], -1).reshape(-1, 3)  # x fwd, y left, z up
        p = math.radians(pitch_deg)
        rot = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
        d_body = d_cam @ rot.T
        d_body /= np.linalg.norm(d_body, axis=1, keepdims=True)
    d_world = np.stack([c * d_body[:, 0] - s * d_body[:, 1], s * d_body[:, 0] + c * d_body[:, 1], d_body[:, 2]], -1)
    mx, my, mz = mount
    o = np.array([pose.x + c * mx - s * my, pose.y + s * mx + c * my, mz])
    t = raycast(o, d_world, solids)
    ok = np.isfinite(t) & (t >= min_range) & (t <= max_range)
    pts = np.asarray(mount) + d_body[ok] * t[ok, None]
    pts = pts[pts[:, 2] > 0.03]
    if zone_top is not None:
        pts = pts[pts[:, 2] <= zone_top]
    return pts


# --------------------------------------------------------------------------------------------
# Benchmarks


def _timed(fn: Callable[[], object], repeat: int, inner: int = 1) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(inner):
            fn()
        out.append((time.perf_counter() - t0) / inner)
    return out


def _figures(name: str, unit: str, scale: float, ours: list[float], reference: str, ref: list[float]) -> dict:
    med = statistics.median(ours) * scale
    p90 = sorted(ours)[int(0.9 * (len(ours) - 1))] * scale
    ref_med = statistics.median(ref) * scale
    return {"name": name, "unit": unit, "median": med, "p90": p90, "reference": reference,
            "reference_median": ref_med, "ratio": ref_med / med if med > 0 else float("inf")}


def bench_flc_call_us(params: Params | None = None, repeat: int = 200) -> dict:
    """One scalar FuzzyGoalTracker.wheel_speeds call [µs] vs one scikit-fuzzy control-module
    evaluation of the same 35 rules (ControlSystemSimulation.compute)."""
    from skfuzzy import control as ctrl

    from ..flc import FuzzyGoalTracker, skfuzzy_control_system

    p = params or Params()
    tracker = FuzzyGoalTracker(p.flc)
    rng = np.random.default_rng(0)
    ds = rng.uniform(0.0, p.flc.d_max, 64).tolist()
    phis = rng.uniform(-math.pi, math.pi, 64).tolist()
    k = [0]

    def ours() -> None:
        i = k[0] = (k[0] + 1) % 64
        tracker.wheel_speeds(ds[i], phis[i])

    sim = ctrl.ControlSystemSimulation(skfuzzy_control_system(p.flc))

    def ref() -> None:
        i = k[0] = (k[0] + 1) % 64
        sim.input["d"] = ds[i]
        sim.input["phi"] = math.degrees(phis[i])
        sim.compute()

    t_ours = _timed(ours, repeat, inner=200)
    t_ref = _timed(ref, max(5, repeat // 20))
    return _figures("flc_call_us", "us", 1e6, t_ours, "scikit-fuzzy control module (Mamdani, same rules)", t_ref)


def benchmark_scene() -> tuple[list[Solid], Pose, tuple[float, float]]:
    """A room corner with a pole and a box ahead of the chair (the navigator benchmark's world)."""
    solids: list[Solid] = [
        Cylinder(1.6, 0.3, 0.15, 0.0, 1.2),
        Box((2.2, -1.0, 0.0), (2.8, -0.4, 0.8)),
        Box((4.0, -3.0, 0.0), (4.1, 3.0, 2.5)),
        Box((-1.0, 2.0, 0.0), (4.0, 2.1, 2.5)),
    ]
    return solids, Pose(0.0, 0.0, 0.0), (5.0, -0.5)


def naive_step_reference(ref: dict, nav: object, obs: Observation, pose: Pose, target: tuple[float, float], t: float) -> tuple[float, float]:
    """The benchmark's naive reference of one navigator step, the same mathematics written the plain
    way (it never calls Navigator.step): the memory as a Python dict of voxels (every raw point
    merged one by one, every voxel transformed and view-tested one by one), the per-bin minimum in a
    dict, I, S, J_a and the smooth part of F_x in a Python loop over the intruded bins, then the FLC
    and the robust law's speed/turn formula. ``ref`` holds its memory between calls. Returns (V, w)."""
    from ..dvz import sat
    from ..kinematics import wheels_to_body, wrap_angle

    geo, grid, shape, p = nav.geometry, nav.grid, nav.shape, nav.params  # type: ignore[attr-defined]
    vox = p.dvz.memory_voxel
    mem: dict[tuple[int, int, int], tuple[float, float, float, float]] = ref.setdefault("memory", {})
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    visible = nav.world.visible  # type: ignore[attr-defined]
    # 1. memory: drop what the view sees (it is replaced), far and expired voxels; merge the frame
    for key, (wx, wy, wz, stamp) in list(mem.items()):
        dx, dy = wx - pose.x, wy - pose.y
        bx, by = c * dx + s * dy, -s * dx + c * dy
        if math.hypot(bx, by) > p.dvz.memory_radius or t - stamp > p.dvz.memory_s or visible(np.array([[bx, by, wz]]))[0]:
            del mem[key]
    for x, y, z in np.asarray(obs.points, dtype=float).tolist():
        wx, wy = pose.x + c * x - s * y, pose.y + s * x + c * y
        mem[(math.floor(wx / vox), math.floor(wy / vox), math.floor(z / vox))] = (wx, wy, z, t)
    # 2. per-bin minimum range from O
    best: dict[int, float] = {}
    ox, oz = -geo.origin_back, geo.origin_height
    for wx, wy, wz, _ in mem.values():
        dx, dy = wx - pose.x, wy - pose.y
        x, y, z = c * dx + s * dy - ox, -s * dx + c * dy, wz - oz
        if not 0.0 < wz <= geo.zone_height:
            continue
        r = math.sqrt(x * x + y * y + z * z)
        it = int((math.atan2(y, x) - grid.theta_min) // grid.d_theta) % grid.n_theta
        ip = int((math.atan2(z, math.hypot(x, y)) - grid.phi_min) // grid.d_phi)
        if 0 <= ip < grid.n_phi and r < best.get(ip * grid.n_theta + it, math.inf):
            best[ip * grid.n_theta + it] = r
    # 3. zone sums over the intruded bins
    v_prev = ref.get("v", 0.0)
    c_x = geo.c_x(v_prev)
    i_sum = s_sum = ja = fx = 0.0
    rho, rho_th, uv = shape.rho.ravel().tolist(), shape.rho_th.ravel().tolist(), shape.flow["x"]["uv"].ravel().tolist()
    for k, r in best.items():
        dh = c_x * rho[k]
        if r < dh:
            i_sum += dh / r - 1.0
            s_sum += dh / r
            ja -= c_x * rho_th[k] / r
            fx += dh * uv[k] / (r * r)
    da = shape.d_area
    i_sum, s_sum, ja, fx = i_sum * da, s_sum * da, ja * da, fx * da
    # 4. FLC towards the target, then the robust law's formula when intruded
    d = math.hypot(target[0] - pose.x, target[1] - pose.y)
    phi = wrap_angle(math.atan2(target[1] - pose.y, target[0] - pose.x) - pose.heading)
    v_nom, w_nom = wheels_to_body(*nav.flc.wheel_speeds(d, phi), p.wheelchair.wheelbase)  # type: ignore[attr-defined]
    if i_sum <= p.dvz.i_flc_to_dvz:
        v, w = v_nom, w_nom
    else:
        w = -p.dvz.w_s * sat(ja / s_sum / p.dvz.kappa_a)
        jv = 2.0 * geo.lambda_cx * max(v_prev, p.dvz.v_eps) * s_sum / c_x
        v_dot = min((v_nom - v_prev) * p.supervisor.control_hz, -max(0.0, fx * v_prev + ja * w) / jv)
        v = max(0.0, v_prev + v_dot / p.supervisor.control_hz)
    ref["v"] = v
    return v, w


def bench_navigator_step_ms(params: Params | None = None, n_points: int = 30000, repeat: int = 60) -> dict:
    """One Navigator.step [ms] from an observation already in the wheelchair frame (``n_points``
    requested, ~25k obstacle points, Kinect-like 57° view; each step a new frame, so the memory
    merges it) vs :func:`naive_step_reference`, the same step written plainly in Python. Also
    ``reused_median``: a step that gets the same observation again (the simulator's 20 Hz control on
    10 Hz frames), and the per-stage breakdown of the last new-frame step."""
    from ..navigator import Navigator

    p = params or Params()
    solids, pose, target = benchmark_scene()
    side = int(math.sqrt(n_points * 1.6)) + 1
    pts = sensor_points(solids, pose, n_h=side, n_v=side, zone_top=None)
    if len(pts) > n_points:
        pts = pts[np.random.default_rng(0).choice(len(pts), n_points, replace=False)]
    pts = pts.astype(np.float32)
    nav = Navigator(p)
    t = [0.0]

    def ours() -> None:
        t[0] += 0.05
        nav.step(Observation(points=pts, stamp=t[0]), pose, target, t[0])

    for _ in range(5):
        ours()
    t_ours = _timed(ours, repeat)
    breakdown = dict(nav.timings_ms)
    t_reused = []
    for _ in range(max(3, repeat // 4)):  # a new frame, then the same one again (timed), as at 20 Hz on 10 Hz frames
        ours()
        same = Observation(points=pts, stamp=t[0])
        t[0] += 0.05
        t0 = time.perf_counter()
        nav.step(same, pose, target, t[0])
        t_reused.append(time.perf_counter() - t0)
    ref_nav = Navigator(p)
    state: dict = {}

    def ref() -> None:
        t[0] += 0.05
        naive_step_reference(state, ref_nav, Observation(points=pts, stamp=t[0]), pose, target, t[0])

    ref()
    t_ref = _timed(ref, max(3, repeat // 20))
    out = _figures("navigator_step_ms", "ms", 1e3, t_ours, "the same step written plainly in Python (dict memory and bins, loop sums)",
                   t_ref)
    out["points"] = len(pts)
    out["memory_voxels"] = len(nav.memory)
    out["reused_median"] = statistics.median(t_reused) * 1e3
    out["breakdown_ms"] = breakdown
    return out


def run_random_world(seed: int, params: Params | None = None) -> dict:
    """Simulate the navigator in ``random_world(seed)`` (default seed 0, 160x120 @ 10 Hz): a plain
    dict of the outcome, for a process pool (tests/integration/test_random_worlds.py, benchmarks)."""
    from ..sim.loop import simulate
    from ..sim.worldgen import random_world

    p = params or Params()
    world = random_world(seed, p)
    r = simulate(world, world.params(p))
    return {"seed": seed, "outcome": r.outcome, "reason": r.reason, "time_s": r.time_s, "collision_t": r.collision_t,
            "min_clearance_m": r.min_clearance_m, "verdict": r.verdict()}
