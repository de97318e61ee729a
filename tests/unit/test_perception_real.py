"""Perception on the real Kinect frames of shared/data/depth (issue 4).

What each test expects was written from looking at the colour and depth images (previews made with
matplotlib) and at top and side views of the points. Files have no mount: the pipeline estimates one
from the floor and reports in the floor frame (x forward along the view, y left, z up, origin on the
floor below the camera). The range crop is the sensor's 0.5-4 m.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from wcnav_core.config import Params, SensorParams
from wcnav_core.perception import Perception, PerceptionResult, read_depth_file, read_pcd
from wcnav_core.perception.cli import perceive_main
from wcnav_core.perception.readers import fakenect_depth_files, guess_depth_format

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "depth"
pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason="shared/data/depth is not there")

PEOPLE = "pcl/five_people.pcd"
CARPET = "pcl/frame_20121214T142255.814212.pcd"
CARPET_TIFF = "pcl/frame_20121214T142255.814212_depth.tiff"
BOTTLES = "pcl/milk_cartoon_all_small_clorox.pcd"
OFFICE = "pcl/office1.pcd"
TUM = "open3d/other_formats_TUM_depth.png"
SUN = "open3d/other_formats_SUN_depth.png"
NYU = "open3d/other_formats_NYU_depth.pgm"
FAKENECT = "fakenect_nyu"
ALL = (PEOPLE, CARPET, CARPET_TIFF, BOTTLES, OFFICE, TUM, SUN, NYU, FAKENECT)
# NYU's own calibration (data/README.md): depth = 351.3 / (1092.5 - d), i.e. 1/z = a d + b
NYU_SENSOR = SensorParams(disparity_a=-1.0 / 351.3, disparity_b=1092.5 / 351.3)

_cache: dict[str, PerceptionResult] = {}


def perceive(name: str) -> PerceptionResult:
    if name not in _cache:
        _cache[name] = Perception(Params(), mount_known=False).full(read_depth_file(DATA / name))
    return _cache[name]


def big(result: PerceptionResult, min_points: int = 100) -> list:
    return [c for c in result.obstacles if c.points >= min_points]


# ---------------------------------------------------------------- readers on the real files
@pytest.mark.parametrize("name", ALL)
def test_every_shared_frame_reads_as_640x480_metres(name: str) -> None:
    f = read_depth_file(DATA / name)
    assert f.depth.shape == (480, 640) and f.depth.dtype == np.float32
    valid = f.depth[np.isfinite(f.depth)]
    assert 0.7 < valid.size / f.depth.size < 0.95
    assert valid.min() > 0.4 and valid.max() < 10.0
    assert f.intrinsics.fx == pytest.approx(525.0, abs=0.01)


def test_pcd_keeps_the_organized_layout_and_its_own_intrinsics() -> None:
    c = read_pcd(DATA / CARPET)
    assert c.points.shape == (480, 640, 3) and c.colors is not None
    assert (c.intrinsics.cx, c.intrinsics.cy) == (320.0, 240.0)  # as its .xml says
    assert read_pcd(DATA / PEOPLE).intrinsics.cx == 319.5
    # x / z follows the pixel column: the layout is the image's
    z = c.points[..., 2]
    row = 300
    ok = np.isfinite(z[row])
    u = np.arange(640)[ok]
    np.testing.assert_allclose(c.points[row, ok, 0] / z[row, ok], (u - 320.0) / 525.0, atol=1e-4)


def test_the_carpet_frame_as_tiff_matches_its_pcd() -> None:
    a, b = read_depth_file(DATA / CARPET).depth, read_depth_file(DATA / CARPET_TIFF).depth
    both = np.isfinite(a) & np.isfinite(b)
    assert both.mean() > 0.85
    assert np.abs(a[both] - b[both]).max() < 0.001  # mm quantisation


def test_png_encodings_are_guessed() -> None:
    from PIL import Image

    tum = np.array(Image.open(DATA / TUM))
    sun = np.array(Image.open(DATA / SUN))
    assert guess_depth_format(tum, ".png") == "tum"
    assert guess_depth_format(sun, ".png") == "sun"
    t = read_depth_file(DATA / TUM)
    assert 2.0 < np.nanmedian(t.depth) < 3.0  # an office seen from ~2.4 m
    forced = read_depth_file(DATA / TUM, depth_format="mm")
    np.testing.assert_allclose(np.nanmedian(forced.depth), 5.0 * np.nanmedian(t.depth), rtol=1e-5)
    s = read_depth_file(DATA / SUN)
    assert 1.0 < np.nanmin(s.depth) and np.nanmax(s.depth) < 9.9  # the corridor, 1.06-9.87 m


def test_nyu_disparity_follows_the_formula() -> None:
    raw = np.frombuffer((DATA / NYU).read_bytes()[17:], dtype="<u2").reshape(480, 640)
    z = read_depth_file(DATA / NYU, sensor=NYU_SENSOR).depth
    ok = raw < 2047
    np.testing.assert_allclose(z[ok], 351.3 / (1092.5 - raw[ok].astype(np.float64)), rtol=1e-5)
    assert np.all(np.isnan(z[~ok]))
    # DESIGN.md's default calibration reads the same scene within 10 %
    z0 = read_depth_file(DATA / NYU).depth
    assert np.nanmedian(np.abs(z0[ok] / z[ok] - 1.0)) < 0.1


def test_fakenect_dump_lists_twenty_frames_and_reads_like_the_pgm() -> None:
    files = fakenect_depth_files(DATA / FAKENECT)
    assert len(files) == 20 and all(f.name.startswith("d-") for f in files)
    a = read_depth_file(DATA / FAKENECT)
    b = read_depth_file(DATA / NYU)
    np.testing.assert_array_equal(a.depth, b.depth)
    assert a.stamp == 1.0  # d-1.000000-1000.pgm: walltime 1 s


# ---------------------------------------------------------------- what the pipeline finds
def test_five_people_floor_and_people() -> None:
    """A corridor, camera at head height looking almost level, five people walking away 1.8-2.8 m
    ahead. The two in the middle walk shoulder to shoulder (one 15 cm behind the other) and their
    outlines touch: they may come out as one cluster, so at least four person-sized ones."""
    r = perceive(PEOPLE)
    assert r.frame == "floor"
    assert 1.2 < r.camera_height_m < 1.4 and 0.0 < r.pitch_deg < 10.0 and abs(r.roll_deg) < 3.0
    people = [c for c in r.obstacles if c.size[2] > 1.0 and 1.5 < c.centroid[0] < 3.0 and 0.2 < c.size[1] < 1.1]
    assert len(people) >= 4
    # the nearest person walks on the right (y < 0), about 1.8 m ahead
    nearest = min(people, key=lambda c: c.centroid[0])
    assert nearest.centroid[1] < 0 and nearest.min[0] == pytest.approx(1.8, abs=0.1)
    # people stand on the floor: their points reach down to the floor cut
    assert all(c.min[2] < 0.3 for c in people)


@pytest.mark.parametrize("name", [CARPET, CARPET_TIFF])
def test_carpet_floor_laptop_and_box(name: str) -> None:
    """Looking down ~45 deg from 0.7 m at a carpet: an open laptop 0.5-0.7 m ahead with a small box
    touching its right side (one obstacle: they touch), a wooden cabinet in the top right corner of
    the view (1-1.5 m ahead, right), a chair's base at the top edge."""
    r = perceive(name)
    assert 0.6 < r.camera_height_m < 0.8 and 40.0 < r.pitch_deg < 50.0
    front = [c for c in r.obstacles if 0.45 < c.centroid[0] < 0.8]
    assert len(front) == 1
    laptop_and_box = front[0]
    assert 0.12 < laptop_and_box.size[2] < 0.3  # the open screen
    assert laptop_and_box.min[1] < -0.15 and laptop_and_box.max[1] > 0.15  # box right, laptop left
    assert any(c.centroid[0] > 0.9 and c.centroid[1] < -0.2 and c.size[2] > 0.2 for c in r.obstacles)


def test_bottles_on_the_carpet() -> None:
    """Three bottles side by side 0.5-0.8 m ahead (detergent left, milk carton centre, bleach right),
    0.15-0.25 m tall; chair castors far behind."""
    r = perceive(BOTTLES)
    assert 0.4 < r.camera_height_m < 0.55 and 30.0 < r.pitch_deg < 40.0
    bottles = sorted(
        (c for c in r.obstacles if 0.45 < c.centroid[0] < 0.8 and 0.12 < c.size[2] < 0.3),
        key=lambda c: -c.centroid[1],
    )
    assert len(bottles) == 3
    left, centre, right = (c.centroid[1] for c in bottles)
    assert left > 0.15 and abs(centre) < 0.12 and right < -0.1


def test_office_floor_chair_desk_and_cabinets() -> None:
    """A level camera 1.35 m up: the office chair 2.4 m ahead left of centre, the desk with monitors
    further left, cabinets on the right; the door (4.5 m) is beyond the range crop."""
    r = perceive(OFFICE)
    assert 1.25 < r.camera_height_m < 1.45 and abs(r.pitch_deg) < 5.0
    chair = [c for c in r.obstacles if 2.1 < c.centroid[0] < 2.7 and 0.3 < c.centroid[1] < 1.0 and c.size[2] > 0.4]
    assert len(chair) == 1
    assert any(c.centroid[1] > 1.0 and c.points >= 100 for c in r.obstacles)  # the desk side
    assert any(c.centroid[1] < -0.5 and c.size[2] > 1.0 for c in r.obstacles)  # the cabinets
    assert r.points[:, 0].max() <= 4.0 + 0.05


def test_tum_office_desks_and_chairs() -> None:
    """Looking down ~28 deg from 1.75 m: a row of desks 2-3 m ahead across the view, a purple chair
    front left (1.4 m), a yellow chair front right (1.8 m)."""
    r = perceive(TUM)
    assert 1.5 < r.camera_height_m < 1.9 and 20.0 < r.pitch_deg < 35.0
    desks = [c for c in big(r) if c.size[1] > 1.5 and 2.0 < c.centroid[0] < 3.0]
    assert len(desks) == 1
    assert any(1.2 < c.centroid[0] < 1.7 and c.centroid[1] > 0.3 and c.size[2] > 0.4 for c in big(r))
    assert any(1.5 < c.centroid[0] < 2.0 and c.centroid[1] < -0.3 for c in big(r))


def test_sun_corridor_is_free_down_the_middle() -> None:
    """A corridor 1.15 m camera height, level: walls and partitions both sides, nothing in the middle."""
    r = perceive(SUN)
    assert 1.0 < r.camera_height_m < 1.3 and abs(r.pitch_deg) < 8.0
    p = r.points
    assert np.count_nonzero((np.abs(p[:, 1]) < 0.35) & (p[:, 0] < 3.0)) == 0
    assert any(c.centroid[1] > 0.5 and c.size[0] > 1.0 for c in big(r))  # the left wall along the corridor
    assert any(c.centroid[1] < -0.4 and c.size[2] > 1.0 for c in big(r))  # the partitions on the right


def test_nyu_basement_shelves() -> None:
    """Shelves 2.5-4 m ahead across most of the view; the camera 1.5 m up, pitched ~13 deg down."""
    r = perceive(NYU)
    assert 1.35 < r.camera_height_m < 1.65 and 8.0 < r.pitch_deg < 18.0
    assert any(c.size[1] > 1.5 and 2.5 < c.centroid[0] < 4.0 for c in big(r))


def test_real_frame_with_missing_floor_gets_drop_off_markers() -> None:
    """Bottom left of the bottles frame the camera gets no return from a white lid nearer than the
    Kinect's 0.5 m: floor should be visible there and is not, so it must count as an obstacle."""
    r = perceive(BOTTLES)
    m = r.dropoff_points
    assert len(m) > 100 and np.all(m[:, 2] == 0.0)
    near_left = (m[:, 0] < 0.45) & (m[:, 1] > 0.0) & (m[:, 1] < 0.35)
    assert np.count_nonzero(near_left) > 0.5 * len(m)
    # and the markers reach the observation the DVZ gets
    assert len(r.observation.points) == len(r.points) + len(m)


def test_corridor_with_all_floor_seen_has_no_drop_off() -> None:
    assert len(perceive(SUN).dropoff_points) == 0
    assert len(perceive(OFFICE).dropoff_points) == 0


# ---------------------------------------------------------------- the perceive command
def test_perceive_writes_design_json(tmp_path: Path) -> None:
    out, err = io.StringIO(), io.StringIO()
    path = tmp_path / "people.json"
    assert perceive_main(str(DATA / PEOPLE), str(path), None, Params(), False, out=out, err=err) == 0
    data = json.loads(path.read_text())
    assert data["frame"] == "floor"
    assert data["valid_points"] == int(np.count_nonzero(np.isfinite(read_depth_file(DATA / PEOPLE).depth)))
    assert set(data["floor"]) >= {"normal", "offset_m", "inliers", "camera_height_m", "pitch_deg"}
    assert data["floor"]["normal"] == pytest.approx([0.0, 0.0, 1.0], abs=1e-6)
    assert all(set(o) == {"centroid", "min", "max", "points"} for o in data["obstacles"])
    assert {"total", "read", "cloud", "voxel", "floor", "clusters", "tracks"} <= set(data["timings_ms"])
    text = out.getvalue()
    assert "floor" in text and " m" in text and "ms" in text
    assert err.getvalue() == ""


def test_perceive_with_the_mount_given_reports_the_wheelchair_frame(tmp_path: Path) -> None:
    # the office camera really is 1.35 m up and level: say so, and the mount check is quiet
    params = Params().with_value("sensor.mount_z", 1.35).with_value("sensor.pitch_deg", 0.0)
    out, err = io.StringIO(), io.StringIO()
    path = tmp_path / "office.json"
    assert perceive_main(str(DATA / OFFICE), str(path), None, params, True, out=out, err=err) == 0
    data = json.loads(path.read_text())
    assert data["frame"] == "wheelchair"
    assert data["floor"]["camera_height_m"] == pytest.approx(1.35, abs=0.05)
    # the configured 15 deg pitch on the same frame is a mis-mount: warned about
    out = io.StringIO()
    perceive_main(str(DATA / OFFICE), None, None, Params().with_value("sensor.mount_z", 1.35), True, out=out, err=err)
    assert "check the sensor mount" in out.getvalue()


def test_perceive_bad_file_is_exit_2_with_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)
    out, err = io.StringIO(), io.StringIO()
    assert perceive_main(str(bad), None, None, Params(), False, out=out, err=err) == 2
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and "broken.png" in lines[0]


def test_fast_path_marks_the_same_missing_floor() -> None:
    """The command path, mount unknown, calibrates on the frame's floor and marks the same region."""
    obs = Perception(Params(), mount_known=False).fast(read_depth_file(DATA / BOTTLES))
    assert not obs.blind
    m = obs.points[obs.points[:, 2] == 0.0]
    assert len(m) > 20
    assert np.count_nonzero((m[:, 0] < 0.45) & (m[:, 1] > 0.0)) > 0.5 * len(m)
