"""The live loop's watchdogs and ``wcnav run``'s exit codes, each stop path checked at the board.

The controllers here are plain functions (constant speed, raising, NaN...): these tests are about
the loop's safety paths, not the navigator; one test at the end runs the real perception and
navigator in the loop on the simulated Kinect.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from waiting import wait_until

from wcnav_core.config import Params
from wcnav_core.drive import open_drive
from wcnav_core.drive.sim import SimDrive
from wcnav_core.live import LiveLoop, run_main
from wcnav_core.sensors import SourceContext, SyntheticSource
from wcnav_core.types import FILE_INTRINSICS, WheelCommand

PARAMS = Params()
SUP = PARAMS.supervisor
SLACK_S = 0.15  # scheduling slack on a loaded 2-core machine, on top of the timeouts themselves


class Scene:
    """A frame source whose frames can be dropped or made all-invalid on demand."""

    def __init__(self) -> None:
        self.drop = threading.Event()
        self.invalid = threading.Event()
        self.good = np.full((480, 640), 2.0, dtype=np.float32)
        self.bad = np.full((480, 640), np.nan, dtype=np.float32)
        self.source = SyntheticSource(self.frame, FILE_INTRINSICS, 30.0)

    def frame(self, seq, t):
        if self.drop.is_set():
            return None
        return self.bad if self.invalid.is_set() else self.good


def forward(v=0.4):
    return lambda obs, pose, target, t: WheelCommand(v, v)


@pytest.fixture
def bridge(board):
    d = open_drive(f"bridge:{board.port}", PARAMS)
    yield d
    d.close()


def last_line_is_stop(board) -> bool:
    last_cmd = board.log.commands[-1][0] if board.log.commands else -1.0
    last_stop = board.log.stops[-1][0] if board.log.stops else -1.0
    return last_stop > last_cmd and board.motors == (0, 0)


def test_stale_sensor_stops_latches_and_rearms(board, bridge):
    scene = Scene()
    loop = LiveLoop(scene.source, bridge, forward(), PARAMS)
    try:
        threading.Timer(0.5, scene.drop.set).start()
        res = loop.run((50.0, 0.0), duration_s=10.0)
        assert res.outcome == "fault" and res.exit_code == 3
        assert res.reason.startswith("sensor stale: no frame")
        ev = res.faults[-1]
        assert ev.kind == "sensor" and ev.latency_s <= SUP.sensor_timeout_s + SLACK_S
        assert wait_until(lambda: last_line_is_stop(board))
        # latched: a new run refuses until re-armed, and the chair stays stopped
        again = loop.run((50.0, 0.0), duration_s=1.0)
        assert again.outcome == "fault" and "re-arm" in again.reason
        assert board.motors == (0, 0)
        scene.drop.clear()
        loop.rearm()
        ok = loop.run((50.0, 0.0), duration_s=0.5)
        assert ok.outcome == "duration" and ok.exit_code == 0
        assert max(c[2] for c in board.log.commands) == 400
    finally:
        loop.close()


def test_all_invalid_frames_count_as_no_frame(board, bridge):
    scene = Scene()
    loop = LiveLoop(scene.source, bridge, forward(), PARAMS)
    try:
        threading.Timer(0.4, scene.invalid.set).start()
        res = loop.run((50.0, 0.0), duration_s=10.0)
        assert res.outcome == "fault" and "none valid" in res.reason
        assert res.faults[-1].latency_s <= SUP.sensor_timeout_s + SLACK_S
        assert loop.frames_seen > loop.frames_valid
        assert wait_until(lambda: last_line_is_stop(board))
    finally:
        loop.close()


def test_silent_link_stops_within_the_link_timeout(board, bridge):
    scene = Scene()
    loop = LiveLoop(scene.source, bridge, forward(), PARAMS)
    try:
        threading.Timer(0.5, board.go_silent).start()
        res = loop.run((50.0, 0.0), duration_s=10.0)
        assert res.outcome == "fault" and res.exit_code == 3
        assert "drive link" in res.reason and "silent" in res.reason
        ev = res.faults[-1]
        assert ev.kind == "drive" and ev.latency_s <= SUP.link_timeout_s + SLACK_S
        assert wait_until(lambda: last_line_is_stop(board))
    finally:
        loop.close()


def test_chair_estop_status_stops(board, bridge):
    scene = Scene()
    loop = LiveLoop(scene.source, bridge, forward(), PARAMS)
    try:
        threading.Timer(0.4, board.set_status, args=(1,)).start()
        res = loop.run((50.0, 0.0), duration_s=10.0)
        assert res.outcome == "fault" and "e-stop" in res.reason
        assert board.motors == (0, 0)
    finally:
        loop.close()


def test_controller_exception_stops(board, bridge):
    def boom(obs, pose, target, t):
        if t > 0.4:
            raise ZeroDivisionError("division by zero")
        return WheelCommand(0.3, 0.3)

    loop = LiveLoop(Scene().source, bridge, boom, PARAMS)
    try:
        res = loop.run((50.0, 0.0), duration_s=10.0)
        assert res.outcome == "fault" and res.exit_code == 3
        assert res.reason == "controller error: ZeroDivisionError: division by zero"
        assert wait_until(lambda: last_line_is_stop(board))
    finally:
        loop.close()


def test_nan_never_reaches_the_drive_link(board, bridge):
    def nan_later(obs, pose, target, t):
        return WheelCommand(float("nan"), 0.2) if t > 0.3 else WheelCommand(0.2, 0.2)

    loop = LiveLoop(Scene().source, bridge, nan_later, PARAMS)
    try:
        res = loop.run((50.0, 0.0), duration_s=10.0)
        assert res.outcome == "fault" and "non-finite" in res.reason
        assert wait_until(lambda: last_line_is_stop(board))
        # every speed command the board ever got was the finite one (or its ramp)
        assert {(c[2], c[3]) for c in board.log.commands} <= {(v, v) for v in range(0, 201)}
    finally:
        loop.close()


@pytest.mark.parametrize(("reason", "code"), [("interrupted (Ctrl-C)", 130), ("interrupted (SIGTERM)", 143)])
def test_operator_stop_request(board, bridge, reason, code):
    loop = LiveLoop(Scene().source, bridge, forward(), PARAMS)
    try:
        threading.Timer(0.4, loop.request_stop, args=(reason,)).start()
        res = loop.run((50.0, 0.0), duration_s=10.0)
        assert res.outcome == "interrupted" and res.exit_code == code
        assert res.faults[-1].latency_s <= 1.0 / SUP.control_hz + SLACK_S
        assert wait_until(lambda: last_line_is_stop(board))
    finally:
        loop.close()


def test_commands_respect_speed_and_acceleration_limits(board, bridge):
    w = PARAMS.wheelchair
    wild = lambda obs, pose, target, t: WheelCommand(5.0, -3.0) if int(t * 4) % 2 else WheelCommand(-4.0, 4.0)  # noqa: E731
    loop = LiveLoop(Scene().source, bridge, wild, PARAMS)
    try:
        res = loop.run((50.0, 0.0), duration_s=1.5)
        assert res.outcome == "duration"
    finally:
        loop.close()
    cap = round(1000 * w.max_wheel_speed)
    dv_max = 1000 * max(w.max_accel, w.max_decel) / SUP.control_hz + 1.0  # one tick at the larger limit, 1 mm/s rounding
    seen = [(c[2], c[3]) for c in board.log.commands]
    assert seen and all(abs(a) <= cap and abs(b) <= cap for a, b in seen)
    distinct = [seen[0]] + [b for a, b in zip(seen, seen[1:]) if b != a]
    for (l0, r0), (l1, r1) in zip(distinct, distinct[1:]):
        assert abs(l1 - l0) <= dv_max and abs(r1 - r0) <= dv_max


def test_target_reached_and_blocked_outcomes():
    loop = LiveLoop(Scene().source, SimDrive(PARAMS), forward(0.5), PARAMS, tolerance_m=0.1)
    try:
        res = loop.run((0.6, 0.0), duration_s=20.0)
        assert res.outcome == "reached" and res.exit_code == 0
        assert math.hypot(res.pose.x - 0.6, res.pose.y) <= 0.1
        # the distance driven (by odometry) is reported: straight on, it is the distance covered
        assert res.distance_m == pytest.approx(math.hypot(res.pose.x, res.pose.y), abs=0.02)
    finally:
        loop.close()
    params = PARAMS.with_value("supervisor.blocked_timeout_s", 0.5)
    stuck = lambda obs, pose, target, t: WheelCommand.stop("no free way: swept footprint blocked")  # noqa: E731
    loop = LiveLoop(Scene().source, SimDrive(params), stuck, params)
    try:
        res = loop.run((3.0, 0.0), duration_s=20.0)
        assert res.outcome == "blocked" and res.exit_code == 4 and "no free way" in res.reason
    finally:
        loop.close()


def test_recording_holds_every_frame_and_command(tmp_path, board, bridge):
    from collections import Counter

    from wcnav_core.record import Recorder, iter_messages

    rec = Recorder(tmp_path / "live.mcap")
    scene = Scene()
    loop = LiveLoop(scene.source, bridge, forward(), PARAMS, rec)
    try:
        threading.Timer(0.8, scene.drop.set).start()
        res = loop.run((50.0, 0.0), duration_s=10.0)
    finally:
        loop.close()
        rec.close()
    counts = Counter(m.topic for m in iter_messages(tmp_path / "live.mcap"))
    assert counts["/depth"] == loop.frames_seen == scene.source.frames_produced
    assert counts["/cmd"] == loop.commands_sent + 1  # the commands and the fault's stop
    assert counts["/fault"] == 1 and res.outcome == "fault"


# ----- wcnav run -----------------------------------------------------------------------------
def frames_dir(tmp_path: Path, n: int = 40) -> Path:
    d = tmp_path / "frames"
    d.mkdir()
    for i in range(n):
        np.save(d / f"{i:04d}.npy", np.full((120, 160), 2.0, dtype=np.float32))
    return d


def test_run_main_usage_errors(tmp_path, capsys, board):
    step = forward()
    obs = lambda f: None  # noqa: E731
    common = dict(params=PARAMS, step_fn=step, observe_fn=obs, install_signals=False)
    frames = frames_dir(tmp_path)
    assert run_main(sensor=f"replay:{frames}", drive=f"bridge:{board.port}", target=(1.0, 0.0), **common) == 2
    assert "--bench-test" in capsys.readouterr().err
    assert run_main(sensor="kinect2", drive="sim", target=(1.0, 0.0), **common) == 2
    assert "unknown sensor" in capsys.readouterr().err
    assert run_main(sensor="freenect", drive="tank", target=(1.0, 0.0), **common) == 2
    assert run_main(sensor=f"replay:{tmp_path / 'none'}", drive="sim", target=(1.0, 0.0), **common) == 2
    assert "no such file" in capsys.readouterr().err
    assert run_main(sensor=f"replay:{frames}", drive="sim", target=(float("nan"), 0.0), **common) == 2
    assert board.log.commands == []  # nothing moved


def test_run_main_bench_test_on_the_bridge_then_the_replay_ends(tmp_path, capsys, board):
    frames = frames_dir(tmp_path, 30)
    code = run_main(sensor=f"replay:{frames}", drive=f"bridge:{board.port}", target=(50.0, 0.0), params=PARAMS,
                    bench_test=True, step_fn=forward(0.3), observe_fn=lambda f: None, install_signals=False,
                    record=str(tmp_path / "run.mcap"))
    assert code == 3
    err = capsys.readouterr().err
    assert "sensor ended" in err
    assert wait_until(lambda: last_line_is_stop(board))
    assert max(c[2] for c in board.log.commands) == 300
    assert (tmp_path / "run.mcap").stat().st_size > 0


def test_run_main_duration_ends_with_0(tmp_path):
    frames = frames_dir(tmp_path, 60)
    code = run_main(sensor=f"replay:{frames}", drive="sim", target=(50.0, 0.0), params=PARAMS, duration=0.5,
                    step_fn=forward(0.3), observe_fn=lambda f: None, install_signals=False)
    assert code == 0


CHILD = """
import json, sys, threading, os, signal
import numpy as np
from wcnav_core.config import Params
from wcnav_core.drive.boards import BridgeBoard
from wcnav_core.live import run_main
from wcnav_core.types import WheelCommand
board = BridgeBoard()
frames = sys.argv[1]
def step(obs, pose, target, t):
    if t > 0.3 and not os.path.exists(frames + ".ready"):
        open(frames + ".ready", "w").close()
    return WheelCommand(0.3, 0.3)
code = run_main(sensor="replay:" + frames, drive="bridge:" + board.port, target=(50.0, 0.0), params=Params(),
                bench_test=True, step_fn=step, observe_fn=lambda f: None)
import time
time.sleep(0.1)
last_cmd = board.log.commands[-1][0] if board.log.commands else -1
last_stop = board.log.stops[-1][0] if board.log.stops else -1
print(json.dumps({"code": code, "stop_last": last_stop > last_cmd, "motors": board.motors,
                  "moved": any(c[2] > 0 for c in board.log.commands)}))
board.close()
sys.exit(code)
"""


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signals_stop_the_chair_with_their_exit_code(tmp_path, sig, code):
    frames = frames_dir(tmp_path, 600)  # 20 s of frames: the signal comes first
    proc = subprocess.Popen([sys.executable, "-c", textwrap.dedent(CHILD), str(frames)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert wait_until(lambda: Path(str(frames) + ".ready").exists() or proc.poll() is not None, 60.0)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == code, err
    res = json.loads(out.strip().splitlines()[-1])
    assert res["moved"] and res["stop_last"] and res["motors"] == [0, 0]
    assert "the chair was stopped" in err and "Traceback" not in err


# ----- the real perception and navigator in the loop -------------------------------------------
def test_real_perception_and_navigator_drive_to_a_target_in_an_empty_room():
    pytest.importorskip("wcnav_core.navigator")
    from wcnav_core.navigator import Navigator
    from wcnav_core.perception.pipeline import Perception
    from wcnav_core.scenario import loads_scenario
    from wcnav_core.sim.kinect import SimulatedKinect
    from wcnav_core.sim.world import World

    sc = loads_scenario(textwrap.dedent("""
        [start]
        x = 0.0
        y = 0.0
        heading_deg = 0
        [target]
        x = 1.5
        y = 0.0
        [room]
        bounds = [-2.0, -3.0, 5.0, 3.0]
        height = 2.5
    """))
    # this test is about the real navigator in the loop, not the watchdog: on a loaded shared
    # machine 640x480 rendering plus perception can leave 200 ms between frames, so the sensor
    # timeout is set to its hard cap here
    params = PARAMS.with_value("supervisor.sensor_timeout_s", 0.5)
    kin = SimulatedKinect(World(sc), params.sensor, rng=np.random.default_rng(0))
    drive = SimDrive(params)
    holder = {}
    source = SyntheticSource(lambda seq, t: kin.render(holder["loop"].pose(), t).depth, kin.intrinsics, 10.0)
    nav = Navigator(params)
    perception = Perception(params)
    loop = LiveLoop(source, drive, nav, params, observe_fn=perception.fast)
    holder["loop"] = loop
    try:
        res = loop.run((1.5, 0.0), duration_s=40.0)
    finally:
        loop.close()
    assert res.outcome == "reached", res.reason
    assert loop.max_abs_speed_sent <= params.wheelchair.max_wheel_speed


def test_tick_api_with_the_simulated_kinect_source_as_the_gui_uses_it():
    from wcnav_core.sensors import open_source

    drive = SimDrive(PARAMS)
    holder = {}
    source = open_source("sim:paper-static", PARAMS, SourceContext(pose_fn=lambda: holder["loop"].pose()))
    loop = LiveLoop(source, drive, params=PARAMS, target=(2.5, -2.5))  # the real perception and navigator
    holder["loop"] = loop
    try:
        assert loop.pose() == source.start_pose  # poses and the target in the scenario's world frame
        samples = []
        for _ in range(10):
            sample, cloud, info = loop.step()
            assert info.outcome == "" and cloud is None
            samples.append(sample)
            time.sleep(loop.period)
        assert samples[-1].t > samples[0].t
        assert loop.status.link == "ok" and loop.status.frames > 0
        loop.stop()  # the Stop button: latched
        sample, _, info = loop.step()
        assert info.outcome == "interrupted" and info.done
        assert (sample.v_left, sample.v_right) == (0.0, 0.0)
        assert drive.status().commanded == (0.0, 0.0)
        loop.begin()
        _, _, info = loop.step()
        assert info.outcome == "fault" and "re-arm" in info.reason
    finally:
        loop.close()


# ----- the newest cloud, for a view (the GUI's 3D view during execution) ---------------------------
def test_the_latest_cloud_is_the_observed_points_in_the_world_frame_decimated_and_stamped():
    """A synthetic source through the loop: what perception handed the navigator comes out of
    ``latest_cloud`` (from another thread), moved into the world by the pose it was seen from."""
    from wcnav_core.types import Observation, Pose

    chair_pts = np.column_stack([np.linspace(1.0, 2.0, 50_000), np.zeros(50_000), np.full(50_000, 0.5)])
    seen = []

    def observe(frame, pose):
        seen.append(pose)
        return Observation(points=chair_pts.astype(np.float32), stamp=frame.stamp)

    scene = Scene()
    origin = Pose(1.0, 2.0, math.pi / 2)  # the chair faces +y in the world
    loop = LiveLoop(scene.source, SimDrive(PARAMS), lambda obs, pose, target, t: WheelCommand(0.0, 0.0),
                    PARAMS, observe_fn=observe, origin=origin, target=(50.0, 0.0))
    try:
        assert loop.latest_cloud() is None  # nothing observed yet
        loop.begin()
        for _ in range(5):
            _, cloud, info = loop.step()
            assert cloud is None and info.outcome == ""
            time.sleep(loop.period)
        got = {}
        reader = threading.Thread(target=lambda: got.update(world=loop.latest_cloud(),
                                                            chair=loop.latest_cloud(frame="chair")))
        reader.start()
        reader.join(5)
        world, chair = got["world"], got["chair"]
        assert world is not None and chair is not None and world.seq == chair.seq >= 1
        assert world.frame == "world" and chair.frame == "chair"
        assert world.points.dtype == np.float32 and world.points.flags.c_contiguous
        assert 0 < len(world.points) <= 30_000 and world.points.shape[1] == 3  # decimated from 50,000
        assert 0.0 <= world.stamp <= loop.clock() - loop._t0 + 0.1  # in loop time
        # chair frame x forward -> world +y from the origin (the pose it was seen from: the origin, standing)
        assert seen[-1] == pytest.approx(origin)
        np.testing.assert_allclose(world.points[:, 0], 1.0, atol=1e-5)
        np.testing.assert_allclose(world.points[:, 1], 2.0 + chair.points[:, 0], atol=1e-5)
        np.testing.assert_allclose(world.points[:, 2], 0.5, atol=1e-6)
        assert loop.latest_cloud(since=world.seq) is None or loop.latest_cloud(since=world.seq).seq > world.seq
        assert len(loop.latest_cloud(max_points=1000).points) <= 1000
        with pytest.raises(ValueError):
            loop.latest_cloud(frame="camera")
    finally:
        loop.close()


def test_the_latest_cloud_with_the_real_perception_on_the_simulated_kinect():
    from wcnav_core.sensors import open_source

    drive = SimDrive(PARAMS)
    holder = {}
    source = open_source("sim:paper-static", PARAMS, SourceContext(pose_fn=lambda: holder["loop"].pose()))
    loop = LiveLoop(source, drive, lambda obs, pose, target, t: WheelCommand(0.0, 0.0), PARAMS,
                    observe_fn=_perception(), target=(2.5, -2.5))
    holder["loop"] = loop
    try:
        loop.begin()
        deadline = time.monotonic() + 30.0
        cloud = None
        while time.monotonic() < deadline:
            loop.step()
            cloud = loop.latest_cloud()
            if cloud is not None and len(cloud.points):
                break
            time.sleep(loop.period)
        assert cloud is not None and len(cloud.points) > 0, "perception saw no obstacle in paper-static"
        assert np.all(np.isfinite(cloud.points))
        assert cloud.points[:, 2].min() >= -0.01  # obstacle points and drop-off markers: never below the floor
    finally:
        loop.close()


def _perception():
    from wcnav_core.perception.pipeline import Perception

    p = Perception(PARAMS)
    return lambda frame, pose: p.fast(frame, pose)


def _blind_frame(far: float, some_valid: bool) -> np.ndarray:
    """No return anywhere (what a Kinect gives nearer than 0.5 m), but for a top band at ``far`` when
    ``some_valid``: 5 % of the pixels, under the frame's 20 % validity threshold."""
    d = np.zeros((480, 640), np.float32)
    if some_valid:
        d[:24] = far
    return d


@pytest.mark.parametrize(("near", "some_valid"), [(True, True), (True, False), (False, True)])
def test_blind_frames_are_the_navigators_call_only_when_something_is_too_near(near: bool, some_valid: bool):
    """The real perception and navigator: a wall fills the view 0.6 m ahead, then the frames turn blind
    (too few valid pixels). With the wall remembered in front and a few pixels still valid, that is the
    navigator's "too near to see" (it never drives on): the run ends as blocked, not as a stale sensor.
    With no valid pixel at all, or with nothing near (an open room at 2.5 m), it is a stale sensor at once."""
    params = Params().with_sections({"supervisor": {"blocked_timeout_s": 1.5}})
    blind = threading.Event()
    far = 0.62 if near else 2.5
    full = np.full((480, 640), far, np.float32)
    dark = _blind_frame(far, some_valid)
    source = SyntheticSource(lambda seq, t: dark if blind.is_set() else full, FILE_INTRINSICS, 30.0)
    drive = open_drive("sim", params)
    loop = LiveLoop(source, drive, None, params)
    threading.Timer(0.8, blind.set).start()
    try:
        res = loop.run((5.0, 0.0), duration_s=8.0)
    finally:
        loop.close()
        drive.close()
    assert loop.frames_seen > loop.frames_valid  # blind frames came
    if near and some_valid:
        assert res.outcome == "blocked", res.reason
        assert loop.max_abs_speed_sent == 0.0  # it never drove into what it could not see
    else:
        # the loop's frame check ("none valid") or the navigator's staleness latch, whichever sees it first: on
        # a loaded machine the navigator's 0.2 s can come before the loop's count of blind frames
        assert res.outcome == "fault" and ("none valid" in res.reason or "sensor stale" in res.reason), res.reason
        assert res.faults[-1].latency_s <= params.supervisor.sensor_timeout_s + SLACK_S
