"""The live cloud during execution with a real sensor source (a replayed recording through the live loop):
the execution child sends what perception saw, decimated and coloured, and the 3D view draws it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wcnav_app.runner import CloudFrame
from wcnav_app.view3d import MAX_CLOUD_POINTS

REPLAY = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "depth" / "fakenect_nyu"
TIMEOUT_MS = 90_000  # the first execution starts the fork server; a loaded machine is slow at it


@pytest.mark.skipif(not REPLAY.is_dir(), reason="the shared fakenect recording is not here")
def test_execution_with_a_replayed_sensor_shows_its_cloud(qtbot, world_file: Path, isolated_settings: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    from wcnav_app.main import MainWindow
    from wcnav_app.models import SessionModel

    w = MainWindow(SessionModel(), settings_dir=isolated_settings, with_3d=True, scenarios={}, realtime=1.0)
    qtbot.addWidget(w)
    assert w.load_scenario(str(world_file))
    w.show()
    qtbot.waitExposed(w)
    w.sources.sensor.setCurrentIndex(w.sources.sensor.findData("replay"))
    w.sources.replay_path.setText(str(REPLAY))
    w.sources.replay_path.editingFinished.emit()
    assert w.model.sensor_spec == f"replay:{REPLAY}"
    w.model.set_target(0.3, 0.0)
    # the Execute gating has its own tests: this one is about the cloud's way from the live loop to the view
    monkeypatch.setattr(w.model, "execute_allowed", lambda: (True, ""))
    frames: list[CloudFrame] = []
    shown = w.view3d.set_cloud
    monkeypatch.setattr(w.view3d, "set_cloud", lambda pts, colors=None: (frames.append(CloudFrame(pts, colors)),
                                                                          shown(pts, colors)))
    assert w.execute() is not None
    qtbot.waitUntil(lambda: w.view3d.cloud_points > 0 or w.exec_worker is None, timeout=TIMEOUT_MS)
    assert w.view3d.cloud_points > 0, "no live cloud reached the 3D view"
    f = frames[-1]
    assert f.points.dtype == np.float32 and f.points.shape[1] == 3 and len(f.points) <= MAX_CLOUD_POINTS
    assert f.colors is not None and f.colors.shape == (len(f.points), 4)  # coloured by the child, not here
    w.stop("test over")
    qtbot.waitUntil(lambda: w.exec_worker is None, timeout=TIMEOUT_MS)
    w.close()
