"""The caregiver's places: a click on the map and a name make a place; it is saved beside the profile and
comes back in the next session; a bad places file warns and never blocks start-up."""

from __future__ import annotations

from pathlib import Path

import pytest
from PySide6.QtCore import QPoint, Qt

from wcnav_app.main import MainWindow
from wcnav_app.models import SessionModel
from wcnav_core.places import Place, load_places, save_places


def _click_map(window, qtbot, x: float, y: float) -> None:
    pos = window.map.view_to_widget(x, y)
    qtbot.mouseClick(window.map.viewport(), Qt.MouseButton.LeftButton, pos=QPoint(round(pos.x()), round(pos.y())))


def test_a_click_and_a_name_make_a_saved_place(window, qtbot, isolated_settings: Path) -> None:
    _click_map(window, qtbot, 1.5, -1.0)
    panel = window.places_panel
    qtbot.keyClicks(panel.name, "Kitchen")
    qtbot.mouseClick(panel.add_btn, Qt.MouseButton.LeftButton)
    [place] = window.model.places
    assert place.name == "Kitchen"
    assert (place.x, place.y) == pytest.approx((1.5, -1.0), abs=0.05)
    assert panel.list.count() == 1 and panel.name.text() == ""
    saved, frame = load_places(isolated_settings / "places.toml")
    assert saved == [place]
    assert frame == "scenario gui-test-corridor"
    assert len(window.map.place_labels) == 1  # the caregiver sees it on the map


def test_here_is_the_chairs_pose_and_a_place_can_be_chosen_and_removed(window, qtbot) -> None:
    panel = window.places_panel
    qtbot.keyClicks(panel.name, "Door")
    qtbot.mouseClick(panel.here_btn, Qt.MouseButton.LeftButton)
    [door] = window.model.places
    assert (door.x, door.y, door.heading_deg) == (0.0, 0.0, 0.0)  # the world's start: no execution yet
    window.model.set_target(1.0, 1.0)
    panel.list.setCurrentRow(0)
    panel._on_activated(panel.list.item(0))
    assert window.model.target == (0.0, 0.0) and window.model.target_name == "Door"
    qtbot.mouseClick(panel.remove_btn, Qt.MouseButton.LeftButton)
    assert window.model.places == []


def test_a_place_without_a_name_or_with_a_taken_name_is_refused(window, qtbot) -> None:
    panel = window.places_panel
    messages: list[str] = []
    window.model.message.connect(messages.append)
    assert not panel.add_at_target()
    assert "name" in messages[-1]
    qtbot.keyClicks(panel.name, "Bed")
    assert panel.add_at_target()
    window.model.set_target(1.0, 1.5)
    qtbot.keyClicks(panel.name, "bed")  # the same place, moved: still one place
    assert panel.add_at_target()
    assert [(p.name, p.x, p.y) for p in window.model.places] == [("bed", 1.0, 1.5)]


def test_places_go_with_the_profile(window, qtbot, tmp_path: Path, isolated_settings: Path, world_file: Path) -> None:
    profile = tmp_path / "alice.toml"
    assert window.save_profile(str(profile))
    qtbot.keyClicks(window.places_panel.name, "Kitchen")
    window.places_panel.add_at_target()
    assert load_places(tmp_path / "alice.places.toml")[0][0].name == "Kitchen"
    other = MainWindow(SessionModel(), settings_dir=isolated_settings, with_3d=False, scenarios={}, realtime=0.0)
    qtbot.addWidget(other)
    assert other.load_scenario(str(world_file))
    assert other.load_profile(str(profile))
    assert [p.name for p in other.model.places] == ["Kitchen"]


def test_a_bad_places_file_warns_and_is_kept(window, qtbot, isolated_settings: Path) -> None:
    path = isolated_settings / "places.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("version = 1\n[[place]]\nname = 'A'\n", encoding="utf-8")
    assert not window.load_places()
    msg = window.statusBar().currentMessage()
    assert "Places not loaded" in msg and "x: missing" in msg and "\n" not in msg
    assert window.model.places == []
    assert path.read_text(encoding="utf-8").endswith("name = 'A'\n")  # untouched
    qtbot.keyClicks(window.places_panel.name, "Bed")
    window.places_panel.add_at_target()
    assert (isolated_settings / "places.toml.bad").read_text(encoding="utf-8").endswith("name = 'A'\n")
    assert [p.name for p in load_places(path)[0]] == ["Bed"]


def test_the_gui_starts_with_the_saved_places(qapp, tmp_path: Path, world_file: Path, isolated_settings: Path) -> None:
    from wcnav_app.main import gui_main
    from wcnav_core.config import Params

    save_places([Place("Kitchen", 2.0, 0.0)], isolated_settings / "places.toml")
    out = tmp_path / "shot.png"
    assert gui_main(str(world_file), False, str(out), Params(), settings_dir=isolated_settings) == 0
    (isolated_settings / "places.toml").write_text("garbage [", encoding="utf-8")
    assert gui_main(str(world_file), False, str(out), Params(), settings_dir=isolated_settings) == 0


def test_the_start_pose_is_typed_or_set_on_the_map_with_a_drag(window, qtbot) -> None:
    import math

    from wcnav_app.models import Preview
    from wcnav_core.sim.result import SimResult

    m = window.model
    r = SimResult("w", outcome="reached", time_s=1.0)
    m.set_preview(Preview(r, m.fingerprint()))
    assert m.execute_allowed()[0]
    window.start_panel.y.setValue(-0.5)
    assert (m.scenario.start.x, m.scenario.start.y) == (0.0, -0.5)
    assert not m.execute_allowed()[0]  # a preview from the old start does not hold
    window.start_panel.x.setValue(1.2)
    messages: list[str] = []
    m.message.connect(messages.append)
    window.start_panel.y.setValue(1.4)  # inside the box at (1.2, 1.4): refused, the last pose holds
    assert (m.scenario.start.x, m.scenario.start.y) == (1.2, -0.5)
    assert window.start_panel.y.value() == -0.5
    assert "Start pose refused" in messages[-1] and "touches" in messages[-1]
    # on the map: press where the chair stands, drag the way it faces (here: +y, 90°)
    qtbot.mouseClick(window.start_panel.pick, Qt.MouseButton.LeftButton)
    assert window.map.start_mode
    a, b = window.map.view_to_widget(-0.5, -1.0), window.map.view_to_widget(-0.5, 0.0)
    vp = window.map.viewport()
    target_before = m.target
    qtbot.mousePress(vp, Qt.MouseButton.LeftButton, pos=QPoint(round(a.x()), round(a.y())))
    qtbot.mouseMove(vp, QPoint(round(b.x()), round(b.y())))
    qtbot.mouseRelease(vp, Qt.MouseButton.LeftButton, pos=QPoint(round(b.x()), round(b.y())))
    s = m.scenario.start
    assert (s.x, s.y) == pytest.approx((-0.5, -1.0), abs=0.05)
    assert math.degrees(s.heading) == pytest.approx(90.0, abs=3.0)
    assert m.target == target_before  # setting the start is not a target click
    assert not window.map.start_mode and not window.start_panel.pick.isChecked()
    qtbot.keyClicks(window.places_panel.name, "Start")
    window.places_panel.add_here()  # "here" is the new start
    assert m.places[-1].heading_deg == pytest.approx(round(math.degrees(s.heading), 1))


def _wall_plan(tmp_path: Path) -> Path:
    """A plan of the corridor world (x -1.5..3.5, y -2..2 at 0.1 m) with a wall right across it at x = 1.3-1.6.
    (Not nearer: with the wall 0.15 m ahead of its front and the floor behind its start never seen, the chair
    can neither edge ahead nor turn round, and the run ends blocked before the planner has ruled out a way.)"""
    import numpy as np

    img = np.full((40, 50), 254, np.uint8)
    img[:, 28:31] = 0
    (tmp_path / "plan.pgm").write_bytes(b"P5\n50 40\n255\n" + img.tobytes())
    (tmp_path / "plan.yaml").write_text("image: plan.pgm\nresolution: 0.1\norigin: [-1.5, -2.0, 0.0]\n"
                                        "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return tmp_path / "plan.yaml"


def test_a_floor_plan_reaches_the_preview_and_sets_the_places_frame(window, qtbot, tmp_path: Path) -> None:
    assert not window.load_floor_plan(str(tmp_path / "none.yaml"))
    assert "Floor plan not loaded" in window.statusBar().currentMessage()
    fp = window.model.fingerprint()
    assert window.load_floor_plan(str(_wall_plan(tmp_path)))
    assert window.model.fingerprint() != fp  # a new plan is a new world for the gate
    assert window.map.plan_item.image is not None
    qtbot.keyClicks(window.places_panel.name, "Hall")
    window.places_panel.add_at_target()
    assert window.model.places_frame == "floor plan plan.yaml"
    # the plan's wall closes the way in the planner of the preview's child process: no route
    with qtbot.waitSignal(window.model.previewChanged, timeout=120_000, check_params_cb=lambda p: p is not None):
        window.start_preview()
    qtbot.waitUntil(lambda: window.preview_worker is None, timeout=120_000)
    assert window.model.preview.result.outcome == "no_route"
    window.model.set_floor_plan(None)
    assert window.map.plan_item.image is None
