"""The standalone bundle: packaging/build.sh builds it, and it renders a screenshot (slow: ~1-2 min)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest
from PySide6.QtGui import QImage

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_the_bundle_builds_and_takes_a_screenshot(tmp_path: Path) -> None:
    if shutil.which("bash") is None:
        pytest.skip("bash is needed to run packaging/build.sh")
    env = dict(os.environ, WCNAV_DIST=str(tmp_path / "dist"), WCNAV_BUILD=str(tmp_path / "build"))
    build = subprocess.run(["bash", str(ROOT / "packaging" / "build.sh")], env=env, capture_output=True, text=True,
                           timeout=1200)
    assert build.returncode == 0, build.stderr[-2000:]
    exe = tmp_path / "dist" / "wcnav" / "wcnav"
    assert exe.is_file()
    assert (tmp_path / "dist" / "wcnav" / "share" / "applications" / "wcnav.desktop").is_file()
    shot = tmp_path / "bundle.png"
    run_env = dict(os.environ, QT_QPA_PLATFORM="offscreen", WCNAV_CONFIG_DIR=str(tmp_path / "cfg"))
    run = subprocess.run([str(exe), "paper-static", "--preview", "--screenshot", str(shot)], env=run_env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    img = QImage(str(shot))
    assert not img.isNull() and img.width() >= 800 and img.height() >= 600
    bad = subprocess.run([str(exe), "no-such-world", "--screenshot", str(shot)], env=run_env,
                         capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and "no-such-world" in bad.stderr
