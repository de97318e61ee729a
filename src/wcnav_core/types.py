"""Small value types shared by every part of the loop (DESIGN.md, "The loop")."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np


class Mode(str, Enum):
    """Which controller produced a command."""

    FLC = "FLC"
    DVZ = "DVZ"
    STOP = "STOP"


@dataclass(frozen=True)
class Pose:
    """A planar pose in the world (odometry) frame: x, y [m], heading [rad] from +x, counter-clockwise."""

    x: float
    y: float
    heading: float

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.heading], dtype=float)


@dataclass(frozen=True)
class WheelCommand:
    """Wheel speeds [m/s] for the next control period, and the mode that chose them."""

    v_left: float
    v_right: float
    mode: Mode = Mode.FLC
    reason: str = ""

    @staticmethod
    def stop(reason: str = "") -> WheelCommand:
        return WheelCommand(0.0, 0.0, Mode.STOP, reason)

    @property
    def is_stop(self) -> bool:
        return self.v_left == 0.0 and self.v_right == 0.0

    def is_finite(self) -> bool:
        return math.isfinite(self.v_left) and math.isfinite(self.v_right)


@dataclass(frozen=True)
class Track:
    """A tracked obstacle in the wheelchair frame at the observation's time."""

    track_id: int
    centroid: tuple[float, float, float]  # [m]
    velocity: tuple[float, float, float]  # [m/s], in the world frame, expressed along the chair's axes
    size: tuple[float, float, float]  # [m] extents of its bounding box
    age_s: float = 0.0


@dataclass
class Observation:
    """What perception hands the navigator for one frame.

    ``points`` are obstacle points in the wheelchair frame (N, 3) [m]: floor removed, the chair's
    own body removed, points above the zone top removed, and drop-off markers added (places where
    the floor should be visible and is not). ``labels`` (N,) gives each point's index into
    ``tracks`` or -1. ``blind`` is set when the frame had too few valid pixels (it counts as no frame).
    """

    points: np.ndarray
    stamp: float
    tracks: tuple[Track, ...] = ()
    labels: np.ndarray | None = None
    blind: bool = False
    valid_fraction: float = 1.0
    timings_ms: dict[str, float] = field(default_factory=dict)

    @staticmethod
    def empty(stamp: float) -> Observation:
        return Observation(points=np.zeros((0, 3), dtype=np.float32), stamp=stamp)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a depth image [px]."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def scaled(self, width: int, height: int) -> Intrinsics:
        """The same camera at another resolution (binning keeps the field of view)."""
        sx, sy = width / self.width, height / self.height
        return Intrinsics(width, height, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5)


#: The PrimeSense/OpenNI default that fits frames read from files (DESIGN.md).
FILE_INTRINSICS = Intrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)


@dataclass(frozen=True)
class DepthFrame:
    """One depth image in metres (H, W) float32, NaN or 0 where there is no return.

    ``stamp`` is the capture time [s] (monotonic for live sources, simulated time in the simulator).
    """

    depth: np.ndarray
    stamp: float
    intrinsics: Intrinsics
    seq: int = 0
