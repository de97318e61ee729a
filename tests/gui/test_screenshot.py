"""``wcnav gui --screenshot``: the window rendered to a PNG (after the preview with ``--preview``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from PySide6.QtGui import QImage

from wcnav_app.main import gui_main
from wcnav_app.scene import MODE_COLORS
from wcnav_core.config import Params


def _rgb(path: Path) -> np.ndarray:
    img = QImage(str(path)).convertToFormat(QImage.Format.Format_RGB888)
    assert not img.isNull(), f"{path} is not an image"
    arr = np.frombuffer(img.constBits(), dtype=np.uint8, count=img.sizeInBytes())
    return arr.reshape(img.height(), img.bytesPerLine())[:, : 3 * img.width()].reshape(img.height(), img.width(), 3).copy()


def _has_colour(px: np.ndarray, rgba: tuple[float, ...], tol: int = 40) -> int:
    target = np.array([int(255 * c) for c in rgba[:3]])
    return int((np.abs(px.astype(int) - target).max(axis=2) < tol).sum())


def test_screenshot_after_the_preview(qapp, tmp_path: Path, world_file: Path, isolated_settings: Path) -> None:
    out = tmp_path / "shot.png"
    assert gui_main(str(world_file), True, str(out), Params(), settings_dir=isolated_settings) == 0
    px = _rgb(out)
    assert px.shape[0] >= 600 and px.shape[1] >= 800
    assert len(np.unique(px.reshape(-1, 3) // 16, axis=0)) > 30  # not a blank window
    assert _has_colour(px, MODE_COLORS["FLC"]) > 50  # the previewed path is on the map
    assert not (isolated_settings / "gui.ini").exists()  # a screenshot run leaves the settings alone


def test_screenshot_without_preview_has_no_path(qapp, tmp_path: Path, world_file: Path, isolated_settings: Path) -> None:
    out = tmp_path / "plain.png"
    assert gui_main(str(world_file), False, str(out), Params(), settings_dir=isolated_settings) == 0
    assert _has_colour(_rgb(out), MODE_COLORS["FLC"], tol=20) < 20


def test_the_command_line(tmp_path: Path, world_file: Path) -> None:
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", WCNAV_CONFIG_DIR=str(tmp_path / "cfg"))
    out = tmp_path / "cli.png"
    r = subprocess.run([sys.executable, "-m", "wcnav_core.cli", "gui", str(world_file), "--screenshot", str(out)],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 10_000
    bad = subprocess.run([sys.executable, "-m", "wcnav_app", str(world_file), "--screenshot", str(tmp_path / "x.jpg")],
                         env=env, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    assert "expected a .png" in bad.stderr and "Traceback" not in bad.stderr
    missing = subprocess.run([sys.executable, "-m", "wcnav_app", "no-such-world", "--screenshot", str(out)],
                             env=env, capture_output=True, text=True, timeout=120)
    assert missing.returncode == 2
    assert "no-such-world" in missing.stderr and "Traceback" not in missing.stderr


def test_the_operator_screen_renders_offscreen(tmp_path: Path, world_file: Path) -> None:
    from wcnav_core.places import Place, save_places

    cfg = tmp_path / "cfg"
    save_places([Place("Kitchen", 2.0, 0.0), Place("Door", -1.0, 1.0)], cfg / "places.toml")
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", WCNAV_CONFIG_DIR=str(cfg))
    out = tmp_path / "operator.png"
    r = subprocess.run([sys.executable, "-m", "wcnav_core.cli", "gui", str(world_file), "--operator", "--preview",
                        "--screenshot", str(out)], env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    px = _rgb(out)
    assert px.shape[:2] == (800, 1280)
    assert _has_colour(px, (0.75, 0.0, 0.0, 1.0), tol=20) > 20_000  # the STOP along the edge
    assert _has_colour(px, (0.0, 0.42, 0.12, 1.0), tol=20) > 5_000  # Go, enabled by the preview
    assert _has_colour(px, MODE_COLORS["FLC"]) > 50  # the previewed path on the operator's map
    assert (px.mean(axis=2) < 30).mean() > 0.3  # high contrast: a black screen
