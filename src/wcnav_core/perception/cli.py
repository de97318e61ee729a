"""``wcnav perceive FRAME [--json FILE] [--depth-format ...]``: the full pipeline on one depth file."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import TextIO

from ..config import Params
from .pipeline import Perception, PerceptionResult
from .readers import FrameError, read_depth_file


def summary(result: PerceptionResult, name: str) -> str:
    """A short human summary of one frame's perception, with units."""
    lines = [f"{name}: {result.valid_points} valid points ({100 * result.valid_fraction:.0f} %), frame '{result.frame}'"]
    if result.blind:
        lines.append("  blind: too few valid pixels (counts as no frame)")
    if result.floor is not None:
        f = result.floor
        extra = ""
        if result.camera_height_m is not None:
            extra = f", camera {result.camera_height_m:.2f} m above it, pitched {result.pitch_deg:.1f} deg down"
            if result.roll_deg is not None:
                extra += f", roll {result.roll_deg:.1f} deg"
        lines.append(f"  floor: {f.inliers} inlier points{extra}")
    else:
        lines.append("  floor: none found")
    lines.append(f"  obstacles: {len(result.obstacles)}")
    for c in result.obstacles:
        cx, cy, cz = c.centroid
        sx, sy, sz = c.size
        lines.append(f"    at ({cx:.2f}, {cy:.2f}, {cz:.2f}) m, {sx:.2f} x {sy:.2f} x {sz:.2f} m, {c.points} points")
    if len(result.dropoff_points):
        lines.append(f"  drop-off / no-return markers: {len(result.dropoff_points)} (treated as obstacles)")
    for w in result.warnings:
        lines.append(f"  warning: {w}")
    t = result.timings_ms
    lines.append(f"  time: {t.get('pipeline', t.get('total', 0.0)):.1f} ms perception, {t.get('read', 0.0):.1f} ms reading the file")
    return "\n".join(lines)


def perceive_main(
    frame_path: str,
    json_path: str | None,
    depth_format: str | None,
    params: Params,
    mount_given: bool,
    out: TextIO | None = None,
    err: TextIO | None = None,
    frame_index: int = 0,
) -> int:
    """Run the full pipeline on one frame; write DESIGN.md's JSON to ``json_path`` ("-" = stdout).

    Returns 0 on success, 2 when the frame cannot be read or the JSON cannot be written (one line on
    stderr). ``mount_given``: the sensor mount in ``params`` was set by the user (profile / --set), so
    coordinates are in the wheelchair frame; otherwise the mount is estimated from the floor.
    """
    out = out or sys.stdout
    err = err or sys.stderr
    t0 = time.perf_counter()
    try:
        frame = read_depth_file(frame_path, depth_format, params.sensor, frame_index)
    except FrameError as e:
        print(f"wcnav perceive: {e}", file=err)
        return 2
    read_ms = (time.perf_counter() - t0) * 1e3
    # timed on a second run: the first pays one-time costs (lazy imports, caches) the loop never sees
    Perception(params, mount_known=mount_given).full(frame)
    result = Perception(params, mount_known=mount_given).full(frame)
    stages = dict(result.timings_ms)
    pipeline_ms = stages.pop("total", 0.0)
    # "total" covers the whole command (read included); "pipeline" is the perception itself
    result.timings_ms = {"read": read_ms, **stages, "pipeline": pipeline_ms, "total": read_ms + pipeline_ms}
    data = result.to_json()
    if json_path:
        text = json.dumps(data, indent=1)
        if json_path == "-":
            print(text, file=out)
        else:
            try:
                Path(json_path).write_text(text + "\n", encoding="utf-8")
            except OSError as e:
                print(f"wcnav perceive: {json_path}: cannot write ({e.strerror})", file=err)
                return 2
    if json_path != "-":
        print(summary(result, Path(frame_path).name), file=out)
    return 0
