"""Frame transforms shared by the simulated Kinect and perception (DESIGN.md, "Frames and units").

Camera optical frame: z forward, x right, y down. Wheelchair frame: x forward, y left, z up,
origin on the floor below the middle of the drive axle.
"""

from __future__ import annotations

import math

import numpy as np

from .config import SensorParams
from .types import Intrinsics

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
