"""Work off the GUI thread: the preview simulation and the execution loop.

Both are ``QThread`` subclasses that talk to the GUI only through queued signals and a ``Mailbox``
holding the latest telemetry: the GUI reads it on its own timer, so a slow frame never queues up behind
another (stale frames are dropped, STYLE.md rule 7). Stop is a ``threading.Event`` that the execution loop
checks before every control tick, so the stop command goes out within one tick.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

import numpy as np
from PySide6.QtCore import QThread, Signal

from wcnav_core.config import Params
from wcnav_core.sim.result import SimResult

from .models import Fingerprint, Preview, Telemetry


class Mailbox:
    """A one-slot, thread-safe box: ``put`` replaces, ``take`` empties. Holds the latest value only."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._value: Any = None
        self._fresh = False
        self.dropped = 0

    def put(self, value: Any) -> None:
        with self._lock:
            if self._fresh:
                self.dropped += 1
            self._value, self._fresh = value, True

    def take(self) -> Any:
        with self._lock:
            if not self._fresh:
                return None
            self._fresh = False
            return self._value


class PreviewWorker(QThread):
    """Runs ``wcnav_core.sim.loop.simulate`` for the target and parameters it was given."""

    progressed = Signal(float)  # 0..1
    done = Signal(object)  # Preview
    failed = Signal(str)  # one line
    cancelled = Signal()

    def __init__(self, scenario: Any, params: Params, fingerprint: Fingerprint, *, seed: int = 0,
                 resolution: tuple[int, int] = (160, 120), sensor_hz: float = 10.0) -> None:
        super().__init__()
        self.scenario, self.params, self.fingerprint = scenario, params, fingerprint
        self.seed, self.resolution, self.sensor_hz = seed, resolution, sensor_hz
        self._cancel = threading.Event()
        self._last_pct = -1

    def cancel(self) -> None:
        self._cancel.set()

    def _progress(self, frac: float) -> None:
        pct = int(100 * min(max(frac, 0.0), 1.0))
        if pct != self._last_pct:  # at most 101 signals per run
            self._last_pct = pct
            self.progressed.emit(pct / 100.0)

    def run(self) -> None:
        try:
            from wcnav_core.sim.loop import simulate

            result: SimResult = simulate(
                self.scenario, self.params, seed=self.seed, resolution=self.resolution, sensor_hz=self.sensor_hz,
                progress=self._progress, cancel=self._cancel.is_set, target=self.fingerprint.target,
            )
        except Exception as e:  # shown as a message; the GUI never crashes on a failed preview
            self.failed.emit(_one_line(e))
            return
        if self._cancel.is_set():
            self.cancelled.emit()
            return
        self.done.emit(Preview(result, self.fingerprint))


class ExecutionWorker(QThread):
    """Steps the chosen loop at the control rate until the target is reached, a Stop, or a fault.

    ``realtime``: 1.0 paces the loop at the control rate (what a real chair needs); larger values run a
    simulated world faster (tests, benchmarks); 0 runs it unpaced.
    """

    ended = Signal(str, str, bool)  # outcome, reason, fault (a fault latches like a Stop)
    started_run = Signal()

    def __init__(self, scenario: Any, params: Params, target: tuple[float, float], *, sensor: str = "sim",
                 drive: str = "sim", seed: int = 0, realtime: float = 1.0, resolution: tuple[int, int] = (160, 120),
                 sensor_hz: float = 10.0, max_duration_s: float | None = None) -> None:
        super().__init__()
        self.scenario, self.params, self.target = scenario, params, target
        self.sensor_spec, self.drive_spec = sensor, drive
        self.seed, self.realtime = seed, realtime
        self.resolution, self.sensor_hz = resolution, sensor_hz
        self.max_duration_s = max_duration_s
        self.mailbox = Mailbox()  # the latest telemetry (the views show only the newest state)
        self.clouds = Mailbox()  # the latest sensor cloud, world frame (N, 3): stale clouds are dropped
        # every tick for the plots; bounded, so a GUI that falls behind loses old rows, never memory
        self.history: deque[Telemetry] = deque(maxlen=4096)
        self._stop = threading.Event()
        self._hold = threading.Event()  # freezes a simulated world (for --screenshot); never used on hardware
        self.stop_reason = ""
        self.ticks = 0
        self.stop_sent_tick: int | None = None
        self.result: SimResult | None = None

    def request_stop(self, reason: str = "Stop pressed") -> None:
        """Thread-safe; the loop sends the stop command before its next tick."""
        if not self._stop.is_set():
            self.stop_reason = reason
            self._stop.set()

    def hold_simulation(self) -> None:
        """Freeze the simulated world where it is (the screenshot of an execution); Stop still works."""
        self._hold.set()

    @property
    def stop_requested(self) -> bool:
        return self._stop.is_set()

    def _publish(self, tel: Telemetry, cloud: np.ndarray | None) -> None:
        self.history.append(tel)  # deque.append is atomic: no lock needed
        self.mailbox.put(tel)
        if cloud is not None:
            self.clouds.put(cloud)

    def drain_history(self) -> list[Telemetry]:
        """The ticks since the last call (GUI thread)."""
        out: list[Telemetry] = []
        while True:
            try:
                out.append(self.history.popleft())
            except IndexError:
                return out

    def run(self) -> None:
        kind = self.sensor_spec.partition(":")[0]
        if kind == "sim" and self.drive_spec == "sim":
            self._run_sim()
        else:
            self._run_live()

    # --- the simulated world -------------------------------------------------------------------
    def _run_sim(self) -> None:
        try:
            from wcnav_core.sim.loop import SimSession

            session = SimSession(self.scenario, self.params, seed=self.seed, resolution=self.resolution,
                                 sensor_hz=self.sensor_hz, target=self.target)
        except Exception as e:
            self.ended.emit("stopped", f"cannot start the simulated world: {_one_line(e)}", True)
            return
        tap = SensorTap(session)
        self.started_run.emit()
        dt = 1.0 / self.params.supervisor.control_hz
        wall0 = time.monotonic()
        frame_times: list[float] = []
        limit = self.max_duration_s
        try:
            while True:
                while self._hold.is_set() and not self._stop.is_set():
                    self._stop.wait(0.01)
                if self._stop.is_set():
                    # the simulated chair gets no further command: it stands still from this tick
                    self.stop_sent_tick = self.ticks
                    self.ended.emit("stopped", self.stop_reason, True)
                    return
                t_start = time.perf_counter()
                sample = session.step()
                latency_ms = 1e3 * (time.perf_counter() - t_start)
                self.ticks += 1
                cloud = tap.take_cloud()
                fresh = cloud is not None
                if fresh:
                    frame_times.append(sample.t)
                frame_times = [t for t in frame_times if t > sample.t - 1.0]
                pose = session.pose
                tel = Telemetry(session.t, pose.x, pose.y, pose.heading, sample.v_left, sample.v_right,
                                sample.mode, sample.intrusion, float(len(frame_times)), "simulated: ok", latency_ms)
                self._publish(tel, cloud if fresh else None)
                if session.finished:
                    r = session.result
                    self.result = r
                    self.ended.emit(r.outcome, r.reason or r.verdict(), r.outcome != "reached")
                    return
                if limit is not None and session.t >= limit:
                    self.ended.emit("stopped", f"execution limit of {limit:.0f} s reached", True)
                    return
                if self.realtime > 0:
                    due = wall0 + self.ticks * dt / self.realtime
                    # wait in short slices so a Stop is seen at once, not after a full period
                    while not self._stop.is_set() and (rest := due - time.monotonic()) > 0:
                        self._stop.wait(min(rest, 0.01))
                elif self.ticks % 10 == 0:
                    time.sleep(0)  # let the GUI thread run (the GIL)
        except Exception as e:  # a controller or simulator exception is a fault: stop and latch
            self.ended.emit("stopped", f"fault: {_one_line(e)}", True)

    # --- hardware (or replayed) sources ---------------------------------------------------------
    def _run_live(self) -> None:
        try:
            from wcnav_core.drive import open_drive
            from wcnav_core.live import LiveLoop
            from wcnav_core.sensors import open_source
        except ImportError as e:
            self.ended.emit("stopped", f"live execution is not available: {_one_line(e)}", True)
            return
        loop = None
        try:
            source = open_source(self.sensor_spec, self.params)
            drive = open_drive(self.drive_spec, self.params)
            loop = LiveLoop(source, drive, params=self.params, target=self.target)
        except Exception as e:
            if loop is not None:
                _send_stop(loop)
            self.ended.emit("stopped", f"cannot start: {_one_line(e)}", True)
            return
        self.started_run.emit()
        try:
            while True:
                if self._stop.is_set():
                    _send_stop(loop)
                    self.stop_sent_tick = self.ticks
                    self.ended.emit("stopped", self.stop_reason, True)
                    return
                t_start = time.perf_counter()
                sample, cloud, info = loop.step()
                self.ticks += 1
                status = getattr(loop, "status", None)
                tel = Telemetry(sample.t, sample.x, sample.y, sample.heading_rad, sample.v_left, sample.v_right,
                                sample.mode, sample.intrusion, float(getattr(status, "sensor_hz", 0.0) or 0.0),
                                str(getattr(status, "link", "ok")), 1e3 * (time.perf_counter() - t_start))
                self._publish(tel, cloud)
                outcome, reason = _outcome(info)
                if outcome:
                    _send_stop(loop)
                    self.ended.emit(outcome, reason, outcome not in ("reached",))
                    return
        except Exception as e:  # port vanished, sensor stale...: stop, latch, say why
            _send_stop(loop)
            self.ended.emit("stopped", f"fault: {_one_line(e)}", True)


class SensorTap:
    """Keeps the simulated Kinect's latest depth frame and turns it into the live cloud the operator sees.

    The loop hands perception only what it needs (the obstacle points); the 3D view shows the whole
    cloud, floor included, as the Kinect delivers it. The tap wraps the session's ``kinect.render`` so
    nothing is rendered twice; it runs on the worker thread.
    """

    def __init__(self, session: Any) -> None:
        self.kinect = session.kinect
        self._render = self.kinect.render
        self._latest: tuple[Any, Any] | None = None
        self._rays: np.ndarray | None = None
        self.kinect.render = self._tapped_render

    def _tapped_render(self, pose: Any, t: float) -> Any:
        frame = self._render(pose, t)
        self._latest = (frame, pose)
        return frame

    def take_cloud(self) -> np.ndarray | None:
        """The newest frame as world points (N, 3) [m], or None when no new frame came."""
        if self._latest is None:
            return None
        frame, pose = self._latest
        self._latest = None
        if self._rays is None or self._rays.shape[:2] != frame.depth.shape:
            from wcnav_core.geometry import pixel_rays

            self._rays = pixel_rays(frame.intrinsics).reshape(-1, 3).astype(np.float32)
        depth = frame.depth.reshape(-1)
        ok = np.isfinite(depth)
        cam = self._rays[ok] * depth[ok, None]
        origin, rot = self.kinect.camera_pose(pose)
        return (cam @ rot.T.astype(np.float32) + origin.astype(np.float32)).astype(np.float32)


def _send_stop(obj: Any) -> None:
    """Send the stop command through whatever the loop offers; never raises (we are already stopping)."""
    for name in ("stop", "send_stop", "close"):
        fn = getattr(obj, name, None)
        if callable(fn):
            try:
                fn()
            except Exception:
                continue
            return


def _outcome(info: Any) -> tuple[str, str]:
    """('' , '') while the run goes on, else (outcome, reason) from the step's info."""
    if info is None:
        return "", ""
    get = info.get if isinstance(info, dict) else (lambda k, d=None: getattr(info, k, d))
    outcome = get("outcome", "") or ""
    if not outcome and get("done", False):
        outcome = "stopped"
    if outcome in ("", "running", None):
        return "", ""
    return str(outcome), str(get("reason", "") or "")


def _one_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return text[0] if text else type(e).__name__
