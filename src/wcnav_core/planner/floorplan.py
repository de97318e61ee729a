"""Floor plans (issue 9): ROS map_server maps, a YAML file beside a PGM image.

The YAML holds ``image`` (path relative to the YAML file), ``resolution`` [m/px], ``origin`` [x, y, yaw]
(the world position of the image's lower-left pixel corner), ``occupied_thresh``, ``free_thresh`` and
``negate`` (map_server's meanings: with negate 0 a pixel's occupancy is p = (255 − value) / 255; p above
occupied_thresh is occupied, below free_thresh free, in between unknown). ``mode`` may be ``trinary``
(the default; ``scale`` reads the same here, since the planner only needs the three classes). Image row 0
is the top of the map (largest y). The plan is given in the world (odometry) frame. Every mistake in the
files is a :class:`FloorPlanError` whose message is one line naming the file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import ConfigError, read_user_text
from .local_map import LocalMap

_REQUIRED = ("image", "resolution", "origin", "occupied_thresh", "free_thresh", "negate")
_KNOWN = (*_REQUIRED, "mode")


class FloorPlanError(ConfigError):
    """A floor-plan file is not acceptable; the message is one line: ``FILE: problem``."""


@dataclass(frozen=True)
class FloorPlan:
    """A floor plan as two boolean grids, row 0 at the smallest y; cell (r, c) covers
    x in [ox + c·res, ox + (c+1)·res), y in [oy + r·res, oy + (r+1)·res) [m]."""

    occupied: np.ndarray
    free: np.ndarray
    resolution: float  # [m] per cell
    origin: tuple[float, float]  # [m] world position of cell (0, 0)'s lower-left corner
    source: str = ""

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        ny, nx = self.occupied.shape
        ox, oy = self.origin
        return ox, oy, ox + nx * self.resolution, oy + ny * self.resolution

    def apply_to(self, local_map: LocalMap) -> None:
        """Write the plan into a local map's static layers (occupied always wins over sensed free)."""
        local_map.ensure_covers(*self.bounds)
        ny, nx = local_map.shape
        rr, cc = np.mgrid[0:ny, 0:nx]
        centers = local_map.cell_center(rr.ravel(), cc.ravel())
        pr = np.floor((centers[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        pc = np.floor((centers[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        inside = (pr >= 0) & (pr < self.occupied.shape[0]) & (pc >= 0) & (pc < self.occupied.shape[1])
        occ = np.zeros(ny * nx, dtype=bool)
        free = np.zeros(ny * nx, dtype=bool)
        occ[inside] = self.occupied[pr[inside], pc[inside]]
        free[inside] = self.free[pr[inside], pc[inside]]
        occ = occ.reshape(ny, nx)
        # a plan finer than the map: also mark every map cell holding an occupied plan cell's centre, so a
        # thin wall is never lost between two sampled centres
        orow, ocol = np.nonzero(self.occupied)
        if len(orow):
            xy = np.stack([self.origin[0] + (ocol + 0.5) * self.resolution, self.origin[1] + (orow + 0.5) * self.resolution], -1)
            mr, mc = local_map.cell_of(xy)
            ok = local_map.inside(mr, mc)
            occ[mr[ok], mc[ok]] = True
        local_map.static_occupied |= occ
        local_map.static_free |= free.reshape(ny, nx) & ~occ
        local_map.version += 1


def _parse_scalar(text: str) -> Any:
    text = text.strip()
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1]
    if text.startswith("[") and text.endswith("]"):
        inner = text[1:-1].strip()
        return [_parse_scalar(x) for x in inner.split(",")] if inner else []
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def parse_map_yaml(text: str, source: str) -> dict[str, Any]:
    """The flat ``key: value`` YAML that map_server writes (numbers, strings, one-line lists)."""
    out: dict[str, Any] = {}
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].rstrip()
        if not line.strip():
            continue
        key, sep, value = line.partition(":")
        if not sep or not key.strip() or key != key.lstrip():
            raise FloorPlanError(f"{source}: line {n}: expected 'key: value', got {raw.strip()!r}")
        out[key.strip()] = _parse_scalar(value)
    return out


def _number(data: dict[str, Any], key: str, source: str) -> float:
    v = data[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise FloorPlanError(f"{source}: {key}: expected a number, got {v!r}")
    return float(v)


def read_pgm(path: Path) -> tuple[np.ndarray, int]:
    """A binary (P5) or ASCII (P2) PGM image as uint16 (H, W), row 0 at the top, and its maximum value."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FloorPlanError(f"{path}: no such image file") from None
    except OSError as e:
        raise FloorPlanError(f"{path}: cannot read ({e.strerror})") from None
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise FloorPlanError(f"{path}: not a PGM image (expected P5 or P2 header; PNG and other formats are not read)")
    # header: magic, width, height, maxval, separated by whitespace, '#' comments to end of line
    tokens: list[bytes] = []
    i = 2
    while len(tokens) < 3:
        while i < len(data) and data[i : i + 1].isspace():
            i += 1
        if i < len(data) and data[i : i + 1] == b"#":
            while i < len(data) and data[i : i + 1] not in (b"\n", b"\r"):
                i += 1
            continue
        j = i
        while j < len(data) and not data[j : j + 1].isspace():
            j += 1
        if j == i:
            raise FloorPlanError(f"{path}: truncated PGM header")
        tokens.append(data[i:j])
        i = j
    try:
        width, height, maxval = (int(t) for t in tokens)
    except ValueError:
        raise FloorPlanError(f"{path}: bad PGM header {b' '.join(tokens)!r}") from None
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise FloorPlanError(f"{path}: bad PGM size or maximum ({width} x {height}, max {maxval})")
    if magic == b"P2":
        try:
            values = np.array(data[i:].split(), dtype=np.int64)
        except ValueError:
            raise FloorPlanError(f"{path}: non-numeric pixel values") from None
        if values.size < width * height:
            raise FloorPlanError(f"{path}: truncated image ({values.size} of {width * height} pixels)")
        return values[: width * height].reshape(height, width).astype(np.uint16), maxval
    i += 1  # exactly one whitespace byte after maxval
    dtype = np.dtype(">u2") if maxval > 255 else np.dtype(np.uint8)
    need = width * height * dtype.itemsize
    if len(data) - i < need:
        raise FloorPlanError(f"{path}: truncated image ({len(data) - i} of {need} bytes)")
    return np.frombuffer(data, dtype=dtype, count=width * height, offset=i).reshape(height, width).astype(np.uint16), maxval


def load_floor_plan(yaml_path: str | Path) -> FloorPlan:
    """Load a ROS map_server map (YAML + PGM); every problem is one FloorPlanError line."""
    p = Path(yaml_path)
    text = read_user_text(p, "a map_server YAML file", FloorPlanError)
    data = parse_map_yaml(text, str(p))
    for key in _REQUIRED:
        if key not in data:
            raise FloorPlanError(f"{p}: {key}: missing")
    for key in data:
        if key not in _KNOWN:
            raise FloorPlanError(f"{p}: {key}: unknown key (expected {', '.join(_KNOWN)})")
    res = _number(data, "resolution", str(p))
    if res <= 0:
        raise FloorPlanError(f"{p}: resolution: must be positive, got {res}")
    origin = data["origin"]
    if not isinstance(origin, list) or len(origin) != 3 or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in origin
    ):
        raise FloorPlanError(f"{p}: origin: expected [x, y, yaw], got {origin!r}")
    if abs(origin[2]) > 1e-9:
        raise FloorPlanError(f"{p}: origin: a rotated map (yaw {origin[2]}) is not supported; use yaw 0")
    occ_t = _number(data, "occupied_thresh", str(p))
    free_t = _number(data, "free_thresh", str(p))
    if not 0.0 <= free_t <= occ_t <= 1.0:
        raise FloorPlanError(f"{p}: free_thresh/occupied_thresh: need 0 <= free_thresh <= occupied_thresh <= 1")
    negate = data["negate"]
    if negate not in (0, 1, True, False):
        raise FloorPlanError(f"{p}: negate: expected 0 or 1, got {negate!r}")
    mode = data.get("mode", "trinary")
    if mode not in ("trinary", "scale"):
        raise FloorPlanError(f"{p}: mode: expected trinary or scale, got {mode!r}")
    image = data["image"]
    if not isinstance(image, str) or not image:
        raise FloorPlanError(f"{p}: image: expected a file name, got {image!r}")
    try:
        pixels, maxval = read_pgm(p.parent / image)
    except FloorPlanError as e:
        raise FloorPlanError(f"{p}: image: {e}") from None
    value = np.minimum(pixels.astype(float) / maxval, 1.0)
    occ = value if negate else 1.0 - value  # map_server: p = (255 - value) / 255 unless negated
    occupied = occ > occ_t
    free = (occ < free_t) & ~occupied
    # image row 0 is the top: flip so that row 0 is the smallest y, like the local map
    return FloorPlan(np.flipud(occupied).copy(), np.flipud(free).copy(), res, (float(origin[0]), float(origin[1])), str(p))
