"""Pure geometry for the views: what to draw, in world coordinates, as numpy arrays.

Nothing here imports Qt or OpenGL, so the shapes are tested without a display. The views
(``mapview``, ``view3d``) turn these arrays into items with one ``setData`` call each.
Units: m, rad; world frame x, y on the floor, z up (DESIGN.md, "Frames and units").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from wcnav_core.config import Params
from wcnav_core.geometry import camera_rotation

# RGBA per mode and the route's colour, shared by the map, the 3D view, the plots and `simulate --plot`:
# one palette, in the core (re-exported here for the views)
from wcnav_core.palette import MODE_COLORS, ROUTE_COLOR

__all__ = ["MODE_COLORS", "ROUTE_COLOR"]

BLIND_RANGE_M = 0.5  # the Kinect v1 sees nothing closer (DESIGN.md); the sensor's min_range is used when set
#: the most points of a live cloud the 3D view draws (and the execution child sends): with Mesa's software
#: OpenGL each point costs the GUI thread about 0.5 us per frame, so 30,000 points are about 14 ms a frame
CLOUD_MAX_POINTS = 30_000
CLOUD_Z_RANGE_M = (0.0, 2.0)  # the height colour ramp of the live cloud: blue at the floor, red at 2 m
#: a drop-off (scenario ``[[dropoffs]]``): a dark patch where the floor is missing, its edge in warning yellow
#: (the colour of a stair nosing), in the map and in the 3D view alike
DROPOFF_FILL: tuple[float, float, float, float] = (0.08, 0.08, 0.10, 0.85)
DROPOFF_EDGE: tuple[float, float, float, float] = (1.0, 0.78, 0.0, 1.0)
DROPOFF_PATCH_Z_M = 0.004  # just above the floor grid (no z-fighting), below the driven path (0.02 m)


def rot2(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def body_corners(params: Params, x: float, y: float, heading: float) -> np.ndarray:
    """The chair body's footprint (4, 2) in the world: the body box of the wheelchair parameters,
    the axle midpoint at (x, y), heading [rad] from +x."""
    w = params.wheelchair
    local = np.array(
        [[w.front, w.width / 2], [-w.axle_from_rear, w.width / 2], [-w.axle_from_rear, -w.width / 2], [w.front, -w.width / 2]]
    )
    return local @ rot2(heading).T + np.array([x, y])


def obstacle_center(ob: Any, t: float) -> tuple[float, float, float]:
    """An obstacle's centre at time t [s] (moving obstacles move; static ones have no ``center_at``)."""
    fn = getattr(ob, "center_at", None)
    c = fn(t) if callable(fn) else ob.center
    return float(c[0]), float(c[1]), float(c[2])


def obstacle_footprint(ob: Any, t: float = 0.0, segments: int = 32) -> np.ndarray:
    """The outline (M, 2) of an obstacle seen from above, closed (first point repeated)."""
    cx, cy, _ = obstacle_center(ob, t)
    if ob.kind == "box":
        sx, sy = float(ob.size[0]) / 2, float(ob.size[1]) / 2
        pts = np.array([[sx, sy], [-sx, sy], [-sx, -sy], [sx, -sy], [sx, sy]])
        return pts @ rot2(math.radians(float(getattr(ob, "yaw_deg", 0.0) or 0.0))).T + np.array([cx, cy])
    a = np.linspace(0.0, 2 * math.pi, segments + 1)
    r = float(ob.radius)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def dropoff_outline(d: Any, segments: int = 48) -> np.ndarray:
    """The edge (M, 2) of a drop-off region seen from above, closed (first point repeated)."""
    cx, cy = float(d.center[0]), float(d.center[1])
    if d.kind == "box":
        sx, sy = float(d.size[0]) / 2, float(d.size[1]) / 2
        pts = np.array([[sx, sy], [-sx, sy], [-sx, -sy], [sx, -sy], [sx, sy]])
        return pts @ rot2(math.radians(float(getattr(d, "yaw_deg", 0.0) or 0.0))).T + np.array([cx, cy])
    a = np.linspace(0.0, 2 * math.pi, segments + 1)
    r = float(d.radius)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def dropoff_patch(d: Any, z: float = DROPOFF_PATCH_Z_M) -> tuple[np.ndarray, np.ndarray]:
    """The region as a flat mesh at height ``z``: vertices (V, 3) (the centre, then the outline) and a
    triangle fan (F, 3) (every region is convex)."""
    ring = dropoff_outline(d)[:-1]
    n = len(ring)
    v = np.vstack([[float(d.center[0]), float(d.center[1])], ring])
    v = np.column_stack([v, np.full(n + 1, z)])
    k = np.arange(n)
    faces = np.column_stack([np.zeros(n, dtype=np.int32), 1 + k, 1 + (k + 1) % n]).astype(np.int32)
    return v, faces


def dropoff_edge_lines(d: Any, z: float = DROPOFF_PATCH_Z_M + 0.002) -> np.ndarray:
    """The region's edge as line segments (2K, 3) at height ``z`` (GL "lines" mode)."""
    ring = dropoff_outline(d)
    a, b = ring[:-1], ring[1:]
    seg = np.empty((2 * len(a), 3), dtype=np.float32)
    seg[0::2, :2], seg[1::2, :2], seg[:, 2] = a, b, z
    return seg


def obstacle_z_range(ob: Any) -> tuple[float, float]:
    """Bottom and top of an obstacle solid [m]."""
    cz = float(ob.center[2])
    if ob.kind == "box":
        h = float(ob.size[2]) / 2
    elif ob.kind == "cylinder":
        h = float(ob.height) / 2
    else:
        h = float(ob.radius)
    return cz - h, cz + h


def path_segments_by_mode(xs: np.ndarray, ys: np.ndarray, modes: list[str]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Split a path into one polyline per mode with NaN breaks, so each mode is one plot item.

    A segment from sample k to k+1 takes the mode of sample k (the command applied over it).
    """
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    n = len(xs)
    for mode in MODE_COLORS:
        px: list[float] = []
        py: list[float] = []
        for k in range(n - 1):
            if modes[k] != mode:
                continue
            if px and (px[-1] != xs[k] or py[-1] != ys[k]):
                px.append(math.nan)
                py.append(math.nan)
            if not px or math.isnan(px[-1]):
                px.append(float(xs[k]))
                py.append(float(ys[k]))
            px.append(float(xs[k + 1]))
            py.append(float(ys[k + 1]))
        out[mode] = (np.asarray(px, dtype=float), np.asarray(py, dtype=float))
    return out


def route_points(route: Any, z: float | None = None) -> np.ndarray:
    """The planned route (a list of world (x, y) points [m], ``SimResult.route``) as an (N, 2) float array,
    or (N, 3) float32 lifted to height ``z`` [m] for the 3D view; empty arrays for no route."""
    pts = np.asarray(list(route or []), dtype=np.float64).reshape(-1, 2)
    if z is None:
        return pts
    return np.column_stack([pts, np.full(len(pts), z)]).astype(np.float32)


def segment_colors(modes: list[str]) -> np.ndarray:
    """RGBA (N, 4) per sample for a line strip coloured by mode."""
    grey = (0.6, 0.6, 0.6, 1.0)
    return np.array([MODE_COLORS.get(m, grey) for m in modes], dtype=np.float32).reshape(-1, 4)


def height_colors(z: np.ndarray, z_lo: float = 0.0, z_hi: float = 2.0) -> np.ndarray:
    """RGBA (N, 4) float32 for points coloured by height: blue at the floor to red at z_hi [m]."""
    s = np.clip((np.asarray(z, dtype=np.float32) - z_lo) / max(z_hi - z_lo, 1e-6), 0.0, 1.0)
    out = np.empty((s.shape[0], 4), dtype=np.float32)
    # a short, perceptually ordered ramp: blue -> cyan -> yellow -> red
    out[:, 0] = np.clip(2.0 * s - 0.5, 0.0, 1.0)
    out[:, 1] = np.clip(1.5 - np.abs(2.0 * s - 1.0) * 1.5, 0.0, 1.0)
    out[:, 2] = np.clip(1.0 - 2.0 * s, 0.0, 1.0)
    out[:, 3] = 1.0
    return out


def decimate(points: np.ndarray, max_points: int, rng: np.random.Generator | None = None) -> np.ndarray:
    """At most ``max_points`` rows of ``points``: an even stride keeps the cloud's structure and costs O(N)."""
    n = points.shape[0]
    if n <= max_points:
        return points
    step = math.ceil(n / max_points)
    return points[::step][:max_points]


def cloud_for_view(points: np.ndarray, max_points: int = CLOUD_MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """A live cloud (N, 3) [m] as the 3D view draws it: at most ``max_points`` points (float32, contiguous)
    and their height colours (float32 RGBA). Built where the cloud is made (the execution child), so the
    GUI thread only uploads it."""
    pts = np.ascontiguousarray(decimate(np.asarray(points, dtype=np.float32).reshape(-1, 3), max_points))
    return pts, height_colors(pts[:, 2], *CLOUD_Z_RANGE_M)


@dataclass(frozen=True)
class Ellipsoid:
    """The DVZ security zone as drawn: centre (world), semi-axes (along the chair's x, y, z) and yaw [rad]."""

    center: tuple[float, float, float]
    semi_axes: tuple[float, float, float]
    yaw: float


def dvz_zone(params: Params, x: float, y: float, heading: float, speed: float) -> tuple[Ellipsoid, float]:
    """The security zone at speed V [m/s] for a chair at (x, y, heading) and the zone's top [m].

    Uses the core's resolved zone (``wcnav_core.dvz.zone_geometry``), so the drawing is the controller's:
    c_x(V) = lambda V² + c_xmin, c_y = ratio_y c_x, c_z = ratio_z c_x, centred centre_ratio c_x ahead of
    the origin O, which sits origin_back behind the axle at origin_height (DVZ.md).
    """
    g = _zone_geometry(params)
    cx = float(g.c_x(abs(speed)))
    ahead = -float(g.origin_back) + float(g.centre_ratio) * cx
    c, s = math.cos(heading), math.sin(heading)
    e = Ellipsoid((x + ahead * c, y + ahead * s, float(g.origin_height)),
                  (cx, float(g.ratio_y) * cx, float(g.ratio_z) * cx), heading)
    return e, float(g.zone_height)


@lru_cache(maxsize=4)
def _zone_geometry(params: Params) -> Any:
    """The resolved zone for these (immutable, hashable) parameters: resolving it searches the origin's
    offset, far too slow to repeat at every frame of the 3D view."""
    from wcnav_core.dvz import zone_geometry

    return zone_geometry(params)


def dvz_ellipsoid(params: Params, x: float, y: float, heading: float, speed: float) -> Ellipsoid:
    return dvz_zone(params, x, y, heading, speed)[0]


def ellipsoid_mesh(e: Ellipsoid, rows: int = 12, cols: int = 24, z_clip: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangle faces (F, 3) of an ellipsoid, optionally flattened onto z_clip
    (the DVZ is truncated by the floor and by the zone's top)."""
    th = np.linspace(0.0, math.pi, rows + 1)
    ph = np.linspace(0.0, 2 * math.pi, cols, endpoint=False)
    st, ct = np.sin(th)[:, None], np.cos(th)[:, None]
    a, b, c = e.semi_axes
    x = a * st * np.cos(ph)[None, :]
    y = b * st * np.sin(ph)[None, :]
    z = c * np.broadcast_to(ct, x.shape)
    v = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    cy, sy = math.cos(e.yaw), math.sin(e.yaw)
    r = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    v = v @ r.T + np.asarray(e.center)
    if z_clip is not None:
        v[:, 2] = np.clip(v[:, 2], z_clip[0], z_clip[1])
    return v, _sphere_faces(rows, cols)


@lru_cache(maxsize=8)
def _sphere_faces(rows: int, cols: int) -> np.ndarray:
    """Triangles of a (rows + 1) x cols latitude-longitude grid (the same for every zone: computed once)."""
    i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    j2 = (j + 1) % cols
    p, q, r, s = i * cols + j, i * cols + j2, (i + 1) * cols + j, (i + 1) * cols + j2
    faces = np.stack([np.stack([p, r, q], -1), np.stack([q, r, s], -1)], axis=2).reshape(-1, 3).astype(np.int32)
    faces.setflags(write=False)  # shared between calls
    return faces


def box_mesh(center: tuple[float, float, float], size: tuple[float, float, float], yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (8, 3) and faces (12, 3) of a box of full extents ``size`` rotated by ``yaw`` about z."""
    sx, sy, sz = (float(s) / 2 for s in size)
    v = np.array([[x, y, z] for z in (-sz, sz) for y in (-sy, sy) for x in (-sx, sx)], dtype=float)
    c, s = math.cos(yaw), math.sin(yaw)
    v = v @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T + np.asarray(center, dtype=float)
    faces = np.array(
        [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]],
        dtype=np.int32,
    )
    return v, faces


def cylinder_mesh(center: tuple[float, float, float], radius: float, height: float, cols: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A closed vertical cylinder (V, 3), (F, 3)."""
    a = np.linspace(0.0, 2 * math.pi, cols, endpoint=False)
    cx, cy, cz = center
    ring = np.column_stack([cx + radius * np.cos(a), cy + radius * np.sin(a)])
    bot = np.column_stack([ring, np.full(cols, cz - height / 2)])
    top = np.column_stack([ring, np.full(cols, cz + height / 2)])
    v = np.vstack([bot, top, [[cx, cy, cz - height / 2], [cx, cy, cz + height / 2]]])
    faces = []
    for j in range(cols):
        j2 = (j + 1) % cols
        faces += [(j, j2, cols + j), (j2, cols + j2, cols + j), (2 * cols, j2, j), (2 * cols + 1, cols + j, cols + j2)]
    return v, np.asarray(faces, dtype=np.int32)


def obstacle_mesh(ob: Any, t: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    c = obstacle_center(ob, t)
    if ob.kind == "box":
        return box_mesh(c, tuple(ob.size), math.radians(float(getattr(ob, "yaw_deg", 0.0) or 0.0)))
    if ob.kind == "cylinder":
        return cylinder_mesh(c, float(ob.radius), float(ob.height))
    r = float(ob.radius)
    return ellipsoid_mesh(Ellipsoid(c, (r, r, r), 0.0), rows=10, cols=16)


def chair_mesh(params: Params, x: float, y: float, heading: float) -> tuple[np.ndarray, np.ndarray]:
    """The chair's body box in the world."""
    w = params.wheelchair
    mid = (w.front - w.axle_from_rear) / 2
    c, s = math.cos(heading), math.sin(heading)
    return box_mesh((x + mid * c, y + mid * s, w.height / 2), (w.length, w.width, w.height), heading)


def _cam_to_world(params: Params, x: float, y: float, heading: float) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (3, 3) and position (3,) of the camera optical frame in the world."""
    sp = params.sensor
    r_body = camera_rotation(sp.pitch_deg, sp.yaw_deg)
    c, s = math.cos(heading), math.sin(heading)
    r_world = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    pos = r_world @ np.array([sp.mount_x, sp.mount_y, sp.mount_z]) + np.array([x, y, 0.0])
    return r_world @ r_body, pos


def frustum_corner_rays(params: Params) -> np.ndarray:
    """Unit-depth rays (4, 3) through the image corners in the optical frame (TL, TR, BR, BL)."""
    sp = params.sensor
    us = np.array([-0.5, sp.width_px - 0.5, sp.width_px - 0.5, -0.5])
    vs = np.array([-0.5, -0.5, sp.height_px - 0.5, sp.height_px - 0.5])
    return np.column_stack([(us - sp.cx) / sp.fx, (vs - sp.cy) / sp.fy, np.ones(4)])


def frustum_lines(params: Params, x: float, y: float, heading: float) -> np.ndarray:
    """Line segments (2K, 3) of the sensor's field of view in the world: the near plane at min_range
    (the blind zone), the far plane at max_range and the four edges, each edge clipped at the floor."""
    sp = params.sensor
    rot, pos = _cam_to_world(params, x, y, heading)
    rays = frustum_corner_rays(params) @ rot.T  # world directions, unit optical depth

    def at(depth: float) -> np.ndarray:
        pts = pos + depth * rays
        return clip_to_floor(pos, pts)

    near, far = at(max(sp.min_range, 0.0) or BLIND_RANGE_M), at(sp.max_range)
    segs: list[np.ndarray] = []
    for k in range(4):
        k2 = (k + 1) % 4
        segs += [near[k], near[k2], far[k], far[k2], pos, far[k]]
    return np.asarray(segs, dtype=np.float32)


def clip_to_floor(origin: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Move points below the floor back along their ray from ``origin`` onto z = 0."""
    out = pts.copy()
    below = out[:, 2] < 0.0
    if np.any(below) and origin[2] > 0.0:
        d = out[below] - origin
        t = origin[2] / np.maximum(origin[2] - out[below, 2], 1e-9)
        out[below] = origin + d * t[:, None]
    return out


@dataclass(frozen=True)
class MountCoverage:
    """What the mount cannot see, along the chair's centre line (wheelchair frame, m).

    ``floor_near``: the first floor point in view ahead of the axle (floor closer than this is hidden by the
    lower edge of the image or by the blind range); ``height_at_max``: the top of the view at max_range
    (anything higher there is above the upper edge); ``blind_range``: the nearest valid depth.
    """

    floor_near: float
    floor_far: float
    height_at_max: float
    blind_range: float


def mount_coverage(params: Params) -> MountCoverage:
    """Where the lower and upper image edges meet the floor / the far range, on the centre line."""
    sp = params.sensor
    half_v = math.atan2(sp.height_px / 2, sp.fy)
    pitch = math.radians(sp.pitch_deg)
    low = pitch + half_v  # angle below horizontal of the lower edge
    up = pitch - half_v  # of the upper edge (negative: looks up)
    blind = max(sp.min_range, 0.0) or BLIND_RANGE_M
    floor_near = sp.mount_x + (sp.mount_z / math.tan(low) if low > 1e-6 else math.inf)
    # the blind range hides floor nearer than where a ray at depth min_range lands
    floor_near = max(floor_near, sp.mount_x + blind * math.cos(low))
    floor_far = sp.mount_x + (sp.mount_z / math.tan(up) if up > 1e-6 else math.inf)
    height_at_max = sp.mount_z - sp.max_range * math.sin(up)
    return MountCoverage(floor_near, floor_far, height_at_max, blind)


def blind_floor_polygon(params: Params, x: float, y: float, heading: float) -> np.ndarray:
    """A floor polygon (4, 3) ahead of the chair that the mount cannot see (below the lower edge and in
    the blind zone), for drawing as a translucent patch."""
    cov = mount_coverage(params)
    sp = params.sensor
    half_w = math.tan(math.atan2(sp.width_px / 2, sp.fx))
    x0, x1 = sp.mount_x, cov.floor_near
    d0 = 0.05
    d1 = max(x1 - sp.mount_x, d0)
    local = np.array([[x0, d0 * half_w], [x1, d1 * half_w + 0.0], [x1, -d1 * half_w], [x0, -d0 * half_w]])
    world = local @ rot2(heading).T + np.array([x, y])
    return np.column_stack([world, np.full(4, 0.005)])


def grid_extent(scenario: Any) -> tuple[float, float, float, float]:
    """The floor area to draw: the room when there is one, else the start/target/obstacles plus a margin."""
    room = getattr(scenario, "room", None) if scenario is not None else None
    if room is not None:
        b = [float(v) for v in room.bounds]
        return b[0], b[1], b[2], b[3]
    xs: list[float] = [-3.0, 3.0]
    ys: list[float] = [-3.0, 3.0]
    if scenario is not None:
        xs += [float(scenario.start.x), float(scenario.target.x)]
        ys += [float(scenario.start.y), float(scenario.target.y)]
        for ob in scenario.obstacles:
            xs.append(float(ob.center[0]))
            ys.append(float(ob.center[1]))
        for d in getattr(scenario, "dropoffs", ()) or ():
            ring = dropoff_outline(d)
            xs += [float(ring[:, 0].min()), float(ring[:, 0].max())]
            ys += [float(ring[:, 1].min()), float(ring[:, 1].max())]
    return min(xs) - 1.0, min(ys) - 1.0, max(xs) + 1.0, max(ys) + 1.0
