"""Settings kept between sessions: window layout, last profile, last scenario, chosen sources.

Stored as an INI file ``gui.ini`` in the user's config directory (``QStandardPaths.AppConfigLocation``,
e.g. ``~/.config/wcnav/``), or in ``WCNAV_CONFIG_DIR`` when set (tests use an isolated directory).
A settings file that cannot be read warns once and the application starts with defaults; it never
blocks start-up (pymmcore-gui's rule).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

from PySide6.QtCore import QByteArray, QSettings, QStandardPaths

from .access import AccessSettings

SETTINGS_VERSION = 1
log = logging.getLogger(__name__)


def config_dir() -> Path:
    env = os.environ.get("WCNAV_CONFIG_DIR")
    if env:
        return Path(env)
    base = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.GenericConfigLocation)
    return Path(base or Path.home() / ".config") / "wcnav"


@dataclass
class AppSettings:
    """The validated settings; unknown or ill-typed values fall back to the defaults."""

    geometry: QByteArray = field(default_factory=QByteArray)
    window_state: QByteArray = field(default_factory=QByteArray)
    last_profile: str = ""
    last_scenario: str = ""
    sensor: str = "sim"
    drive: str = "sim"
    access: AccessSettings = field(default_factory=AccessSettings)  # the operator's switch access
    locked: bool = False  # the caregiver's lock: start on the operator screen, the editing panels hidden
    lock_pin: str = ""  # the lock's PIN as salt$sha256 ('' no PIN: the lock is a switch only)
    warning: str = ""  # set when the file could not be used

    @staticmethod
    def path(directory: Path | None = None) -> Path:
        return (directory or config_dir()) / "gui.ini"

    @classmethod
    def load(cls, directory: Path | None = None) -> AppSettings:
        p = cls.path(directory)
        out = cls()
        if not p.exists():
            return out
        try:
            q = QSettings(str(p), QSettings.Format.IniFormat)
            if q.status() != QSettings.Status.NoError:
                raise ValueError("not a valid settings file")
            version = q.value("version", None)
            if version is None:
                raise ValueError("no settings version")
            if str(version) != str(SETTINGS_VERSION):
                raise ValueError(f"unsupported settings version {version!r}")
            out.geometry = _bytes(q.value("window/geometry"), "window/geometry")
            out.window_state = _bytes(q.value("window/state"), "window/state")
            out.last_profile = _text(q.value("session/last_profile"))
            out.last_scenario = _text(q.value("session/last_scenario"))
            out.sensor = _text(q.value("session/sensor")) or "sim"
            out.drive = _text(q.value("session/drive")) or "sim"
            out.locked = _text(q.value("operator/locked")) == "true"
            out.lock_pin = _text(q.value("operator/lock_pin"))
            names = AccessSettings().to_strings()
            out.access, bad = AccessSettings.from_strings({k: q.value(f"operator/{k}") for k in names})
            if bad:  # one bad value is that value's default, not all the settings lost
                out.warning = f"{p}: operator settings: {bad}; using the defaults for those"
                log.warning(out.warning)
        except Exception as e:  # a broken settings file must never stop the program
            out = cls(warning=f"{p}: settings ignored ({e}); using defaults")
            log.warning(out.warning)
        return out

    def save(self, directory: Path | None = None) -> str:
        """Write the settings; returns an error line ('' on success) instead of raising."""
        p = self.path(directory)
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            q = QSettings(str(p), QSettings.Format.IniFormat)
            q.clear()
            q.setValue("version", SETTINGS_VERSION)
            q.setValue("window/geometry", self.geometry)
            q.setValue("window/state", self.window_state)
            q.setValue("session/last_profile", self.last_profile)
            q.setValue("session/last_scenario", self.last_scenario)
            q.setValue("session/sensor", self.sensor)
            q.setValue("session/drive", self.drive)
            q.setValue("operator/locked", "true" if self.locked else "false")
            q.setValue("operator/lock_pin", self.lock_pin)
            for k, v in self.access.to_strings().items():
                q.setValue(f"operator/{k}", v)
            q.sync()
            if q.status() != QSettings.Status.NoError:
                return f"{p}: cannot write the settings"
        except OSError as e:
            return f"{p}: cannot write the settings ({e.strerror})"
        return ""


def _bytes(v: object, key: str) -> QByteArray:
    if v is None:
        return QByteArray()
    if not isinstance(v, QByteArray):
        raise ValueError(f"{key}: not a saved window layout")
    return v


def _text(v: object) -> str:
    return v if isinstance(v, str) else ""
