"""The planned route (issue 9) in the GUI: drawn after a preview, cleared when it goes stale, and a preview with
no route says so and keeps Execute disabled. The real simulator runs the preview (a child process)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import Qt

PREVIEW_TIMEOUT_MS = 120_000

# a small room; the target stands in a closed pen of four 0.6 m walls (the camera sees over them)
WALLED_IN = """
version = 1
name = "gui-walled-in"
duration_s = 60

[start]
x = -1.5
y = 0.0
heading_deg = 0

[target]
x = 1.5
y = 0.0

[room]
bounds = [-2.5, -2.0, 3.0, 2.0]
height = 2.5

[[obstacles]]
kind = "box"
center = [0.75, 0.0, 0.3]
size = [0.1, 1.6, 0.6]

[[obstacles]]
kind = "box"
center = [2.25, 0.0, 0.3]
size = [0.1, 1.6, 0.6]

[[obstacles]]
kind = "box"
center = [1.5, 0.75, 0.3]
size = [1.6, 0.1, 0.6]

[[obstacles]]
kind = "box"
center = [1.5, -0.75, 0.3]
size = [1.6, 0.1, 0.6]
"""


def _preview(window, qtbot) -> None:
    with qtbot.waitSignal(window.model.previewChanged, timeout=PREVIEW_TIMEOUT_MS,
                          check_params_cb=lambda p: p is not None):
        qtbot.mouseClick(window.preview_btn, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: window.preview_worker is None, timeout=PREVIEW_TIMEOUT_MS)


def _route_on_map(window) -> np.ndarray:
    xs, ys = window.map.route_item.getData()
    if xs is None:
        return np.zeros((0, 2))
    return np.column_stack([xs, ys])


def test_the_map_draws_the_planned_route_of_the_preview(window, qtbot) -> None:
    assert window.load_scenario("paper-static")
    _preview(window, qtbot)
    r = window.model.preview.result
    assert r.reached
    assert len(r.route) >= 2  # the route came back from the preview's process with the result
    np.testing.assert_allclose(_route_on_map(window), np.asarray(r.route, dtype=float))
    assert window.map.route_item.opts["pen"].style() == Qt.PenStyle.DashLine  # a plan, not the driven path


def test_the_route_is_cleared_by_a_new_preview_and_a_new_target(window, qtbot) -> None:
    _preview(window, qtbot)
    assert len(window.model.preview.result.route) >= 2
    assert len(_route_on_map(window)) >= 2
    window.target_panel.y.setValue(window.model.target[1] + 0.2)
    assert len(_route_on_map(window)) == 0  # stale: it led to the old target
    _preview(window, qtbot)
    assert len(_route_on_map(window)) >= 2
    with qtbot.waitSignal(window.model.previewStarted):
        w = window.start_preview()
    assert w is not None
    assert len(_route_on_map(window)) == 0  # the new preview's route, or none, comes with its result
    cancelled: list[bool] = []
    w.cancelled.connect(lambda: cancelled.append(True))  # from the worker's thread: collected, then polled
    window.cancel_preview()
    qtbot.waitUntil(lambda: window.preview_worker is None and bool(cancelled), timeout=PREVIEW_TIMEOUT_MS)
    # cancelled: the last preview still holds, so its route and its verdict are shown again
    np.testing.assert_allclose(_route_on_map(window), np.asarray(window.model.preview.result.route, dtype=float))
    assert "reached the target" in window.verdict.text()


def test_a_walled_in_target_is_no_route_and_execute_stays_disabled(window, qtbot, tmp_path: Path) -> None:
    world = tmp_path / "walled_in.toml"
    world.write_text(WALLED_IN, encoding="utf-8")
    assert window.load_scenario(str(world))
    _preview(window, qtbot)
    r = window.model.preview.result
    assert r.outcome == "no_route", r.verdict()
    assert "no route to the target" in window.verdict.text().lower()
    assert not window.execute_btn.isEnabled()
    assert "no route to the target" in window.execute_btn.toolTip()
    assert len(_route_on_map(window)) == 0
    assert window.execute() is None  # refused even when called directly
    assert window.exec_worker is None


@pytest.mark.parametrize("route", [[], [(0.0, 0.0), (1.0, 0.5), (2.0, 0.5)]])
def test_route_points_shapes(route) -> None:
    from wcnav_app.scene import route_points

    flat = route_points(route)
    assert flat.shape == (len(route), 2)
    lifted = route_points(route, 0.05)
    assert lifted.shape == (len(route), 3) and lifted.dtype == np.float32
    np.testing.assert_allclose(lifted[:, :2], flat)
    assert np.all(lifted[:, 2] == np.float32(0.05))
