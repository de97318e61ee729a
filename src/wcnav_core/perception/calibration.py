"""Floor calibration: the camera's mount from the floor plane it sees (DESIGN.md, "Frames and units").

Mount unknown (a file): the floor plane in the optical frame gives the camera's height and its pitch
and roll; points are then reported in the floor-aligned frame (origin on the floor below the camera,
z up, x forward along the view projected on the floor, y left). Mount known: the floor measured in the
wheelchair frame is compared with the configured one; a mis-mounted sensor is a safety issue (the
floor cut would either keep the floor as obstacles or hide low obstacles), so it is warned about.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import SensorParams
from .floor import FloorPlane


@dataclass(frozen=True)
class MountEstimate:
    """A camera mount measured from the floor: height [m], pitch down and roll [deg], and the 4x4
    transform from the optical frame to the floor-aligned frame."""

    camera_height_m: float
    pitch_deg: float
    roll_deg: float
    camera_to_floor: np.ndarray


@dataclass(frozen=True)
class MountCheck:
    """How far the measured floor lies from the configured mount (wheelchair frame)."""

    height_error_m: float  # measured floor height below the camera minus mount_z (+: camera higher than set)
    tilt_error_deg: float  # angle between the measured floor normal and the wheelchair's z
    pitch_error_deg: float  # measured pitch minus the configured pitch_deg
    warnings: tuple[str, ...]


def estimate_mount(floor_in_camera: FloorPlane) -> MountEstimate:
    """The mount from a floor plane given in the optical frame (normal pointing up)."""
    n = np.asarray(floor_in_camera.normal, dtype=np.float64)
    h = float(floor_in_camera.offset)  # n . 0 + offset = height of the camera above the plane
    fwd = np.array([0.0, 0.0, 1.0])  # the optical axis
    # pitch down: the optical axis's angle below the horizontal
    pitch = -math.degrees(math.asin(max(-1.0, min(1.0, float(n @ fwd)))))
    x_axis = fwd - (fwd @ n) * n
    if np.linalg.norm(x_axis) < 1e-6:  # looking straight down: use the image's up as forward
        x_axis = np.array([0.0, -1.0, 0.0]) - (np.array([0.0, -1.0, 0.0]) @ n) * n
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(n, x_axis)
    # roll: the camera's x (right) axis against the horizontal, positive when the right side dips
    roll = math.degrees(math.asin(max(-1.0, min(1.0, -float(n @ np.array([1.0, 0.0, 0.0]))))))
    t = np.eye(4)
    t[0, :3], t[1, :3], t[2, :3] = x_axis, y_axis, n
    t[2, 3] = h
    return MountEstimate(camera_height_m=h, pitch_deg=pitch, roll_deg=roll, camera_to_floor=t)


def check_mount(
    floor_in_chair: FloorPlane,
    sensor: SensorParams,
    height_tolerance_m: float = 0.05,
    tilt_tolerance_deg: float = 3.0,
) -> MountCheck:
    """Compare a floor plane measured in the wheelchair frame with the configured mount."""
    n = np.asarray(floor_in_chair.normal, dtype=np.float64)
    cam = np.array([sensor.mount_x, sensor.mount_y, sensor.mount_z])
    measured_height = float(n @ cam + floor_in_chair.offset)  # camera's height over the measured floor
    height_err = measured_height - sensor.mount_z
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(n[2])))))
    # the floor tilting up ahead (normal leaning back, n_x < 0) means the camera is pitched more than set
    yaw = math.radians(sensor.yaw_deg)
    along_view = float(n[0] * math.cos(yaw) + n[1] * math.sin(yaw))
    pitch_err = -math.degrees(math.asin(max(-1.0, min(1.0, along_view))))
    warnings = []
    if abs(height_err) > height_tolerance_m:
        warnings.append(
            f"floor measured {measured_height:.2f} m below the camera, mount_z is {sensor.mount_z:.2f} m "
            f"({height_err:+.2f} m): check the sensor mount"
        )
    if tilt > tilt_tolerance_deg:
        warnings.append(f"floor tilted {tilt:.1f} deg from the mount's level (pitch off by {pitch_err:+.1f} deg): check the sensor mount")
    return MountCheck(height_error_m=height_err, tilt_error_deg=tilt, pitch_error_deg=pitch_err, warnings=tuple(warnings))


def transform_plane(plane: FloorPlane, transform: np.ndarray) -> FloorPlane:
    """The same plane expressed in another frame (``transform`` maps source points to that frame)."""
    r, t = transform[:3, :3], transform[:3, 3]
    n = r @ np.asarray(plane.normal)
    d = plane.offset - float(n @ t)
    return FloorPlane(normal=(float(n[0]), float(n[1]), float(n[2])), offset=d, inliers=plane.inliers)
