"""The live cloud during execution with a real sensor source (a replayed recording through the live loop):
the execution child sends what perception saw, decimated and coloured, and the 3D view draws it.

The recording is made here (3 s of the simulated Kinect's frames of the small world, as ``.npy`` files):
the shared fakenect dump holds 20 copies of one frame with one walltime, so it ends at once, and on a
loaded machine the sensor watchdog may end the run before its first tick."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wcnav_app.runner import CloudFrame
from wcnav_app.view3d import MAX_CLOUD_POINTS

TIMEOUT_MS = 90_000  # the first execution starts the fork server; a loaded machine is slow at it


def _recording(world_file: Path, folder: Path, seconds: float = 3.0) -> Path:
    """A folder of depth frames (replayed at ``sensor.rate_hz``): what the chair sees from the start."""
    from wcnav_core.scenario import load_scenario
    from wcnav_core.sim.kinect import SimulatedKinect
    from wcnav_core.sim.world import World

    sc = load_scenario(world_file)
    params = sc.params()
    depth = SimulatedKinect(World(sc), params.sensor, rng=np.random.default_rng(0)).render(sc.start, 0.0).depth
    folder.mkdir()
    for k in range(int(seconds * params.sensor.rate_hz)):
        np.save(folder / f"{k:04d}.npy", depth)
    return folder


def test_execution_with_a_replayed_sensor_shows_its_cloud(qtbot, world_file: Path, isolated_settings: Path,
                                                          tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from wcnav_app.main import MainWindow
    from wcnav_app.models import SessionModel

    replay = _recording(world_file, tmp_path / "recording")
    w = MainWindow(SessionModel(), settings_dir=isolated_settings, with_3d=True, scenarios={}, realtime=1.0)
    qtbot.addWidget(w)
    assert w.load_scenario(str(world_file))
    w.show()
    qtbot.waitExposed(w)
    w.sources.sensor.setCurrentIndex(w.sources.sensor.findData("replay"))
    w.sources.replay_path.setText(str(replay))
    w.sources.replay_path.editingFinished.emit()
    assert w.model.sensor_spec == f"replay:{replay}"
    w.model.set_target(5.0, 0.0)  # far: the run lasts until the recording ends or the Stop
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
