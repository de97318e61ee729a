"""The main window offscreen: map clicks, typed targets, profiles, settings, the Stop keys."""

from __future__ import annotations

from pathlib import Path

import pytest
from PySide6.QtCore import QPoint, Qt
from PySide6.QtWidgets import QDockWidget

from wcnav_app.main import MainWindow
from wcnav_app.models import LATCHED, SessionModel
from wcnav_app.settings import AppSettings
from wcnav_core.config import Params


def test_clicking_the_map_sets_the_target(window, qtbot) -> None:
    pos = window.map.view_to_widget(1.5, -1.0)
    with qtbot.waitSignal(window.model.targetChanged) as sig:
        qtbot.mouseClick(window.map.viewport(), Qt.MouseButton.LeftButton, pos=QPoint(round(pos.x()), round(pos.y())))
    x, y = sig.args
    assert x == pytest.approx(1.5, abs=0.05) and y == pytest.approx(-1.0, abs=0.05)
    # the typed fields follow the click
    assert window.target_panel.x.value() == pytest.approx(x)
    assert window.target_panel.y.value() == pytest.approx(y)


def test_typing_the_target(window, qtbot) -> None:
    with qtbot.waitSignal(window.model.targetChanged):
        window.target_panel.x.setValue(1.25)
    assert window.model.target[0] == 1.25


def test_the_world_sets_the_target_and_the_overrides(window) -> None:
    assert window.model.target == (2.0, 0.0)
    assert window.model.scenario.name == "gui-test-corridor"


def test_a_bad_world_is_a_message_not_a_crash(window, tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[start]\nx = 'left'\n", encoding="utf-8")
    before = window.model.scenario
    assert not window.load_scenario(str(bad))
    assert window.model.scenario is before
    assert "Cannot load scenario" in window.statusBar().currentMessage()


def test_profile_round_trip(window, tmp_path: Path) -> None:
    p = tmp_path / "mine.toml"
    field = window.params_panel.fields["wheelchair.max_wheel_speed"]
    field.editor.setText("0.8")
    field.editor.editingFinished.emit()
    window.params_panel._on_committed("dvz", "law", "paper")
    edited = window.model.params
    assert edited.wheelchair.max_wheel_speed == 0.8
    assert window.save_profile(str(p))
    window.model.set_params(Params())
    assert window.load_profile(str(p))
    assert window.model.params == edited
    assert window.params_panel.fields["wheelchair.max_wheel_speed"].editor.text() == "0.8"


def test_a_bad_profile_keeps_the_parameters(window, tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("version = 1\n[wheelchair]\nmax_wheel_speed = 9.0\n", encoding="utf-8")
    before = window.model.params
    assert not window.load_profile(str(p))
    assert window.model.params == before
    assert "max_wheel_speed" in window.statusBar().currentMessage()


def test_esc_stops_and_latches(window, qtbot) -> None:
    with qtbot.waitSignal(window.model.executionChanged):
        qtbot.keyClick(window.map, Qt.Key.Key_Escape)
    assert window.model.state == LATCHED
    assert window.rearm_btn.isEnabled()
    assert window.stop_btn.isEnabled()
    qtbot.mouseClick(window.rearm_btn, Qt.MouseButton.LeftButton)
    assert window.model.state != LATCHED


def test_space_stops_but_still_types_in_a_field(window, qtbot) -> None:
    edit = window.params_panel.fields["wheelchair.width"].editor
    edit.setFocus()
    qtbot.keyClick(edit, Qt.Key.Key_Space)
    assert window.model.state != LATCHED  # typing a space while idle is not a stop
    window.map.setFocus()
    qtbot.keyClick(window.map, Qt.Key.Key_Space)
    assert window.model.state == LATCHED


def test_settings_are_kept_between_sessions(qtbot, world_file: Path, isolated_settings: Path, tmp_path) -> None:
    w = MainWindow(SessionModel(), settings_dir=isolated_settings, with_3d=False, scenarios={})
    qtbot.addWidget(w)
    w.load_scenario(str(world_file))
    w.resize(800, 520)
    w.model.profile_path = str(tmp_path / "p.toml")
    w.show()
    w.findChild(QDockWidget, "setup_dock").hide()
    w.close()
    s = AppSettings.load(isolated_settings)
    assert s.warning == ""
    assert s.last_scenario == str(world_file)
    assert s.last_profile == str(tmp_path / "p.toml")
    w2 = MainWindow(SessionModel(), settings_dir=isolated_settings, with_3d=False, scenarios={})
    qtbot.addWidget(w2)
    w2.apply_settings(s)
    w2.show()
    assert w2.height() == 520
    assert not w2.findChild(QDockWidget, "setup_dock").isVisible()  # the layout came back


@pytest.mark.parametrize(
    "content",
    [b"\x00\xff\xfe garbage\n[window]\ngeometry=12\n", b"version=7\n", b"version=1\n[window]\ngeometry=oops\n"],
    ids=["garbage", "future-version", "bad-geometry"],
)
def test_a_broken_settings_file_warns_and_starts(qtbot, isolated_settings: Path, content: bytes) -> None:
    isolated_settings.mkdir(parents=True)
    AppSettings.path(isolated_settings).write_bytes(content)
    s = AppSettings.load(isolated_settings)
    assert "settings ignored" in s.warning
    assert s.geometry.isEmpty() and s.last_scenario == ""
    w = MainWindow(SessionModel(), settings_dir=isolated_settings, with_3d=False, scenarios={})
    qtbot.addWidget(w)
    w.apply_settings(s)
    assert "settings ignored" in w.statusBar().currentMessage()


def test_a_real_drive_with_a_simulated_sensor_needs_the_bench_test_box(window, qtbot) -> None:
    from wcnav_app.main import blind_drive_reason

    assert blind_drive_reason("sim:paper-static", "bridge:/dev/ttyUSB0")
    assert blind_drive_reason("replay:/data/rec", "whill:/dev/ttyUSB0")
    assert blind_drive_reason("freenect", "bridge:/dev/ttyUSB0") == ""
    assert blind_drive_reason("sim:paper-static", "sim") == ""
    # in the window: a preview in the simulated world does not let a real drive run blind
    window.sources.drive.setCurrentIndex(window.sources.drive.findData("bridge"))
    window.sources.port.setCurrentText("/dev/ttyUSB-test")
    assert window.model.drive_spec == "bridge:/dev/ttyUSB-test"
    with qtbot.waitSignal(window.model.previewChanged, timeout=120_000, check_params_cb=lambda p: p is not None):
        window.start_preview()
    assert window.execute_btn.isEnabled()  # the preview itself was fine
    assert window.execute() is None
    assert "bench test" in window.statusBar().currentMessage()
    assert window.model.state != "running"
