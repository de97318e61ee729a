"""The Kinect source through the REAL libfreenect, driven by libfreenect's fakenect replay.

Each libfreenect run happens in a subprocess: the fake library is chosen by LD_LIBRARY_PATH,
which the dynamic loader reads when the process starts, and libfreenect_sync keeps global state.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from wcnav_core.config import Params
from wcnav_core.sensors.fakenect import (
    RAW_INVALID,
    depth_to_raw,
    quantisation_step,
    raw_to_depth,
    read_dump,
    read_index,
    write_dump,
)

LIBDIR = Path("/usr/lib/x86_64-linux-gnu")
FAKE_DIR = LIBDIR / "fakenect"
NYU_DUMP = Path(__file__).resolve().parents[3] / "shared" / "data" / "depth" / "fakenect_nyu"
if not NYU_DUMP.is_dir():
    NYU_DUMP = Path("/work/shared/data/depth/fakenect_nyu")
HAVE_LIB = (LIBDIR / "libfreenect_sync.so.0.5").exists() and (FAKE_DIR / "libfreenect.so.0.5").exists()
needs_lib = pytest.mark.skipif(not HAVE_LIB, reason="libfreenect0.5 (with its fakenect folder) is not installed")
S = Params().sensor
A, B = S.disparity_a, S.disparity_b


def run_child(code: str, fakenect_path: Path | None, timeout: float = 60.0) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop("FAKENECT_PATH", None)
    if fakenect_path is not None:
        env["LD_LIBRARY_PATH"] = f"{FAKE_DIR}:{env.get('LD_LIBRARY_PATH', '')}".rstrip(":")
        env["FAKENECT_PATH"] = str(fakenect_path)
    else:
        # the real library, no device attached
        env["LD_LIBRARY_PATH"] = ":".join(p for p in env.get("LD_LIBRARY_PATH", "").split(":") if "fakenect" not in p)
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, env=env)


def result_of(r: subprocess.CompletedProcess) -> dict:
    """The child's JSON line (fakenect prints its own warnings on stdout, without a newline)."""
    m = re.search(r"RESULT (\{.*?\})(?:Warning|$)", r.stdout, re.MULTILINE)
    assert m, r.stdout
    return json.loads(m.group(1))


def sim_frames(n: int) -> list[np.ndarray]:
    """Depth frames of our simulated Kinect: a floor, a box ahead and a cylinder (noise on)."""
    from wcnav_core.scenario import loads_scenario
    from wcnav_core.sim.kinect import SimulatedKinect
    from wcnav_core.sim.world import World
    from wcnav_core.types import Pose

    sc = loads_scenario(textwrap.dedent("""
        [start]
        x = 0.0
        y = 0.0
        heading_deg = 0
        [target]
        x = 3.0
        y = 0.0
        [[obstacles]]
        kind = "box"
        center = [2.0, 0.3, 0.4]
        size = [0.5, 0.5, 0.8]
        [[obstacles]]
        kind = "cylinder"
        center = [3.0, -0.8, 0.5]
        radius = 0.2
        height = 1.0
    """))
    kin = SimulatedKinect(World(sc), S, rng=np.random.default_rng(1))
    return [kin.render(Pose(0.05 * i, 0.0, 0.0), i / 30).depth for i in range(n)]


def test_disparity_round_trip_is_within_half_a_step():
    z = np.linspace(0.5, 4.0, 500)
    back = raw_to_depth(depth_to_raw(z, A, B), A, B)
    assert np.all(np.abs(back - z) <= 0.5 * quantisation_step(back, A) * 1.01 + 1e-6)
    assert depth_to_raw(np.array([np.nan, 0.0, -1.0, 1e6]), A, B).tolist() == [RAW_INVALID] * 3 + [
        depth_to_raw(np.array([1e6]), A, B)[0]]
    assert np.isnan(raw_to_depth(np.array([RAW_INVALID]), A, B)).all()


def test_writer_and_reader_agree(tmp_path):
    frames = sim_frames(3)
    written = write_dump(tmp_path, frames, rate_hz=30.0, a=A, b=B)
    index = (tmp_path / "INDEX.txt").read_text().splitlines()
    assert [n for n in index if n.startswith("d-")] == [w.path.name for w in written]
    assert index[-1].startswith("a-")  # the dump ends on tilt records, not on a depth frame
    assert written[0].path.read_bytes().startswith(b"P5 640 480 65535\n")
    assert written[0].path.stat().st_size == len(b"P5 640 480 65535\n") + 2 * 640 * 480
    got = read_dump(tmp_path, A, B)
    assert [f.walltime for f, _ in got] == pytest.approx([1.0, 1.0 + 1 / 30, 1.0 + 2 / 30])
    for (_, d), ref in zip(got, frames):
        ok = np.isfinite(ref)
        assert np.array_equal(np.isfinite(d), ok)
        assert np.all(np.abs(d[ok] - ref[ok]) <= 0.5 * quantisation_step(ref[ok], A) * 1.01 + 1e-6)


@needs_lib
def test_our_dump_replays_through_the_real_libfreenect(tmp_path):
    frames = sim_frames(6)
    write_dump(tmp_path / "dump", frames, rate_hz=30.0, a=A, b=B)
    out = tmp_path / "got.npz"
    r = run_child(f"""
        import numpy as np
        from wcnav_core.config import Params
        from wcnav_core.sensors import open_source
        src = open_source("freenect", Params())
        src.start()
        got = []
        while len(got) < 5:
            f = src.read(2.0)
            if f is None:
                break
            got.append(f.depth)
        np.savez({str(out)!r}, *got)
        print("frames", len(got), src.intrinsics.fx)
    """, tmp_path / "dump")
    assert r.returncode == 0, r.stderr
    got = np.load(out)
    depths = [got[k] for k in sorted(got.files, key=lambda s: int(s.split("_")[1]))]
    assert len(depths) == 5
    # fakenect delivers the frames in order; each equals ours within the disparity quantisation
    for d, ref in zip(depths, frames):
        ok = np.isfinite(ref)
        assert np.array_equal(np.isfinite(d), ok)
        err = np.abs(d[ok] - ref[ok])
        assert np.all(err <= 0.5 * quantisation_step(ref[ok], A) * 1.01 + 1e-6)
    assert "594.21" in r.stdout  # libfreenect's calibration (the sensor parameters), not the files'


@needs_lib
def test_nyu_dump_gives_20_frames_then_the_watchdog_stops_the_chair():
    assert len(read_index(NYU_DUMP)) == 20
    r = run_child("""
        import json
        from wcnav_core.config import Params
        from wcnav_core.drive.sim import SimDrive
        from wcnav_core.live import LiveLoop
        from wcnav_core.sensors import open_source
        from wcnav_core.types import WheelCommand
        p = Params()
        src = open_source("freenect", p)
        drive = SimDrive(p)
        loop = LiveLoop(src, drive, lambda obs, pose, target, t: WheelCommand(0.3, 0.3), p)
        res = loop.run((100.0, 0.0), duration_s=30.0)
        loop.close()
        print("RESULT", json.dumps({"outcome": res.outcome, "reason": res.reason, "code": res.exit_code,
                          "frames": loop.frames_seen, "valid": loop.frames_valid,
                          "speed_after": drive.wheel_speeds(), "commanded": drive.status().commanded,
                          "kind": res.faults[-1].kind}), flush=True)
    """, NYU_DUMP)
    # the process exits although a libfreenect call is blocked for ever in the worker thread
    assert r.returncode == 0, r.stderr
    res = result_of(r)
    assert res["frames"] == 20 and res["valid"] == 20
    assert res["outcome"] == "fault" and res["code"] == 3 and res["kind"] == "sensor"
    assert "sensor stale" in res["reason"]
    assert res["commanded"] == [0.0, 0.0]  # the stop was sent


@needs_lib
def test_no_kinect_is_a_clear_error_not_a_hang():
    r = run_child("""
        from wcnav_core.config import Params
        from wcnav_core.sensors import NoDeviceError, open_source
        try:
            open_source("freenect", Params()).start()
        except NoDeviceError as e:
            print("NoDeviceError:", e)
    """, None, timeout=30)
    assert r.returncode == 0, r.stderr
    assert "NoDeviceError: no Kinect found" in r.stdout


@needs_lib
def test_wcnav_run_without_a_kinect_exits_3():
    r = run_child("""
        import sys
        from wcnav_core.config import Params
        from wcnav_core.live import run_main
        from wcnav_core.types import WheelCommand
        sys.exit(run_main(sensor="freenect", drive="sim", target=(1.0, 0.0), params=Params(),
                          step_fn=lambda o, p, t, s: WheelCommand(0.1, 0.1), observe_fn=lambda f: None))
    """, None, timeout=30)
    assert r.returncode == 3
    assert "no Kinect found" in r.stderr
    assert "Traceback" not in r.stderr


@needs_lib
def test_cli_run_without_a_kinect_exits_3():
    env = dict(os.environ)
    env.pop("FAKENECT_PATH", None)
    env["LD_LIBRARY_PATH"] = ""
    r = subprocess.run([sys.executable, "-m", "wcnav_core.cli", "run", "--sensor", "freenect", "--drive", "sim",
                        "--target", "1,0"], capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 3, r.stderr
    assert "no Kinect found" in r.stderr and "Traceback" not in r.stderr


@needs_lib
def test_accelerometer_and_tilt_through_the_real_libfreenect(tmp_path):
    from wcnav_core.sensors.fakenect import tilt_state_bytes

    frames = sim_frames(3)
    # the Kinect upright and still: gravity along -y of its accelerometer (819 counts per g)
    write_dump(tmp_path / "dump", frames, 30.0, A, B, tilt=tilt_state_bytes((12, -819, 40), tilt_half_deg=-12))
    r = run_child("""
        import json
        from wcnav_core.config import Params
        from wcnav_core.sensors import open_source
        src = open_source("freenect", Params())
        src.start()
        src.read(2.0)
        src.read(2.0)
        t = src.read_tilt()
        print("RESULT", json.dumps({"accel": t.accel_mps2, "tilt": t.tilt_deg}), flush=True)
    """, tmp_path / "dump")
    assert r.returncode == 0, r.stderr
    got = result_of(r)
    assert got["accel"] == pytest.approx([12 * 9.80665 / 819, -9.80665, 40 * 9.80665 / 819])
    assert got["tilt"] == -6.0
