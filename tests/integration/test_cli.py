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
