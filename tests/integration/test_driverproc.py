"""The driver child (``sensors.driverproc``): a real child process and a real shared-memory ring, driven by
drivers that misbehave on purpose (``child_drivers``). Whatever the child does - garbage in a slot, a
malformed message, a crash, silence - the parent gets a SensorError or a stale sensor, the chair is
stopped, and nothing is left in /dev/shm.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from waiting import wait_until

from wcnav_core.config import Params
from wcnav_core.drive.sim import SimDrive
from wcnav_core.live import LiveLoop
from wcnav_core.sensors import SensorError
from wcnav_core.sensors.driverproc import DriverProcessSource, DriverSpec
from wcnav_core.types import WheelCommand

HERE = Path(__file__).resolve().parent
PARAMS = Params()
SUP = PARAMS.supervisor


@pytest.fixture(autouse=True)
def _importable_test_drivers(monkeypatch):
    # the child imports its driver by name: this folder must be on its path
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.delenv("WCNAV_DRIVER_LOG", raising=False)


def source(kind: str = "none", good: int = 10, **args) -> DriverProcessSource:
    return DriverProcessSource(DriverSpec(entry="child_drivers:paced", label="test driver",
                                          max_frame_bytes=64 * 48 * 4, args={"kind": kind, "good": good, **args}))


def read_all(src: DriverProcessSource, limit_s: float = 10.0) -> tuple[list, BaseException | None]:
    frames, err = [], None
    end = time.monotonic() + limit_s
    while time.monotonic() < end:
        try:
            f = src.read(0.5)
        except SensorError as e:
            err = e
            break
        if f is not None:
            frames.append(f)
        elif src.ended:
            break
    return frames, err


def child_gone(src: DriverProcessSource) -> bool:
    return src._proc is not None and src._proc.poll() is not None


def test_good_frames_arrive_in_order_with_their_header():
    src = source("none", frames=20)
    try:
        src.start()
        name = src.shm_name
        assert src.info == {"device": "test pattern"}
        frames, err = read_all(src)
        assert err is None and src.ended
        assert [f.seq for f in frames] == list(range(1, 21))
        f = frames[3]
        assert f.depth.dtype == np.float32 and f.depth.shape == (48, 64)
        assert np.isnan(f.depth[:16]).all() and np.allclose(f.depth[16:], 2.03)
        assert (f.intrinsics.width, f.intrinsics.height, f.intrinsics.fx, f.intrinsics.cx) == (64, 48, 60.0, 31.5)
        assert abs(f.stamp - time.monotonic()) < 30  # the machine's monotonic clock, as the parent's
        assert src.device_counters[-1] == 1019
        assert name == "" or not Path("/dev/shm", name).exists()  # unlinked once the child had it mapped
    finally:
        src.close()
    assert child_gone(src)


def test_frames_wait_for_the_first_read():
    # a replay starts where the loop starts reading: no frame is lost between start() and the first read
    src = source("none", frames=5)
    try:
        src.start()
        time.sleep(0.5)
        frames, err = read_all(src)
        assert err is None and [f.seq for f in frames] == [1, 2, 3, 4, 5]
    finally:
        src.close()


@pytest.mark.parametrize("kind, words", [
    ("dtype", "unknown pixel type"),
    ("size", "bytes for a 64x48"),
    ("intrinsics", "bad intrinsics"),
    ("stamp", "not the machine's monotonic clock"),
    ("torn", "announced but slot holds frame 0"),
    ("seq_back", "frame number 9 after 10"),
    ("message", "unknown message"),
    ("not_json", "not JSON"),
])
def test_garbage_from_the_child_is_a_sensor_error(kind, words):
    src = source(kind, good=10)
    try:
        src.start()
        frames, err = read_all(src)
        assert len(frames) <= 10 and [f.seq for f in frames] == list(range(1, len(frames) + 1))
        assert isinstance(err, SensorError), err
        msg = str(err)
        assert msg.startswith("the test driver sent a bad frame (") and words in msg, msg
        assert "\n" not in msg
        assert src.log_path is not None and str(src.log_path) in msg  # kept for the diagnosis
        assert wait_until(lambda: child_gone(src), 3.0)  # a driver that writes garbage is stopped
    finally:
        src.close()
        if src.log_path is not None:
            src.log_path.unlink(missing_ok=True)


def test_a_native_crash_in_the_child_is_named_with_its_signal():
    src = source("crash", good=5)
    try:
        src.start()
        frames, err = read_all(src)
        assert len(frames) == 5
        assert isinstance(err, SensorError)
        assert str(err).startswith("the test driver crashed (signal 11, SIGSEGV); its output is in ")
        log = src.log_path.read_text()
        assert "Fatal Python error: Segmentation fault" in log  # faulthandler's stack, in the log only
    finally:
        src.close()
        src.log_path.unlink(missing_ok=True)


def test_a_frame_too_big_for_the_ring_is_an_error_not_a_crash():
    src = DriverProcessSource(DriverSpec(entry="child_drivers:big_frames", label="test driver",
                                         max_frame_bytes=64 * 48 * 4))
    try:
        src.start()
        _, err = read_all(src)
        assert isinstance(err, SensorError) and "does not fit" in str(err)
    finally:
        src.close()
        src.log_path.unlink(missing_ok=True)


def test_a_child_that_cannot_start_is_one_line():
    src = DriverProcessSource(DriverSpec(entry="child_drivers:no_such_driver", label="test driver",
                                         max_frame_bytes=1024))
    with pytest.raises(SensorError) as e:
        src.start()
    assert "AttributeError" in str(e.value) and "\n" not in str(e.value)
    assert src.log_path.exists() and "Traceback" in src.log_path.read_text()
    src.log_path.unlink()


@pytest.mark.parametrize("kind", ["nan", "hang", "crash", "dtype"])
def test_every_misbehaviour_is_a_latched_sensor_fault_and_a_stop(kind):
    drive = SimDrive(PARAMS)
    src = source(kind, good=15)
    loop = LiveLoop(src, drive, lambda obs, pose, target, t: WheelCommand(0.3, 0.3), PARAMS)
    try:
        res = loop.run((50.0, 0.0), duration_s=20.0)
        name = src.shm_name
    finally:
        loop.close()
    assert res.outcome == "fault" and res.exit_code == 3
    ev = res.faults[-1]
    assert ev.kind == "sensor" and loop.fault is ev  # latched
    expected = {"nan": "sensor stale: frames arrive but none valid", "hang": "sensor stale: no frame",
                "crash": "sensor failed: the test driver crashed (signal 11, SIGSEGV)",
                "dtype": "sensor failed: the test driver sent a bad frame"}[kind]
    assert res.reason.startswith(expected), res.reason
    assert drive.status().commanded == (0.0, 0.0) or list(drive.status().commanded) == [0.0, 0.0]
    assert loop.stops_sent >= 1
    assert loop.frames_seen >= 15
    assert name == "" or not Path("/dev/shm", name).exists()
    assert child_gone(src)
    if src.log_path is not None:
        src.log_path.unlink(missing_ok=True)


def test_the_child_goes_when_the_parent_is_killed(tmp_path):
    # the parent dies without closing anything: the child sees EOF on its lifeline and exits,
    # and the segment was unlinked as soon as the child had mapped it
    code = textwrap.dedent(f"""
        import os, signal, sys
        sys.path.insert(0, {str(HERE)!r})
        from wcnav_core.sensors.driverproc import DriverProcessSource, DriverSpec
        src = DriverProcessSource(DriverSpec(entry="child_drivers:paced", label="test driver",
                                             max_frame_bytes=64 * 48 * 4, args={{}}))
        src.start()
        src.read(2.0)
        print(src.pid, src.shm_name or "-", flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == -signal.SIGKILL, r.stderr
    pid, name = r.stdout.split()
    assert name == "-" or not Path("/dev/shm", name).exists()
    assert wait_until(lambda: not _alive(int(pid)), 5.0)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_close_ends_a_stopped_child():
    src = source("none")
    src.start()
    assert src.read(5.0) is not None
    os.kill(src.pid, signal.SIGSTOP)
    t = time.monotonic()
    src.close()
    assert child_gone(src) and src._proc.returncode == -signal.SIGKILL
    print(f"close() of a stopped child took {time.monotonic() - t:.2f} s")


def test_ctrl_c_is_the_parents_to_handle():
    # the terminal sends SIGINT to the whole process group; the child leaves the stop to the parent
    src = source("none")
    try:
        src.start()
        assert src.read(5.0) is not None
        os.kill(src.pid, signal.SIGINT)
        for _ in range(10):
            assert src.read(2.0) is not None  # frames go on
        assert not child_gone(src)
    finally:
        src.close()
    assert src._proc.returncode == 0  # closed through its lifeline, not killed
