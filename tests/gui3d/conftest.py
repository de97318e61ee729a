"""The 3D view under Xvfb with Mesa's software OpenGL (Qt's offscreen platform has no OpenGL widgets).

pytest-xvfb starts the virtual display (DISPLAY) for the session; this conftest selects Qt's xcb
platform and Mesa's software rasteriser. Qt fixes the platform once per process, so run these apart
from the widget tests: ``pytest tests/gui3d`` (in a combined run the whole process uses Xvfb).
When xcb cannot start here (no Xvfb, missing xcb libraries), the 3D tests are skipped with the reason.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SMALL_WORLD = Path(__file__).parent.parent / "gui" / "data" / "corridor.toml"  # the widget tests' world

_PROBE = "from PySide6.QtWidgets import QApplication; QApplication(['probe']); print('ok')"


def _xcb_works() -> str:
    """'' when a Qt xcb application starts on this display, else why not."""
    if not os.environ.get("DISPLAY"):
        return "no X display (install Xvfb and pytest-xvfb)"
    env = dict(os.environ, QT_QPA_PLATFORM="xcb")
    try:
        out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        return "the xcb probe timed out"
    if out.returncode != 0 or "ok" not in out.stdout:
        lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
        return "Qt's xcb platform cannot start: " + (lines[0] if lines else f"exit {out.returncode}")
    return ""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # Runs after pytest-xvfb's pytest_configure has set DISPLAY (this conftest is imported before it),
    # and before the first test makes the QApplication, so the platform can still be chosen.
    here = Path(__file__).parent
    ours = [item for item in items if here in Path(str(item.fspath)).parents]
    if not ours:
        return
    why_not = _xcb_works()
    if not why_not:
        os.environ["QT_QPA_PLATFORM"] = "xcb"
        os.environ["LIBGL_ALWAYS_SOFTWARE"] = "1"  # Mesa's llvmpipe: the same pixels on every machine
        from wcnav_app.main import prepare_application

        prepare_application()  # as the application does: GL contexts shared between 3D views
    for item in ours:
        item.add_marker(pytest.mark.gl)
        if why_not:
            item.add_marker(pytest.mark.skip(reason=why_not))


@pytest.fixture(autouse=True)
def isolated_settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    d = tmp_path / "config"
    monkeypatch.setenv("WCNAV_CONFIG_DIR", str(d))
    return d


@pytest.fixture
def world_file(tmp_path: Path) -> Path:
    p = tmp_path / "corridor.toml"
    p.write_text(SMALL_WORLD.read_text(encoding="utf-8"), encoding="utf-8")
    return p


@pytest.fixture
def view(qtbot, world_file: Path):
    """The 3D view of the small world, shown and exposed (it is a native window of its own)."""
    from wcnav_app.models import SessionModel
    from wcnav_app.view3d import QtView3D
    from wcnav_core.scenario import load_scenario

    m = SessionModel()
    s = load_scenario(world_file)
    m.set_scenario(str(world_file), s, s.params())
    v = QtView3D(m)
    qtbot.addWidget(v)
    v.resize(640, 480)
    v.show()
    qtbot.waitExposed(v)
    qtbot.waitUntil(v.view.isExposed)
    return v
