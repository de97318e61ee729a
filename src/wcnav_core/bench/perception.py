"""Perception benchmarks on every real frame of ``shared/data/depth`` (issue 4; DESIGN.md targets).

* ``perception_full_ms``: :meth:`Perception.full` (voxel grid, floor plane, clusters, tracks), mount
  unknown as for a file. Reference: the paper's order in Open3D (§3.2): VoxelGrid 1 cm on the whole
  cloud, PassThrough at the sensor's range, RANSAC plane removal, then DBSCAN clustering.
* ``frame_to_points_ms``: :meth:`Perception.fast` (the command path's obstacle points). Reference: the
  same Open3D chain without the clustering.

Both time only the processing of a frame already in memory (reading the files is not the loop's
work), a few repetitions per frame, and report the median and 90th percentile over all of them.
Print nothing: ``wcnav bench`` prints.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Params
from ..types import DepthFrame

#: The real frames (one per scene and reader: the TIFF is the carpet frame again, through another reader).
REAL_FRAMES = (
    "pcl/five_people.pcd",
    "pcl/frame_20121214T142255.814212.pcd",
    "pcl/frame_20121214T142255.814212_depth.tiff",
    "pcl/milk_cartoon_all_small_clorox.pcd",
    "pcl/office1.pcd",
    "open3d/other_formats_TUM_depth.png",
    "open3d/other_formats_SUN_depth.png",
    "open3d/other_formats_NYU_depth.pgm",
)


def data_dir() -> Path:
    """``../shared/data/depth`` from the project root (the checkout), where the frames are read in place."""
    return Path(__file__).resolve().parents[3].parent / "shared" / "data" / "depth"


def load_real_frames(params: Params, directory: Path | None = None) -> list[tuple[str, DepthFrame]]:
    from ..perception.readers import read_depth_file

    d = directory or data_dir()
    if not d.is_dir():
        raise FileNotFoundError(f"{d}: the shared depth frames are not there")
    return [(name, read_depth_file(d / name, sensor=params.sensor)) for name in REAL_FRAMES]


def _p90(values: list[float]) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, math.ceil(0.9 * len(s)) - 1)]


def _time(fn: Callable[[], object], repeat: int) -> list[float]:
    fn()  # warm-up: caches, first-call allocations
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return out


def open3d_paper_chain(frame: DepthFrame, params: Params, cluster: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """The paper's PCL order in Open3D on one frame: cloud, VoxelGrid 1 cm, PassThrough, RANSAC plane
    removal, and (``cluster``) DBSCAN clustering. Returns (obstacle points, labels or None)."""
    import open3d as o3d

    intr = frame.intrinsics
    depth = np.nan_to_num(frame.depth, nan=0.0, posinf=0.0, neginf=0.0).astype(np.float32)
    cam = o3d.camera.PinholeCameraIntrinsic(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy)
    pcd = o3d.geometry.PointCloud.create_from_depth_image(o3d.geometry.Image(depth), cam, depth_scale=1.0, depth_trunc=1e3)
    pcd = pcd.voxel_down_sample(0.01)
    s = params.sensor
    pcd = pcd.crop(o3d.geometry.AxisAlignedBoundingBox((-20.0, -20.0, s.min_range), (20.0, 20.0, s.max_range)))
    if len(pcd.points) >= 3:
        _, inliers = pcd.segment_plane(distance_threshold=0.02, ransac_n=3, num_iterations=100)
        pcd = pcd.select_by_index(inliers, invert=True)
    labels = None
    if cluster and len(pcd.points):
        labels = np.asarray(pcd.cluster_dbscan(eps=0.05, min_points=10, print_progress=False))
    return np.asarray(pcd.points, dtype=np.float32), labels


def _entry(name: str, ours: list[float], reference: str, ref: list[float]) -> dict[str, Any]:
    med, ref_med = statistics.median(ours), statistics.median(ref)
    return {
        "name": name,
        "unit": "ms",
        "median": med,
        "p90": _p90(ours),
        "reference": reference,
        "reference_median": ref_med,
        "ratio": ref_med / med if med > 0 else None,
        "frames": len(REAL_FRAMES),
    }


def bench_perception_full(params: Params | None = None, repeat: int = 5, reference_repeat: int = 2) -> dict[str, Any]:
    """``perception_full_ms``: the full pipeline per 640x480 real frame vs the Open3D paper chain."""
    import open3d as o3d

    from ..perception.pipeline import Perception

    params = params or Params()
    ours: list[float] = []
    ref: list[float] = []
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        for _, frame in load_real_frames(params):
            perception = Perception(params, mount_known=False)
            ours += _time(lambda f=frame, p=perception: p.full(f), repeat)
            ref += _time(lambda f=frame: open3d_paper_chain(f, params, cluster=True), reference_repeat)
    return _entry(
        "perception_full_ms", ours, "Open3D: VoxelGrid 1 cm on the whole cloud, PassThrough, RANSAC, DBSCAN", ref
    )


def bench_frame_to_points(params: Params | None = None, repeat: int = 10, reference_repeat: int = 2) -> dict[str, Any]:
    """``frame_to_points_ms``: the fast command path per real frame vs the Open3D chain without clusters."""
    import open3d as o3d

    from ..perception.pipeline import Perception

    params = params or Params()
    ours: list[float] = []
    ref: list[float] = []
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        for _, frame in load_real_frames(params):
            perception = Perception(params, mount_known=False)
            perception.fast(frame)  # calibrates the mount from this frame's floor (kept for 30 frames)
            ours += _time(lambda f=frame, p=perception: p.fast(f), repeat)
            ref += _time(lambda f=frame: open3d_paper_chain(f, params, cluster=False), reference_repeat)
    return _entry("frame_to_points_ms", ours, "Open3D: VoxelGrid 1 cm, PassThrough, RANSAC plane removal", ref)


#: The name the speed suite calls (``wcnav_core.bench.speed``).
bench_perception_full_ms = bench_perception_full
