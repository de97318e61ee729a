"""The 3D view's field of view follows the camera model chosen in the sources panel."""

from __future__ import annotations

import numpy as np
import pytest

from wcnav_app.panels import QtSourcesPanel
from wcnav_app.scene import frustum_lines
from wcnav_app.view3d import QtView3D


def _spread_deg(lines: np.ndarray, mount_x: float) -> float:
    """The widest bearing of the drawn view's points from the camera, seen from above [deg]."""
    return float(np.degrees(np.max(np.abs(np.arctan2(lines[:, 1], lines[:, 0] - mount_x)))))


@pytest.mark.parametrize("name", ["realsense_d435", "realsense_d455"])
def test_the_drawn_field_of_view_follows_the_chosen_model(view: QtView3D, qtbot, name: str) -> None:
    model = view.model
    panel = QtSourcesPanel(model, {})
    qtbot.addWidget(panel)
    kinect = np.array(view.fov.pos, copy=True)
    assert np.allclose(kinect, frustum_lines(model.params, 0.0, 0.0, 0.0))
    i = panel.sensor_model.findData(name)
    panel.sensor_model.setCurrentIndex(i)
    panel.sensor_model.activated.emit(i)
    assert model.params.sensor.model == name
    drawn = np.asarray(view.fov.pos)
    assert np.allclose(drawn, frustum_lines(model.params, 0.0, 0.0, 0.0))
    mx = model.params.sensor.mount_x
    # 87°-wide cameras against the Kinect's 57°: the drawn view is wider
    assert _spread_deg(drawn, mx) > _spread_deg(kinect, mx) + 10.0
    # what the mount cannot see is spelled out for this camera: its own minimum range, not the Kinect's 0.5 m
    assert f"unseen: < {model.params.sensor.min_range:.1f} m" in view.info.text()
    view.render_image()  # and it draws
