"""libfreenect's "fakenect" dump layout: a writer (so that our simulator's frames can be replayed
through the real libfreenect API) and a reader.

A dump directory holds ``INDEX.txt`` (file names in replay order, one a line) and files named
``TYPE-WALLTIME-TIMESTAMP.ext``: ``d-...pgm`` depth frames (header ``P5 640 480 65535\\n`` then
raw 11-bit disparity as little-endian uint16, 2047 = no reading). fakenect sleeps for the
WALLTIME differences, so the dump replays at the rate it was written with.

Depth [m] and raw disparity are related by ``1/z = a * raw + b`` (``sensor.disparity_a``,
``sensor.disparity_b``; libfreenect's example calibration). Writing inverts it and rounds, so a
round trip is exact up to half a disparity step: |dz| <= 0.5 |a| z² (about 2.5 cm at 4 m).
"""

from __future__ import annotations

import re
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .base import SensorError

RAW_INVALID = 2047
RAW_MAX_VALID = 2046
_NAME = re.compile(r"^([dra])-([0-9.]+)-([0-9]+)\.(pgm|ppm|dump)$")


def depth_to_raw(depth_m: np.ndarray, a: float, b: float) -> np.ndarray:
    """Depth [m] -> raw 11-bit disparity (uint16); NaN, 0 and depths outside the code range -> 2047."""
    z = np.asarray(depth_m, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        raw = np.rint((1.0 / z - b) / a)
        ok = np.isfinite(z) & (z > 0) & np.isfinite(raw) & (raw >= 0) & (raw <= RAW_MAX_VALID)
    out = np.full(z.shape, RAW_INVALID, dtype=np.uint16)
    out[ok] = raw[ok].astype(np.uint16)
    return out


def raw_to_depth(raw: np.ndarray, a: float, b: float) -> np.ndarray:
    """Raw 11-bit disparity -> depth [m] float32; 2047 and codes that give no positive depth -> NaN."""
    r = np.asarray(raw).astype(np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.float32(a) * r + np.float32(b)
        z = np.where((inv > 0) & (r < RAW_INVALID), 1.0 / inv, np.nan)
    return z.astype(np.float32)


def quantisation_step(z_m: np.ndarray, a: float) -> np.ndarray:
    """Depth change of one disparity step at depth z [m]: |dz/draw| = |a| z²."""
    return abs(a) * np.asarray(z_m, dtype=np.float64) ** 2


def write_pgm16(path: Path, raw: np.ndarray) -> None:
    """``P5 W H 65535\\n`` then little-endian uint16 (fakenect's layout; not the PGM standard's order)."""
    h, w = raw.shape
    with open(path, "wb") as f:
        f.write(f"P5 {w} {h} 65535\n".encode("ascii"))
        f.write(np.ascontiguousarray(raw, dtype="<u2").tobytes())


def read_pgm16(path: Path) -> np.ndarray:
    """Read fakenect's one-line-header 16-bit PGM (little-endian samples)."""
    data = Path(path).read_bytes()
    nl = data.find(b"\n")
    head = data[:nl].split() if nl > 0 else []
    if len(head) != 4 or head[0] != b"P5":
        raise SensorError(f"{path}: not a fakenect depth frame (expected a 'P5 W H 65535' header)")
    w, h, maxval = int(head[1]), int(head[2]), int(head[3])
    if maxval != 65535:
        raise SensorError(f"{path}: expected 16-bit samples (65535), got maxval {maxval}")
    body = data[nl + 1 :]
    if len(body) < 2 * w * h:
        raise SensorError(f"{path}: truncated ({len(body)} of {2 * w * h} bytes)")
    return np.frombuffer(body[: 2 * w * h], dtype="<u2").reshape(h, w).copy()


@dataclass(frozen=True)
class DumpFrame:
    walltime: float  # [s] the recording's wall clock
    timestamp: int  # the Kinect's own counter
    path: Path


def tilt_state_bytes(accel_counts: tuple[int, int, int], tilt_half_deg: int = 0, status: int = 0) -> bytes:
    """A raw ``freenect_raw_tilt_state`` (int16 x, y, z accelerometer counts at 819 per g; int8
    tilt angle in half degrees; int status), as fakenect's ``a-`` files hold it."""
    return struct.pack("<hhhbxi", *accel_counts, tilt_half_deg, status)


def write_dump(directory: str | Path, frames: Iterable[np.ndarray], rate_hz: float, a: float, b: float,
               start_walltime: float = 1.0, tilt: bytes | None = None) -> list[DumpFrame]:
    """Write depth frames [m] (H, W) as a fakenect dump at ``rate_hz``; returns what was written.

    Frames must be 640x480 for libfreenect. fakenect reads the index one line ahead, so a dump
    of one frame would hang it: at least two frames are required. ``tilt`` (see
    ``tilt_state_bytes``) adds an accelerometer/tilt record before each frame.
    """
    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[DumpFrame] = []
    names: list[str] = []
    for i, depth in enumerate(frames):
        wall = start_walltime + i / rate_hz
        # the Kinect's counter runs at 60 MHz in the device; any increasing 32-bit value will do
        ts = (round(wall * 60e6)) & 0xFFFFFFFF
        if tilt is not None:
            pa = out_dir / f"a-{wall - 0.0005:.6f}-{ts}.dump"
            pa.write_bytes(tilt)
            names.append(pa.name)
        p = out_dir / f"d-{wall:.6f}-{ts}.pgm"
        write_pgm16(p, depth_to_raw(depth, a, b))
        written.append(DumpFrame(wall, ts, p))
        names.append(p.name)
    if len(written) < 2:
        raise SensorError(f"{out_dir}: a fakenect dump needs at least two frames")
    # Trailing non-depth records: at the end of the index libfreenect_sync's thread frees its
    # buffers, and a caller still copying the last depth frame reads freed memory (a segfault in
    # 3 of 5 runs with a dump that ends on a depth frame). Our Kinect driver does not use the sync
    # API and replays such dumps safely (tests/integration/test_freenect.py), but other programs
    # replaying our dumps may: tilt records one and two frame periods later keep them safe too.
    last = written[-1]
    for k in (1, 2):
        wall = last.walltime + k / rate_hz
        pa = out_dir / f"a-{wall:.6f}-{(round(wall * 60e6)) & 0xFFFFFFFF}.dump"
        pa.write_bytes(tilt if tilt is not None else tilt_state_bytes((0, 0, 0)))
        names.append(pa.name)
    (out_dir / "INDEX.txt").write_text("".join(f"{n}\n" for n in names), encoding="ascii")
    return written


def read_index(directory: str | Path) -> list[DumpFrame]:
    """The depth frames of a dump in replay order (INDEX.txt), each named by walltime and timestamp."""
    d = Path(directory)
    index = d / "INDEX.txt"
    if not index.is_file():
        raise SensorError(f"{d}: not a fakenect dump (no INDEX.txt)")
    out: list[DumpFrame] = []
    for line in index.read_text(encoding="ascii", errors="replace").splitlines():
        m = _NAME.match(line.strip())
        if m and m.group(1) == "d":
            out.append(DumpFrame(float(m.group(2)), int(m.group(3)), d / line.strip()))
    return out


def read_dump(directory: str | Path, a: float, b: float) -> list[tuple[DumpFrame, np.ndarray]]:
    """Every depth frame of a dump in order, converted to metres."""
    return [(f, raw_to_depth(read_pgm16(f.path), a, b)) for f in read_index(directory)]
