"""The operator's drive screen: large place tiles, the preview, one Go, a STOP along the screen's edge.

Another view over the same ``SessionModel`` as the caregiver's window: it shows the model and says what the
operator asks for (``placeChosen``, ``goRequested``, ``stopRequested``, ``resumeRequested``); the window runs
the preview and the execution exactly as for its own buttons, through the same gate (Go is enabled only by
``SessionModel.execute_allowed``).

Safety, on top of DESIGN.md's rules:

* While the chair moves, every key, click, touch or switch press anywhere in the application is a STOP
  (``OperatorInputFilter``): the scan stops, nothing else can be chosen.
* After a STOP or a fault the chair stays stopped until the operator holds the switch on Resume for
  ``resume_hold_s`` (a press that began after the stop; a short press says how, and does nothing). Resume
  then previews the target anew; Go needs that new preview.
"""

from __future__ import annotations

import math
from typing import Any

from PySide6.QtCore import QElapsedTimer, QEvent, QObject, Qt, QTimer, Signal
from PySide6.QtGui import QEnterEvent, QKeyEvent
from PySide6.QtWidgets import (
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSizePolicy,
    QVBoxLayout,
    QWidget,
)

from wcnav_core.places import Place

from .access import AccessSettings, Speaker, SwitchScanner
from .models import IDLE, LATCHED, RUNNING, Preview, SessionModel

#: High contrast (WCAG AAA: white and yellow on black), large type; the scan highlight is a thick yellow frame.
STYLE = """
QWidget#operator { background: #000000; color: #ffffff; font-size: 22pt; }
QLabel { color: #ffffff; }
QLabel#op_banner { font-size: 26pt; font-weight: bold; color: #ffff00; }
QLabel#op_verdict { font-size: 24pt; }
QLabel#op_note { font-size: 18pt; color: #ffcc66; }
QPushButton { background: #1a1a1a; color: #ffffff; border: 4px solid #ffffff; border-radius: 12px;
              font-size: 28pt; font-weight: bold; padding: 12px; }
QPushButton:disabled { color: #7a7a7a; border-color: #555555; }
QPushButton[chosen="true"] { background: #00306e; }
QPushButton#op_go:enabled { background: #006b1f; }
QPushButton#op_resume { background: #5a3c00; }
QPushButton[scanned="true"] { border: 10px solid #ffff00; }
QPushButton#op_stop { background: #c00000; color: #ffffff; border: 6px solid #ffffff; font-size: 44pt; }
QPushButton#op_stop[scanned="true"] { border: 10px solid #ffff00; }
"""


def plain_verdict(name: str, preview: Preview) -> tuple[str, bool]:
    """What the preview found, in plain words: ("Kitchen: 12 s, nothing in the way", True)."""
    r = preview.result
    t = f"{r.time_s:.0f} s"
    if preview.safe:
        clear = r.min_clearance_m
        way = "nothing in the way" if not math.isfinite(clear) or clear >= 0.15 else \
            f"passes {100 * clear:.0f} cm from an obstacle"
        return f"{name}: {t}, {r.path_length_m:.1f} m, {way}", True
    if r.outcome == "no_route":
        return f"{name}: there is no way there. Choose another place.", False
    if r.outcome == "collision" or r.collided or r.collision_t is not None:
        when = r.collision_t if r.collision_t is not None else r.time_s
        return f"{name}: the chair would touch something after {when:.0f} s. Not safe: choose another place.", False
    if r.outcome == "timeout":
        return f"{name}: not reached in {t}. Choose another place.", False
    return f"{name}: the way is blocked. Choose another place.", False


def target_label(model: SessionModel) -> str:
    if model.target_name:
        return model.target_name
    x, y = model.target
    return f"The target (x {x:.1f} m, y {y:.1f} m)"


class Tile(QPushButton):
    """A large button; with a dwell time, a pointer resting on it clicks it (or starts holding it)."""

    dwelled = Signal()

    def __init__(self, text: str, name: str, description: str, parent: QWidget | None = None) -> None:
        super().__init__(text, parent)
        self.setAccessibleName(name)
        self.setAccessibleDescription(description)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.setMinimumHeight(96)
        self.dwell = QTimer(self)
        self.dwell.setSingleShot(True)
        self.dwell.timeout.connect(self.dwelled.emit)
        self.dwell_s = 0.0
        self.setProperty("scanned", False)

    def set_flag(self, name: str, on: bool) -> None:
        if bool(self.property(name)) != on:
            self.setProperty(name, on)
            self.style().unpolish(self)
            self.style().polish(self)

    def enterEvent(self, event: QEnterEvent) -> None:
        if self.dwell_s > 0 and self.isEnabled():
            self.dwell.start(int(1000 * self.dwell_s))
        super().enterEvent(event)

    def leaveEvent(self, event: QEvent) -> None:
        self.dwell.stop()
        super().leaveEvent(event)


class QtOperatorScreen(QWidget):
    """The operator's screen over the session model (see the module's docstring)."""

    placeChosen = Signal(object)  # Place
    goRequested = Signal()
    stopRequested = Signal(str)  # reason
    resumeRequested = Signal()
    unlockRequested = Signal()  # the caregiver's Ctrl+Alt+U

    def __init__(self, model: SessionModel, access: AccessSettings | None = None, *, view: QWidget | None = None,
                 parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.model = model
        self.access = access or AccessSettings()
        self.speaker = Speaker(self.access.speak)
        self.setObjectName("operator")
        self.setAttribute(Qt.WidgetAttribute.WA_StyledBackground, True)
        self.setStyleSheet(STYLE)
        self.setAccessibleName("Operator drive screen")
        self.tiles: dict[str, Tile] = {}
        self._last_state = model.state
        self._hold_by = ""  # what is holding Resume now: "key", "mouse", "dwell" ('' none)
        self._hold_clock = QElapsedTimer()
        self._hold_timer = QTimer(self)
        self._hold_timer.setInterval(50)
        self._hold_timer.timeout.connect(self._hold_tick)

        # --- the banner (what is happening), the view, the tiles, the verdict, Go / Resume; STOP on the right
        self.banner = QLabel()
        self.banner.setObjectName("op_banner")
        self.banner.setWordWrap(True)
        self.banner.setAccessibleName("State of the chair")
        self.verdict = QLabel("Choose a place")
        self.verdict.setObjectName("op_verdict")
        self.verdict.setWordWrap(True)
        self.verdict.setAccessibleName("Preview verdict")
        self.verdict.setMinimumHeight(2 * self.verdict.fontMetrics().lineSpacing() + 8)
        self.note = QLabel()  # a passing message (why Go was refused, a preview that failed)
        self.note.setObjectName("op_note")
        self.note.setWordWrap(True)
        self.note.setAccessibleName("Message")
        self._note_timer = QTimer(self)
        self._note_timer.setSingleShot(True)
        self._note_timer.timeout.connect(self.note.clear)
        self.view = view
        self.tile_grid = QGridLayout()
        self.tile_grid.setSpacing(14)
        self.no_places = QLabel("No places yet: the caregiver adds them in the setup window.")
        self.no_places.setWordWrap(True)
        self.go = Tile("Go", "Go", "Drive to the previewed place")
        self.go.setObjectName("op_go")
        self.go.clicked.connect(self._on_go)
        self.go.dwelled.connect(self.go.click)
        self.resume = Tile("Resume (hold)", "Resume", "")
        self.resume.setObjectName("op_resume")
        self.resume.pressed.connect(lambda: self.start_hold("mouse"))
        self.resume.released.connect(lambda: self.end_hold("mouse"))
        self.resume.dwelled.connect(lambda: self.start_hold("dwell"))
        self.stop_btn = Tile("STOP", "Stop", "Stops the chair at once. While the chair moves, any key or switch "
                             "press stops it too")
        self.stop_btn.setObjectName("op_stop")
        self.stop_btn.setMinimumWidth(220)
        # a press, not a click: the chair stops when the button goes down, not when it is let go
        self.stop_btn.pressed.connect(lambda: self.stopRequested.emit("Stop pressed (operator)"))
        # a head pointer that cannot click stops by resting on STOP (the dwell timer runs while moving too)
        self.stop_btn.dwelled.connect(lambda: self.stopRequested.emit("Stop (dwell on STOP)"))

        left = QVBoxLayout()
        left.addWidget(self.banner)
        middle = QHBoxLayout()
        tiles_box = QVBoxLayout()
        tiles_box.addLayout(self.tile_grid, 1)
        tiles_box.addWidget(self.no_places)
        middle.addLayout(tiles_box, 2)
        if view is not None:
            view.setMinimumSize(320, 240)
            middle.addWidget(view, 3)
        left.addLayout(middle, 1)
        left.addWidget(self.verdict)
        left.addWidget(self.note)
        actions = QHBoxLayout()
        actions.addWidget(self.go, 2)
        actions.addWidget(self.resume, 1)
        left.addLayout(actions)
        outer = QHBoxLayout(self)
        outer.setContentsMargins(16, 16, 16, 16)
        outer.setSpacing(16)
        outer.addLayout(left, 4)
        outer.addWidget(self.stop_btn, 1)

        self.scanner = SwitchScanner(self.scan_items, self.access.scan_interval_s, self)
        self.scanner.highlightChanged.connect(self._on_highlight)
        self.apply_access(self.access)

        model.placesChanged.connect(self._on_places)
        model.gateChanged.connect(self._on_gate)
        model.executionChanged.connect(self._on_execution)
        model.previewChanged.connect(self._on_preview)
        model.previewStarted.connect(self._on_preview_started)
        model.targetChanged.connect(lambda _x, _y: self._mark_chosen())
        self._on_places(model.places)
        self._on_gate(*model.execute_allowed())
        self._on_execution(model.state, model.reason)

    def show_note(self, text: str, seconds: float = 15.0) -> None:
        self.note.setText(text)
        self._note_timer.start(int(1000 * seconds))

    # --- settings ---------------------------------------------------------------------------
    def apply_access(self, access: AccessSettings) -> None:
        self.access = access
        self.scanner.set_interval(access.scan_interval_s)
        self.speaker.enabled = access.speak
        if access.speak and not self.speaker.available and not self.speaker.unavailable:
            self.speaker.open()
        for tile in self._all_tiles():
            tile.dwell_s = access.dwell_s
        how = {"single-switch": "wait for the highlight on Resume, then hold the switch",
               "two-switch": "move to Resume, then hold the select switch",
               "keyboard": "move to Resume, then hold Space or Enter",
               "mouse": "press and hold it"}[access.mode]
        self.resume.setAccessibleDescription(f"After a stop: {how} for {access.resume_hold_s:.0f} s to allow "
                                             "moving again (then the way is previewed anew)")
        self._update_scanning()

    # --- what the scan offers ---------------------------------------------------------------
    def _all_tiles(self) -> list[Tile]:
        return [*self.tiles.values(), self.go, self.resume, self.stop_btn]

    def scan_items(self) -> list[QWidget]:
        """The tiles a press can choose now, in order. STOP is not scanned: while the chair stands there is
        nothing to stop, and while it moves every press stops it."""
        if self.model.state == RUNNING:
            return []
        if self.model.state == LATCHED:
            return [self.resume]
        return [*self.tiles.values(), self.go]

    def _update_scanning(self) -> None:
        if self.model.state == RUNNING or not self.isVisible():
            self.scanner.stop()
            if self.model.state == RUNNING:
                self.scanner.move_to(None)
            return
        if self.access.mode != "mouse" or self.scanner.current is not None:
            self.scanner.refresh()
        if self.access.mode == "single-switch":
            self.scanner.start()
        else:
            self.scanner.stop()

    def showEvent(self, event: Any) -> None:
        super().showEvent(event)
        self._update_scanning()

    def hideEvent(self, event: Any) -> None:
        super().hideEvent(event)
        self.scanner.stop()

    def _on_highlight(self, widget: QWidget | None) -> None:
        for tile in self._all_tiles():
            tile.set_flag("scanned", tile is widget)
        if widget is not None and self.isVisible():
            widget.setFocus(Qt.FocusReason.OtherFocusReason)  # screen readers follow the focus

    # --- input (from OperatorInputFilter while the chair stands) -----------------------------
    def key_press(self, event: QKeyEvent) -> None:
        key = event.key()
        mods = event.modifiers()
        if key == Qt.Key.Key_U and mods & Qt.KeyboardModifier.ControlModifier and mods & Qt.KeyboardModifier.AltModifier:
            self.unlockRequested.emit()
            return
        if event.isAutoRepeat():  # a held key repeats: only its first press counts (and no hold starts anew)
            return
        if key in self.access.select:
            self.select_pressed()
        elif key in self.access.next:
            self._scan_by_hand(+1)
        elif key in (Qt.Key.Key_Backtab, Qt.Key.Key_Left, Qt.Key.Key_Up):
            self._scan_by_hand(-1)

    def key_release(self, event: QKeyEvent) -> None:
        if event.isAutoRepeat():
            return
        if event.key() in self.access.select:
            self.end_hold("key")

    def _scan_by_hand(self, delta: int) -> None:
        if self.scanner.current is None:
            self.scanner.refresh()
        else:
            self.scanner.step(delta)
        self.scanner.restart_interval()

    def select_pressed(self) -> None:
        w = self.scanner.current
        if w is None:  # the first press of a mouse user's keyboard: show where the highlight is
            self.scanner.refresh()
            return
        if w is self.resume:
            self.start_hold("key")
        elif w.isEnabled() and isinstance(w, QPushButton):
            w.click()
            self.scanner.restart_interval()

    # --- Resume: a deliberate hold ------------------------------------------------------------
    def start_hold(self, by: str) -> None:
        if self.model.state != LATCHED or self._hold_by:
            return
        self._hold_by = by
        self.scanner.paused = True
        self._hold_clock.start()
        self._hold_timer.start()
        self._hold_tick()

    def end_hold(self, by: str) -> None:
        if self._hold_by != by:
            return
        held = self._hold_clock.elapsed() / 1000.0
        self._cancel_hold()
        if held < self.access.resume_hold_s and self.model.state == LATCHED:
            self.banner.setText(f"Stopped. To go on, hold the switch on Resume for {self.access.resume_hold_s:.0f} s "
                                f"(held {held:.1f} s).")

    def _cancel_hold(self) -> None:
        self._hold_by = ""
        self._hold_timer.stop()
        self.scanner.paused = False
        self.resume.setText("Resume (hold)")

    def _hold_tick(self) -> None:
        if self.model.state != LATCHED:
            self._cancel_hold()
            return
        if self._hold_by == "dwell" and not self.resume.underMouse():
            self._cancel_hold()
            return
        held = self._hold_clock.elapsed() / 1000.0
        need = self.access.resume_hold_s
        if held >= need:
            self._cancel_hold()
            self.resumeRequested.emit()
            return
        self.resume.setText(f"Resume… {need - held:.1f} s")

    @property
    def holding(self) -> bool:
        return bool(self._hold_by)

    # --- model handlers ---------------------------------------------------------------------
    def _on_places(self, places: list[Place]) -> None:
        for tile in self.tiles.values():
            self.tile_grid.removeWidget(tile)
            tile.deleteLater()
        self.tiles = {}
        cols = 2 if len(places) <= 4 else 3
        for i, p in enumerate(places):
            tile = Tile(p.name, p.name, f"Preview the way to {p.name}")
            tile.setObjectName(f"place:{p.name}")
            tile.dwell_s = self.access.dwell_s
            tile.clicked.connect(lambda _=False, place=p: self._choose(place))
            tile.dwelled.connect(tile.click)
            self.tile_grid.addWidget(tile, i // cols, i % cols)
            self.tiles[p.name] = tile
        self.no_places.setVisible(not places)
        self._on_execution(self.model.state, self.model.reason)
        self._mark_chosen()

    def _choose(self, place: Place) -> None:
        if self.model.state != IDLE:
            return
        self.placeChosen.emit(place)

    def _on_go(self) -> None:
        if self.model.execute_allowed()[0]:
            self.goRequested.emit()

    def _mark_chosen(self) -> None:
        for name, tile in self.tiles.items():
            tile.set_flag("chosen", name == self.model.target_name)

    def _on_gate(self, allowed: bool, why: str) -> None:
        self.go.setEnabled(allowed)
        self.go.setAccessibleDescription("Drive to the previewed place" if allowed else f"Go is not possible: {why}")
        if allowed and self.model.state == IDLE and self.access.mode != "mouse":
            # the preview is good: the highlight goes to Go at once instead of scanning through every place
            self.scanner.move_to(self.go)
            self.scanner.restart_interval()
        else:
            self._update_scanning()

    def _on_preview_started(self) -> None:
        self.verdict.setText(f"{target_label(self.model)}: looking at the way…")

    def _on_preview(self, preview: Preview | None) -> None:
        if preview is None:
            self.verdict.setText("Choose a place")
            return
        text, ok = plain_verdict(target_label(self.model), preview)
        self.verdict.setText(text)
        self.verdict.setStyleSheet("color: #7dff7d;" if ok else "color: #ff8080;")
        if self.model.state == IDLE:
            self.banner.setText(f"Ready for {target_label(self.model)}: choose Go." if ok else
                                "Choose another place.")
        if ok:
            self.speaker.say(f"Preview ready: {target_label(self.model)}, {preview.result.time_s:.0f} seconds")

    def _on_execution(self, state: str, reason: str) -> None:
        running, latched = state == RUNNING, state == LATCHED
        for tile in self.tiles.values():
            tile.setEnabled(state == IDLE)
        self.resume.setVisible(latched)
        self.go.setVisible(not latched)
        if running:
            self.banner.setText(f"Moving to {target_label(self.model)}. Press any switch or key to STOP.")
        elif latched:
            self.banner.setText(f"Stopped{f': {reason}' if reason else ''}. To go on, hold the switch on Resume "
                                f"for {self.access.resume_hold_s:.0f} s.")
        elif reason == "Target reached":
            self.banner.setText(f"Arrived: {target_label(self.model)}.")
        else:
            self.banner.setText("Choose a place." if not reason or reason == "re-armed" else f"{reason}. Choose a place.")
        if state != self._last_state:
            if running:
                self.speaker.say("Going")
            elif latched:
                self.speaker.say("Stopped")
            elif reason == "Target reached":
                self.speaker.say(f"Arrived: {target_label(self.model)}")
            self._last_state = state
        if not latched and self._hold_by:
            self._cancel_hold()
        self._update_scanning()

    def interactive_widgets(self) -> list[QWidget]:
        """Every control the operator can act on (the accessibility test walks these and all children)."""
        return [w for w in self.findChildren(QWidget) if w.focusPolicy() != Qt.FocusPolicy.NoFocus]


def _is_delivery_target(obj: QObject) -> bool:
    """Key and mouse events reach a QWindow first and then the widget: act on one delivery only."""
    if isinstance(obj, QWidget):
        return True
    from .view3d import GLViewWindow

    return isinstance(obj, GLViewWindow)


PRESS_EVENTS = {QEvent.Type.KeyPress, QEvent.Type.MouseButtonPress, QEvent.Type.MouseButtonDblClick,
                QEvent.Type.TouchBegin, QEvent.Type.TabletPress, QEvent.Type.Wheel}
RELEASE_EVENTS = {QEvent.Type.KeyRelease, QEvent.Type.MouseButtonRelease, QEvent.Type.TouchEnd,
                  QEvent.Type.TabletRelease}


class OperatorInputFilter(QObject):
    """The operator screen's input, application-wide while it is shown.

    While the chair moves: every press anywhere (key, mouse button, touch, tablet, wheel) is a STOP, and is
    swallowed, so it can do nothing else. While it stands: the screen's keys are switch input (select / next),
    swallowed so that a focused button does not also act on them; mouse clicks reach the tiles as usual.
    Another window of the application (a caregiver's PIN dialog) keeps its input while the chair stands.
    """

    def __init__(self, screen: QtOperatorScreen) -> None:
        super().__init__(screen)
        self.screen = screen
        self.presses_while_moving = 0

    def eventFilter(self, obj: QObject, event: QEvent) -> bool:
        s = self.screen
        t = event.type()
        if not (t in PRESS_EVENTS or t in RELEASE_EVENTS) or not s.isVisible() or not _is_delivery_target(obj):
            return False
        if t == QEvent.Type.ShortcutOverride:
            # a key that is some action's shortcut comes first as this event, and the shortcut would take it
            # before any key press: while moving, the key is claimed (then stops as a key press); else it is
            # left to the shortcuts (the operator screen disables its window's actions)
            if s.model.state == RUNNING and s.isVisible():
                event.accept()
                s.stopRequested.emit("Stop pressed (operator)")
                return True
            return False
        if s.model.state == RUNNING:
            if t in PRESS_EVENTS:
                self.presses_while_moving += 1
                s.stopRequested.emit("Stop pressed (operator)")
            return True
        if not isinstance(obj, QWidget):
            # a 3D view's native window has its keys directly when it has the focus: the screen's own view's
            # keys are still the screen's (any other's belong to their window)
            if obj is not getattr(s.view, "view", None):
                return False
        elif obj.window() is not s.window():
            return False
        if t == QEvent.Type.KeyPress and isinstance(event, QKeyEvent):
            s.key_press(event)
            return True
        if t == QEvent.Type.KeyRelease and isinstance(event, QKeyEvent):
            s.key_release(event)
            return True
        return False
