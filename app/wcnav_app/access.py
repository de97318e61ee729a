"""Switch access for the operator screen: the settings, the scanner and the spoken confirmations.

People who cannot use a joystick reach a computer through one or two switches, a head pointer (a mouse
with a dwell click) or sip-and-puff; all of them arrive as key presses or mouse clicks. The operator screen
works with each (``AccessSettings.mode``):

* ``single-switch``: automatic scanning. The highlight steps through the tiles every ``scan_interval_s``;
  a press of a select key chooses the highlighted tile.
* ``two-switch``: one switch (a next key) moves the highlight, the other (a select key) chooses.
* ``keyboard``: the same with the arrow keys and Tab as next/previous keys.
* ``mouse``: click a tile; with ``dwell_s`` > 0 resting the pointer on a tile for that long clicks it (a head
  pointer's dwell click).

Every mode accepts the others' inputs too (a caregiver's mouse click works in single-switch mode).
"""

from __future__ import annotations

import hashlib
import logging
import math
import secrets
from collections.abc import Callable
from dataclasses import dataclass, fields, replace
from typing import Any

from PySide6.QtCore import QObject, Qt, QTimer, Signal
from PySide6.QtGui import QKeySequence
from PySide6.QtWidgets import QWidget

log = logging.getLogger(__name__)
MODES = ("single-switch", "two-switch", "keyboard", "mouse")


def parse_keys(text: str) -> tuple[int, ...]:
    """'Space, Return, F1' -> Qt key codes; raises ValueError naming an unknown key."""
    out = []
    for name in (t.strip() for t in text.split(",")):
        if not name:
            continue
        seq = QKeySequence(name)
        if seq.count() != 1 or seq[0].key() == Qt.Key.Key_unknown:
            raise ValueError(f"unknown key {name!r} (Qt key names: Space, Return, Tab, F1, 1, A...)")
        out.append(int(seq[0].key().value))
    if not out:
        raise ValueError("at least one key is needed")
    return tuple(out)


@dataclass(frozen=True)
class AccessSettings:
    """How the operator reaches the screen (kept in the GUI's settings; a bad value falls back to its default)."""

    mode: str = "single-switch"  # one of MODES
    scan_interval_s: float = 1.5  # [s] single-switch: how long the highlight rests on each tile (0.3 - 10)
    select_keys: str = "Space, Return, Enter"  # what a switch press (or the keyboard's select) sends
    next_keys: str = "Tab, Right, Down"  # two-switch / keyboard: move the highlight on
    dwell_s: float = 0.0  # [s] a pointer resting this long on a tile clicks it (0 = no dwell click; 0.5 - 5)
    resume_hold_s: float = 2.0  # [s] how long the switch is held on Resume to re-arm after a stop (1 - 5)
    speak: bool = False  # spoken confirmations ("Preview ready", "Going", "Stopped"), where an engine exists

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {self.mode!r}")
        for key, lo, hi, zero_ok in (("scan_interval_s", 0.3, 10.0, False), ("dwell_s", 0.5, 5.0, True),
                                     ("resume_hold_s", 1.0, 5.0, False)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{key}: expected a number of seconds, got {v!r}")
            if not (lo <= v <= hi or (zero_ok and v == 0)):
                raise ValueError(f"{key}: must be within {lo} - {hi} s{' (or 0: off)' if zero_ok else ''}, got {v}")
        parse_keys(self.select_keys)
        parse_keys(self.next_keys)
        if set(parse_keys(self.select_keys)) & set(parse_keys(self.next_keys)):
            raise ValueError("select_keys and next_keys share a key")

    @property
    def select(self) -> tuple[int, ...]:
        return parse_keys(self.select_keys)

    @property
    def next(self) -> tuple[int, ...]:
        return parse_keys(self.next_keys)

    @classmethod
    def from_strings(cls, values: dict[str, Any]) -> tuple[AccessSettings, str]:
        """From the settings file's text values: (settings, warning). Each bad value falls back to its default
        and is named in the warning; the rest are kept."""
        out = cls()
        bad: list[str] = []
        for f in fields(cls):
            if f.name not in values or values[f.name] is None:
                continue
            raw = values[f.name]
            try:
                if f.type in ("float", float):
                    v: Any = float(raw)
                elif f.type in ("bool", bool):
                    v = raw if isinstance(raw, bool) else str(raw).strip().lower() in ("1", "true", "yes", "on")
                else:
                    v = str(raw)
                out = replace(out, **{f.name: v})
            except (ValueError, TypeError) as e:
                bad.append(str(e) if str(e).startswith(f.name) else f"{f.name}: {e}")
        return out, ("; ".join(bad))

    def to_strings(self) -> dict[str, str]:
        return {f.name: str(getattr(self, f.name)).lower() if isinstance(getattr(self, f.name), bool)
                else str(getattr(self, f.name)) for f in fields(self)}


def hash_pin(pin: str, salt: str | None = None) -> str:
    """'salt$sha256' of a caregiver's PIN (the settings file never holds the PIN itself)."""
    salt = salt if salt is not None else secrets.token_hex(8)
    return f"{salt}${hashlib.sha256((salt + pin).encode('utf-8')).hexdigest()}"


def pin_matches(pin: str, stored: str) -> bool:
    if not stored:
        return True
    salt, _, _digest = stored.partition("$")
    return secrets.compare_digest(hash_pin(pin, salt), stored)


class SwitchScanner(QObject):
    """The highlight over the operator screen's tiles: steps on its own (single switch) or on a next press.

    ``items`` gives the tiles that can be chosen now, in scanning order; the highlight stays on its tile when
    the list changes, if that tile is still offered.
    """

    highlightChanged = Signal(object)  # QWidget | None

    def __init__(self, items: Callable[[], list[QWidget]], interval_s: float, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._items = items
        self.current: QWidget | None = None
        self.timer = QTimer(self)
        self.timer.setInterval(int(1000 * interval_s))
        self.timer.timeout.connect(self.step)
        self.paused = False  # a press is being held (the highlight must not move away from it)

    def set_interval(self, interval_s: float) -> None:
        self.timer.setInterval(int(1000 * interval_s))

    @property
    def scanning(self) -> bool:
        return self.timer.isActive()

    def start(self) -> None:
        if not self.timer.isActive():
            self.timer.start()

    def stop(self) -> None:
        self.timer.stop()

    def restart_interval(self) -> None:
        """The highlight just moved by itself (a new tile offered): give the user a whole interval on it."""
        if self.timer.isActive():
            self.timer.start()

    def items(self) -> list[QWidget]:
        return [w for w in self._items() if w.isVisibleTo(w.window()) and w.isEnabled()]

    def refresh(self) -> None:
        """The offered tiles changed: keep the highlight if its tile is still there, else take the first."""
        items = self.items()
        if self.current not in items:
            self.move_to(items[0] if items else None)

    def move_to(self, widget: QWidget | None) -> None:
        if widget is self.current:
            return
        self.current = widget
        self.highlightChanged.emit(widget)

    def step(self, delta: int = 1) -> None:
        if self.paused:
            return
        items = self.items()
        if not items:
            self.move_to(None)
            return
        i = items.index(self.current) if self.current in items else -1
        self.move_to(items[(i + delta) % len(items)] if i >= 0 or delta > 0 else items[-1])


class Speaker:
    """Spoken confirmations through Qt TextToSpeech, when it is installed, has an engine, and is switched on.

    Anything missing (the module, its system libraries, an engine) makes it silent, never an error: speech
    is a confirmation, the screen says everything too.
    """

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._tts: Any = None
        self.unavailable = ""
        self.spoken: list[str] = []  # what was said (the screen's log of confirmations)
        if enabled:
            self.open()

    def open(self) -> None:
        """Find the speech engine (once it is wanted: loading Qt TextToSpeech costs time at start-up)."""
        try:
            from PySide6.QtTextToSpeech import QTextToSpeech

            if not QTextToSpeech.availableEngines():
                self.unavailable = "no speech engine is installed"
                return
            self._tts = QTextToSpeech()
        except (ImportError, OSError, RuntimeError) as e:
            self.unavailable = f"Qt TextToSpeech is not available ({str(e).splitlines()[0] if str(e) else e})"
        if self.unavailable:
            log.info("spoken confirmations off: %s", self.unavailable)

    @property
    def available(self) -> bool:
        return self._tts is not None

    def say(self, text: str) -> None:
        if not self.enabled:
            return
        self.spoken.append(text)
        if self._tts is not None:
            try:
                self._tts.say(text)
            except RuntimeError as e:  # the engine went away: silent from now on
                log.info("speech failed: %s", e)
                self._tts = None
