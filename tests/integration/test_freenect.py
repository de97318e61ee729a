"""The Kinect source through the REAL libfreenect, driven by libfreenect's fakenect replay.

Each libfreenect run happens in a subprocess: the fake library is chosen by LD_LIBRARY_PATH,
which the dynamic loader reads when the process starts, and libfreenect_sync keeps global state.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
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
from wcnav_core.types import WheelCommand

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
def test_nyu_dump_gives_20_frames_then_the_end_stops_the_chair():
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
    assert r.returncode == 0, r.stderr
    res = result_of(r)
    assert res["frames"] == 20 and res["valid"] == 20
    assert res["outcome"] == "fault" and res["code"] == 3 and res["kind"] == "sensor"
    assert res["reason"] == "sensor ended: the source has no more frames"  # the driver saw the dump end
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


# ----- the Kinect driver in its child process (issue 14) ----------------------------------------
def open_scene_frames(n: int) -> list[np.ndarray]:
    """A still chair on an open floor, without the simulated noise. Nothing to avoid: these tests are
    about the driver, and in a replayed view that stays put while the simulated chair moves, noise and
    obstacles move with the chair: the navigator may then rightly find no route."""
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
        x = 2.0
        y = 0.0
    """))
    kin = SimulatedKinect(World(sc), Params().with_sections({"sensor": {"noise": False}}).sensor,
                          rng=np.random.default_rng(2))
    return [kin.render(Pose(0.0, 0.0, 0.0), i / 30).depth for i in range(n)]


def dump_ending_on_depth(directory: Path, frames: list[np.ndarray]) -> Path:
    """A paced fakenect dump (30 Hz) whose INDEX.txt ends on its last depth frame, as a recording cut
    at any moment may: the case in which libfreenect_sync freed the buffer being copied."""
    write_dump(directory, frames, rate_hz=30.0, a=A, b=B)
    index = directory / "INDEX.txt"
    lines = index.read_text().splitlines()
    last_depth = max(i for i, n in enumerate(lines) if n.startswith("d-"))
    index.write_text("".join(f"{n}\n" for n in lines[: last_depth + 1]))
    return directory


@pytest.fixture(scope="module")
def dump60(tmp_path_factory) -> Path:
    return dump_ending_on_depth(tmp_path_factory.mktemp("dump60"), open_scene_frames(60))


@pytest.fixture(scope="module")
def dump90(tmp_path_factory) -> Path:
    one = open_scene_frames(1)[0]
    return dump_ending_on_depth(tmp_path_factory.mktemp("dump90"), [one] * 90)


def fake_env(dump: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = f"{FAKE_DIR}:{env.get('LD_LIBRARY_PATH', '')}".rstrip(":")
    env["FAKENECT_PATH"] = str(dump)
    env.pop("WCNAV_DRIVER_LOG", None)
    return env


def shm_of(pid: int) -> list[str]:
    return [n for n in os.listdir("/dev/shm") if n.startswith("wcnav-") and f"-{pid}-" in n]


def driver_logs() -> set[Path]:
    import tempfile

    return set(Path(tempfile.gettempdir()).glob("wcnav-freenect-driver-*.log"))


def check_recording(path: Path, n_frames: int) -> dict[str, list]:
    """The recording is complete (summary and footer written) and holds every frame; its messages by topic."""
    from mcap.reader import make_reader

    from wcnav_core.record import iter_messages

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None, "no summary: the recording was not closed"
    by_topic: dict[str, list] = {}
    for m in iter_messages(path):
        by_topic.setdefault(m.topic, []).append(m.data)
    seqs = [d["seq"] for d in by_topic.get("/depth", [])]
    if n_frames:
        assert seqs == list(range(1, n_frames + 1))
    counts = {c.topic: summary.statistics.channel_message_counts.get(cid, 0) for cid, c in summary.channels.items()}
    assert counts["/depth"] == len(seqs)
    return by_topic


@needs_lib
def test_five_paced_replays_in_a_row_end_in_exit_3_with_a_stop_and_a_whole_recording(dump60, tmp_path):
    logs_before = driver_logs()
    for run in range(5):
        rec = tmp_path / f"R{run}.mcap"
        p = subprocess.Popen([sys.executable, "-m", "wcnav_core.cli", "run", "--sensor", "freenect", "--drive", "sim",
                              "--target", "2,0", "--record", str(rec)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, env=fake_env(dump60))
        out, err = p.communicate(timeout=120)
        assert p.returncode == 3, (run, p.returncode, out, err)
        assert err.splitlines() == ["wcnav run: stopped: sensor ended: the source has no more frames"], err
        # libfreenect's and fakenect's own lines stay in the driver's log
        assert "Warning" not in out + err and "Invalid index" not in out + err
        topics = check_recording(rec, 60)
        faults = topics["/fault"]
        assert faults[-1]["source"] == "sensor" and "no more frames" in faults[-1]["reason"]
        last_cmd = topics["/cmd"][-1]
        assert (last_cmd["v_left"], last_cmd["v_right"], last_cmd["mode"]) == (0.0, 0.0, "STOP")
        assert shm_of(p.pid) == []
    assert driver_logs() == logs_before  # a driver that ended well leaves no log behind


@needs_lib
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSEGV])
def test_a_killed_kinect_driver_is_a_latched_sensor_fault_within_the_timeout(dump90, monkeypatch, sig):
    from waiting import wait_until

    from wcnav_core.drive.sim import SimDrive
    from wcnav_core.live import LiveLoop
    from wcnav_core.sensors import open_source

    for k, v in fake_env(dump90).items():
        monkeypatch.setenv(k, v)
    p = Params()
    drive = SimDrive(p)
    src = open_source("freenect", p)
    loop = LiveLoop(src, drive, lambda obs, pose, target, t: WheelCommand(0.3, 0.3), p)
    killed: list[float] = []

    def killer() -> None:
        if wait_until(lambda: loop.frames_seen >= 15, 30.0):
            killed.append(time.monotonic())
            os.kill(src.pid, sig)

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    try:
        res = loop.run((100.0, 0.0), duration_s=30.0)
    finally:
        loop.close()
        th.join(1.0)
    assert killed, "the driver never delivered 15 frames"
    name = signal.Signals(sig).name
    assert res.outcome == "fault" and res.exit_code == 3
    assert res.reason.startswith(f"sensor failed: the Kinect driver crashed (signal {int(sig)}, {name})"), res.reason
    ev = res.faults[-1]
    assert ev.kind == "sensor" and loop.fault is ev  # latched until re-armed
    latency = ev.stopped - killed[0]
    print(f"{name}: the chair stopped {1000 * latency:.0f} ms after the kill")
    assert 0 <= latency <= p.supervisor.sensor_timeout_s
    assert drive.status().commanded == (0.0, 0.0) or list(drive.status().commanded) == [0.0, 0.0]
    assert 15 <= loop.frames_seen < 90
    assert shm_of(os.getpid()) == []
    assert src.log_path is not None and src.log_path.exists()  # kept, and named in the reason
    if sig == signal.SIGSEGV:
        assert "Segmentation fault" in src.log_path.read_text()
    src.log_path.unlink()


@needs_lib
def test_a_stopped_kinect_driver_is_a_stale_sensor_and_is_ended(dump90, monkeypatch):
    from waiting import wait_until

    from wcnav_core.drive.sim import SimDrive
    from wcnav_core.live import LiveLoop
    from wcnav_core.sensors import open_source

    for k, v in fake_env(dump90).items():
        monkeypatch.setenv(k, v)
    p = Params()
    drive = SimDrive(p)
    src = open_source("freenect", p)
    loop = LiveLoop(src, drive, lambda obs, pose, target, t: WheelCommand(0.3, 0.3), p)
    stopped: list[float] = []

    def freezer() -> None:
        if wait_until(lambda: loop.frames_seen >= 15, 30.0):
            stopped.append(time.monotonic())
            os.kill(src.pid, signal.SIGSTOP)

    th = threading.Thread(target=freezer, daemon=True)
    th.start()
    try:
        res = loop.run((100.0, 0.0), duration_s=30.0)
    finally:
        loop.close()
        th.join(1.0)
    assert stopped
    assert res.outcome == "fault" and res.reason.startswith("sensor stale: no frame"), res.reason
    ev = res.faults[-1]
    assert ev.kind == "sensor" and loop.fault is ev
    print(f"SIGSTOP: the chair stopped {1000 * (ev.stopped - stopped[0]):.0f} ms after the driver froze")
    assert ev.stopped - stopped[0] <= p.supervisor.sensor_timeout_s + 1.0 / p.supervisor.control_hz + 0.15
    assert drive.status().commanded == (0.0, 0.0) or list(drive.status().commanded) == [0.0, 0.0]
    assert src._proc.returncode == -signal.SIGKILL  # close() ended the frozen child
    assert shm_of(os.getpid()) == []


def _driver_child_of(pid: int) -> int | None:
    try:
        kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except FileNotFoundError:
        return None
    for k in kids:
        try:
            if b"wcnav_core.sensors.driverproc" in Path(f"/proc/{k}/cmdline").read_bytes():
                return int(k)
        except FileNotFoundError:
            continue
    return None


def _bytes_read(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/io").read_text().splitlines():
            if line.startswith("rchar:"):
                return int(line.split()[1])
    except (FileNotFoundError, PermissionError):
        pass
    return 0


@needs_lib
def test_wcnav_run_says_in_one_line_that_the_kinect_driver_crashed(dump90, tmp_path):
    from waiting import wait_until

    rec = tmp_path / "R.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "wcnav_core.cli", "run", "--sensor", "freenect", "--drive", "sim",
                             "--target", "2,0", "--record", str(rec)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=fake_env(dump90))
    try:
        child: list[int] = []
        assert wait_until(lambda: bool(child.append(c) or True) if (c := _driver_child_of(proc.pid)) else False,
                          60.0, 0.01), "no driver child"
        # the replay is under way once the child has read some 40 frames' worth (614 kB each; its imports count too)
        assert wait_until(lambda: _bytes_read(child[0]) > 40 * 614_400, 60.0, 0.01)
        os.kill(child[0], signal.SIGSEGV)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 3, (out, err)
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("wcnav run: stopped: sensor failed: the Kinect driver crashed (signal 11, SIGSEGV); "
                               "its output is in "), err
    log = Path(lines[0].rsplit(" ", 1)[1])
    assert "Segmentation fault" in log.read_text()
    log.unlink()
    assert "Warning" not in out and "Traceback" not in err
    topics = check_recording(rec, 0)
    assert 5 <= len(topics["/depth"]) < 90
    assert "crashed (signal 11" in topics["/fault"][-1]["reason"]
    assert topics["/cmd"][-1]["v_left"] == 0.0 and topics["/cmd"][-1]["v_right"] == 0.0
    assert shm_of(proc.pid) == []


@needs_lib
def test_the_drivers_own_output_goes_to_the_log_asked_for(monkeypatch, tmp_path):
    from wcnav_core.sensors import open_source

    log = tmp_path / "driver.log"
    for k, v in fake_env(NYU_DUMP).items():
        monkeypatch.setenv(k, v)
    monkeypatch.setenv("WCNAV_DRIVER_LOG", str(log))
    src = open_source("freenect", Params())
    frames = 0
    try:
        src.start()
        while src.read(3.0) is not None:
            frames += 1
    finally:
        src.close()
    assert frames == 20 and src.ended
    # fakenect's end-of-dump line, which a user's terminal never shows
    assert f"No more lines in [{NYU_DUMP}]" in log.read_text()


@needs_lib
def test_ctrl_c_during_a_kinect_run_is_the_operators_stop(dump90):
    from waiting import wait_until

    # a terminal's Ctrl-C: SIGINT to the whole process group, the driver child included
    proc = subprocess.Popen([sys.executable, "-m", "wcnav_core.cli", "run", "--sensor", "freenect", "--drive", "sim",
                             "--target", "2,0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=fake_env(dump90), start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        child: list[int] = []
        assert wait_until(lambda: bool(child.append(c) or True) if (c := _driver_child_of(proc.pid)) else False,
                          60.0, 0.01), "no driver child"
        assert wait_until(lambda: _bytes_read(child[0]) > 40 * 614_400, 60.0, 0.01)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, (out, err)
    assert err.splitlines() == ["wcnav run: interrupted (Ctrl-C); the chair was stopped"], err
    assert shm_of(proc.pid) == []
