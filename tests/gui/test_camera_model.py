"""The camera model (sensor.model) in the 'World and hardware' panel: the simulated preview's camera."""

from __future__ import annotations

from conftest import choose

from wcnav_app.panels import QtSourcesPanel
from wcnav_core.config import SENSOR_MODELS


def test_the_camera_model_combo_lists_the_models_with_their_view(window) -> None:
    combo = window.sources.sensor_model
    assert combo.accessibleName() == "Camera model"
    assert [combo.itemData(i) for i in range(combo.count())] == list(SENSOR_MODELS)
    labels = [combo.itemText(i) for i in range(combo.count())]
    assert labels == ["Kinect v1 (57° x 44°, 0.5-4 m)", "RealSense D435 (89° x 58°, 0.2-3 m)",
                      "RealSense D455 (89° x 58°, 0.35-6 m)"]
    assert combo.currentData() == window.model.params.sensor.model == "kinect_v1"
    # and the RealSense is a sensor to run on
    assert window.sources.sensor.findData("realsense") >= 0


def test_a_chosen_model_reaches_the_previews_params(window, qtbot) -> None:
    combo = window.sources.sensor_model
    with qtbot.waitSignal(window.model.paramsChanged):
        choose(combo, "realsense_d435")
    s = window.model.params.sensor
    d435 = SENSOR_MODELS["realsense_d435"]
    assert (s.model, s.width_px, s.fx, s.min_range, s.max_range) == (
        "realsense_d435", d435.width_px, d435.fx, d435.min_range, d435.max_range)
    # the generated Sensor tab shows the same
    assert window.params_panel.fields["sensor.model"].editor.currentText() == "realsense_d435"
    with qtbot.waitSignal(window.model.previewChanged, timeout=120_000, check_params_cb=lambda p: p is not None):
        worker = window.start_preview()
    assert worker is not None and worker.spec.params.sensor == s
    # a model set elsewhere (a profile, the Sensor tab) shows in the combo
    window.params_panel.fields["sensor.model"].editor.setCurrentText("realsense_d455")
    assert combo.currentData() == "realsense_d455"


def test_the_panel_alone_sets_and_follows_the_model(qtbot) -> None:
    from wcnav_app.models import SessionModel

    model = SessionModel()
    panel = QtSourcesPanel(model, {})
    qtbot.addWidget(panel)
    choose(panel.sensor_model, "realsense_d455")
    assert model.params.sensor.max_range == SENSOR_MODELS["realsense_d455"].max_range
    model.set_params(model.params.with_value("sensor.model", "kinect_v1"))
    assert panel.sensor_model.currentData() == "kinect_v1"


def test_a_live_realsense_with_a_real_drive_needs_no_bench_test_but_its_recording_does() -> None:
    from wcnav_app.main import blind_drive_reason

    assert blind_drive_reason("realsense", "bridge:/dev/ttyUSB0") == ""
    assert blind_drive_reason("realsense:/data/rec.db3", "bridge:/dev/ttyUSB0")
