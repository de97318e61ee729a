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
        "reached", "collision", "fell", "timeout", "no_route", "stopped")
    assert png.stat().st_size > 10_000
    world.write_text(DROPOFF_WORLD.replace("depth = 0.18", "depth = 0"), encoding="utf-8")
    out = wcnav("simulate", str(world), "--quiet")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [f"wcnav: {world}: dropoffs[0].depth: must be greater than 0, got 0"]
