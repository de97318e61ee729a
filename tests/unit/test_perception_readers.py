"""Depth-file readers on files written here: every format round-trips, every broken file is one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from wcnav_core.config import SensorParams
from wcnav_core.perception.readers import (
    FrameError,
    decode_depth,
    disparity_to_metres,
    guess_depth_format,
    read_depth_file,
    read_pcd,
)
from wcnav_core.types import FILE_INTRINSICS

H, W = 48, 64


def depth_mm(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    mm = rng.integers(500, 4000, (H, W)).astype(np.uint16)
    mm[rng.random((H, W)) < 0.2] = 0
    return mm


def write_pgm(path: Path, values: np.ndarray, header: bytes | None = None) -> Path:
    h, w = values.shape
    path.write_bytes((header or f"P5 {w} {h} 65535\n".encode()) + values.astype("<u2").tobytes())
    return path


def write_pcd(path: Path, pts: np.ndarray, width: int, height: int, kind: str = "binary") -> Path:
    n = width * height
    header = (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {width}\nHEIGHT {height}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {kind}\n"
    ).encode()
    if kind == "ascii":
        body = "\n".join(" ".join(f"{v:.6f}" for v in p) for p in pts.reshape(-1, 3)).encode() + b"\n"
    else:
        body = pts.astype("<f4").tobytes()
    path.write_bytes(header + body)
    return path


def organized_cloud(width: int = W, height: int = H, z: float = 2.0) -> np.ndarray:
    u, v = np.meshgrid(np.arange(width), np.arange(height))
    intr = FILE_INTRINSICS.scaled(width, height)
    zz = np.full((height, width), z, dtype=np.float32)
    zz[::7, ::5] = np.nan
    return np.stack([(u - intr.cx) / intr.fx * zz, (v - intr.cy) / intr.fy * zz, zz], axis=-1).astype(np.float32)


# ---------------------------------------------------------------- round trips
def test_png_in_mm(tmp_path: Path) -> None:
    mm = depth_mm()
    Image.fromarray(mm).save(tmp_path / "d.png")
    f = read_depth_file(tmp_path / "d.png")
    np.testing.assert_allclose(f.depth[mm > 0], mm[mm > 0] / 1000.0, rtol=1e-6)
    assert np.all(np.isnan(f.depth[mm == 0]))
    assert f.intrinsics == FILE_INTRINSICS.scaled(W, H)


def test_png_tum_and_sun_conventions(tmp_path: Path) -> None:
    mm = depth_mm(1)
    tum = (mm.astype(np.uint32) * 5).astype(np.uint16)  # 1/5000 m
    Image.fromarray(tum).save(tmp_path / "tum.png")
    f = read_depth_file(tmp_path / "tum.png", depth_format="tum")
    np.testing.assert_allclose(f.depth[mm > 0], mm[mm > 0] / 1000.0, rtol=1e-6)
    sun = ((mm << 3) | (mm >> 13)).astype(np.uint16)  # SUN's rotation of the mm value
    Image.fromarray(sun).save(tmp_path / "sun.png")
    f = read_depth_file(tmp_path / "sun.png", depth_format="sun")
    np.testing.assert_allclose(f.depth[mm > 0], mm[mm > 0] / 1000.0, rtol=1e-6)


def test_guessing_is_mm_unless_unambiguous() -> None:
    mm = depth_mm(2)
    assert guess_depth_format(mm, ".png") == "mm"
    # round millimetres (a synthetic frame) are still mm, though their low bits look like SUN's
    assert guess_depth_format(np.full((H, W), 1000, np.uint16), ".png") == "mm"
    far = (mm.astype(np.uint32) * 5).clip(0, 65535).astype(np.uint16)
    assert guess_depth_format(far, ".png") == "tum"
    sun = ((mm << 3) | (mm >> 13)).astype(np.uint16)
    assert guess_depth_format(sun.clip(10001), ".png") == "sun"
    assert guess_depth_format(np.full((H, W), 900, np.uint16), ".pgm") == "disparity11"


def test_tiff_in_mm(tmp_path: Path) -> None:
    mm = depth_mm(3)
    Image.fromarray(mm).save(tmp_path / "d.tiff")
    f = read_depth_file(tmp_path / "d.tiff")
    np.testing.assert_allclose(f.depth[mm > 0], mm[mm > 0] / 1000.0, rtol=1e-6)


def test_npy_in_metres(tmp_path: Path) -> None:
    d = np.full((H, W), 1.5, dtype=np.float64)
    d[0, 0] = 0.0
    d[1, 1] = np.inf
    np.save(tmp_path / "d.npy", d)
    f = read_depth_file(tmp_path / "d.npy")
    assert f.depth.dtype == np.float32 and f.depth[5, 5] == 1.5
    assert np.isnan(f.depth[0, 0]) and np.isnan(f.depth[1, 1])


def test_disparity_pgm_and_fakenect_dump(tmp_path: Path) -> None:
    s = SensorParams()
    raw = np.full((H, W), 700, dtype=np.uint16)
    raw[0] = 2047
    write_pgm(tmp_path / "d.pgm", raw)
    f = read_depth_file(tmp_path / "d.pgm")
    assert f.depth[5, 5] == pytest.approx(1.0 / (s.disparity_a * 700 + s.disparity_b), rel=1e-5)
    assert np.all(np.isnan(f.depth[0]))
    # a fakenect dump directory: INDEX.txt lists d-*.pgm in replay order
    dump = tmp_path / "dump"
    dump.mkdir()
    write_pgm(dump / "d-2.500000-77.pgm", raw)
    (dump / "INDEX.txt").write_text("r-2.500000-77.ppm\nd-2.500000-77.pgm\n")
    g = read_depth_file(dump)
    np.testing.assert_array_equal(g.depth, f.depth)
    assert g.stamp == 2.5


def test_disparity_formula_and_no_reading() -> None:
    s = SensorParams(disparity_a=-0.003, disparity_b=3.3)
    z = disparity_to_metres(np.array([600, 1000, 1100, 2047], dtype=np.uint16), s)
    assert z[0] == pytest.approx(1 / (3.3 - 1.8), rel=1e-6)
    assert z[1] == pytest.approx(1 / (3.3 - 3.0), rel=1e-5)
    assert np.isnan(z[2])  # 1/z <= 0: beyond the model's range
    assert np.isnan(z[3])  # 2047 = no reading
    with pytest.raises(ValueError, match="unknown depth format"):
        decode_depth(np.zeros((2, 2), np.uint16), "inches", s)


def test_big_endian_netpbm_pgm_is_read_too(tmp_path: Path) -> None:
    raw = np.full((H, W), 700, dtype=np.uint16)
    (tmp_path / "be.pgm").write_bytes(f"P5\n# a comment\n{W} {H}\n65535\n".encode() + raw.astype(">u2").tobytes())
    f = read_depth_file(tmp_path / "be.pgm")
    s = SensorParams()
    assert f.depth[3, 3] == pytest.approx(1.0 / (s.disparity_a * 700 + s.disparity_b), rel=1e-5)


@pytest.mark.parametrize("kind", ["binary", "ascii"])
def test_organized_pcd(tmp_path: Path, kind: str) -> None:
    pts = organized_cloud()
    path = write_pcd(tmp_path / "c.pcd", pts, W, H, kind)
    c = read_pcd(path)
    assert c.points.shape == (H, W, 3)
    np.testing.assert_allclose(c.points[np.isfinite(pts)], pts[np.isfinite(pts)], atol=1e-5)
    intr = FILE_INTRINSICS.scaled(W, H)
    assert c.intrinsics.fx == pytest.approx(intr.fx, abs=0.01) and c.intrinsics.cx == pytest.approx(intr.cx, abs=0.01)
    f = read_depth_file(path)
    assert f.depth[1, 1] == pytest.approx(2.0) and np.isnan(f.depth[0, 0])


# ---------------------------------------------------------------- every broken file: FrameError, one line
def _one_line_error(path: Path, match: str, **kw) -> None:
    with pytest.raises(FrameError) as e:
        read_depth_file(path, **kw)
    msg = str(e.value)
    assert "\n" not in msg and path.name in msg and match in msg, msg
    assert isinstance(e.value, ValueError)


def test_missing_and_empty_files(tmp_path: Path) -> None:
    _one_line_error(tmp_path / "nope.png", "no such file")
    for name in ("e.png", "e.pgm", "e.tiff", "e.pcd", "e.npy"):
        (tmp_path / name).write_bytes(b"")
        _one_line_error(tmp_path / name, "empty")


def test_unknown_type_and_format(tmp_path: Path) -> None:
    (tmp_path / "d.jpg").write_bytes(b"xx")
    _one_line_error(tmp_path / "d.jpg", "unsupported file type")
    Image.fromarray(depth_mm()).save(tmp_path / "d.png")
    _one_line_error(tmp_path / "d.png", "unknown depth format", depth_format="inches")
    _one_line_error(tmp_path, "not a fakenect dump")


def test_broken_pgms(tmp_path: Path) -> None:
    raw = np.full((H, W), 700, dtype=np.uint16)
    data = f"P5 {W} {H} 65535\n".encode() + raw.astype("<u2").tobytes()
    (tmp_path / "t.pgm").write_bytes(data[:-100])
    _one_line_error(tmp_path / "t.pgm", "truncated")
    (tmp_path / "x.pgm").write_bytes(data + b"\x00" * 64)
    _one_line_error(tmp_path / "x.pgm", "wrong size")
    (tmp_path / "h.pgm").write_bytes(b"P5 64")
    _one_line_error(tmp_path / "h.pgm", "header")
    (tmp_path / "c.pgm").write_bytes(b"P5 sixty four 65535\n" + b"\x00" * 10)
    _one_line_error(tmp_path / "c.pgm", "corrupt PGM header")
    (tmp_path / "m.pgm").write_bytes(b"P2 4 4 65535\n0 0 0")
    _one_line_error(tmp_path / "m.pgm", "not a binary PGM")
    (tmp_path / "8.pgm").write_bytes(f"P5 {W} {H} 255\n".encode() + b"\x01" * (W * H))
    _one_line_error(tmp_path / "8.pgm", "8-bit")


def test_broken_images(tmp_path: Path) -> None:
    (tmp_path / "junk.png").write_bytes(np.random.default_rng(0).bytes(500))
    _one_line_error(tmp_path / "junk.png", "Pillow")
    Image.fromarray(depth_mm()).save(tmp_path / "full.png")
    data = (tmp_path / "full.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    _one_line_error(tmp_path / "cut.png", "truncated")
    Image.fromarray(np.zeros((H, W, 3), np.uint8)).save(tmp_path / "rgb.png")
    _one_line_error(tmp_path / "rgb.png", "16-bit single-channel")
    Image.fromarray(np.zeros((H, W), np.uint8)).save(tmp_path / "grey8.png")
    _one_line_error(tmp_path / "grey8.png", "16-bit single-channel")
    Image.fromarray(np.zeros((3, 4), np.uint16)).save(tmp_path / "tiny.tiff")
    _one_line_error(tmp_path / "tiny.tiff", "too small")


def test_broken_npy(tmp_path: Path) -> None:
    np.save(tmp_path / "cube.npy", np.zeros((4, H, W)))
    _one_line_error(tmp_path / "cube.npy", "single-channel")
    (tmp_path / "bad.npy").write_bytes(b"\x93NUMPY garbage")
    _one_line_error(tmp_path / "bad.npy", "corrupt or truncated")
    np.save(tmp_path / "s.npy", np.array(["a", "b"]))
    _one_line_error(tmp_path / "s.npy", "numeric")
    full = tmp_path / "full.npy"
    np.save(full, np.ones((H, W)))
    (tmp_path / "cut.npy").write_bytes(full.read_bytes()[:200])
    _one_line_error(tmp_path / "cut.npy", "corrupt or truncated")


def test_broken_pcds(tmp_path: Path) -> None:
    pts = organized_cloud()
    good = write_pcd(tmp_path / "good.pcd", pts, W, H).read_bytes()
    (tmp_path / "cut.pcd").write_bytes(good[: len(good) - 500])
    _one_line_error(tmp_path / "cut.pcd", "truncated")
    (tmp_path / "nodata.pcd").write_bytes(good[:60])
    _one_line_error(tmp_path / "nodata.pcd", "header")
    (tmp_path / "junk.pcd").write_bytes(b"hello world\n" * 5)
    _one_line_error(tmp_path / "junk.pcd", "corrupt PCD header")
    write_pcd(tmp_path / "count.pcd", pts, W, H)
    text = (tmp_path / "count.pcd").read_bytes().replace(f"POINTS {W * H}".encode(), b"POINTS 12")
    (tmp_path / "count.pcd").write_bytes(text)
    _one_line_error(tmp_path / "count.pcd", "points")
    write_pcd(tmp_path / "flat.pcd", pts, W * H, 1)
    _one_line_error(tmp_path / "flat.pcd", "unorganized")
    write_pcd(tmp_path / "ascii.pcd", pts, W, H, "ascii")
    lines = (tmp_path / "ascii.pcd").read_bytes().splitlines(keepends=True)
    (tmp_path / "ascii_cut.pcd").write_bytes(b"".join(lines[: len(lines) // 2]))
    _one_line_error(tmp_path / "ascii_cut.pcd", "truncated")


def test_broken_compressed_pcd(tmp_path: Path) -> None:
    head = (
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {W}\nHEIGHT {H}\nPOINTS {W * H}\nDATA binary_compressed\n"
    ).encode()
    sizes = np.array([1000, W * H * 12], dtype="<u4").tobytes()
    (tmp_path / "c.pcd").write_bytes(head + sizes + b"\x00" * 100)
    _one_line_error(tmp_path / "c.pcd", "truncated")
    wrong = np.array([100, 12345], dtype="<u4").tobytes()
    (tmp_path / "w.pcd").write_bytes(head + wrong + b"\x00" * 100)
    _one_line_error(tmp_path / "w.pcd", "uncompressed size")
    # sizes that agree but bytes that are not LZF: Open3D fails to decode
    ok_sizes = np.array([100, W * H * 12], dtype="<u4").tobytes()
    (tmp_path / "z.pcd").write_bytes(head + ok_sizes + b"\xff" * 100)
    _one_line_error(tmp_path / "z.pcd", "PCD")
