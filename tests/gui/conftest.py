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
