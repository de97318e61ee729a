"""Perception on Kinect depth frames: readers, the fast command path and the full pipeline (issue 4)."""

from ..geometry import zone_top as zone_height
from .pipeline import Perception, PerceptionResult, PerceptionSettings
from .readers import FrameError, read_depth_file, read_pcd

__all__ = ["FrameError", "Perception", "PerceptionResult", "PerceptionSettings", "read_depth_file", "read_pcd", "zone_height"]
