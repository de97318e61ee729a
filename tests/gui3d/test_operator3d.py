"""The operator's screen with its own 3D view (a second GL view over the same model, under Xvfb)."""

from __future__ import annotations

from conftest import SMALL_WORLD
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QApplication

from wcnav_app.access import AccessSettings
from wcnav_app.main import MainWindow
from wcnav_app.models import SessionModel
from wcnav_core.places import Place


def test_the_operator_screen_has_its_own_3d_view_and_names_everything(qtbot, isolated_settings) -> None:
    w = MainWindow(SessionModel(), settings_dir=isolated_settings, with_3d=True, scenarios={}, realtime=0.0,
                   access=AccessSettings(mode="two-switch"))
    qtbot.addWidget(w)
    w.persist = False
    assert w.load_scenario(str(SMALL_WORLD))
    w.model.set_places([Place("Door", -1.0, 1.0), Place("Kitchen", 2.0, 0.0)])
    w.set_operator_mode(True, fullscreen=False)
    w.resize(1280, 800)
    w.show()
    qtbot.waitExposed(w)
    assert w.operator_view is not None and w.operator_view is not w.view3d
    assert w._views3d() == [w.operator_view]  # the shown one gets the live cloud
    assert w.operator_view.container.isVisible() and not w.operator_view.top_btn.isVisible()
    missing = [type(x).__name__ for x in w.operator.interactive_widgets() if not x.accessibleName().strip()]
    assert not missing, missing
    v = w.operator_view.view
    qtbot.waitUntil(lambda: v.isExposed() and v.isValid(), timeout=10_000)
    img = w.operator_view.render_image()
    assert not img.isNull() and img.width() > 200
    # a key that reaches the 3D view's own window is still the switch's
    before = w.operator.scanner.current
    QApplication.sendEvent(w.operator_view.view, _key(Qt.Key.Key_Tab))
    assert w.operator.scanner.current is not before
    w.close()


def _key(key: Qt.Key):
    from PySide6.QtCore import QEvent
    from PySide6.QtGui import QKeyEvent

    return QKeyEvent(QEvent.Type.KeyPress, key, Qt.KeyboardModifier.NoModifier)
