"""The RealSense source through the real SDK (pyrealsense2) without a camera: recordings made here by
librealsense itself (a ``software_device`` with a z16 depth stream and a ``depth_units`` option, frames
pushed at 30 Hz into an ``rs.recorder``), played back through the driver child, ``wcnav run`` and MCAP.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from wcnav_core.config import Params
from wcnav_core.sensors import NoDeviceError, SensorError, open_source

rs = pytest.importorskip("pyrealsense2")
S = Params().sensor
NOISELESS = Params().with_sections({"sensor": {"noise": False}}).sensor


def record_db3(path: Path, frames_m: list[np.ndarray], intrinsics: tuple[float, float, float, float],
               depth_units: float, fps: int = 30, options: dict | None = None) -> Path:
    """A librealsense recording of depth frames [m] (NaN = no return) as z16 in ``depth_units`` [m];
    ``options``: more read-only options of the depth sensor (``rs.option`` -> value)."""
    h, w = frames_m[0].shape
    dev = rs.software_device()
    dev.register_info(rs.camera_info.name, "Intel RealSense D435 (software device)")
    dev.register_info(rs.camera_info.serial_number, "123456789")
    sensor = dev.add_sensor("Stereo Module")
    intr = rs.intrinsics()
    intr.width, intr.height = w, h
    intr.fx, intr.fy, intr.ppx, intr.ppy = intrinsics
    intr.model = rs.distortion.brown_conrady
    intr.coeffs = [0.0] * 5
    vs = rs.video_stream()
    vs.type, vs.fmt, vs.index, vs.uid = rs.stream.depth, rs.format.z16, 0, 0
    vs.width, vs.height, vs.fps, vs.bpp, vs.intrinsics = w, h, fps, 2, intr
    profile = sensor.add_video_stream(vs)
    sensor.add_read_only_option(rs.option.depth_units, depth_units)
    for opt, value in (options or {}).items():
        sensor.add_read_only_option(opt, value)
    recorder = rs.recorder(str(path), dev)
    sensor.open(profile)
    sensor.start(lambda f: None)
    vp = profile.as_video_stream_profile()
    t0 = time.time()
    nxt = time.monotonic()
    for i, d in enumerate(frames_m):
        with np.errstate(invalid="ignore"):
            z16 = np.where(np.isfinite(d) & (d > 0), np.rint(d / depth_units), 0).clip(0, 65535).astype(np.uint16)
        f = rs.software_video_frame()
        f.pixels, f.stride, f.bpp = z16, w * 2, 2
        f.timestamp, f.domain, f.frame_number = (t0 + i / fps) * 1000.0, rs.timestamp_domain.system_time, i + 1
        f.profile = vp
        sensor.on_video_frame(f)
        nxt += 1.0 / fps  # the recorder stamps frames as they arrive: push them at the camera's rate
        time.sleep(max(0.0, nxt - time.monotonic()))
    time.sleep(0.1)
    sensor.stop()
    sensor.close()
    del recorder  # the recording is written out when the recorder goes
    return path


def floor_frames(n: int, sensor=NOISELESS) -> list[np.ndarray]:
    """Our simulated Kinect's view of an open floor, as a 640x480 depth camera at the sensor's mount
    (``sensor``: its intrinsics)."""
    from wcnav_core.scenario import loads_scenario
    from wcnav_core.sim.kinect import SimulatedKinect
    from wcnav_core.sim.world import World
    from wcnav_core.types import Pose

    sc = loads_scenario("[start]\nx = 0.0\ny = 0.0\nheading_deg = 0\n[target]\nx = 2.0\ny = 0.0\n")
    # without the simulated noise: a replayed view that stays put while the simulated chair moves turns
    # noise into things that move with the chair, and the navigator may rightly find no route
    kin = SimulatedKinect(World(sc), sensor, rng=np.random.default_rng(3))
    return [kin.render(Pose(0.0, 0.0, 0.0), i / 30).depth for i in range(n)]


@pytest.fixture(scope="module")
def floor60(tmp_path_factory) -> Path:
    return record_db3(tmp_path_factory.mktemp("rs") / "floor60.db3", floor_frames(60), (S.fx, S.fy, S.cx, S.cy), 0.001)


def test_a_recording_plays_back_with_the_streams_own_intrinsics_and_units(tmp_path):
    # a D455-like 848x480 stream counting tenths of a millimetre: nothing is taken from the Kinect's constants
    w, h = 848, 480
    frames = []
    for i in range(12):
        d = np.full((h, w), 1.5 + 0.1 * i, np.float32)
        d[:100] = np.nan  # no return
        frames.append(d)
    rec = record_db3(tmp_path / "d455.db3", frames, (427.5, 426.0, 421.3, 238.9), 0.0001)
    src = open_source(f"realsense:{rec}", Params())
    got = []
    try:
        src.start()
        while True:
            f = src.read(3.0)
            if f is None:
                break
            got.append(f)
    finally:
        src.close()
    assert src.ended and [f.seq for f in got] == list(range(1, 13))
    assert [c for c in src.device_counters] == list(range(1, 13))  # the recording's frame numbers
    for i, f in enumerate(got):
        assert f.depth.shape == (480, 848) and f.depth.dtype == np.float32
        assert np.isnan(f.depth[:100]).all()
        assert np.allclose(f.depth[100:], 1.5 + 0.1 * i, atol=1e-4)
    i0 = got[0].intrinsics
    assert (i0.width, i0.height) == (848, 480)
    assert (i0.fx, i0.fy, i0.cx, i0.cy) == pytest.approx((427.5, 426.0, 421.3, 238.9), abs=1e-3)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("WCNAV_DRIVER_LOG", None)
    return env


def test_wcnav_run_replays_a_librealsense_recording_into_the_mcap(floor60, tmp_path):
    from test_freenect import check_recording

    rec = tmp_path / "R.mcap"
    p = subprocess.run([sys.executable, "-m", "wcnav_core.cli", "run", "--sensor", f"realsense:{floor60}", "--drive",
                        "sim", "--target", "2,0", "--record", str(rec)], capture_output=True, text=True, timeout=120,
                       env=_env())
    assert p.returncode == 3, (p.stdout, p.stderr)
    assert p.stderr.splitlines() == ["wcnav run: stopped: sensor ended: the source has no more frames"], p.stderr
    topics = check_recording(rec, 60)  # every frame, in order
    d0 = topics["/depth"][0]
    # the recorder halves the image: the stream's own intrinsics, scaled
    assert (d0["width"], d0["height"]) == (320, 240)
    assert d0["fx"] == pytest.approx(S.fx / 2) and d0["cx"] == pytest.approx((S.cx + 0.5) / 2 - 0.5)
    assert topics["/fault"][-1]["source"] == "sensor"
    assert topics["/cmd"][-1]["mode"] == "STOP"


def test_a_missing_recording_is_a_usage_error(tmp_path):
    p = subprocess.run([sys.executable, "-m", "wcnav_core.cli", "run", "--sensor", f"realsense:{tmp_path}/none.db3",
                        "--drive", "sim", "--target", "2,0"], capture_output=True, text=True, timeout=120, env=_env())
    assert p.returncode == 2
    assert p.stderr.strip().endswith("no such recording") and len(p.stderr.splitlines()) == 1


def test_no_camera_is_exit_3_in_one_line_naming_realsense():
    # this machine has no RealSense attached (the SDK sees no device)
    assert len(rs.context().query_devices()) == 0
    with pytest.raises(NoDeviceError, match="no RealSense camera found"):
        open_source("realsense", Params()).start()
    p = subprocess.run([sys.executable, "-m", "wcnav_core.cli", "run", "--sensor", "realsense", "--drive", "sim",
                        "--target", "2,0"], capture_output=True, text=True, timeout=120, env=_env())
    assert p.returncode == 3
    assert p.stderr.splitlines() == ["wcnav run: no RealSense camera found"], p.stderr


def test_a_recording_that_is_not_one_is_a_sensor_error(tmp_path):
    bad = tmp_path / "junk.db3"
    bad.write_bytes(b"not a rosbag" * 100)
    src = open_source(f"realsense:{bad}", Params())
    try:
        src.start()
        with pytest.raises(SensorError, match="RealSense recording cannot be played"):
            for _ in range(20):
                src.read(1.0)
    finally:
        src.close()
        if src.log_path is not None:
            src.log_path.unlink(missing_ok=True)


def test_the_filters_run_in_the_child_when_asked(tmp_path):
    # decimation by 2 in librealsense: the frame and its intrinsics come back halved
    frames = [np.full((480, 640), 2.0, np.float32) for _ in range(5)]
    rec = record_db3(tmp_path / "f.db3", frames, (S.fx, S.fy, S.cx, S.cy), 0.001)
    params = Params().with_sections({"sensor": {"rs_decimation": 2}})
    src = open_source(f"realsense:{rec}", params)
    try:
        src.start()
        f = src.read(5.0)
    finally:
        src.close()
    assert f is not None and f.depth.shape == (240, 320)
    assert f.intrinsics.fx == pytest.approx(S.fx / 2, rel=1e-3)
    assert np.allclose(f.depth, 2.0)



def test_perceive_reads_frame_n_of_a_recording(floor60, tmp_path):
    import json

    from wcnav_core.perception.readers import FrameError, read_depth_file

    f0 = read_depth_file(floor60)
    f7 = read_depth_file(floor60, frame_index=7)
    assert f0.depth.shape == f7.depth.shape == (480, 640)
    assert f7.seq == 1  # the child sent that one frame only
    assert (f0.intrinsics.fx, f0.intrinsics.cx) == pytest.approx((S.fx, S.cx))
    ref = floor_frames(1)[0]
    ok = np.isfinite(ref)
    assert np.array_equal(np.isfinite(f7.depth), ok)
    assert np.abs(f7.depth[ok] - ref[ok]).max() <= 0.0005 + 1e-6  # millimetre units: half a step
    with pytest.raises(FrameError, match="has no depth frame 60"):
        read_depth_file(floor60, frame_index=60)
    out = tmp_path / "p.json"
    p = subprocess.run([sys.executable, "-m", "wcnav_core.cli", "perceive", str(floor60), "--frame", "3", "--json",
                        str(out)], capture_output=True, text=True, timeout=120, env=_env())
    assert p.returncode == 0, p.stderr
    assert json.loads(out.read_text())
    p = subprocess.run([sys.executable, "-m", "wcnav_core.cli", "perceive", str(floor60), "--frame", "99"],
                       capture_output=True, text=True, timeout=120, env=_env())
    assert p.returncode == 2 and len(p.stderr.splitlines()) == 1 and "no depth frame 99" in p.stderr


def test_replay_of_a_db3_is_the_realsense_playback(floor60):
    # the GUI's "Replay recording…" field gives replay:PATH
    from wcnav_core.sensors.base import is_live_source
    from wcnav_core.sensors.realsense import RealSenseSource

    src = open_source(f"replay:{floor60}", Params())
    assert isinstance(src, RealSenseSource) and not is_live_source(f"replay:{floor60}")
    try:
        src.start()
        assert src.read(5.0) is not None
    finally:
        src.close()


WIDE = (380.0, 380.0, 319.5, 239.5)  # 640x480 with fx = 380 px: 80° across, where the Kinect model says 57°


def test_a_run_takes_the_streams_own_intrinsics_as_its_one_sensor_model(tmp_path):
    import io
    from dataclasses import replace

    from wcnav_core.live import run_main
    from wcnav_core.record import iter_messages
    from wcnav_core.world_model import WorldModel

    fx, fy, cx, cy = WIDE
    frames = floor_frames(20, replace(NOISELESS, fx=fx, fy=fy, cx=cx, cy=cy))
    rec = record_db3(tmp_path / "wide.db3", frames, WIDE, 0.001)
    loops = []
    err = io.StringIO()
    mcap = tmp_path / "R.mcap"
    code = run_main(sensor=f"realsense:{rec}", drive="sim", target=(2.0, 0.0), params=Params(), stderr=err,
                    install_signals=False, record=str(mcap), on_loop=loops.append)
    assert code == 3  # the recording's end
    (loop,) = loops
    s = loop.params.sensor
    assert (s.width_px, s.height_px) == (640, 480)
    assert (s.fx, s.fy, s.cx, s.cy) == pytest.approx(WIDE)
    # what the recording does not say stays the model's: its range, noise model and the mount
    assert (s.model, s.min_range, s.max_range, s.mount_z) == ("kinect_v1", S.min_range, S.max_range, S.mount_z)
    # one object for everyone: the navigator's world model (what it may clear as seen) and perception
    # (the mount check) were built from it
    world = loop.controller.world
    assert world.params.sensor is s
    assert loop.observe_fn.__self__.params.sensor is s
    # a point 2 m ahead of the camera at its height and 1.3 m to the left (34° off its axis): inside the
    # stream's view (40° half-angle), outside the Kinect's nominal one (28°)
    side = np.array([[S.mount_x + 2.0, 1.3, S.mount_z]])
    assert world.visible(side).tolist() == [True]
    assert WorldModel(Params()).visible(side).tolist() == [False]
    note = ("the camera's own intrinsics (640x480, fx 380.0, fy 380.0, cx 319.5, cy 239.5 px) replace the "
            "kinect_v1 model's nominal ones (640x480, fx 594.2, fy 591.0, cx 339.5, cy 242.7 px)")
    assert err.getvalue().splitlines() == [f"wcnav run: {note}",
                                           "wcnav run: stopped: sensor ended: the source has no more frames"]
    events = [m.data["text"] for m in iter_messages(str(mcap), {"/event"})]
    assert f"sensor: {note}" in events


def test_the_nominal_model_stands_when_the_stream_agrees_and_the_range_comes_from_the_device(tmp_path):
    from wcnav_core.live import adopt_stream_model

    frames = [np.full((480, 640), 2.0, np.float32) for _ in range(3)]
    same = record_db3(tmp_path / "same.db3", frames, (S.fx, S.fy, S.cx, S.cy), 0.001)
    ranged = record_db3(tmp_path / "ranged.db3", frames, WIDE, 0.001,
                        options={rs.option.min_distance: 0.25, rs.option.max_distance: 5.0})
    for rec, expect in ((same, None), (ranged, (0.25, 5.0))):
        src = open_source(f"realsense:{rec}", Params())
        try:
            src.start()
            params, note = adopt_stream_model(Params(), src)
        finally:
            src.close()
        if expect is None:
            assert note == "" and params == Params()
        else:
            assert src.stream_model.depth_range_m == pytest.approx(expect)
            assert (params.sensor.min_range, params.sensor.max_range) == pytest.approx(expect)
            assert note.endswith("0.25-5 m) replace the kinect_v1 model's nominal ones (640x480, fx 594.2, fy 591.0, "
                                 "cx 339.5, cy 242.7 px, 0.5-4 m)")
