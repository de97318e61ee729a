"""The generated parameter panels: every field, with its unit and tooltip; bad values refused."""

from __future__ import annotations

from dataclasses import fields

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QCheckBox, QComboBox, QLineEdit

from wcnav_app.models import SessionModel
from wcnav_app.panels import QtParamsPanel
from wcnav_core.config import SECTIONS, Params, field_info


def _panel(qtbot) -> tuple[SessionModel, QtParamsPanel]:
    model = SessionModel()
    panel = QtParamsPanel(model)
    qtbot.addWidget(panel)
    return model, panel


def _type(qtbot, edit: QLineEdit, text: str) -> None:
    edit.setFocus()
    edit.selectAll()
    edit.clear()
    qtbot.keyClicks(edit, text)
    qtbot.keyClick(edit, Qt.Key.Key_Return)


def test_every_field_has_an_editor_with_unit_and_tooltip(qtbot) -> None:
    _, panel = _panel(qtbot)
    expected = {f"{name}.{f.name}" for name, cls in SECTIONS.items() for f in fields(cls)}
    assert set(panel.fields) == expected
    for dotted, widget in panel.fields.items():
        section, key = dotted.split(".")
        info = field_info(section, key)
        assert widget.unit_label.text() == (info["unit"] or "")
        tip = widget.editor.toolTip()
        assert info["doc"] in tip
        if info.get("hi") is not None:
            assert f"{info['hi']:g}" in tip  # the range is in the tooltip


def test_editors_match_the_field_types(qtbot) -> None:
    _, panel = _panel(qtbot)
    assert isinstance(panel.fields["sensor.noise"].editor, QCheckBox)
    assert isinstance(panel.fields["dvz.law"].editor, QComboBox)
    assert isinstance(panel.fields["wheelchair.width"].editor, QLineEdit)
    assert panel.fields["dvz.c_xmin"].editor.text() == ""  # derived: shown empty with a placeholder
    assert panel.fields["dvz.c_xmin"].editor.placeholderText() == "derived"


def test_a_good_value_reaches_the_model(qtbot) -> None:
    model, panel = _panel(qtbot)
    with qtbot.waitSignal(model.paramsChanged):
        _type(qtbot, panel.fields["wheelchair.width"].editor, "0.72")
    assert model.params.wheelchair.width == 0.72
    panel.fields["sensor.noise"].editor.setChecked(False)
    assert model.params.sensor.noise is False
    panel.fields["dvz.law"].editor.setCurrentText("paper")
    assert model.params.dvz.law == "paper"


def test_out_of_range_value_is_refused(qtbot) -> None:
    model, panel = _panel(qtbot)
    before = model.params
    field = panel.fields["wheelchair.max_wheel_speed"]
    _type(qtbot, field.editor, "2.5")  # the hard cap is 1.8 m/s
    assert model.params == before
    assert "at most 1.8" in field.error
    assert "Refused" in panel.error_label.text()
    assert field.editor.styleSheet()  # shown in red


def test_cross_field_rule_is_refused(qtbot) -> None:
    model, panel = _panel(qtbot)
    before = model.params
    field = panel.fields["dvz.i_dvz_to_flc"]
    _type(qtbot, field.editor, "0.5")  # above i_flc_to_dvz: no hysteresis
    assert model.params == before
    assert "hysteresis" in field.error


def test_letters_cannot_be_typed_into_a_number(qtbot) -> None:
    model, panel = _panel(qtbot)
    edit = panel.fields["wheelchair.length"].editor
    _type(qtbot, edit, "abc")
    assert "abc" not in edit.text()
    assert model.params.wheelchair.length == Params().wheelchair.length


def test_an_error_clears_after_a_good_value(qtbot) -> None:
    model, panel = _panel(qtbot)
    field = panel.fields["wheelchair.width"]
    _type(qtbot, field.editor, "-1")
    assert field.error
    _type(qtbot, field.editor, "0.7")
    assert field.error == ""
    assert model.params.wheelchair.width == 0.7


def test_panels_follow_the_model(qtbot) -> None:
    model, panel = _panel(qtbot)
    model.set_params(Params().with_value("sensor.pitch_deg", 20.0).with_value("dvz.c_xmin", 0.4))
    assert panel.fields["sensor.pitch_deg"].editor.text() == "20"
    assert panel.fields["dvz.c_xmin"].editor.text() == "0.4"


def test_a_tuple_field_takes_comma_separated_numbers(qtbot) -> None:
    model, panel = _panel(qtbot)
    _type(qtbot, panel.fields["flc.distance_peaks"].editor, "0, 0.5, 1.5, 3, 5")
    assert model.params.flc.distance_peaks == (0.0, 0.5, 1.5, 3.0, 5.0)
    _type(qtbot, panel.fields["flc.distance_peaks"].editor, "0, 3, 1")  # wrong count and order
    assert model.params.flc.distance_peaks == (0.0, 0.5, 1.5, 3.0, 5.0)
    assert panel.fields["flc.distance_peaks"].error
