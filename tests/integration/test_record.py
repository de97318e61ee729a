"""MCAP session recording: write and read back, size per recorded second, a killed writer, replay."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from wcnav_core.config import Params
from wcnav_core.record import (
    Recorder,
    RecordingError,
    decimate_min,
    decode_png16,
    depth_from_message,
    encode_png16,
    iter_messages,
)
from wcnav_core.sensors import open_source
from wcnav_core.sensors.fakenect import quantisation_step, write_dump
from wcnav_core.types import DepthFrame, Mode, Pose, WheelCommand

PARAMS = Params()
A, B = PARAMS.sensor.disparity_a, PARAMS.sensor.disparity_b


def sim_depth(n: int, seed: int = 0) -> list[DepthFrame]:
    """Simulated Kinect frames (noise and edge dropouts on) of a small room, the chair moving."""
    from wcnav_core.scenario import loads_scenario
    from wcnav_core.sim.kinect import SimulatedKinect
    from wcnav_core.sim.world import World

    sc = loads_scenario(textwrap.dedent("""
        [start]
        x = -1.5
        y = 0.0
        heading_deg = 0
        [target]
        x = 2.0
        y = 0.0
        [room]
        bounds = [-3.0, -2.0, 3.0, 2.0]
        height = 2.5
        [[obstacles]]
        kind = "box"
        center = [0.5, 0.4, 0.4]
        size = [0.5, 0.5, 0.8]
        [[obstacles]]
        kind = "sphere"
        center = [1.2, -0.5, 0.3]
        radius = 0.3
    """))
    kin = SimulatedKinect(World(sc), PARAMS.sensor, rng=np.random.default_rng(seed))
    return [kin.render(Pose(-1.5 + 0.02 * i, 0.0, 0.01 * i), i / 30.0) for i in range(n)]


def test_png16_round_trip():
    rng = np.random.default_rng(3)
    img = rng.integers(0, 65535, size=(37, 53), dtype=np.uint16)
    assert np.array_equal(decode_png16(encode_png16(img)), img)


def test_write_and_read_back(tmp_path):
    frames = sim_depth(10)
    path = tmp_path / "s.mcap"
    base = time.monotonic()  # stamps are the loop's monotonic clock
    with Recorder(path) as rec:
        for i, f in enumerate(frames):
            rec.depth(DepthFrame(f.depth, base + i / 30, f.intrinsics, i), 0.9)
            rec.pose(base + i / 30, Pose(0.1 * i, 0.0, 0.05 * i))
            rec.command(base + i / 30, WheelCommand(0.2, 0.3, Mode.DVZ, "avoid"))
            rec.state(base + i / 30, "DVZ", 0.5 * i)
        rec.command(base + 1.0, WheelCommand(float("nan"), 0.0))  # JSON has no NaN: written as null
        rec.fault(base + 1.0, "sensor stale", "sensor")
    msgs = list(iter_messages(path))
    counts = Counter(m.topic for m in msgs)
    assert counts == {"/depth": 10, "/pose": 10, "/cmd": 11, "/state": 10, "/fault": 1}
    depth = [m for m in msgs if m.topic == "/depth"]
    for m, ref in zip(depth, frames):
        got = depth_from_message(m)
        expect = decimate_min(ref.depth, 2)
        assert got.depth.shape == (240, 320) and got.intrinsics.fx == pytest.approx(ref.intrinsics.fx / 2)
        ok = np.isfinite(expect)
        assert np.array_equal(np.isfinite(got.depth), ok)
        assert np.all(np.abs(got.depth[ok] - expect[ok]) <= 0.5 * quantisation_step(expect[ok], A) * 1.01 + 1e-6)
    assert [depth_from_message(m).seq for m in depth] == list(range(10))
    poses = [m.data for m in msgs if m.topic == "/pose"]
    assert poses[3]["heading"] == pytest.approx(0.15) and poses[3]["pose"]["position"]["x"] == pytest.approx(0.3)
    cmds = [m.data for m in msgs if m.topic == "/cmd"]
    assert cmds[0] == {"v_left": 0.2, "v_right": 0.3, "mode": "DVZ", "reason": "avoid", "stamp": base}
    assert cmds[-1]["v_left"] is None
    assert [m.data["reason"] for m in msgs if m.topic == "/fault"] == ["sensor stale"]
    # log times are wall-clock nanoseconds, in order per topic
    t = [m.log_time_ns for m in depth]
    assert t == sorted(t) and abs(t[0] / 1e9 - time.time()) < 60


def test_size_per_recorded_second_is_under_a_megabyte(tmp_path):
    n = 60  # two recorded seconds at 30 Hz of noisy simulated frames at 640x480
    frames = sim_depth(n, seed=5)
    path = tmp_path / "size.mcap"
    t0 = time.perf_counter()
    with Recorder(path) as rec:
        for i, f in enumerate(frames):
            rec.depth(DepthFrame(f.depth, i / 30.0, f.intrinsics, i))
            rec.pose(i / 30.0, Pose(0.0, 0.0, 0.0))
            rec.command(i / 30.0, WheelCommand(0.1, 0.1))
    cpu_ms = (time.perf_counter() - t0) / n * 1000
    mb_per_s = path.stat().st_size / (n / 30.0) / 1e6
    print(f"\nrecording: {mb_per_s:.3f} MB per recorded second at 30 Hz 640x480 (raw depth: 18.4 MB/s); "
          f"{cpu_ms:.1f} ms per frame")
    assert mb_per_s <= 1.0


def test_a_killed_writer_loses_at_most_the_last_second(tmp_path):
    path = tmp_path / "killed.mcap"
    code = f"""
        import sys, time
        import numpy as np
        from wcnav_core.record import Recorder
        from wcnav_core.types import DepthFrame, FILE_INTRINSICS, Pose
        rng = np.random.default_rng(0)
        base = np.full((480, 640), 2.0, np.float32)
        rec = Recorder({str(path)!r})
        i = 0
        while True:
            now = time.monotonic()
            rec.depth(DepthFrame(base + 0.01 * rng.standard_normal(base.shape, dtype=np.float32), now,
                                 FILE_INTRINSICS, i))
            rec.pose(now, Pose(0.01 * i, 0.0, 0.0))
            print(i, now, flush=True)
            i += 1
            time.sleep(1 / 30)
    """
    proc = subprocess.Popen([sys.executable, "-c", textwrap.dedent(code)], stdout=subprocess.PIPE, text=True)
    last: tuple[int, float] | None = None
    t_end = time.monotonic() + 3.5
    try:
        assert proc.stdout is not None
        while time.monotonic() < t_end:
            line = proc.stdout.readline()
            if not line:
                break
            i, stamp = line.split()
            last = (int(i), float(stamp))
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        if proc.stdout is not None:
            proc.stdout.close()
    assert last is not None and last[0] > 30
    got = [m for m in iter_messages(path, {"/pose"})]
    assert got, "nothing survived"
    last_saved = max(m.data["stamp"] for m in got)
    lost_s = last[1] - last_saved
    print(f"\nkilled writer: last message queued at {last[1]:.3f}, last one in the file at {last_saved:.3f}: "
          f"{lost_s:.3f} s lost")
    # the writer closes a chunk every second; one more frame period covers the item in flight
    assert lost_s <= 1.0 + 0.25
    # and every message up to there is intact and in order
    xs = [m.data["pose"]["position"]["x"] for m in got]
    assert xs == sorted(xs) and len(xs) == round(xs[-1] / 0.01) + 1


def test_replay_of_a_recording_plays_every_frame(tmp_path):
    frames = sim_depth(12)
    path = tmp_path / "r.mcap"
    with Recorder(path) as rec:
        for i, f in enumerate(frames):
            rec.depth(DepthFrame(f.depth, 50.0 + i / 30, f.intrinsics, i))
    src = open_source(f"replay:{path}", PARAMS)
    got = []
    with src:
        while True:
            f = src.read(1.0)
            if f is None:
                break
            got.append(f)
    assert src.ended and len(got) == 12
    ref = decimate_min(frames[7].depth, 2)
    ok = np.isfinite(ref)
    assert np.array_equal(np.isfinite(got[7].depth), ok)
    # paced at the recorded rate (stamps are the replay's clock; their spacing follows the recording)
    gaps = np.diff([f.stamp for f in got])
    assert np.median(gaps) == pytest.approx(1 / 30, abs=0.02)


def test_replay_of_a_folder_and_a_fakenect_dump(tmp_path):
    frames = sim_depth(4)
    folder = tmp_path / "npy"
    folder.mkdir()
    for i, f in enumerate(frames):
        np.save(folder / f"{i:03d}.npy", f.depth)
    with open_source(f"replay:{folder}", PARAMS) as src:
        got = [src.read(10.0) for _ in range(4)]
        assert src.read(0.5) is None and src.ended
    assert all(g is not None for g in got)
    assert np.allclose(np.nan_to_num(got[2].depth), np.nan_to_num(frames[2].depth))
    dump = tmp_path / "dump"
    write_dump(dump, [f.depth for f in frames], 30.0, A, B)
    with open_source(f"replay:{dump}", PARAMS) as src:
        got = [src.read(10.0) for _ in range(4)]
    ok = np.isfinite(frames[1].depth)
    assert np.array_equal(np.isfinite(got[1].depth), ok)


def test_bad_paths_are_one_line_errors(tmp_path):
    from wcnav_core.sensors import SensorError

    with pytest.raises(SensorError, match="no such file"):
        open_source(f"replay:{tmp_path / 'missing.mcap'}", PARAMS)
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap at all")
    with pytest.raises(RecordingError, match="not a readable MCAP"):
        list(iter_messages(tmp_path / "junk.mcap"))
    with pytest.raises(RecordingError, match="cannot write"):
        Recorder(tmp_path / "no" / "such" / "dir.mcap")


def test_metadata_and_foxglove_schemas(tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "m.mcap"
    with Recorder(path, metadata={"sensor": "freenect"}) as rec:
        rec.pose(1.0, Pose(0, 0, 0))
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        names = {s.name for s in summary.schemas.values()}
        assert {"foxglove.CompressedImage", "foxglove.PoseInFrame"} <= names
        assert [m.metadata for m in reader.iter_metadata()] == [{"sensor": "freenect"}]
        schema = next(s for s in summary.schemas.values() if s.name == "foxglove.PoseInFrame")
        assert json.loads(schema.data)["properties"]["pose"]["type"] == "object"
    assert os.path.getsize(path) > 0 and Path(path).suffix == ".mcap"


def test_an_overloaded_recorder_sheds_frames_instead_of_blocking(tmp_path):
    frames = sim_depth(2)
    path = tmp_path / "shed.mcap"
    with Recorder(path, max_pending_frames=2) as rec:
        for i in range(40):
            rec.depth(DepthFrame(frames[i % 2].depth, i / 30.0, frames[0].intrinsics, i))
            rec.command(i / 30.0, WheelCommand(0.1, 0.1))
        dropped = rec.frames_dropped
    counts = Counter(m.topic for m in iter_messages(path))
    assert dropped > 0
    assert counts["/depth"] == 40 - dropped and counts["/cmd"] == 40  # small messages are never shed
