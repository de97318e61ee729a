"""The `wcnav` command as users script it: exit codes, one-line errors, JSON outputs."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from wcnav_core.kinematics import dead_reckon

ENV = {**os.environ, "QT_QPA_PLATFORM": "offscreen", "PYTHONWARNINGS": "ignore"}


def wcnav(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "wcnav_core.cli", *args], capture_output=True, text=True, timeout=timeout, env=ENV,
        stdin=subprocess.DEVNULL,
    )


def test_help_lists_every_subcommand():
    out = wcnav("--help")
    assert out.returncode == 0
    for sub in ("gui", "scenarios", "simulate", "perceive", "run", "bench"):
        assert sub in out.stdout
    for sub in ("simulate", "perceive", "run", "bench", "gui"):
        h = wcnav(sub, "--help")
        assert h.returncode == 0 and "--set" in h.stdout and "--profile" in h.stdout


@pytest.mark.parametrize(
    "args",
    [
        ("simulate",),
        ("simulate", "paper-static", "--set", "wheelchair.width=-1"),
        ("simulate", "paper-static", "--set", "wheelchair.max_wheel_speed=5"),
        ("simulate", "paper-static", "--resolution", "big"),
        ("simulate", "no-such-scenario"),
        ("simulate", "paper-static", "--floor-plan", "/nonexistent/map.yaml"),
        ("simulate", "paper-static", "--floor-plan", "/etc/hostname"),
        ("--profile", "/nonexistent/profile.toml", "scenarios"),
        ("run", "--sensor", "sim", "--drive", "sim", "--target", "one,two"),
        ("frobnicate",),
    ],
)
def test_bad_usage_is_exit_2_with_one_line(args):
    out = wcnav(*args)
    assert out.returncode == 2, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, out.stderr
    assert "Traceback" not in out.stderr


def test_set_before_the_subcommand_is_kept(tmp_path):
    out = wcnav("--set", "wheelchair.width=-1", "scenarios")
    assert out.returncode == 2 and "wheelchair.width" in out.stderr


def test_scenarios_lists_the_paper_experiments():
    out = wcnav("scenarios")
    assert out.returncode == 0
    for name in ("paper-static", "paper-suspended-sim", "paper-real-static", "paper-dynamic", "paper-suspended"):
        assert name in out.stdout


def test_simulate_writes_the_design_json_and_a_figure(tmp_path: Path):
    js, png = tmp_path / "run.json", tmp_path / "run.png"
    out = wcnav("simulate", "paper-static", "--json", str(js), "--plot", str(png))
    assert out.returncode == 0, out.stderr
    assert "paper-static" in out.stdout
    data = json.loads(js.read_text())
    for key in ("scenario", "outcome", "reason", "reached", "collided", "time_s", "path_length_m",
                "min_clearance_m", "mode_switches", "max_intrusion", "trajectory"):
        assert key in data
    assert data["outcome"] in ("reached", "collision", "timeout", "no_route", "stopped")
    traj = data["trajectory"]
    assert len(traj) > 10
    dt = traj[1]["t"] - traj[0]["t"]
    assert math.isclose(dt, 0.05, abs_tol=1e-6)  # one sample per control tick at 20 Hz
    for s in traj:
        assert s["mode"] in ("FLC", "DVZ", "STOP")
        assert set(s) >= {"t", "x", "y", "heading_rad", "v_left", "v_right", "mode", "intrusion"}
    # each pose follows from the previous one and the logged wheel speeds by Eq. 2, within 1 cm
    from wcnav_core.types import Pose

    for a, b in zip(traj, traj[1:]):
        p = dead_reckon(Pose(a["x"], a["y"], a["heading_rad"]), a["v_left"], a["v_right"], 0.55, b["t"] - a["t"])
        assert math.hypot(p.x - b["x"], p.y - b["y"]) < 0.01
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the ride figures (issue 17): the mean speed of the ticks is the path length over the time driven
    ride = data["ride"]
    assert set(ride) == {"mean_speed_ms", "turn_reversals_per_s", "jerk_p95_ms3", "wheel_reversed_s",
                         "wheel_commanded_back_s", "a_w_ms2"}
    assert ride["mean_speed_ms"] == pytest.approx(data["path_length_m"] / data["time_s"], rel=0.02)
    assert all(math.isfinite(v) and v >= 0.0 for v in ride.values())


def test_simulate_with_a_floor_plan_plans_through_the_gap_from_the_start(tmp_path: Path):
    """The wall-gap trap with its walls drawn in a map_server floor plan: the first route already goes
    through the far gap (sensing alone first tries the straight line) and the chair gets there."""
    import numpy as np

    trap = Path(__file__).parent / "traps" / "wall_gap.toml"
    img = np.full((80, 80), 254, np.uint8)  # 8 x 8 m at 0.1 m, origin (-4, -4); image row 0 is y = +4
    img[int((4 - 1.8) * 10) :, 39:42] = 0  # the long wall, x = 0, y from -4 to 1.8
    img[: int((4 - 3.1) * 10), 39:42] = 0  # the short wall, y from 3.1 to 4
    (tmp_path / "plan.pgm").write_bytes(b"P5\n80 80\n255\n" + img.tobytes())
    (tmp_path / "plan.yaml").write_text("image: plan.pgm\nresolution: 0.1\norigin: [-4.0, -4.0, 0.0]\n"
                                        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    js = tmp_path / "run.json"
    out = wcnav("simulate", str(trap), "--floor-plan", str(tmp_path / "plan.yaml"), "--json", str(js), "--quiet")
    assert out.returncode == 0, out.stderr
    data = json.loads(js.read_text())
    assert data["outcome"] == "reached", data["reason"]
    route = data["route"]
    assert max(y for _, y in route) > 1.9  # through the gap (y 1.8 to 3.1), not along y = -1


# --------------------------------------------------------------------------- bad input found by trying (issue 14)


FAR_TARGET = "version = 1\n[start]\nx = 0\ny = 0\n[target]\nx = {x}\ny = 0\n"


@pytest.mark.parametrize("x", ["1e308", "inf", "nan", "100.5"])
def test_a_target_beyond_the_map_is_one_line_naming_the_key(tmp_path: Path, x: str):
    world = tmp_path / "far.toml"
    world.write_text(FAR_TARGET.format(x=x), encoding="utf-8")
    out = wcnav("simulate", str(world), "--quiet")
    assert out.returncode == 2, out.stderr
    assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr, out.stderr
    assert "target.x" in out.stderr


@pytest.mark.parametrize(
    "args",
    [
        ("run", "--sensor", "sim", "--drive", "sim", "--target", "1e308,0"),
        ("run", "--sensor", "sim", "--drive", "sim", "--target", "0,-250"),
        ("simulate", "paper-static", "--plot", "out.txt"),
        ("simulate", "paper-static", "--plot", "{missing}/out.png"),
        ("simulate", "paper-static", "--json", "{missing}/out.json"),
        ("simulate", "paper-static", "--json", "{tmp}"),
        ("run", "--sensor", "sim", "--drive", "sim", "--target", "2,0", "--record", "{missing}/s.mcap"),
        ("perceive", "frame.npy", "--json", "{missing}/p.json"),
        ("bench", "--suite", "speed", "--json", "{missing}/b.json"),
        ("gui", "paper-static", "--screenshot", "{missing}/shot.png"),
        ("gui", "paper-statik"),
    ],
)
def test_bad_outputs_and_targets_fail_before_the_work_in_one_line(tmp_path: Path, args: tuple[str, ...]):
    args = tuple(a.format(missing=tmp_path / "no" / "such", tmp=tmp_path) for a in args)
    out = wcnav(*args, timeout=60)
    assert out.returncode == 2, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, out.stderr  # once, not twice (the GUI's error was printed by two layers)
    assert "Traceback" not in out.stderr
    # nothing ran: no progress, no verdict, no run summary on stdout
    assert out.stdout == "", out.stdout
    if "out.txt" in args:
        assert ".png" in out.stderr


def test_a_negative_target_can_be_written_with_a_space(tmp_path: Path):
    # `--target -1,2` looks like an option to argparse; the obvious spelling is accepted
    for spelling in (("--target", "-1,2"), ("--target=-1,2",)):
        out = wcnav("run", "--sensor", "sim:paper-static", "--drive", "sim", *spelling, "--duration", "0.3", timeout=120)
        assert out.returncode == 0, out.stderr
        assert "expected one argument" not in out.stderr


def _closed_pipe_run(args: tuple[str, ...], cwd: Path) -> tuple[int, str]:
    """Run wcnav with its stdout a pipe whose reader has already gone (what `| head` leaves)."""
    p = subprocess.Popen(
        [sys.executable, "-m", "wcnav_core.cli", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL, env=ENV, cwd=cwd,
    )
    assert p.stdout is not None and p.stderr is not None
    p.stdout.close()  # the reader goes away before a byte is read: every write gets EPIPE
    with p.stderr:
        err = p.stderr.read().decode()
    return p.wait(timeout=300), err


@pytest.mark.parametrize(
    "args",
    [
        ("scenarios",),
        ("perceive", "frame.npy", "--json", "-"),
        ("perceive", "frame.npy"),
        ("simulate", "paper-static", "--quiet", "--set", "sensor.rate_hz=30"),
        ("run", "--sensor", "sim:paper-static", "--drive", "sim", "--target", "2,0", "--duration", "0.3"),
    ],
)
def test_a_closed_pipe_ends_quietly_like_a_unix_tool(tmp_path: Path, args: tuple[str, ...]):
    import numpy as np

    frame = np.full((120, 160), 2500, dtype=np.uint16)  # a wall 2.5 m ahead, in mm
    frame[80:, :] = 1500
    np.save(tmp_path / "frame.npy", frame)
    rc, err = _closed_pipe_run(args, tmp_path)
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert "Exception ignored" not in err, err  # Python's complaint when it flushes stdout at exit
    assert rc == 141, err  # 128 + SIGPIPE, what a shell reports for `head`'s writer


def test_scenarios_into_head_through_a_real_shell():
    out = subprocess.run(
        f"{sys.executable} -m wcnav_core.cli scenarios | head -c 10", shell=True, capture_output=True, text=True,
        env=ENV, timeout=60,
    )
    assert len(out.stdout) == 10
    assert "Traceback" not in out.stderr and "Error" not in out.stderr, out.stderr


def test_a_moving_obstacle_starting_at_the_target_simulates(tmp_path: Path):
    # DESIGN.md: a moving obstacle may start at the target (someone walking away from the door)
    world = tmp_path / "walker.toml"
    world.write_text(
        "version = 1\nduration_s = 20\n[start]\nx = 0\ny = 0\n[target]\nx = 3\ny = 0\n"
        "[[obstacles]]\nkind = \"cylinder\"\ncenter = [3.0, 0.0, 0.9]\nradius = 0.25\nheight = 1.8\n"
        "velocity = [0.8, 0.0, 0.0]\n",  # walking on, away from the chair
        encoding="utf-8",
    )
    out = wcnav("simulate", str(world), "--json", str(tmp_path / "w.json"), "--quiet")
    assert out.returncode == 0, out.stderr
    run = json.loads((tmp_path / "w.json").read_text())
    assert run["outcome"] == "reached", run["outcome"]
    assert not run["collided"]


DROPOFF_WORLD = """
name = "cli-dropoff"
duration_s = 4
[start]
x = 0.0
y = 0.0
[target]
x = 4.0
y = 0.0
[room]
bounds = [-1.0, -2.0, 5.0, 2.0]
[[dropoffs]]
kind = "cylinder"
center = [2.0, 1.2]
radius = 0.4
depth = 0.18
"""


def test_simulate_a_world_with_drop_offs_and_refuse_a_bad_one(tmp_path: Path):
    world, js, png = tmp_path / "w.toml", tmp_path / "w.json", tmp_path / "w.png"
    world.write_text(DROPOFF_WORLD, encoding="utf-8")
    out = wcnav("simulate", str(world), "--json", str(js), "--plot", str(png), "--quiet")
    assert out.returncode == 0, out.stderr
    data = json.loads(js.read_text())
    assert data["fell"] is (data["outcome"] == "fell") and data["outcome"] in (
        "reached", "collision", "fell", "timeout", "no_route", "blocked", "stopped")
    assert png.stat().st_size > 10_000
    world.write_text(DROPOFF_WORLD.replace("depth = 0.18", "depth = 0"), encoding="utf-8")
    out = wcnav("simulate", str(world), "--quiet")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [f"wcnav: {world}: dropoffs[0].depth: must be greater than 0, got 0"]


# --------------------------------------------------------------------------- the first hour (issue 14)


def test_run_ends_in_plain_words_with_no_status_line_into_a_pipe():
    out = wcnav("run", "--sensor", "sim:paper-static", "--drive", "sim", "--target", "2.5,-2.5", "--duration", "0.5",
                timeout=120)
    assert out.returncode == 0, out.stderr  # --duration ending before the target is a job done (DESIGN.md)
    assert "the 0.5 s of --duration ended after" in out.stdout and "m from the target" in out.stdout
    assert "\r" not in out.stdout + out.stderr and "m to go" not in out.stderr  # no live status off a terminal


def test_run_shows_a_live_status_line_on_a_terminal():
    import pty
    import select

    master, slave = pty.openpty()
    p = subprocess.Popen(
        [sys.executable, "-m", "wcnav_core.cli", "run", "--sensor", "sim:paper-static", "--drive", "sim",
         "--target", "2.5,-2.5", "--duration", "2"], stdout=slave, stderr=slave, stdin=subprocess.DEVNULL, env=ENV)
    os.close(slave)
    chunks = []
    try:
        while True:
            ready, _, _ = select.select([master], [], [], 120)
            if not ready:
                break
            try:
                data = os.read(master, 4096)
            except OSError:  # EIO: the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
    finally:
        os.close(master)
    assert p.wait(timeout=60) == 0
    text = b"".join(chunks).decode(errors="replace")
    status = [s for s in text.split("\r") if "m to go" in s]
    assert status, text
    assert all(" s " in s and "m/s" in s for s in status)  # time, distance, mode, speed
    assert "--duration ended" in text


def test_a_replay_says_which_target_it_takes(tmp_path: Path):
    rec = tmp_path / "session.mcap"
    out = wcnav("run", "--sensor", "sim:paper-static", "--drive", "sim", "--target", "2.5,-2.5", "--duration", "0.5",
                "--record", str(rec), timeout=120)
    assert out.returncode == 0, out.stderr
    # paper-static starts at (-2.5, 2.5) facing the target: 7.07 m straight ahead in the replay's odometry frame
    out = wcnav("run", "--sensor", f"replay:{rec}", "--drive", "sim", "--target", "2.5,-2.5", timeout=120)
    assert "the recorded run's target 2.5,-2.5 is --target=7.07,0.00 here" in out.stderr, out.stderr


def test_progress_ends_at_100_percent_when_the_job_ends_early():
    import io

    from wcnav_core.sim.progress import ConsoleProgress

    stream = io.StringIO()
    p = ConsoleProgress("simulating", after_s=0.0, stream=stream)
    p(0.1)
    p(0.6)  # a run that reached its target at 60 % of its time limit
    p.done()
    assert stream.getvalue().splitlines()[-1].startswith("simulating: 100%")


def test_simulate_counts_the_mode_switches_its_figure_marks(tmp_path: Path):
    from wcnav_core.sim.result import is_mode_switch

    out = wcnav("simulate", "paper-dynamic", "--json", str(tmp_path / "d.json"), "--quiet")
    assert out.returncode == 0, out.stderr
    run = json.loads((tmp_path / "d.json").read_text())
    modes = [s["mode"] for s in run["trajectory"]]
    assert run["mode_switches"] == sum(is_mode_switch(a, b) for a, b in zip(modes, modes[1:]))
    assert is_mode_switch("FLC", "DVZ") and is_mode_switch("DVZ", "FLC")
    assert not is_mode_switch("FLC", "STOP") and not is_mode_switch("STOP", "FLC")
    assert f"{run['mode_switches']} mode switches" in out.stdout


def test_wcnav_gui_and_python_m_wcnav_app_are_one_parser():
    a = wcnav("gui", "--help")
    b = subprocess.run([sys.executable, "-m", "wcnav_app", "--help"], capture_output=True, text=True, timeout=60,
                       env=ENV, stdin=subprocess.DEVNULL)
    assert a.returncode == b.returncode == 0
    assert a.stdout == b.stdout and "--execute-s" in a.stdout
