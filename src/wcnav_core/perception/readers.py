"""Depth-frame readers for every file format in ``shared/data/depth`` (data/README.md).

Every reader returns a :class:`~wcnav_core.types.DepthFrame` with depth in metres (float32, H x W,
NaN where there is no return) and raises :class:`FrameError` with one line naming the file and the
problem for anything it cannot read: a missing, empty, truncated, corrupt or wrong-sized file.

Formats (``depth_format`` names the encoding of 16-bit images; guessed when it is unambiguous):

* ``mm``: 16-bit value = depth in millimetres, 0 = none (PNG, TIFF, PGM).
* ``tum``: 16-bit value / 5000 = depth in metres (the TUM RGB-D convention).
* ``sun``: SUN RGB-D's bit-rotated millimetres: mm = ``(d >> 3) | (d << 13)``.
* ``disparity11``: raw 11-bit Kinect disparity, 2047 = none; 1/z = a*raw + b (DESIGN.md,
  ``sensor.disparity_a`` / ``disparity_b``). The PGM dumps (one-line header ``P5 640 480 65535``, then
  little-endian uint16) and libfreenect's fakenect directories (``INDEX.txt`` + ``d-*.pgm``) use it.
* ``.pcd``: organized PCD (ascii, binary or binary_compressed, read by Open3D), camera optical frame.
* ``.npy``: a 2-D array of depth in metres.
* ``.db3``/``.bag``: a librealsense recording (z16 in the stream's depth units), one frame of it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import SensorParams
from ..types import FILE_INTRINSICS, DepthFrame, Intrinsics

DEPTH_FORMATS = ("mm", "tum", "sun", "disparity11")
DISPARITY_NONE = 2047  # the Kinect's raw value for "no reading"
TUM_SCALE = 5000.0  # TUM RGB-D: value / 5000 = metres
KINECT_MAX_MM = 10000  # no Kinect v1 reports depth beyond ~10 m: larger "mm" values mean another encoding


class FrameError(ValueError):
    """A depth file cannot be read; the message is one line naming the file and the problem."""


@dataclass(frozen=True)
class PcdCloud:
    """An organized point cloud read from a PCD file, in the camera optical frame [m].

    ``points`` is (H, W, 3) float32 with NaN where there is no return; ``colors`` (H, W, 3) in [0, 1]
    or None; ``intrinsics`` fitted to the points themselves (the pinhole model that produced them).
    """

    points: np.ndarray
    colors: np.ndarray | None
    intrinsics: Intrinsics

    def depth_frame(self, stamp: float = 0.0) -> DepthFrame:
        depth = np.ascontiguousarray(self.points[..., 2], dtype=np.float32)
        depth = np.where(depth > 0, depth, np.float32(np.nan)).astype(np.float32)
        return DepthFrame(depth=depth, stamp=stamp, intrinsics=self.intrinsics)


def _fail(path: Path, problem: str) -> FrameError:
    return FrameError(f"{path}: {problem}")


def _read_bytes(path: Path) -> bytes:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise _fail(path, "no such file") from None
    except IsADirectoryError:
        raise _fail(path, "is a directory (a fakenect dump needs INDEX.txt)") from None
    except OSError as e:
        raise _fail(path, f"cannot read ({e.strerror})") from None
    if not data:
        raise _fail(path, "empty file")
    return data


def file_intrinsics(width: int, height: int) -> Intrinsics:
    """FILE_INTRINSICS at another resolution (same field of view)."""
    if (width, height) == (FILE_INTRINSICS.width, FILE_INTRINSICS.height):
        return FILE_INTRINSICS
    return FILE_INTRINSICS.scaled(width, height)


def _check_image(path: Path, a: np.ndarray) -> None:
    if a.ndim != 2:
        raise _fail(path, f"expected a single-channel depth image, got an array of shape {a.shape}")
    h, w = a.shape
    if w < 8 or h < 6:
        raise _fail(path, f"image too small ({w}x{h} px)")


def disparity_to_metres(raw: np.ndarray, sensor: SensorParams) -> np.ndarray:
    """Raw 11-bit disparity to depth [m] by 1/z = a*raw + b (DESIGN.md); 2047 or z <= 0 -> NaN."""
    inv = sensor.disparity_a * raw.astype(np.float32) + np.float32(sensor.disparity_b)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (1.0 / inv).astype(np.float32)
    bad = (raw >= DISPARITY_NONE) | ~(inv > 0)
    z[bad] = np.nan
    return z


def guess_depth_format(values: np.ndarray, suffix: str) -> str:
    """The encoding of a 16-bit depth image, from its values: ``mm`` unless another one is unambiguous.

    * ``sun``: SUN's rotation leaves the mm value's top 3 bits in the low 3 bits; real Kinect depths are
      below 16.4 m, so every low-bit triplet is 0 or 1. For genuine mm data (any low bits) this over
      more than 100 pixels has a chance below 4^-100.
    * ``tum``: read as mm, most pixels would lie beyond any Kinect's range (> 10 m).
    * ``disparity11``: a PGM whose values all fit 11 bits (the raw dumps; 2047 = none).
    """
    nz = values[values > 0]
    if nz.size == 0:
        return "mm"
    if suffix == ".pgm" and int(nz.max()) <= DISPARITY_NONE:
        return "disparity11"
    if nz.size > 100 and int(np.max(nz & 7)) <= 1 and int(np.median(nz)) > KINECT_MAX_MM:
        return "sun"
    if float(np.percentile(nz, 90)) > KINECT_MAX_MM and float(np.percentile(nz, 90)) / TUM_SCALE < 12.0:
        return "tum"
    return "mm"


def decode_depth(values: np.ndarray, depth_format: str, sensor: SensorParams) -> np.ndarray:
    """16-bit depth values in ``depth_format`` to metres (float32, NaN = none)."""
    v = values.astype(np.uint16, copy=False)
    if depth_format == "disparity11":
        return disparity_to_metres(v, sensor)
    if depth_format == "sun":
        v = ((v >> 3) | (v << 13)).astype(np.uint16)
        scale = 1e-3
    elif depth_format == "tum":
        scale = 1.0 / TUM_SCALE
    elif depth_format == "mm":
        scale = 1e-3
    else:
        raise ValueError(f"unknown depth format {depth_format!r} (expected one of {', '.join(DEPTH_FORMATS)})")
    z = v.astype(np.float32) * np.float32(scale)
    z[v == 0] = np.nan
    return z


# ---------------------------------------------------------------- PGM (netpbm P5, and the Kinect dumps)
_PNM_TOKEN = re.compile(rb"\s*(?:#[^\n]*\n\s*)*(\S+)")


def _parse_pgm(path: Path, data: bytes) -> np.ndarray:
    if not data.startswith(b"P5"):
        raise _fail(path, "not a binary PGM (no P5 magic)")
    pos = 2
    tokens = []
    for _ in range(3):
        m = _PNM_TOKEN.match(data, pos)
        if m is None:
            raise _fail(path, "truncated PGM header")
        tokens.append(m.group(1))
        pos = m.end()
    try:
        w, h, maxval = (int(t) for t in tokens)
    except ValueError:
        raise _fail(path, f"corrupt PGM header {b' '.join(tokens)!r}") from None
    if pos >= len(data) or not data[pos : pos + 1].isspace():
        raise _fail(path, "truncated PGM header")
    pos += 1  # exactly one whitespace byte ends the header
    if w <= 0 or h <= 0 or not 0 < maxval <= 65535:
        raise _fail(path, f"impossible PGM header: {w}x{h}, maxval {maxval}")
    bpp = 2 if maxval > 255 else 1
    need = w * h * bpp
    have = len(data) - pos
    if have < need:
        raise _fail(path, f"truncated: {have} bytes of pixels, a {w}x{h} 16-bit image needs {need}")
    if have > need:
        raise _fail(path, f"wrong size: {have} bytes of pixels, a {w}x{h} image has {need}")
    if bpp == 1:
        raise _fail(path, "8-bit PGM cannot hold depth (expected maxval 65535)")
    # The Kinect dumps (libfreenect's record, the NYU toolbox) write little-endian despite netpbm's
    # big-endian rule; accept a standard big-endian file when only that reading fits 11 bits.
    le = np.frombuffer(data, dtype="<u2", count=w * h, offset=pos).reshape(h, w)
    if int(le.max()) > DISPARITY_NONE:
        be = le.byteswap()
        if int(be.max()) <= DISPARITY_NONE:
            return be
    return le


# ---------------------------------------------------------------- PNG / TIFF via Pillow
def _read_pillow(path: Path, data: bytes) -> np.ndarray:
    import io

    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as im:
            im.load()
            mode = im.mode
            a = np.array(im)
    except UnidentifiedImageError:
        raise _fail(path, "not an image Pillow can identify (corrupt or wrong format)") from None
    except (OSError, ValueError, SyntaxError) as e:
        raise _fail(path, f"corrupt or truncated image ({str(e).splitlines()[0] if str(e) else type(e).__name__})") from None
    if a.ndim != 2 or a.dtype.itemsize < 2 or mode not in ("I;16", "I;16B", "I;16L", "I", "I;16N"):
        raise _fail(path, f"not a 16-bit single-channel depth image (mode {mode}, shape {a.shape})")
    return a.astype(np.uint16) if a.dtype != np.uint16 else a


# ---------------------------------------------------------------- PCD
_PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")


def _pcd_header(path: Path, data: bytes) -> tuple[dict[str, list[str]], int]:
    header: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = data.find(b"\n", pos)
        if end < 0:
            raise _fail(path, "truncated PCD header (no DATA line)")
        line = data[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *rest = line.split()
        if key not in _PCD_KEYS:
            raise _fail(path, f"corrupt PCD header line {line[:40]!r}")
        header[key] = rest
        if key == "DATA":
            return header, pos
        if len(header) > 20:  # pragma: no cover - the loop above returns or fails first
            raise _fail(path, "corrupt PCD header")


def _pcd_check(path: Path, data: bytes) -> tuple[int, int]:
    """Validate a PCD header against the file's size; return (width, height)."""
    header, pos = _pcd_header(path, data)
    try:
        fields = header["FIELDS"]
        sizes = [int(s) for s in header["SIZE"]]
        counts = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
        width, height = int(header["WIDTH"][0]), int(header["HEIGHT"][0])
        n = int(header.get("POINTS", [str(width * height)])[0])
        kind = header["DATA"][0]
    except (KeyError, IndexError, ValueError):
        raise _fail(path, "corrupt PCD header (missing or non-numeric FIELDS/SIZE/WIDTH/HEIGHT/DATA)") from None
    if not {"x", "y", "z"} <= set(fields):
        raise _fail(path, "PCD has no x y z fields")
    if n != width * height or n <= 0:
        raise _fail(path, f"PCD header says {n} points but WIDTH x HEIGHT = {width}x{height}")
    if len(sizes) != len(fields) or len(counts) != len(fields):
        raise _fail(path, "corrupt PCD header (FIELDS, SIZE and COUNT differ in length)")
    point_bytes = sum(s * c for s, c in zip(sizes, counts))
    body = len(data) - pos
    if kind == "binary":
        if body < n * point_bytes:
            raise _fail(path, f"truncated PCD: {body} bytes of data, {n} points need {n * point_bytes}")
    elif kind == "binary_compressed":
        if body < 8:
            raise _fail(path, "truncated PCD (no compressed-size words)")
        comp, raw = np.frombuffer(data, dtype="<u4", count=2, offset=pos)
        if raw != n * point_bytes:
            raise _fail(path, f"corrupt PCD: uncompressed size {raw} does not match {n} points")
        if body - 8 < comp:
            raise _fail(path, f"truncated PCD: {body - 8} compressed bytes, header says {comp}")
    elif kind == "ascii":
        lines = data[pos:].count(b"\n") + (0 if data.endswith(b"\n") else 1)
        if lines < n:
            raise _fail(path, f"truncated PCD: {lines} lines of data, {n} points")
    else:
        raise _fail(path, f"unknown PCD DATA kind {kind!r}")
    return width, height


def fit_intrinsics(points: np.ndarray) -> Intrinsics:
    """The pinhole intrinsics that produced an organized cloud (H, W, 3), by least squares on x/z and y/z.

    Falls back to FILE_INTRINSICS when there are too few points or the fit is poor (not a pinhole cloud).
    """
    h, w = points.shape[:2]
    sub = points[::4, ::4]
    z = sub[..., 2]
    ok = np.isfinite(z) & (z > 0)
    if np.count_nonzero(ok) < 100:
        return file_intrinsics(w, h)
    vv, uu = np.nonzero(ok)
    u, v = uu * 4.0, vv * 4.0
    xz, yz = sub[..., 0][ok] / z[ok], sub[..., 1][ok] / z[ok]
    fit = []
    for pix, ratio in ((u, xz), (v, yz)):
        a = np.c_[pix, np.ones_like(pix)]
        sol, *_ = np.linalg.lstsq(a, ratio, rcond=None)
        resid_px = np.abs(a @ sol - ratio).max() / max(abs(sol[0]), 1e-12)
        if abs(sol[0]) < 1e-6 or resid_px > 1.0:
            return file_intrinsics(w, h)
        f = 1.0 / sol[0]
        fit.append((f, -sol[1] * f))
    (fx, cx), (fy, cy) = fit
    # the clouds were made with round numbers (525, 319.5 / 320): round away the float32 noise
    return Intrinsics(w, h, round(fx * 100) / 100, round(fy * 100) / 100, round(cx * 100) / 100, round(cy * 100) / 100)


def read_pcd(path: str | Path) -> PcdCloud:
    """An organized PCD file as a :class:`PcdCloud` (H x W layout kept; NaN = no return)."""
    p = Path(path)
    data = _read_bytes(p)
    width, height = _pcd_check(p, data)
    if height < 2:
        raise _fail(p, f"unorganized PCD ({width} x {height}): a depth frame needs an organized H x W cloud")
    import open3d as o3d

    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        pcd = o3d.io.read_point_cloud(str(p), format="pcd", remove_nan_points=False, remove_infinite_points=False)
    pts = np.asarray(pcd.points, dtype=np.float32)
    if pts.shape[0] != width * height:
        raise _fail(p, f"corrupt PCD: Open3D read {pts.shape[0]} of {width * height} points")
    pts = pts.reshape(height, width, 3)
    colors = np.asarray(pcd.colors, dtype=np.float32).reshape(height, width, 3) if pcd.has_colors() else None
    return PcdCloud(points=pts, colors=colors, intrinsics=fit_intrinsics(pts))


# ---------------------------------------------------------------- fakenect dumps
def fakenect_depth_files(directory: str | Path) -> list[Path]:
    """The depth files of a fakenect dump directory, in replay order (from its INDEX.txt)."""
    d = Path(directory)
    index = d / "INDEX.txt"
    if not index.is_file():
        raise _fail(d, "not a fakenect dump (no INDEX.txt)")
    names = [ln.strip() for ln in index.read_text(encoding="ascii", errors="replace").splitlines()]
    files = [d / n for n in names if n.startswith("d-")]
    if not files:
        raise _fail(index, "lists no depth (d-*) files")
    return files


def fakenect_stamp(path: Path) -> float:
    """Capture time [s] from a fakenect name ``TYPE-WALLTIME-TIMESTAMP.ext`` (0 when it does not parse)."""
    parts = path.stem.split("-")
    try:
        return float(parts[1])
    except (IndexError, ValueError):
        return 0.0


# ---------------------------------------------------------------- the one entry point
def read_depth_file(
    path: str | Path, depth_format: str | None = None, sensor: SensorParams | None = None, frame_index: int = 0
) -> DepthFrame:
    """Read one depth frame of any supported format (see the module doc) as metres.

    ``depth_format`` forces the encoding of 16-bit images (guessed when None); ``sensor`` supplies the
    disparity calibration (defaults: DESIGN.md's). Intrinsics are FILE_INTRINSICS (scaled to the image
    size) unless the file says otherwise (a PCD's own points). A fakenect directory gives its first frame.
    A RealSense recording (``.db3``/``.bag``) gives frame ``frame_index`` (0 = the first) with the
    stream's own intrinsics and depth units, read by the SDK in a driver child (``sensors.realsense``).
    """
    p = Path(path)
    sensor = sensor or SensorParams()
    if p.suffix.lower() in (".db3", ".bag"):
        from dataclasses import replace

        from ..config import Params
        from ..sensors.base import SensorError
        from ..sensors.realsense import read_recording_frame

        try:
            return read_recording_frame(p, frame_index, replace(Params(), sensor=sensor))
        except SensorError as e:
            raise FrameError(str(e)) from None
    if frame_index:
        raise _fail(p, f"--frame {frame_index}: only a RealSense recording (.db3, .bag) holds more than one frame")
    if depth_format is not None and depth_format not in DEPTH_FORMATS:
        raise FrameError(f"{p}: unknown depth format {depth_format!r} (expected one of {', '.join(DEPTH_FORMATS)})")
    if p.is_dir():
        p = fakenect_depth_files(p)[0]
        depth_format = depth_format or "disparity11"
    suffix = p.suffix.lower()
    if suffix == ".pcd":
        return read_pcd(p).depth_frame()
    if suffix == ".npy":
        return _read_npy(p)
    data = _read_bytes(p)
    if suffix == ".pgm" or data.startswith(b"P5"):
        values = _parse_pgm(p, data)
        suffix = ".pgm"
    elif suffix in (".png", ".tif", ".tiff"):
        values = _read_pillow(p, data)
    else:
        raise _fail(p, f"unsupported file type {suffix or '(none)'!r} (expected .png .pgm .tiff .pcd .npy)")
    _check_image(p, values)
    fmt = depth_format or guess_depth_format(values, suffix)
    depth = decode_depth(values, fmt, sensor)
    h, w = depth.shape
    stamp = fakenect_stamp(p) if p.name.startswith("d-") else 0.0
    return DepthFrame(depth=depth, stamp=stamp, intrinsics=file_intrinsics(w, h))


def _read_npy(p: Path) -> DepthFrame:
    _read_bytes(p)  # the one-line errors for missing / empty files
    try:
        a = np.load(p, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise _fail(p, f"corrupt or truncated .npy ({str(e).splitlines()[0] if str(e) else type(e).__name__})") from None
    if not isinstance(a, np.ndarray) or a.dtype.kind not in "fiu":
        raise _fail(p, "expected a numeric array of depth in metres")
    _check_image(p, a)
    depth = a.astype(np.float32)
    depth[~(depth > 0) | ~np.isfinite(depth)] = np.nan
    h, w = depth.shape
    return DepthFrame(depth=depth, stamp=0.0, intrinsics=file_intrinsics(w, h))
