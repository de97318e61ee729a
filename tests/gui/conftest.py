"""Widget tests on Qt's offscreen platform (no display, no OpenGL: the 3D view is tested in tests/gui3d).

Qt fixes its platform once per process, so these tests and tests/gui3d are two pytest runs:
``pytest tests/gui`` and ``pytest tests/gui3d``. In a single combined run, tests/gui3d switches the whole
process to Xvfb (the widget tests pass there too).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")


@pytest.fixture(autouse=True)
def isolated_settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Every test gets its own settings directory: the user's settings are never read or written."""
    d = tmp_path / "config"
    monkeypatch.setenv("WCNAV_CONFIG_DIR", str(d))
    return d


SMALL_WORLD = """
version = 1
name = "gui-test-corridor"
description = "a short run past one box, for fast GUI tests"
duration_s = 30
[start]
x = 0.0
y = 0.0
heading_deg = 0
[target]
x = 2.0
y = 0.0
tolerance_m = 0.2
[room]
bounds = [-1.5, -2.0, 3.5, 2.0]
height = 2.5
[[obstacles]]
kind = "box"
center = [1.2, 1.4, 0.4]
size = [0.4, 0.4, 0.8]
[[obstacles]]
kind = "cylinder"
center = [1.0, -1.5, 0.5]
radius = 0.2
height = 1.0
"""


@pytest.fixture
def world_file(tmp_path: Path) -> Path:
    p = tmp_path / "corridor.toml"
    p.write_text(SMALL_WORLD, encoding="utf-8")
    return p


@pytest.fixture
def window(qtbot, world_file: Path, isolated_settings: Path):
    """The main window without the 3D view (no OpenGL offscreen), on the small world, unpaced execution."""
    from wcnav_app.main import MainWindow
    from wcnav_app.models import SessionModel

    w = MainWindow(SessionModel(), settings_dir=isolated_settings, with_3d=False, scenarios={}, realtime=0.0)
    qtbot.addWidget(w)
    assert w.load_scenario(str(world_file))
    w.show()
    qtbot.waitExposed(w)
    return w
