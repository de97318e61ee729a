"""The operator's screen, driven by key events only (a switch interface sends key presses): single-switch
scanning chooses a place, the preview runs at once, Go executes in the simulated world, any press while
moving stops the chair (the next command the simulated drive receives is the stop), a short press cannot
resume, a held one can. No sleeps where a signal or a state can be awaited; the short and long presses
are made by waiting between the press and the release."""

from __future__ import annotations

from pathlib import Path

import pytest
from PySide6.QtCore import QEvent, Qt
from PySide6.QtGui import QKeyEvent
from PySide6.QtWidgets import QApplication

from wcnav_app.access import AccessSettings, pin_matches
from wcnav_app.main import MainWindow
from wcnav_app.models import IDLE, LATCHED, RUNNING, SessionModel
from wcnav_core.places import Place

PREVIEW_TIMEOUT_MS = 120_000
FINISH_TIMEOUT_MS = 60_000
SCAN = AccessSettings(mode="single-switch", scan_interval_s=0.3, resume_hold_s=1.0)


def _operator(qtbot, world_file: Path, settings_dir: Path, access: AccessSettings = SCAN,
              realtime: float = 0.0) -> MainWindow:
    w = MainWindow(SessionModel(), settings_dir=settings_dir, with_3d=False, scenarios={}, realtime=realtime,
                   access=access)
    qtbot.addWidget(w)
    assert w.load_scenario(str(world_file))
    w.persist = False
    w.model.set_places([Place("Door", -1.0, 1.0), Place("Kitchen", 2.0, 0.0)])
    w.set_operator_mode(True, fullscreen=False)
    w.resize(1280, 800)
    w.show()
    qtbot.waitExposed(w)
    return w


def _press(qtbot, w: MainWindow, key: Qt.Key = Qt.Key.Key_Space) -> None:
    qtbot.keyPress(QApplication.focusWidget() or w.operator, key)


def _release(qtbot, w: MainWindow, key: Qt.Key = Qt.Key.Key_Space) -> None:
    qtbot.keyRelease(QApplication.focusWidget() or w.operator, key)


def _switch(qtbot, w: MainWindow) -> None:
    _press(qtbot, w)
    _release(qtbot, w)


def _select_by_scanning(qtbot, w: MainWindow, tile) -> None:
    """Wait until the scan's highlight rests on ``tile``, then press the switch (nothing runs in between:
    the scan cannot move on between the wait's end and the press)."""
    qtbot.waitUntil(lambda: w.operator.scanner.current is tile, timeout=10_000)
    _switch(qtbot, w)


def _preview_by_scanning(qtbot, w: MainWindow) -> None:
    op = w.operator
    assert op.scanner.scanning and op.scanner.current is op.tiles["Door"]  # the scan starts at the first tile
    _select_by_scanning(qtbot, w, op.tiles["Kitchen"])  # the highlight stepped on to the second one
    assert w.model.target == (2.0, 0.0) and w.model.target_name == "Kitchen"
    assert w.preview_worker is not None  # the preview started at once
    qtbot.waitUntil(lambda: w.model.preview is not None and w.preview_worker is None, timeout=PREVIEW_TIMEOUT_MS)
    assert w.model.preview.safe
    assert op.verdict.text().startswith("Kitchen: ") and "nothing in the way" in op.verdict.text()
    assert op.go.isEnabled()
    assert op.scanner.current is op.go  # a good preview moves the highlight to Go


def test_scanning_chooses_a_place_previews_it_and_go_reaches_it(qtbot, world_file, isolated_settings) -> None:
    w = _operator(qtbot, world_file, isolated_settings)
    _preview_by_scanning(qtbot, w)
    _select_by_scanning(qtbot, w, w.operator.go)
    assert w.model.state == RUNNING and w.exec_worker is not None
    assert not w.operator.scanner.scanning  # no scan while the chair moves
    qtbot.waitUntil(lambda: w.model.state != RUNNING, timeout=PREVIEW_TIMEOUT_MS)
    assert w.model.state == IDLE and w.model.reason == "Target reached"
    qtbot.waitUntil(lambda: w.exec_worker is None, timeout=FINISH_TIMEOUT_MS)
    assert "Arrived: Kitchen" in w.operator.banner.text()
    assert w.operator.scanner.scanning  # standing again: the scan goes on


def _moving(qtbot, w: MainWindow):
    _preview_by_scanning(qtbot, w)
    _select_by_scanning(qtbot, w, w.operator.go)
    worker = w.exec_worker
    qtbot.waitUntil(lambda: len(worker.commands) >= 5 and any(v > 0 for v, _, _ in worker.commands),
                    timeout=PREVIEW_TIMEOUT_MS)
    assert w.model.state == RUNNING
    return worker


def _assert_the_next_command_was_a_stop(qtbot, w: MainWindow, worker) -> None:
    qtbot.waitUntil(lambda: w.exec_worker is None, timeout=FINISH_TIMEOUT_MS)
    commands = list(worker.commands)
    k = worker.ticks_at_stop  # the drive loop's tick under way when the key went down
    assert k is not None and k >= 5
    # ticks 1..k began before the press; the one command after them is the stop, and nothing follows it
    assert len(commands) == k + 1, (len(commands), k)
    assert commands[-1] == (0.0, 0.0, "STOP")
    assert any(abs(v_l) + abs(v_r) > 0 for v_l, v_r, _ in commands[:k])  # it was moving


@pytest.mark.parametrize("key", [Qt.Key.Key_A, Qt.Key.Key_Space, Qt.Key.Key_F5])
def test_any_key_while_moving_stops_the_chair(qtbot, world_file, isolated_settings, key) -> None:
    w = _operator(qtbot, world_file, isolated_settings, realtime=1.0)  # paced: still moving at the press
    worker = _moving(qtbot, w)
    _press(qtbot, w, key)
    assert w.model.state == LATCHED  # at once, on the GUI's side too
    _release(qtbot, w, key)
    _assert_the_next_command_was_a_stop(qtbot, w, worker)
    assert w.operator.resume.isVisible() and not w.operator.go.isVisible()
    assert not w.operator.go.isEnabled()


def test_a_click_anywhere_while_moving_stops_the_chair(qtbot, world_file, isolated_settings) -> None:
    w = _operator(qtbot, world_file, isolated_settings, realtime=1.0)
    worker = _moving(qtbot, w)
    qtbot.mouseClick(w.operator.verdict, Qt.MouseButton.LeftButton)  # not even a button
    assert w.model.state == LATCHED
    _assert_the_next_command_was_a_stop(qtbot, w, worker)


def test_a_short_press_cannot_resume_and_a_held_one_can(qtbot, world_file, isolated_settings) -> None:
    w = _operator(qtbot, world_file, isolated_settings, realtime=1.0)
    op = w.operator
    _moving(qtbot, w)
    # the stop's own key, held on and repeating, is not a resume: only a press that begins after the stop
    _press(qtbot, w, Qt.Key.Key_Space)
    assert w.model.state == LATCHED
    for _ in range(4):
        qtbot.wait(400)  # longer than the hold, in all (1 s)
        target = QApplication.focusWidget() or op
        for kind in (QEvent.Type.KeyRelease, QEvent.Type.KeyPress):
            QApplication.sendEvent(target, QKeyEvent(kind, Qt.Key.Key_Space, Qt.KeyboardModifier.NoModifier, " ", True))
    _release(qtbot, w, Qt.Key.Key_Space)
    qtbot.waitUntil(lambda: w.exec_worker is None, timeout=FINISH_TIMEOUT_MS)
    assert w.model.state == LATCHED
    assert op.scanner.items() == [op.resume] and op.scanner.current is op.resume
    # a stray short press on Resume: nothing moves, the screen says how
    _press(qtbot, w)
    assert op.holding
    qtbot.wait(200)
    _release(qtbot, w)
    assert w.model.state == LATCHED and not op.holding
    assert "hold the switch on Resume" in op.banner.text()
    assert not op.go.isEnabled()
    # a press held past the hold time re-arms, and previews anew before Go can be chosen
    _press(qtbot, w)
    qtbot.waitUntil(lambda: w.model.state == IDLE, timeout=10_000)
    _release(qtbot, w)
    assert w.model.preview is None and not op.go.isEnabled()
    assert w.preview_worker is not None
    qtbot.waitUntil(lambda: w.model.preview is not None and w.preview_worker is None, timeout=PREVIEW_TIMEOUT_MS)
    assert op.go.isEnabled()


def test_two_switches_move_and_select(qtbot, world_file, isolated_settings) -> None:
    access = AccessSettings(mode="two-switch", next_keys="1", select_keys="2")
    w = _operator(qtbot, world_file, isolated_settings, access)
    op = w.operator
    assert not op.scanner.scanning  # no automatic scan with two switches
    assert op.scanner.current is op.tiles["Door"]
    _press(qtbot, w, Qt.Key.Key_Space)  # not one of this user's keys: nothing happens
    assert w.preview_worker is None
    _press(qtbot, w, Qt.Key.Key_1)
    assert op.scanner.current is op.tiles["Kitchen"]
    _press(qtbot, w, Qt.Key.Key_2)
    assert w.model.target_name == "Kitchen" and w.preview_worker is not None
    w.cancel_preview()
    qtbot.waitUntil(lambda: w.preview_worker is None, timeout=PREVIEW_TIMEOUT_MS)


def test_the_mouse_chooses_a_tile_and_holds_resume(qtbot, world_file, isolated_settings) -> None:
    w = _operator(qtbot, world_file, isolated_settings, AccessSettings(mode="mouse", resume_hold_s=1.0))
    op = w.operator
    assert op.scanner.current is None  # no highlight for a mouse user
    qtbot.mouseClick(op.tiles["Kitchen"], Qt.MouseButton.LeftButton)
    assert w.model.target_name == "Kitchen"
    qtbot.mouseClick(op.stop_btn, Qt.MouseButton.LeftButton)  # STOP while standing: stopped, needs Resume
    assert w.model.state == LATCHED
    qtbot.waitUntil(lambda: w.preview_worker is None, timeout=PREVIEW_TIMEOUT_MS)
    qtbot.mouseClick(op.resume, Qt.MouseButton.LeftButton)  # a click is a short press
    assert w.model.state == LATCHED
    qtbot.mousePress(op.resume, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: w.model.state == IDLE, timeout=10_000)
    qtbot.mouseRelease(op.resume, Qt.MouseButton.LeftButton)
    w.cancel_preview()
    qtbot.waitUntil(lambda: w.preview_worker is None, timeout=PREVIEW_TIMEOUT_MS)


def test_choosing_another_place_during_a_preview_previews_that_one(qtbot, world_file, isolated_settings) -> None:
    w = _operator(qtbot, world_file, isolated_settings, AccessSettings(mode="mouse"))
    op = w.operator
    qtbot.mouseClick(op.tiles["Door"], Qt.MouseButton.LeftButton)
    first = w.preview_worker
    assert first is not None
    qtbot.mouseClick(op.tiles["Kitchen"], Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: w.model.preview is not None and w.preview_worker is None, timeout=PREVIEW_TIMEOUT_MS)
    assert w.model.preview.fingerprint.target == (2.0, 0.0)
    assert op.verdict.text().startswith("Kitchen")


def test_every_interactive_widget_has_an_accessible_name(qtbot, world_file, isolated_settings) -> None:
    w = _operator(qtbot, world_file, isolated_settings)
    widgets = w.operator.interactive_widgets()
    assert {w.operator.go, w.operator.resume, w.operator.stop_btn, *w.operator.tiles.values()} <= set(widgets)
    missing = [f"{type(x).__name__} {x.objectName()!r}" for x in widgets if not x.accessibleName().strip()]
    assert not missing, missing
    assert all(t.accessibleDescription() for t in (w.operator.go, w.operator.resume, w.operator.stop_btn))


def test_the_lock_hides_the_settings_and_the_pin_unlocks(qtbot, window) -> None:
    window.set_pin("4321")
    window.set_operator_mode(True, fullscreen=False)
    assert not window.setup_dock.isVisible() and not window.menuBar().isVisible()
    assert window.operator.isVisible()
    assert not window.unlock("1234") and window.operator_mode
    assert window.unlock("4321") and not window.operator_mode
    assert window.setup_dock.isVisible()


def test_the_lock_and_the_access_settings_are_kept(qtbot, window, isolated_settings) -> None:
    from wcnav_app.settings import AppSettings

    window.set_pin("99")
    window.operator.apply_access(AccessSettings(mode="two-switch", scan_interval_s=2.0))
    window.set_operator_mode(True, fullscreen=False)
    window.close()
    s = AppSettings.load(isolated_settings)
    assert s.locked and s.access.mode == "two-switch" and s.access.scan_interval_s == 2.0
    assert s.lock_pin != "99" and pin_matches("99", s.lock_pin) and not pin_matches("98", s.lock_pin)


def test_bad_access_settings_fall_back_one_by_one(isolated_settings) -> None:
    s, bad = AccessSettings.from_strings({"mode": "telepathy", "scan_interval_s": "0.01", "dwell_s": "1.0",
                                          "select_keys": "Space", "next_keys": "NoSuchKey"})
    assert s.mode == "single-switch" and s.scan_interval_s == 1.5 and s.dwell_s == 1.0
    assert s.next_keys == AccessSettings().next_keys
    assert "mode" in bad and "scan_interval_s" in bad and "NoSuchKey" in bad


def test_speech_is_off_by_default_and_silent_without_an_engine(qtbot, world_file, isolated_settings) -> None:
    w = _operator(qtbot, world_file, isolated_settings, AccessSettings(mode="mouse", speak=True))
    sp = w.operator.speaker
    assert AccessSettings().speak is False
    # whatever this machine has (an engine or not), the screen works and says what it would speak
    qtbot.mouseClick(w.operator.stop_btn, Qt.MouseButton.LeftButton)
    assert sp.spoken[-1] == "Stopped"
    assert sp.available or sp.unavailable


def test_every_control_of_the_caregivers_window_has_an_accessible_name(window) -> None:
    from PySide6.QtWidgets import QWidget

    controls = [w for w in window.findChildren(QWidget) if w.focusPolicy() != Qt.FocusPolicy.NoFocus]
    assert len(controls) > 60  # every parameter field, the panels, the run controls
    missing = [f"{type(x).__name__} {x.objectName()!r}" for x in controls if not x.accessibleName().strip()]
    assert not missing, missing
    assert window.params_panel.fields["wheelchair.width"].editor.accessibleName() == "Wheelchair width in m"
    assert window.execute_btn.accessibleDescription()


def test_a_shortcut_key_while_moving_stops_the_chair_too(qtbot, world_file, isolated_settings) -> None:
    """Ctrl+S is the caregiver's 'Save profile': on the operator's screen it opens nothing, and while the
    chair moves it stops it like any key."""
    w = _operator(qtbot, world_file, isolated_settings, realtime=1.0)
    assert not any(a.isEnabled() for m in w.menuBar().actions() if m.menu() for a in m.menu().actions())
    worker = _moving(qtbot, w)
    qtbot.keyPress(QApplication.focusWidget() or w.operator, Qt.Key.Key_S, Qt.KeyboardModifier.ControlModifier)
    assert w.model.state == LATCHED
    _assert_the_next_command_was_a_stop(qtbot, w, worker)


def test_a_head_pointer_dwell_clicks_a_tile(qtbot, world_file, isolated_settings) -> None:
    from PySide6.QtCore import QPointF
    from PySide6.QtGui import QEnterEvent

    w = _operator(qtbot, world_file, isolated_settings, AccessSettings(mode="mouse", dwell_s=0.5))
    tile = w.operator.tiles["Kitchen"]
    centre = QPointF(tile.rect().center())
    QApplication.sendEvent(tile, QEnterEvent(centre, centre, QPointF(tile.mapToGlobal(tile.rect().center()))))
    assert w.preview_worker is None  # not at once: only after resting there
    qtbot.waitUntil(lambda: w.model.target_name == "Kitchen", timeout=5_000)
    assert w.preview_worker is not None
    w.cancel_preview()
    qtbot.waitUntil(lambda: w.preview_worker is None, timeout=PREVIEW_TIMEOUT_MS)
    # resting on STOP stops (a pointer that cannot click has this way, while moving too)
    stop = w.operator.stop_btn
    centre = QPointF(stop.rect().center())
    QApplication.sendEvent(stop, QEnterEvent(centre, centre, QPointF(stop.mapToGlobal(stop.rect().center()))))
    assert w.model.state == IDLE
    qtbot.waitUntil(lambda: w.model.state == LATCHED, timeout=5_000)
