"""Frame transforms shared by the simulated Kinect and perception (DESIGN.md, "Frames and units").

Camera optical frame: z forward, x right, y down. Wheelchair frame: x forward, y left, z up,
origin on the floor below the middle of the drive axle.
"""

from __future__ import annotations

import math

import numpy as np

from .config import Params, SensorParams, WheelchairParams
from .types import Intrinsics, Pose

# optical (x right, y down, z forward) -> body-aligned (x forward, y left, z up)
_OPTICAL_TO_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def camera_rotation(pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """Rotation taking optical-frame vectors to the wheelchair frame for a mount pitched down by
    ``pitch_deg`` and yawed counter-clockwise by ``yaw_deg``."""
    p, y = math.radians(pitch_deg), math.radians(yaw_deg)
    # pitch down = positive rotation about the body's +y (left) axis
    ry = np.array([[math.cos(p), 0.0, math.sin(p)], [0.0, 1.0, 0.0], [-math.sin(p), 0.0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0.0], [math.sin(y), math.cos(y), 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ _OPTICAL_TO_BODY


def camera_to_wheelchair(sensor: SensorParams) -> np.ndarray:
    """4x4 homogeneous transform from the camera optical frame to the wheelchair frame."""
    t = np.eye(4)
    t[:3, :3] = camera_rotation(sensor.pitch_deg, sensor.yaw_deg)
    t[:3, 3] = (sensor.mount_x, sensor.mount_y, sensor.mount_z)
    return t


def sensor_intrinsics(sensor: SensorParams) -> Intrinsics:
    """The sensor's intrinsics as configured (fx..cy are given at width_px x height_px)."""
    return Intrinsics(sensor.width_px, sensor.height_px, sensor.fx, sensor.fy, sensor.cx, sensor.cy)


def pixel_rays(intr: Intrinsics) -> np.ndarray:
    """Unit-depth rays (H, W, 3) in the optical frame: pixel (u, v) with depth z is z * ray."""
    u = (np.arange(intr.width, dtype=np.float64) - intr.cx) / intr.fx
    v = (np.arange(intr.height, dtype=np.float64) - intr.cy) / intr.fy
    rays = np.empty((intr.height, intr.width, 3))
    rays[..., 0] = u[None, :]
    rays[..., 1] = v[:, None]
    rays[..., 2] = 1.0
    return rays


# --- the body (DESIGN.md, "The wheelchair body"): one copy for the gate, the planner, the simulator ----------


def body_corners_local(wc: WheelchairParams, grow: float = 0.0) -> np.ndarray:
    """The body box's footprint corners (4, 2) in the wheelchair frame [m], grown by ``grow`` on every side:
    front-left, rear-left, rear-right, front-right."""
    f, r, hw = wc.front + grow, wc.axle_from_rear + grow, 0.5 * wc.width + grow
    return np.array([[f, hw], [-r, hw], [-r, -hw], [f, -hw]])


def body_corners(pose: Pose, wc: WheelchairParams, grow: float = 0.0) -> np.ndarray:
    """The body's footprint corners (4, 2) in the world at ``pose`` [m], in the order of
    :func:`body_corners_local`."""
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    local = body_corners_local(wc, grow)
    return local @ np.array([[c, s], [-s, c]]) + np.array([pose.x, pose.y])


def inscribed_radius(wc: WheelchairParams) -> float:
    """Radius of the largest disc about the axle midpoint that the body always covers [m]."""
    return min(0.5 * wc.width, wc.axle_from_rear, wc.front)


def circumscribed_radius(wc: WheelchairParams) -> float:
    """Radius of the smallest disc about the axle midpoint holding the body: turning on the spot sweeps it [m]."""
    return math.hypot(max(wc.front, wc.axle_from_rear), 0.5 * wc.width)


def zone_top(params: Params) -> float:
    """Top of the security zone [m] (DVZ.md §7): ``dvz.zone_height``, by default the body height + 0.05, and
    never below the body's height (a zone lower than the body would let the planner drop points that the
    body can still hit)."""
    zh = params.dvz.zone_height
    top = float(zh) if zh is not None else params.wheelchair.height + 0.05
    return max(top, params.wheelchair.height)
