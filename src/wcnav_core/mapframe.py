"""Live runs in a floor plan's frame (``wcnav run --floor-plan MAP.yaml --start X,Y,HEADING_DEG --target
PLACE|X,Y``): the start pose the caregiver gives, checked against the plan, and a target given by a place's
name or by coordinates, in the plan's frame.

The plan's free cells are a prior for routes, never seen floor: a plan made with a 2D lidar marks stairwells
and low tables free, so the navigator's gate still needs the sensor's own view. The checks here catch the
user's mistakes only (a start inside a wall, outside the plan, a place that does not exist).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .config import ConfigError, WheelchairParams
from .places import Place, find_place, load_places, places_path_for
from .types import Pose


class MapFrameError(ConfigError):
    """A start pose or target that cannot be used; one line."""


def default_config_dir() -> Path:
    """The user's wcnav settings directory, as the GUI finds it without Qt: ``WCNAV_CONFIG_DIR``, else
    ``$XDG_CONFIG_HOME/wcnav`` or ``~/.config/wcnav``."""
    env = os.environ.get("WCNAV_CONFIG_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "wcnav"


def parse_start(text: str) -> Pose:
    """'X,Y,HEADING_DEG' -> Pose (x, y [m], heading [rad])."""
    try:
        x, y, h = (float(v) for v in text.split(","))
    except ValueError:
        raise MapFrameError(f"--start {text}: expected X,Y,HEADING_DEG (metres, degrees), e.g. --start 1.5,2,90 "
                            "or --start=-1,2,0") from None
    if not all(math.isfinite(v) for v in (x, y, h)):
        raise MapFrameError(f"--start {text}: must be finite numbers")
    return Pose(x, y, math.radians(h))


def parse_xy(text: str) -> tuple[float, float] | None:
    """'X,Y' -> (x, y); None when the text is not two numbers (then it names a place)."""
    parts = text.split(",")
    if len(parts) != 2:
        return None
    try:
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        return None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise MapFrameError(f"--target {text}: must be finite numbers")
    return x, y


def resolve_target(text: str, places_file: str | Path | None, profile: str | Path | None) -> tuple[tuple[float, float], str]:
    """(target, place name or '') for ``--target X,Y`` or ``--target PLACE``. A place is looked up in
    ``places_file``, else beside the profile, else in the user's settings directory."""
    xy = parse_xy(text)
    if xy is not None:
        return xy, ""
    name = text.strip()
    if not name:
        raise MapFrameError("--target: expected X,Y or the name of a place")
    path = Path(places_file) if places_file else places_path_for(profile, default_config_dir())
    if not path.exists():
        raise MapFrameError(f"--target {name}: no places file ({path}); give --target X,Y, or add places "
                            "in the GUI or with --places FILE")
    places, _frame = load_places(path)
    place: Place = find_place(places, name)
    return (place.x, place.y), place.name


def _body_points(pose: Pose, wc: WheelchairParams, step: float) -> np.ndarray:
    """Points covering the body's footprint at the pose (world frame), ``step`` apart [m]."""
    rear, front = -wc.axle_from_rear, wc.length - wc.axle_from_rear
    xs = np.linspace(rear, front, max(2, math.ceil(wc.length / step) + 1))
    ys = np.linspace(-wc.width / 2, wc.width / 2, max(2, math.ceil(wc.width / step) + 1))
    gx, gy = np.meshgrid(xs, ys)
    c, s = math.cos(pose.heading), math.sin(pose.heading)
    return np.column_stack([pose.x + c * gx.ravel() - s * gy.ravel(), pose.y + s * gx.ravel() + c * gy.ravel()])


def check_start(plan: object, pose: Pose, wc: WheelchairParams) -> None:
    """Refuse a start pose outside the plan, or one where the chair's body covers an occupied cell of it."""
    x0, y0, x1, y1 = plan.bounds  # type: ignore[attr-defined]
    where = f"--start {pose.x:g},{pose.y:g},{math.degrees(pose.heading):g}"
    if not (x0 <= pose.x < x1 and y0 <= pose.y < y1):
        raise MapFrameError(f"{where}: outside the floor plan ({plan.source or 'plan'} covers x {x0:g} to {x1:g} m, "  # type: ignore[attr-defined]
                            f"y {y0:g} to {y1:g} m)")
    res = float(plan.resolution)  # type: ignore[attr-defined]
    occupied = plan.occupied  # type: ignore[attr-defined]
    pts = _body_points(pose, wc, res / 2)
    col = np.floor((pts[:, 0] - x0) / res).astype(int)
    row = np.floor((pts[:, 1] - y0) / res).astype(int)
    inside = (row >= 0) & (row < occupied.shape[0]) & (col >= 0) & (col < occupied.shape[1])
    hit = occupied[row[inside], col[inside]]
    if hit.any():
        axle_in_wall = bool(occupied[int((pose.y - y0) // res), int((pose.x - x0) // res)])
        raise MapFrameError(f"{where}: {'inside' if axle_in_wall else 'the chair body overlaps'} a wall of the floor "
                            f"plan ({plan.source or 'plan'}): give the pose where the chair stands")  # type: ignore[attr-defined]
