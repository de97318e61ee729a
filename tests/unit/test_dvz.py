"""3D DVZ mathematics (DVZ.md): d_h, binning, intrusion, derivatives against finite differences of I
on ray-cast synthetic scenes, the laws' documented behaviour, the derived zone geometry."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from wcnav_core import dvz
from wcnav_core.bench.controllers import Box, Cylinder, raycast
from wcnav_core.config import DvzParams, Params, WheelchairParams
from wcnav_core.kinematics import body_to_wheels, integrate_arc
from wcnav_core.types import Pose

P = Params()
GEO = dvz.zone_geometry(P)


def _grid(th0, th1, ph0, ph1, step_deg):
    return dvz.RangeGrid(n_theta=round((th1 - th0) / step_deg), n_phi=round((ph1 - ph0) / step_deg),
                         theta_min=math.radians(th0), theta_max=math.radians(th1),
                         phi_min=math.radians(ph0), phi_max=math.radians(ph1))


def _directions(grid):
    th, ph = np.meshgrid(grid.theta_centres(), grid.phi_centres())
    return np.stack([np.cos(th) * np.cos(ph), np.sin(th) * np.cos(ph), np.sin(ph)], -1).reshape(-1, 3)


def _ranges(grid, e, solids, shift=(0.0, 0.0, 0.0), rot=0.0, geo=GEO):
    """Range grid seen from O after the chair moved by ``shift`` (its own axes) and turned by
    ``rot`` about the axle."""
    c, s = math.cos(rot), math.sin(rot)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    o = np.asarray(shift) + r @ geo.origin
    return raycast(o, e @ r.T, solids).reshape(grid.shape)


def test_paper_shape_closed_form_and_reach():
    th = np.linspace(-math.pi, math.pi, 37)
    ph = np.linspace(-1.2, 1.2, 25)[:, None]
    u = np.cos(th) * np.cos(ph)
    for c_x in (1e-4, 0.8, 1e3):
        d_h = dvz.undeformed_radius(th, ph, c_x)
        assert np.allclose(d_h, 5 * c_x / (3 * (3 - 2 * u)), rtol=1e-12, atol=0)
    assert dvz.undeformed_radius(0.0, 0.0, 0.9) == pytest.approx(1.5)  # 5 c_x / 3 ahead
    assert dvz.undeformed_radius(math.pi, 0.0, 0.9) == pytest.approx(0.3)  # c_x / 3 behind
    assert dvz.undeformed_radius(math.pi / 2, 0.0, 0.9) == pytest.approx(0.5)  # 5 c_x / 9 aside


def test_stable_root_keeps_precision_where_b_is_positive():
    # b > 0 (directions behind O) with b^2 >> |4ac|: the naive root cancels, the stable one does not
    a, b, c = np.array([1.0]), np.array([1e8]), -1.0
    root = dvz._stable_root(a, b, c)[0]
    assert root == pytest.approx(1e-8, rel=1e-9)
    assert (-b[0] + math.sqrt(b[0] ** 2 - 4 * a[0] * c)) / 2 != pytest.approx(1e-8, rel=1e-3)


def test_zone_gradient_matches_finite_differences_for_any_ratios():
    th = np.linspace(-3.0, 3.0, 41)
    ph = np.linspace(-1.1, 1.1, 23)[:, None]
    th, ph = np.broadcast_arrays(th, ph)
    for ry, rz, k in ((dvz.SQRT5_3, dvz.SQRT5_3, 2 / 3), (0.7, 1.4, 2 / 3), (1.0, 2.0, 0.3)):
        _, r_th, r_ph = dvz._rho_and_gradient(th, ph, ry, rz, k)
        h = 1e-6
        fd_th = (dvz._rho_and_gradient(th + h, ph, ry, rz, k)[0] - dvz._rho_and_gradient(th - h, ph, ry, rz, k)[0]) / (2 * h)
        fd_ph = (dvz._rho_and_gradient(th, ph + h, ry, rz, k)[0] - dvz._rho_and_gradient(th, ph - h, ry, rz, k)[0]) / (2 * h)
        assert np.allclose(r_th, fd_th, atol=1e-6) and np.allclose(r_ph, fd_ph, atol=1e-6)
    # the paper's dd_h/dth = -(10 c_x/3) sin th cos ph / (3 - 2u)^2
    _, r_th, _ = dvz._rho_and_gradient(th, ph, dvz.SQRT5_3, dvz.SQRT5_3, 2 / 3)
    u = np.cos(th) * np.cos(ph)
    assert np.allclose(r_th, -(10 / 3) * np.sin(th) * np.cos(ph) / (3 - 2 * u) ** 2, atol=1e-12)


def test_bin_points_is_the_per_bin_minimum():
    grid = dvz.RangeGrid.default(P.dvz)
    rng = np.random.default_rng(3)
    pts = rng.uniform(-4, 4, (5000, 3))
    pts[:10] = pts[10:20] * 0.5  # same bins as others, nearer
    out = dvz.bin_points(pts, grid)
    ref = np.full(grid.shape, np.inf)
    for x, y, z in pts:
        r = math.sqrt(x * x + y * y + z * z)
        it = int((math.atan2(y, x) - grid.theta_min) // grid.d_theta) % grid.n_theta
        ip = int((math.atan2(z, math.hypot(x, y)) - grid.phi_min) // grid.d_phi)
        if 0 <= ip < grid.n_phi:
            ref[ip, it] = min(ref[ip, it], r)
    assert np.array_equal(np.isinf(out), np.isinf(ref))
    assert np.allclose(out[np.isfinite(out)], ref[np.isfinite(ref)])


def test_bin_points_rejects_a_bad_shape():
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        dvz.bin_points(np.zeros((4, 2)), dvz.RangeGrid.default(P.dvz))


def test_intrusion_is_exactly_zero_with_nothing_in_the_zone():
    grid = dvz.RangeGrid.default(P.dvz)
    shape = dvz.ZoneShape(GEO, grid)
    empty = np.full(grid.shape, np.inf)
    t = dvz.zone_terms(shape, empty, GEO.c_xmin)
    assert (t.intrusion, t.s, t.j_alpha, t.f_x, t.f_y, t.n_intruded) == (0.0, 0.0, 0.0, 0.0, 0.0, 0)
    # obstacles just outside the zone (beyond d_h everywhere) still give exactly 0
    outside = shape.radius(GEO.c_xmin) * 1.0001
    t = dvz.zone_terms(shape, outside, GEO.c_xmin)
    assert t.intrusion == 0.0 and t.n_intruded == 0
    inside = outside.copy()
    inside[grid.n_phi // 2, grid.n_theta // 2] *= 0.5
    assert dvz.zone_terms(shape, inside, GEO.c_xmin).intrusion > 0.0


SCENES = {
    "pole": ([Cylinder(1.3, 0.25, 0.12, 0.0, 1.2)], (-15, 35, -50, 30)),
    "yawed_box": ([Box((1.0, -0.5, 0.0), (1.4, -0.1, 0.7))], (-40, 5, -55, 15)),
    "two_boxes": ([Box((1.1, 0.2, 0.0), (1.5, 0.6, 0.9)), Box((1.5, -0.6, 0.0), (1.9, -0.3, 0.5))], (-30, 35, -55, 25)),
}


def _slope(f, h):
    xs = np.array([-2.0, -1.0, 1.0, 2.0]) * h
    return float(np.polyfit(xs, [f(x) for x in xs], 1)[0])


@pytest.mark.parametrize("name", list(SCENES))
def test_derivatives_match_finite_differences_of_intrusion(name):
    """J_V, J_a (about the axle, O behind it), F_x and F_y against the slope of I on a 0.1° grid."""
    solids, (th0, th1, ph0, ph1) = SCENES[name]
    grid = _grid(th0, th1, ph0, ph1, 0.1)
    shape = dvz.ZoneShape(GEO, grid)
    e = _directions(grid)
    v = 0.6
    c_x = GEO.c_x(v)
    base = _ranges(grid, e, solids)
    terms = dvz.zone_terms(shape, base, c_x)
    assert terms.intrusion > 1e-3
    h = 0.006
    fx = _slope(lambda x: dvz.intrusion_only(shape, _ranges(grid, e, solids, (x, 0.0, 0.0)), c_x), h)
    fy = _slope(lambda x: dvz.intrusion_only(shape, _ranges(grid, e, solids, (0.0, x, 0.0)), c_x), h)
    ja = _slope(lambda x: dvz.intrusion_only(shape, _ranges(grid, e, solids, rot=x), c_x), h)
    jv = _slope(lambda x: dvz.intrusion_only(shape, base, GEO.c_x(v + x)), 0.01)
    assert terms.f_x == pytest.approx(fx, rel=0.02)
    assert terms.f_y == pytest.approx(fy, rel=0.02)
    assert terms.j_alpha_eff == pytest.approx(ja, rel=0.02)
    assert terms.j_v(v, GEO.lambda_cx) == pytest.approx(jv, rel=0.02)


def test_moving_obstacle_term_g_matches_finite_differences():
    """A pole walking towards the chair raises I: G = dI/dt > 0, = -v_o . F over its bins."""
    grid = _grid(-15, 35, -50, 30, 0.1)
    shape = dvz.ZoneShape(GEO, grid)
    e = _directions(grid)
    vel = np.array([[-0.5, 0.2, 0.0]])
    c_x = GEO.c_x(0.3)

    def ranges_at(t):
        return _ranges(grid, e, [Cylinder(1.0 + vel[0, 0] * t, 0.25 + vel[0, 1] * t, 0.12, 0.0, 1.2)])

    base = ranges_at(0.0)
    labels = np.where(np.isfinite(base), 0, -1)
    g = dvz.zone_terms(shape, base, c_x, labels, vel).g
    fd = _slope(lambda t: dvz.intrusion_only(shape, ranges_at(t), c_x), 0.012)
    assert g > 0.0
    assert g == pytest.approx(fd, rel=0.02)


@pytest.mark.parametrize(("pole_x", "pole_z", "wall_x"), [(0.8, (0.3, 1.1), 1.2), (0.8, (0.4, 1.0), 1.3)])
def test_g_of_a_still_pole_in_front_of_a_moving_wall_matches_finite_differences(pole_x, pole_z, wall_x):
    """A post in front of a wall panel, each its own segment. Only the wall moves: the post's outline stays
    where it is, so G is the wall's own share (DVZ.md §3: a pair's outline belongs to its nearer bin). The
    old rule (a pair for a segment when either bin was its) gave the post the wall's velocity: 27 % too
    large in the second scene; the outline alone without the wall's edge term, 3 % too small."""
    grid = _grid(-30, 30, -40, 30, 0.1)
    shape = dvz.ZoneShape(GEO, grid)
    e = _directions(grid)
    c_x = GEO.c_x(0.6)

    def post(t, v):
        return Cylinder(pole_x + v * t, 0.0, 0.08, *pole_z)

    def wall(t, v):
        return Box((wall_x + v * t, -0.45, 0.2), (wall_x + 0.15 + v * t, 0.45, 1.2))

    post_only = _ranges(grid, e, [post(0.0, 0.0)])
    wall_only = _ranges(grid, e, [wall(0.0, 0.0)])
    base = np.minimum(post_only, wall_only)
    labels = np.full(grid.shape, -1)
    labels[np.isfinite(wall_only) & (wall_only < post_only)] = 0  # the wall's visible bins
    labels[np.isfinite(post_only) & (post_only <= wall_only)] = 1  # the post's
    assert (labels == 0).sum() > 1000 and (labels == 1).sum() > 1000
    for v in (-0.5, 0.5):  # approaching, receding
        vel = np.array([[v, 0.0, 0.0], [0.0, 0.0, 0.0]])  # the wall moves, the post stands
        g = dvz.zone_terms(shape, base, c_x, labels, vel).g
        fd = _slope(lambda t, v=v: dvz.intrusion_only(shape, _ranges(grid, e, [post(t, 0.0), wall(t, v)]), c_x), 0.012)
        assert abs(fd) > 1e-3
        assert g == pytest.approx(fd, rel=0.015), (v, g, fd)
    # the segments' shares add up: each moving alone sums to both moving together, which is -v F_x
    v = -0.5
    g_wall = dvz.zone_terms(shape, base, c_x, labels, np.array([[v, 0, 0], [0, 0, 0]])).g
    g_post = dvz.zone_terms(shape, base, c_x, labels, np.array([[0, 0, 0], [v, 0, 0]])).g
    g_both = dvz.zone_terms(shape, base, c_x, labels, np.array([[v, 0, 0], [v, 0, 0]])).g
    assert g_wall + g_post == pytest.approx(g_both, rel=1e-9)
    assert g_both == pytest.approx(-v * dvz.zone_terms(shape, base, c_x).f_x, rel=1e-9)


def _closed_loop(world, law: str, steps: int, dt: float = 0.02, v0: float = 0.6, step_deg: float = 1.0,
                 params: Params = P):
    """Kinematic closed loop of the pure avoidance law (no FLC, no supervisor) with an all-around
    range grid ray cast from O. Returns the per-step records."""
    geo = dvz.zone_geometry(params)
    grid = dvz.RangeGrid(n_theta=round(360 / step_deg), n_phi=round(132 / step_deg), phi_min=math.radians(-66),
                         phi_max=math.radians(66))
    shape = dvz.ZoneShape(geo, grid)
    e = _directions(grid)
    pose, v, w, tie = Pose(0.0, 0.0, 0.0), v0, 0.0, 0
    out = []
    wc = params.wheelchair
    for _ in range(steps):
        c, s = math.cos(pose.heading), math.sin(pose.heading)
        sol = []
        for b in world:
            dx, dy = b.x - pose.x, b.y - pose.y
            sol.append(Cylinder(c * dx + s * dy, -s * dx + c * dy, b.radius, b.z_lo, b.z_hi))
        ranges = raycast(geo.origin, e, sol).reshape(grid.shape)
        terms = dvz.zone_terms(shape, ranges, geo.c_x(v))
        if law == "paper":
            out_law = dvz.paper_law(terms, v, params.dvz, geo.lambda_cx)
        else:
            out_law = dvz.robust_law(terms, v, 0.0, 0.0, params.dvz, geo.lambda_cx, tie, 1)
        tie = out_law.tie_dir
        v2, w2, saturated = dvz.saturate(v, w, out_law.v_dot, out_law.w, dt, params.dvz, wc)
        out.append({"pose": pose, "v": v, "w": w, "I": terms.intrusion, "saturated": saturated, "n": terms.n_intruded})
        pose = integrate_arc(pose, *body_to_wheels(v2, w2, wc.wheelbase), wc.wheelbase, dt)
        v, w = v2, w2
    return out


def test_lyapunov_function_does_not_increase_on_unsaturated_steps():
    rec = _closed_loop([Cylinder(2.0, 0.15, 0.15, 0.0, 1.2)], "robust", 300, dt=0.01, step_deg=0.5)
    checked = 0
    for a, b in zip(rec, rec[1:]):
        if a["n"] and not a["saturated"]:
            checked += 1
            assert b["I"] ** 2 / 2 <= a["I"] ** 2 / 2 * (1 + 1e-9)
    assert checked >= 10


def test_head_on_wall_does_not_deadlock():
    """A wall straight ahead gives J_a = 0: the latched tie-break turns the chair away, it keeps
    moving and never touches the wall."""
    wall = [Cylinder(2.2, y, 0.08, 0.0, 1.5) for y in np.arange(-2.0, 2.01, 0.15)]
    rec = _closed_loop(wall, "robust", 300, dt=0.05, step_deg=2.0)
    last = rec[-1]
    assert abs(last["pose"].heading) > math.radians(45)
    assert last["v"] > 0.05
    heads = [r["pose"].heading for r in rec]
    side = math.copysign(1.0, last["pose"].heading)
    assert min(side * h for h in heads) > -0.05  # one latched side: it never turned the other way
    from wcnav_core.memory import box_distance, world_to_body

    surface = np.array([[2.2 - 0.08, y, 0.5] for y in np.arange(-2.0, 2.01, 0.01)])
    clearance = min(box_distance(world_to_body(surface, r["pose"]), P.wheelchair).min() for r in rec)
    assert clearance > 0.1


def test_paper_law_stops_short_and_does_not_steer():
    """DVZ.md §6: the brake F c_x/(2 lambda S) starves the steering; the chair stops about
    5 c_xmin / 3 from O and its heading barely changes."""
    rec = _closed_loop([Cylinder(2.6, 0.1, 0.15, 0.0, 1.2)], "paper", 400, dt=0.05, step_deg=2.0)
    last = rec[-1]
    assert last["v"] < 0.02
    assert max(abs(r["pose"].heading) for r in rec) < 0.05
    gap = 2.6 - 0.15 - (last["pose"].x - GEO.origin_back)  # from O to the pole's surface
    assert gap > 0.9 * 5 * GEO.c_xmin / 3 * 0.8


def test_saturation_limits():
    wc, dv = WheelchairParams(), DvzParams()
    v, w, hit = dvz.saturate(0.5, 0.0, 50.0, 5.0, 0.05, dv, wc)
    assert hit and v == pytest.approx(0.5 + wc.max_accel * 0.05) and w == pytest.approx(dv.dw_max * 0.05)
    v, w, hit = dvz.saturate(0.05, 0.0, -50.0, 0.0, 0.05, dv, wc)
    assert hit and v == 0.0  # never reverses
    v, w, _ = dvz.saturate(1.0, 1.0, 0.0, 1.0, 0.05, dv, wc)
    assert v + 0.5 * abs(w) * wc.wheelbase <= wc.max_wheel_speed + 1e-12


def test_zone_geometry_covers_the_body_and_scales_with_it():
    geo = dvz.zone_geometry(P)
    wc = P.wheelchair
    assert geo.zone_height == pytest.approx(wc.height + 0.05)
    assert geo.origin_height == pytest.approx(geo.zone_height / 2)
    assert geo.lambda_cx == pytest.approx(3 / (10 * 0.5 * wc.max_decel))
    corners = dvz._box_corners(wc, geo.zone_height) - geo.origin
    assert geo.contains(corners, geo.c_xmin).all()
    small = P.with_sections({"wheelchair": {"length": 0.5, "width": 0.43, "height": 0.5, "axle_from_rear": 0.25}})
    g2 = dvz.zone_geometry(small)
    assert g2.c_xmin < geo.c_xmin and g2.zone_height < geo.zone_height
    assert g2.contains(dvz._box_corners(small.wheelchair, g2.zone_height) - g2.origin, g2.c_xmin).all()
    # a zone top set below the body is raised to it; explicit values are kept otherwise
    low = dvz.zone_geometry(P.with_sections({"dvz": {"zone_height": 1.0}}))
    assert low.zone_height == pytest.approx(wc.height)
    paper = dvz.zone_geometry(P.with_sections({"wheelchair": {"height": 1.0}, "dvz": {"zone_height": 1.0, "c_xmin": 0.9}}))
    assert paper.zone_height == 1.0 and paper.c_xmin == 0.9 and paper.origin_height == 0.5


def test_default_grid_is_full_azimuth():
    grid = dvz.RangeGrid.default(replace(P.dvz, grid_deg=2.0))
    assert grid.full_azimuth and grid.shape == (66, 180)


def test_one_binning_gives_the_ranges_and_labels_of_the_two_separate_calls() -> None:
    grid = _grid(-180, 180, -66, 66, 4)
    rng = np.random.default_rng(5)
    pts = rng.uniform(-3, 3, (500, 3))
    pts[:3] = 0.0  # at O itself: not binned
    labels = rng.integers(-1, 4, 500)
    ranges, lab = dvz.bin_points_and_labels(pts, labels, grid)
    assert np.array_equal(ranges, dvz.bin_points(pts, grid)) and np.isfinite(ranges).any()
    assert np.array_equal(lab, dvz.bin_labels(pts, labels, grid, ranges)) and (lab >= 0).any()
    assert dvz.bin_points_and_labels(pts, None, grid)[1] is None
