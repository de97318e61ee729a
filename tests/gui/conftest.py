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


def choose(combo, data: str) -> None:
    """What a user's pick in a combo box does: the index changes and ``activated`` fires."""
    i = combo.findData(data)
    assert i >= 0, data
    combo.setCurrentIndex(i)
    combo.activated.emit(i)


#: a short run past two obstacles, for fast tests (also used by tests/gui3d)
SMALL_WORLD = Path(__file__).parent / "data" / "corridor.toml"


@pytest.fixture
def world_file(tmp_path: Path) -> Path:
    p = tmp_path / "corridor.toml"  # a copy: a test may edit its world
    p.write_text(SMALL_WORLD.read_text(encoding="utf-8"), encoding="utf-8")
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
