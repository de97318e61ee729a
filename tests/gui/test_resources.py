"""Resources: the icons in the package are the repository's, and the default profile is the defaults."""

from __future__ import annotations

import configparser
from pathlib import Path

from PySide6.QtGui import QImage

from wcnav_core.config import Params, load_profile

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "app" / "wcnav_app" / "resources"


def test_package_icons_match_the_repository_icons() -> None:
    for name in ("wcnav.svg", "wcnav.png"):
        assert (PKG / name).read_bytes() == (ROOT / "resources" / "icons" / name).read_bytes(), name
    img = QImage(str(PKG / "wcnav.png"))
    assert img.width() == img.height() == 256


def test_the_default_profile_loads_as_the_defaults() -> None:
    assert load_profile(ROOT / "resources" / "profiles" / "default.toml") == Params()


def test_the_desktop_entry() -> None:
    cp = configparser.ConfigParser(interpolation=None)
    cp.optionxform = str  # type: ignore[assignment, method-assign]
    cp.read(ROOT / "packaging" / "wcnav.desktop", encoding="utf-8")
    entry = cp["Desktop Entry"]
    assert entry["Type"] == "Application"
    assert entry["Exec"].startswith("wcnav gui")
    assert entry["Icon"] == "wcnav"
