"""`wcnav commission` against the simulated boards on a real pty, with a motor model that has the lag and
the braking a real chair has: the measured latency and deceleration are the board's true ones. And `wcnav run`
refuses a real drive whose profile is not commissioned."""

from __future__ import annotations

import datetime as dt
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from wcnav_core.commission import CommissionError, _Sensor, commissioned_params, commissioning_refusal, measure
from wcnav_core.config import Params, load_profile, save_profile
from wcnav_core.drive import open_drive
from wcnav_core.drive.boards import BridgeBoard, MotorModel, WhillBoard
from wcnav_core.sensors import SourceContext, open_source
from wcnav_core.types import Pose

P = Params()
ENV = {**os.environ, "QT_QPA_PLATFORM": "offscreen", "PYTHONWARNINGS": "ignore"}


def stretch(tmp_path: Path, wall_x: float = 4.5) -> Path:
    """The procedure's setting: a clear stretch, a wall ahead at ``wall_x`` [m] (the room's east wall)."""
    p = tmp_path / "stretch.toml"
    p.write_text(f'version = 1\nname = "stretch"\n[start]\nx = 0\ny = 0\nheading_deg = 0\n[target]\nx = 1\ny = 0\n'
                 f"[room]\nbounds = [-1.0, -2.0, {wall_x}, 2.0]\n", encoding="utf-8")
    return p


def make_board(kind: str, model: MotorModel) -> BridgeBoard | WhillBoard:
    return BridgeBoard(motor_model=model) if kind == "bridge" else WhillBoard(motor_model=model)


@pytest.mark.parametrize("kind", ["bridge", "whill"])
@pytest.mark.parametrize(("latency", "decel"), [(0.15, 1.1), (0.3, 0.7)])
def test_the_measured_latency_and_braking_are_the_boards_true_ones(tmp_path: Path, kind: str, latency: float,
                                                                   decel: float) -> None:
    board = make_board(kind, MotorModel(latency_s=latency, accel=0.7, decel=decel))
    link = open_drive(f"{kind}:{board.port}", P)
    source = open_source(f"sim:{stretch(tmp_path)}", P, SourceContext(pose_fn=link.odometry))
    source.start()
    try:
        runs = measure(link, _Sensor(source, P), P, (0.4, 0.7))
    finally:
        source.close()
        link.close()
        board.close()
    assert [r.speed_mps for r in runs] == [0.4, 0.7]
    for r in runs:
        assert r.cruise_mps == pytest.approx(r.speed_mps, abs=0.02)
        # the reports' own delay (one report interval at most) adds to the latency: never less than the truth
        assert latency - 0.01 <= r.latency_s <= latency + 0.06, r
        assert r.decel_mps2 == pytest.approx(decel, rel=0.08), r
        # the stop, from the model: latency at cruise, then braking at decel
        expected = r.cruise_mps * latency + r.cruise_mps ** 2 / (2 * decel)
        assert r.stop_distance_m == pytest.approx(expected, rel=0.15, abs=0.03)
        # the sensor saw the wall come as much closer as odometry says the chair drove
        assert r.wall_before_m is not None and r.wall_after_m is not None
        assert r.wall_before_m - r.wall_after_m == pytest.approx(r.odometry_m, abs=0.1)
    # the board ends stopped
    assert (board.wheel_mm_s() if kind == "bridge" else board.wheel_speeds) in ((0, 0), (0.0, 0.0))


def test_odometry_that_disagrees_with_the_wall_is_refused(tmp_path: Path) -> None:
    # slipping wheels: the chair goes 70 % of what its wheels report (the camera sees where it really is)
    board = BridgeBoard(motor_model=MotorModel(latency_s=0.1, accel=0.7, decel=1.0))
    link = open_drive(f"bridge:{board.port}", P)

    def slipping() -> Pose:
        o = link.odometry()
        return Pose(0.7 * o.x, 0.7 * o.y, o.heading)

    source = open_source(f"sim:{stretch(tmp_path)}", P, SourceContext(pose_fn=slipping))
    source.start()
    try:
        with pytest.raises(CommissionError, match="odometry says the chair drove"):
            measure(link, _Sensor(source, P), P, (0.4, 0.7))
    finally:
        source.close()
        link.close()
    assert board.motors == (0, 0) and board.log.stops  # stopped on the way out
    board.close()


def test_a_wall_too_near_is_refused_before_the_chair_moves(tmp_path: Path, board: BridgeBoard) -> None:
    link = open_drive(f"bridge:{board.port}", P)
    source = open_source(f"sim:{stretch(tmp_path, wall_x=1.8)}", P, SourceContext(pose_fn=link.odometry))
    source.start()
    try:
        with pytest.raises(CommissionError, match="move the chair back"):
            measure(link, _Sensor(source, P), P, (0.4, 0.7))
    finally:
        source.close()
        link.close()
    assert all(c[2] == 0 for c in board.log.commands)  # nothing but stops


def test_the_profile_gets_the_worst_run_and_the_commissioning_record(tmp_path: Path) -> None:
    from wcnav_core.commission import StopRun

    runs = [StopRun(0.4, 0.4, 0.14, 1.2, 0.1, 0.6, None, None, ()),
            StopRun(0.7, 0.7, 0.17, 1.05, 0.3, 1.3, None, None, ())]
    new = commissioned_params(P, runs, dt.date(2026, 12, 17), bench_test=False)
    path = tmp_path / "chair.toml"
    save_profile(new, path)
    wc = load_profile(path).wheelchair
    assert (wc.latency_s, wc.stop_decel) == (0.17, 1.05)  # the longest latency, the weakest braking
    assert wc.commissioned and wc.commissioned_on == "2026-12-17"
    assert commissioning_refusal("bridge:/dev/ttyUSB0", load_profile(path), bench_test=False) == ""
    on_blocks = commissioned_params(P, runs, dt.date(2026, 12, 17), bench_test=True).wheelchair
    assert not on_blocks.commissioned and on_blocks.commissioned_on == ""


def test_only_a_real_drive_with_an_uncommissioned_profile_is_refused() -> None:
    assert "wcnav commission" in commissioning_refusal("bridge:/dev/ttyUSB0", P, bench_test=False)
    assert "wcnav commission" in commissioning_refusal("whill:/dev/ttyUSB0", P, bench_test=False)
    assert commissioning_refusal("bridge:/dev/ttyUSB0", P, bench_test=True) == ""  # on blocks
    assert commissioning_refusal("sim", P, bench_test=False) == ""


def wcnav(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "wcnav_core.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=ENV, stdin=subprocess.DEVNULL)


def test_run_refuses_a_real_drive_until_the_chair_is_commissioned(tmp_path: Path, board: BridgeBoard) -> None:
    profile = tmp_path / "chair.toml"
    profile.write_text("version = 1\n[wheelchair]\nwidth = 0.66\n", encoding="utf-8")
    out = wcnav("run", "--sensor", "freenect", "--drive", f"bridge:{board.port}", "--target", "1,0",
                "--profile", str(profile))
    assert out.returncode == 2, out.stderr
    assert out.stderr.count("\n") == 1 and "wcnav commission" in out.stderr and "Traceback" not in out.stderr
    assert all(c[2] == 0 for c in board.log.commands)  # the chair never moved


def test_the_command_on_a_bench_writes_the_figures_but_not_commissioned(tmp_path: Path) -> None:
    board = BridgeBoard(motor_model=MotorModel(latency_s=0.2, accel=0.7, decel=0.9))
    profile = tmp_path / "chair.toml"
    try:
        out = wcnav("commission", "--drive", f"bridge:{board.port}", "--sensor", f"sim:{stretch(tmp_path)}",
                    "--bench-test", "--profile", str(profile), "--log", str(tmp_path / "runs.json"))
    finally:
        board.close()
    assert out.returncode == 0, out.stderr
    assert "NOT commissioned" in out.stdout
    wc = tomllib.loads(profile.read_text())["wheelchair"]
    assert 0.19 <= wc["latency_s"] <= 0.26 and wc["stop_decel"] == pytest.approx(0.9, rel=0.08)
    assert wc["commissioned"] is False
    assert (tmp_path / "runs.json").stat().st_size > 100


@pytest.mark.parametrize(
    "args",
    [
        ("--drive", "sim", "--sensor", "freenect", "--profile", "{tmp}/p.toml"),
        ("--drive", "bridge:/dev/ttyUSB0", "--sensor", "freenect"),
        ("--drive", "bridge:/dev/ttyUSB0", "--sensor", "sim", "--profile", "{tmp}/p.toml"),
        ("--drive", "bridge:/dev/ttyUSB0", "--sensor", "freenect", "--profile", "{tmp}/no/such/p.toml"),
        ("--drive", "bridge:/dev/ttyUSB0", "--sensor", "freenect", "--profile", "{tmp}/p.toml", "--speeds", "fast"),
        ("--drive", "bridge:/dev/ttyUSB0", "--sensor", "freenect", "--profile", "{tmp}/p.toml", "--speeds", "0.4,3"),
        ("--drive", "bridge:/dev/ttyUSB0", "--sensor", "freenect", "--profile", "{tmp}/p.toml",
         "--set", "wheelchair.width=0.7"),
    ],
)
def test_commission_usage_errors_are_one_line(tmp_path: Path, args: tuple[str, ...]) -> None:
    out = wcnav("commission", *(a.format(tmp=tmp_path) for a in args))
    assert out.returncode == 2, out.stderr
    assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr, out.stderr
    assert not (tmp_path / "p.toml").exists()


def test_sigterm_mid_run_stops_the_chair_and_writes_nothing(tmp_path: Path) -> None:
    import signal
    import time

    board = BridgeBoard(motor_model=MotorModel(latency_s=0.1, accel=0.7, decel=1.0))
    profile = tmp_path / "chair.toml"
    p = subprocess.Popen([sys.executable, "-m", "wcnav_core.cli", "commission", "--drive", f"bridge:{board.port}",
                          "--sensor", f"sim:{stretch(tmp_path)}", "--bench-test", "--profile", str(profile)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, stdin=subprocess.DEVNULL)
    try:
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end and not any(c[2] > 0 for c in board.log.commands):
            time.sleep(0.02)  # until the chair is driving
        assert any(c[2] > 0 for c in board.log.commands)
        p.send_signal(signal.SIGTERM)
        _out, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
        board.close()
    assert p.returncode == 143, err
    assert "SIGTERM" in err and "nothing was written" in err and "Traceback" not in err
    assert board.log.stops and board.log.stops[-1][0] > max(c[0] for c in board.log.commands)  # a stop came last
    assert not profile.exists()
