"""The simulated Kinect v1: depth frames raycast from the sensor mount into the 3D world.

DESIGN.md, "Frames and units": libfreenect's intrinsics at 640x480 (scaled for other resolutions by
binning, :meth:`Intrinsics.scaled`), valid depth 0.5-4 m (NaN outside, and where nothing is hit),
random depth error σ(z) = 0.0012 + 0.0019 (z − 0.4)² m (Nguyen et al. 2012; another camera's with
``sensor.model``: ``SensorParams.depth_sigma``), and invalid pixels near
depth edges (the Kinect's mixed pixels and projector shadows drop out there), all drawn from the
generator passed in, so a seed gives the same frames.

Speed: the rays are computed once per resolution in the wheelchair frame with unit optical depth,
so a hit's ray parameter *is* the pixel's depth; per frame they are only turned by the chair's
heading. The floor's depth does not depend on the pose at all (precomputed; a drop-off replaces it on
the pixels whose floor crossing lies in the region, tested on the rectangle its opening projects to), the walls use the
room-interior exit test, and each obstacle is tested only on the image rectangle its bounding box
projects to (and not at all when beyond range or behind the camera).
"""

from __future__ import annotations

import math

import numpy as np

from ..config import SensorParams
from ..geometry import camera_to_wheelchair, pixel_rays, sensor_intrinsics
from ..types import DepthFrame, Intrinsics, Pose
from .world import World, _inside_room, pit_exit_local, ray_room_interior, ray_solid

# Edge dropouts: a pixel whose 4-neighbour is nearer by more than this jump in inverse depth [1/m]
# (1.5 m in front of 1.7 m trips it, 3.5 m in front of 3.8 m does not) is behind a depth edge; each
# such pixel is invalid with this probability.
EDGE_INV_DEPTH_JUMP = 0.03
EDGE_DROPOUT_P = 0.5


def depth_sigma(z: np.ndarray | float) -> np.ndarray | float:
    """Standard deviation of the Kinect v1's axial depth error at depth z [m] (Nguyen et al. 2012)."""
    return 0.0012 + 0.0019 * (z - 0.4) ** 2


class SimulatedKinect:
    """Renders :class:`DepthFrame` s of a :class:`World` as the mounted Kinect sees them.

    ``width`` x ``height`` is the output resolution (the sensor's intrinsics are given at
    ``sensor.width_px`` x ``sensor.height_px`` and scaled). ``rng`` draws the noise and dropouts.
    """

    def __init__(
        self,
        world: World,
        sensor: SensorParams,
        width: int | None = None,
        height: int | None = None,
        rng: np.random.Generator | None = None,
        *,
        edge_dropout: float = EDGE_DROPOUT_P,
    ) -> None:
        self.world = world
        self.sensor = sensor
        base = sensor_intrinsics(sensor)
        w = int(width if width is not None else sensor.width_px)
        h = int(height if height is not None else sensor.height_px)
        if w < 2 or h < 2:
            raise ValueError(f"image size must be at least 2x2, got {w}x{h}")
        self.intrinsics: Intrinsics = base if (w, h) == (base.width, base.height) else base.scaled(w, h)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.edge_dropout = float(edge_dropout)
        self._seq = 0
        cam = camera_to_wheelchair(sensor)
        self._rot = cam[:3, :3]
        self._mount = cam[:3, 3].copy()
        rays = pixel_rays(self.intrinsics) @ self._rot.T  # (H, W, 3) in the wheelchair frame, unit optical z
        self._dx = np.ascontiguousarray(rays[..., 0], dtype=np.float32)
        self._dy = np.ascontiguousarray(rays[..., 1], dtype=np.float32)
        self._dz = np.ascontiguousarray(rays[..., 2], dtype=np.float32)
        with np.errstate(divide="ignore"):
            floor = np.where(self._dz < 0, -sensor.mount_z / self._dz, np.inf)
        self._floor = floor.astype(np.float32)
        with np.errstate(invalid="ignore"):  # where each ray meets the floor, chair frame (NaN: never)
            self._floor_x = (self._mount[0] + self._floor * self._dx).astype(np.float32)
            self._floor_y = (self._mount[1] + self._floor * self._dy).astype(np.float32)
        with np.errstate(divide="ignore"):
            self._inv_dz = 1.0 / self._dz
        self._ray_len_max = float(np.sqrt(self._dx**2 + self._dy**2 + self._dz**2).max())

    @property
    def seq(self) -> int:
        return self._seq

    def camera_pose(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation optical -> world (3, 3)) of the camera for the chair at ``pose``."""
        c, s = math.cos(pose.heading), math.sin(pose.heading)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return np.array([pose.x, pose.y, 0.0]) + rz @ self._mount, rz @ self._rot

    def true_depth(self, pose: Pose, t: float) -> np.ndarray:
        """Noise-free depth [m] (H, W) float32 of the first hit along each pixel's ray; inf for none."""
        origin, rot = self.camera_pose(pose)
        ox, oy, oz = (float(v) for v in origin)
        c, s = math.cos(pose.heading), math.sin(pose.heading)
        dx = c * self._dx - s * self._dy
        dy = s * self._dx + c * self._dy
        dz = self._dz
        depth = self._floor.copy()
        reach = self.sensor.max_range * self._ray_len_max
        pits = self.world.pits
        if pits is not None:
            self._draw_pits(depth, pits, pose, origin, rot, reach)
        with np.errstate(divide="ignore"):  # the room and every unturned box share the rays' inverses
            inv = (1.0 / dx, 1.0 / dy, self._inv_dz)
        solids = self.world.solids_at(t)
        room = self.world.room
        walls_done = False
        if room is not None and _inside_room(room.bounds, room.height, ox, oy, oz):
            np.minimum(depth, ray_room_interior(room.bounds, room.height, ox, oy, oz, dx, dy, dz, inv), out=depth)
            walls_done = True
        intr = self.intrinsics
        # every solid's bounding box (turned with a box's yaw) in the optical frame, all at once
        todo = np.flatnonzero(~solids.is_wall) if walls_done else np.arange(len(solids))
        centre = solids.center[todo]
        todo = todo[np.linalg.norm(centre - origin, axis=1) - solids.bounding_radius[todo] <= reach]  # in range
        if not todo.size:
            return depth
        local = _BOX_CORNERS[None, :, :] * solids.half[todo][:, None, :]  # (M, 8, 3)
        cy_, sy_ = np.cos(solids.yaw[todo])[:, None], np.sin(solids.yaw[todo])[:, None]
        world_pts = solids.center[todo][:, None, :] + np.stack(
            (cy_ * local[..., 0] - sy_ * local[..., 1], sy_ * local[..., 0] + cy_ * local[..., 1], local[..., 2]), -1)
        cam_pts = (world_pts - origin) @ rot
        z = cam_pts[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = intr.fx * cam_pts[..., 0] / z + intr.cx
            v = intr.fy * cam_pts[..., 1] / z + intr.cy
        behind = np.all(z <= 0.0, axis=1)
        ahead = np.all(z > 1e-3, axis=1)
        umin, umax, vmin, vmax = u.min(axis=1), u.max(axis=1), v.min(axis=1), v.max(axis=1)
        for k, j in enumerate(todo.tolist()):
            if behind[k]:
                continue  # behind the camera
            if ahead[k]:
                u0, u1 = max(math.floor(umin[k]), 0), min(math.ceil(umax[k]) + 1, intr.width)
                v0, v1 = max(math.floor(vmin[k]), 0), min(math.ceil(vmax[k]) + 1, intr.height)
                if u0 >= u1 or v0 >= v1:
                    continue  # outside the field of view
            else:  # straddles the camera plane: test the whole image
                u0, u1, v0, v1 = 0, intr.width, 0, intr.height
            win = (slice(v0, v1), slice(u0, u1))
            hit = ray_solid(solids, j, ox, oy, oz, dx[win], dy[win], dz[win], (inv[0][win], inv[1][win], inv[2][win]))
            np.minimum(depth[win], hit, out=depth[win], casting="unsafe")
        return depth

    def _draw_pits(self, depth: np.ndarray, pits, pose: Pose, origin: np.ndarray, rot: np.ndarray, reach: float) -> None:
        """Drop-offs, in place. Worked in the chair's frame, where every pixel's ray and floor crossing are
        fixed (precomputed): per frame only the pits move, and each is tested only on the image rectangle
        its opening (at z = 0) projects to, as the solids (every ray into a pit passes through it)."""
        ox, oy = float(origin[0]), float(origin[1])
        intr = self.intrinsics
        gap = np.hypot(pits.center[:, 0] - ox, pits.center[:, 1] - oy) - pits.footprint_radius
        todo = np.flatnonzero(gap <= reach)
        if not todo.size:
            return
        ch, sh = math.cos(pose.heading), math.sin(pose.heading)
        mx, my, mz = (float(v) for v in self._mount)
        # every opening's four corners (z = 0) in the optical frame, all at once
        c, s = np.cos(pits.yaw[todo])[:, None], np.sin(pits.yaw[todo])[:, None]
        lx, ly = _RECT_CORNERS[None, :, 0] * pits.half[todo, :1], _RECT_CORNERS[None, :, 1] * pits.half[todo, 1:]
        world = np.stack((pits.center[todo, :1] + c * lx - s * ly, pits.center[todo, 1:] + s * lx + c * ly,
                          np.zeros(lx.shape)), -1)
        cam = (world - origin) @ rot  # (M, 4, 3)
        z = cam[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = intr.fx * cam[..., 0] / z + intr.cx
            v = intr.fy * cam[..., 1] / z + intr.cy
        behind, ahead = np.all(z <= 0.0, axis=1), np.all(z > 1e-3, axis=1)
        umin, umax, vmin, vmax = u.min(axis=1), u.max(axis=1), v.min(axis=1), v.max(axis=1)
        for k, j in enumerate(todo.tolist()):
            if behind[k]:
                continue  # behind the camera
            if ahead[k]:
                u0, u1 = max(math.floor(umin[k]), 0), min(math.ceil(umax[k]) + 1, intr.width)
                v0, v1 = max(math.floor(vmin[k]), 0), min(math.ceil(vmax[k]) + 1, intr.height)
                if u0 >= u1 or v0 >= v1:
                    continue  # outside the field of view
            else:  # the opening straddles the camera plane: the whole image
                u0, u1, v0, v1 = 0, intr.width, 0, intr.height
            hx, hy = float(pits.half[j, 0]), float(pits.half[j, 1])
            # the pit in the chair's frame
            wx, wy = float(pits.center[j, 0]) - pose.x, float(pits.center[j, 1]) - pose.y
            cx, cy = ch * wx + sh * wy, -sh * wx + ch * wy
            win = (slice(v0, v1), slice(u0, u1))
            hit = pit_exit_local(
                bool(pits.is_box[j]), cx, cy, hx, hy, float(pits.yaw[j]) - pose.heading, float(pits.depth[j]),
                mx, my, mz, self._dx[win], self._dy[win], self._dz[win], self._floor[win],
                (self._floor_x[win], self._floor_y[win]),
            )
            if hit is not None:
                np.maximum(depth[win], hit, out=depth[win], casting="unsafe")

    def render(self, pose: Pose, t: float) -> DepthFrame:
        """One depth frame [m] (H, W) float32, NaN where invalid, for the chair at ``pose`` at time t [s]."""
        depth = self.true_depth(pose, t)  # a fresh array: modified in place below
        sensor = self.sensor
        if sensor.noise:
            edges = _near_depth_edges(depth)
            noise = standard_normal_f32(self.rng, depth.shape)
            with np.errstate(invalid="ignore"):  # no-hit pixels (inf) end up inf or NaN: invalid either way
                # σ(z) = noise_sigma0 + noise_k (z - noise_z0)² (sensor.model's camera), in place
                sigma = depth - np.float32(sensor.noise_z0)
                sigma *= sigma
                sigma *= np.float32(sensor.noise_k)
                sigma += np.float32(sensor.noise_sigma0)
                sigma *= noise
                depth += sigma
            # a random draw only for the edge pixels (few): cheap, and still the same for the same seed
            idx = np.flatnonzero(edges)
            if idx.size:
                depth.flat[idx[self.rng.random(idx.size, dtype=np.float32) < self.edge_dropout]] = np.nan
        with np.errstate(invalid="ignore"):
            depth[~((depth >= sensor.min_range) & (depth <= sensor.max_range))] = np.nan
        frame = DepthFrame(depth, float(t), self.intrinsics, self._seq)
        self._seq += 1
        return frame


_RECT_CORNERS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])  # a pit opening's corners, (+-1, +-1)
_BOX_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


def standard_normal_f32(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """N(0, 1) draws (float32) by the Box-Muller transform of uniform draws: exact in distribution
    (to float32's resolution: tails cut beyond 5.8 sigma), and on this machine about twice as fast as
    ``Generator.standard_normal(dtype=float32)``, which was a fifth of a preview frame's rendering."""
    n = int(np.prod(shape))
    half = (n + 1) // 2
    u = rng.random(2 * half, dtype=np.float32)
    r = np.log1p(-u[:half])  # 1 - u lies in (0, 1]: a finite logarithm
    r *= np.float32(-2.0)
    np.sqrt(r, out=r)
    a = u[half:]
    a *= np.float32(2.0 * math.pi)
    out = np.empty(2 * half, dtype=np.float32)
    np.multiply(r, np.cos(a), out=out[:half])
    np.multiply(r, np.sin(a), out=out[half:])
    return out[:n].reshape(shape)


def _near_depth_edges(depth: np.ndarray) -> np.ndarray:
    """Pixels on the far side of a jump in depth (a hit next to no hit included).

    The jump is measured in inverse depth, which is affine in the pixel coordinates on any plane:
    a floor or a wall seen at a slant never trips it, whatever the resolution, while an object's
    outline does. The Kinect loses the background side of an outline (the projector's shadow and
    mixed pixels), so that side is the one marked; the object keeps its silhouette.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.reciprocal(depth, dtype=np.float32)  # no hit (inf) -> 0
    # a zero or NaN depth (a ray starting inside a solid, the live loop's pose inside an obstacle)
    # counts as no hit, not as a NaN that poisons the edge test
    w[~np.isfinite(w)] = 0.0
    edges = np.zeros(depth.shape, dtype=bool)
    d = w[1:, :] - w[:-1, :]  # > 0: the lower pixel is nearer, so the upper one is behind the edge
    edges[:-1, :] |= d > EDGE_INV_DEPTH_JUMP
    edges[1:, :] |= d < -EDGE_INV_DEPTH_JUMP
    d = w[:, 1:] - w[:, :-1]
    edges[:, :-1] |= d > EDGE_INV_DEPTH_JUMP
    edges[:, 1:] |= d < -EDGE_INV_DEPTH_JUMP
    return edges
