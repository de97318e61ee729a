"""Preview and execution with the real simulator, off the GUI thread (no sleeps: signals are awaited)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import Qt

from wcnav_app.models import IDLE, LATCHED, RUNNING
from wcnav_app.workers import ExecutionWorker
from wcnav_core.config import Params
from wcnav_core.scenario import load_scenario

PREVIEW_TIMEOUT_MS = 120_000
# The worker finishes when its child process has sent the stop and exited; on a loaded machine the
# exit alone can take seconds. That Stop acts within one tick is asserted on the tick counters.
FINISH_TIMEOUT_MS = 60_000


def _wait_until_the_window_let_go(window, qtbot) -> None:
    """The window's own slot for the worker's QThread.finished ran (on the GUI thread). Not
    ``waitSignal(worker.finished)``: that signal comes from the worker's thread, and pytest-qt's blocker,
    called there, can miss stopping its own loop (it timed out now and then on a loaded machine)."""
    qtbot.waitUntil(lambda: window.exec_worker is None, timeout=FINISH_TIMEOUT_MS)


def _preview(window, qtbot) -> None:
    with qtbot.waitSignal(window.model.previewChanged, timeout=PREVIEW_TIMEOUT_MS,
                          check_params_cb=lambda p: p is not None):
        qtbot.mouseClick(window.preview_btn, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: window.preview_worker is None, timeout=PREVIEW_TIMEOUT_MS)


def test_preview_shows_the_path_the_plots_and_a_verdict(window, qtbot) -> None:
    assert not window.execute_btn.isEnabled()
    _preview(window, qtbot)
    p = window.model.preview
    assert p is not None and p.result.reached
    assert "reached the target" in window.verdict.text()
    assert "min clearance" in window.verdict.text()
    n = len(p.result.samples)
    assert window.slider.maximum() == n - 1 and window.slider.isEnabled()
    xs, _ = window.map.path_items["FLC"].getData()
    assert xs is not None and len(xs) > 10
    t, vr = window.plots.vr.getData()
    assert len(t) == n and np.nanmax(vr) > 0.1
    assert window.progress.value() == 100
    assert window.execute_btn.isEnabled()


def test_the_slider_scrubs_the_chair_through_the_run(window, qtbot) -> None:
    _preview(window, qtbot)
    first = window.model.preview.result.samples[0]
    with qtbot.waitSignal(window.model.scrubChanged) as sig:
        window.slider.setValue(0)
    assert sig.args[0] is first
    cx, cy = window.map.chair_item.getData()
    # the footprint's centre lies between the axle and the front, within half a body length of the sample
    assert np.hypot(np.mean(cx[:-1]) - first.x, np.mean(cy[:-1]) - first.y) == pytest.approx(0.0, abs=0.4)
    assert "t =   0.0 s" in window.scrub_label.text()


def test_any_change_after_the_preview_greys_execute(window, qtbot) -> None:
    _preview(window, qtbot)
    assert window.execute_btn.isEnabled()
    window.target_panel.y.setValue(0.3)
    assert not window.execute_btn.isEnabled()
    assert "preview again" in window.execute_btn.toolTip()
    _preview(window, qtbot)
    assert window.execute_btn.isEnabled()
    field = window.params_panel.fields["wheelchair.max_wheel_speed"]
    field.editor.setText("0.7")
    field.editor.editingFinished.emit()
    assert not window.execute_btn.isEnabled()


def test_a_failed_preview_does_not_allow_execute(window, qtbot, world_file: Path) -> None:
    world_file.write_text(world_file.read_text().replace("duration_s = 30", "duration_s = 1"))
    assert window.load_scenario(str(world_file))
    _preview(window, qtbot)
    assert window.model.preview.result.outcome == "timeout"
    assert not window.execute_btn.isEnabled()
    assert "did not reach the target" in window.verdict.text()


def test_cancel_stops_the_preview(window, qtbot) -> None:
    w = window.start_preview()
    assert w is not None and window.cancel_btn.isEnabled()
    cancelled: list[bool] = []
    w.cancelled.connect(lambda: cancelled.append(True))  # from the worker's thread: collected, then polled
    qtbot.mouseClick(window.cancel_btn, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: window.preview_worker is None and bool(cancelled), timeout=PREVIEW_TIMEOUT_MS)
    assert window.model.preview is None
    assert not window.execute_btn.isEnabled()
    assert window.preview_btn.isEnabled()


def test_execute_in_simulation_until_the_target_is_reached(window, qtbot) -> None:
    _preview(window, qtbot)
    with qtbot.waitSignal(window.model.executionChanged, timeout=PREVIEW_TIMEOUT_MS,
                          check_params_cb=lambda state, _reason: state != RUNNING):
        qtbot.mouseClick(window.execute_btn, Qt.MouseButton.LeftButton)
    assert window.model.state == IDLE
    assert window.model.reason == "Target reached"
    qtbot.waitUntil(lambda: window.exec_worker is None)
    tel = window.model.telemetry
    tx, ty = window.model.target
    assert np.hypot(tel.x - tx, tel.y - ty) < 0.5
    assert window.mode_label.text().startswith("Mode: ")
    assert window.rate_label.text().endswith("Hz")
    assert window.latency_label.text().endswith("ms")
    assert window.plots.live.view().shape[0] > 0


def test_stop_reaches_the_loop_within_one_tick_and_latches(window, qtbot) -> None:
    window.realtime = 1.0  # paced like a real chair, so the run is still going when Stop comes
    _preview(window, qtbot)
    worker = window.execute()
    assert isinstance(worker, ExecutionWorker)
    ended: list[tuple] = []
    worker.ended.connect(lambda *a: ended.append(a))
    qtbot.waitSignal(window.model.telemetryChanged, timeout=PREVIEW_TIMEOUT_MS).wait()
    assert window.stop_btn.isEnabled()
    assert not ended and not worker.isFinished(), ended  # the run is still going when Stop comes
    qtbot.mouseClick(window.stop_btn, Qt.MouseButton.LeftButton)
    assert window.model.state == LATCHED  # the GUI shows the stop at once
    _wait_until_the_window_let_go(window, qtbot)
    assert ended and ended[0][0] == "stopped"  # the worker said why it ended
    # the loop's tick counter when Stop was pressed, and when the loop sent the stop: at most the tick
    # already under way ran to its end
    assert worker.ticks_at_stop is not None and worker.stop_sent_tick is not None
    assert worker.stop_sent_tick - worker.ticks_at_stop <= 1
    assert not window.execute_btn.isEnabled()
    assert "Re-arm" in window.execute_btn.toolTip()
    assert window.rearm_btn.isEnabled()
    qtbot.mouseClick(window.rearm_btn, Qt.MouseButton.LeftButton)
    assert window.model.state == IDLE
    assert window.execute_btn.isEnabled()  # the preview still holds for this world


def test_space_stops_an_execution_even_from_a_text_field(window, qtbot) -> None:
    window.realtime = 1.0
    _preview(window, qtbot)
    worker = window.execute()
    qtbot.waitSignal(window.model.telemetryChanged, timeout=PREVIEW_TIMEOUT_MS).wait()
    edit = window.params_panel.fields["wheelchair.width"].editor
    qtbot.keyClick(edit, Qt.Key.Key_Space)
    _wait_until_the_window_let_go(window, qtbot)
    assert window.model.state == LATCHED
    assert worker.stop_reason.startswith("Stop pressed")


def test_closing_the_window_stops_the_chair_first(window, qtbot) -> None:
    window.realtime = 1.0
    _preview(window, qtbot)
    worker = window.execute()
    qtbot.waitSignal(window.model.telemetryChanged, timeout=PREVIEW_TIMEOUT_MS).wait()
    window.close()
    assert worker.isFinished()
    assert worker.stop_reason == "window closed"
    assert worker.stop_sent_tick is not None


def test_a_source_that_cannot_start_is_a_fault_message(qtbot, world_file: Path) -> None:
    s = load_scenario(world_file)
    w = ExecutionWorker(s, s.params(Params()), (2.0, 0.0), sensor="replay:/nonexistent/recording", drive="sim")
    got: list[tuple] = []
    w.ended.connect(lambda *a: got.append(a))  # from the worker's thread: collected, then polled
    w.start()
    qtbot.waitUntil(lambda: bool(got) and w.isFinished(), timeout=30_000)
    outcome, reason, fault = got[0]
    assert outcome == "stopped" and fault
    assert "\n" not in reason and reason


REPLAY = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "depth" / "fakenect_nyu"


@pytest.mark.skipif(not REPLAY.is_dir(), reason="the shared fakenect recording is not here")
def test_a_live_sensor_previews_what_it_sees_and_its_end_is_a_fault(window, qtbot) -> None:
    """Replay stands in for the Kinect: the preview runs on a world made from its frames, and when the
    recording ends during execution the sensor goes stale: the chair stops and the window says why."""
    window.sources.sensor.setCurrentIndex(window.sources.sensor.findData("replay"))
    window.sources.replay_path.setText(str(REPLAY))
    window.sources.replay_path.editingFinished.emit()
    assert window.model.sensor_spec == f"replay:{REPLAY}"
    window.model.set_target(0.3, 0.0)  # a short run in the odometry frame (x forward)
    with qtbot.waitSignal(window.model.previewChanged, timeout=PREVIEW_TIMEOUT_MS,
                          check_params_cb=lambda p: p is not None):
        qtbot.mouseClick(window.preview_btn, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: window.preview_worker is None, timeout=PREVIEW_TIMEOUT_MS)
    world = window.model.scenario
    assert world.name == "live snapshot" and len(world.obstacles) > 10  # the basement's walls and things
    p = window.model.preview
    assert p.fingerprint.sensor == f"replay:{REPLAY}"
    if not p.safe:  # the recorded room blocks this target: then Execute must stay greyed out
        assert not window.execute_btn.isEnabled()
        return
    assert window.execute_btn.isEnabled()
    with qtbot.waitSignal(window.model.executionChanged, timeout=PREVIEW_TIMEOUT_MS,
                          check_params_cb=lambda state, _r: state != RUNNING):
        window.execute()
    qtbot.waitUntil(lambda: window.exec_worker is None, timeout=PREVIEW_TIMEOUT_MS)
    if window.model.state == IDLE:  # the target was reached before the recording ran out
        assert window.model.reason == "Target reached"
    else:  # the recording ended: a stale sensor is a fault, the chair stopped and waits for Re-arm
        assert window.model.state == LATCHED
        assert "sensor" in window.model.reason
        assert window.rearm_btn.isEnabled()
