"""The live loop: frame source -> perception -> navigator -> drive link, with the watchdogs of
DESIGN.md ("Safety rules"), and ``run_main`` behind ``wcnav run``.

Threads: a sensor thread takes every frame from the source (so a recording holds every frame,
not only those a control tick happened to see) and remembers the newest valid one; the control
loop runs at ``supervisor.control_hz`` in the caller's thread. Every way out of a tick that is
not a normal command ends in ``drive.stop()`` at once:

=========================  =========================================================  =====
watchdog                   condition                                                  exit
=========================  =========================================================  =====
sensor                     no valid frame for ``sensor_timeout_s`` (or the source       3
                           ended, or failed)
drive link                 the link latched a fault (silent for ``link_timeout_s``,     3
                           garbled, port gone, non-zero board status)
controller                 the controller raised, latched a fault, or proposed NaN       3
operator                   Ctrl-C / SIGTERM (``request_stop``)                         130/143
=========================  =========================================================  =====

A fault latches until ``rearm()``. What reaches the link is what the controller's safety gate sent
(``control/gate.py``: the one limiter and the one holder of the last command); a bare step function
is wrapped in a gate of its own (``FunctionController``). A stop is sent at once and never
rate-limited, and NaN never reaches the link. When the run ends is the run monitor's call
(``run_monitor.py``): the same rulebook as the simulator's.
"""

from __future__ import annotations

import inspect
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, TextIO

import numpy as np

from .config import Params
from .control.contract import Controller, FunctionController, StepResult, StepStatus
from .drive.base import DriveError, DriveLink, drive_names, is_real_drive, open_drive
from .kinematics import wrap_angle
from .perception.tracking import chair_to_world
from .record import Recorder, RecordingError
from .run_monitor import RunEnd, RunMonitor
from .sensors.base import (
    FrameSource,
    NoDeviceError,
    SensorError,
    SourceContext,
    is_live_source,
    open_source,
    sensor_from_stream,
    source_names,
    valid_fraction,
)
from .sim.result import Sample
from .types import DepthFrame, Mode, Observation, Pose, WheelCommand

EXIT_OK, EXIT_USAGE, EXIT_FAULT, EXIT_STOPPED, EXIT_SIGINT, EXIT_SIGTERM = 0, 2, 3, 4, 130, 143

StepFn = Callable[[Observation, Pose, tuple[float, float], float], WheelCommand]
ObserveFn = Callable[..., Observation]


@dataclass
class FaultEvent:
    """One stop the loop made for a fault, with its timing (``time.monotonic()`` seconds)."""

    kind: str  # sensor | drive | controller | signal
    reason: str
    onset: float  # when the condition began (last valid frame / ack, the exception, the signal)
    stopped: float  # when the stop command was sent

    @property
    def latency_s(self) -> float:
        return self.stopped - self.onset


@dataclass
class LiveResult:
    outcome: str  # reached | duration | fault | blocked | no_route | interrupted
    reason: str
    exit_code: int
    time_s: float
    pose: Pose
    ticks: int
    faults: list[FaultEvent] = field(default_factory=list)
    distance_m: float = 0.0  # how far the chair drove by odometry (its drift grows with this)


@dataclass(frozen=True)
class TickInfo:
    outcome: str  # '' while running, else reached | duration | fault | blocked | no_route | interrupted
    reason: str
    done: bool
    fault: FaultEvent | None


@dataclass(frozen=True)
class LiveStatus:
    sensor_hz: float  # frames per second over the last second or so
    link: str  # "ok" or the drive link's latched fault
    fault: str  # the loop's latched fault, '' when armed
    frames: int


@dataclass(frozen=True)
class LiveCloud:
    """The obstacle points of the loop's newest observation (what the navigator saw), for a view."""

    points: np.ndarray  # (N, 3) float32 [m] in ``frame``
    stamp: float  # [s] the frame's stamp, in loop time (the controller's t) when the loop's clock is monotonic
    seq: int  # 1, 2, ...: one more for every new observation
    frame: str  # "world": the loop's origin frame, as ``pose()``; "chair": the wheelchair frame


CLOUD_MAX_POINTS = 30_000  # what a view can draw per frame (and what crosses a process boundary: 360 kB)


def compose(origin: Pose, local: Pose) -> Pose:
    """The pose ``local`` (odometry frame) expressed in the frame where ``origin`` is given."""
    c, s = math.cos(origin.heading), math.sin(origin.heading)
    return Pose(origin.x + c * local.x - s * local.y, origin.y + s * local.x + c * local.y,
                wrap_angle(origin.heading + local.heading))


def _takes_pose(fn: Callable[..., Any]) -> bool:
    try:
        params = [p for p in inspect.signature(fn).parameters.values()
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    except (TypeError, ValueError):
        return False
    return len(params) >= 2


class LiveLoop:
    """Runs the navigator on a live (or replayed, or simulated) sensor and a drive link.

    ``step_fn`` is the controller: a :class:`Controller` (``step(...) -> StepResult``, ``fault``,
    ``rearm``), or a bare function ``(observation, pose, target, t) -> WheelCommand`` that is wrapped in
    a :class:`FunctionController` (its own gate). ``observe_fn(frame[, pose]) -> Observation`` is
    perception (``Perception.fast``). With no ``observe_fn`` the observation is empty (a test
    controller that ignores it).
    """

    def __init__(self, source: FrameSource, drive: DriveLink, step_fn: Controller | StepFn | None = None,
                 params: Params | None = None, recorder: Recorder | None = None, *,
                 observe_fn: ObserveFn | None = None, target: tuple[float, float] | None = None,
                 duration_s: float | None = None, origin: Pose | None = None, startup_timeout_s: float = 3.0,
                 tolerance_m: float = 0.15, clock: Callable[[], float] = time.monotonic) -> None:
        params = params or Params()
        if step_fn is None:
            # the real thing: perception's command path and the navigator
            step_fn = _default_step_fn(params)
            observe_fn = observe_fn or _default_observe_fn(params)
        if origin is None and isinstance(getattr(source, "start_pose", None), Pose):
            origin = source.start_pose  # the simulated Kinect's world frame
        self.source = source
        self.drive = drive
        self.controller: Controller = step_fn if isinstance(step_fn, Controller) else FunctionController(step_fn, params)
        self.monitor: RunMonitor | None = None
        self._last_result: StepResult | None = None
        self.observe_fn = observe_fn
        self.target = target
        self.duration_s = duration_s
        self._observe_with_pose = observe_fn is not None and _takes_pose(observe_fn)
        self.params = params
        self.recorder = recorder
        self.origin = origin or Pose(0.0, 0.0, 0.0)
        self.startup_timeout_s = startup_timeout_s
        self.tolerance_m = tolerance_m
        self.clock = clock
        sup = params.supervisor
        self.period = 1.0 / sup.control_hz
        self.sensor_timeout_s = sup.sensor_timeout_s
        self.link_timeout_s = sup.link_timeout_s
        self._lock = threading.Lock()
        self._latest: DepthFrame | None = None
        self._latest_new = False
        self._last_valid_t: float | None = None
        self._last_any_valid_t: float | None = None  # the newest frame with at least one valid pixel
        self._last_frame_t: float | None = None
        self._sensor_error: str | None = None
        self._sensor_thread: threading.Thread | None = None
        self._closing = threading.Event()
        self._stop_request: tuple[str, float] | None = None  # set from signal handlers: a plain store
        self._fault: FaultEvent | None = None
        self._sent: tuple[float, float] = (0.0, 0.0)
        self._obs: Observation | None = None
        # the newest observation's points with the pose they were taken from (under _lock: read by views)
        self._cloud: tuple[np.ndarray, Pose, float, int] | None = None
        self._cloud_seq = 0
        self.faults: list[FaultEvent] = []
        self.frames_seen = 0
        self.frames_valid = 0
        self.commands_sent = 0
        self.stops_sent = 0  # stop commands the loop sent (each also recorded on /cmd)
        self.max_abs_speed_sent = 0.0
        self._begun = False
        self._waited = False
        self._t0 = 0.0
        self._ticks = 0
        self._distance_m = 0.0  # driven by odometry in this run [m]
        self._last_pose: Pose | None = None
        self._first_fault = 0
        self._last_cmd = WheelCommand.stop()
        self._frame_times: list[float] = []

    # ----- sensor thread -----------------------------------------------------------------
    def start(self) -> None:
        """Start the source and the sensor thread (idempotent)."""
        if self._sensor_thread is not None:
            return
        self.source.start()
        self._sensor_thread = threading.Thread(target=self._sensor_loop, name="live-sensor", daemon=True)
        self._sensor_thread.start()

    def _sensor_loop(self) -> None:
        s = self.params.sensor
        while not self._closing.is_set():
            try:
                frame = self.source.read(0.05)
            except SensorError as e:
                with self._lock:
                    self._sensor_error = str(e)
                return
            if frame is None:
                if self.source.ended:
                    return
                continue
            now = self.clock()
            vf = valid_fraction(frame, s.min_range, s.max_range)
            if self.recorder is not None:
                try:
                    self.recorder.depth(frame, vf)
                except RecordingError:
                    pass  # a failed recording must not stop the sensor; the control loop reports it
            with self._lock:
                self.frames_seen += 1
                self._last_frame_t = now
                self._frame_times.append(now)
                if len(self._frame_times) > 31:
                    del self._frame_times[0]
                # a blind frame goes to the controller too (marked blind by perception): one that fills
                # the view with something too near to measure is the navigator's to judge, as in the preview
                self._latest, self._latest_new = frame, True
                if vf > 0.0:
                    self._last_any_valid_t = now
                if vf >= s.min_valid_fraction:
                    self.frames_valid += 1
                    self._last_valid_t = now

    # ----- operator ------------------------------------------------------------------------
    def request_stop(self, reason: str) -> None:
        """Ask the loop to stop (Ctrl-C, SIGTERM, the GUI's Stop). Safe from a signal handler:
        it only stores a value; the control loop sends the stop within one tick."""
        self._stop_request = (reason, self.clock())

    @property
    def fault(self) -> FaultEvent | None:
        return self._fault

    def rearm(self) -> None:
        """The operator's Re-arm: clear the latched fault (raises DriveError if the link cannot work)."""
        self.drive.rearm()
        self.controller.rearm()
        self._last_result = None
        self._fault = None
        self._stop_request = None
        self._sent = (0.0, 0.0)
        if self.recorder is not None:
            self.recorder.event(self.clock(), "re-armed")

    # ----- the stop paths ------------------------------------------------------------------
    def _stop(self, kind: str, reason: str, onset: float) -> FaultEvent:
        self.drive.stop(reason)  # never raises; a gone port is the link's own latched fault
        stopped = self.clock()
        if kind == "drive" and self.drive.fault_time is not None:
            stopped = min(stopped, self.drive.fault_time)  # the link sent its stop when it latched
        self._sent = (0.0, 0.0)
        ev = FaultEvent(kind, reason, onset, stopped)
        if self._fault is None:
            self._fault = ev
        self.faults.append(ev)
        self.stops_sent += 1
        if self.recorder is not None:
            self.recorder.command(stopped, WheelCommand.stop(reason))
            self.recorder.fault(stopped, reason, kind)
        return ev

    def _check_watchdogs(self, now: float) -> tuple[str, str, float] | None:
        """(kind, reason, onset) of the first watchdog that fires, or None."""
        req = self._stop_request
        if req is not None:
            return "signal", req[0], req[1]
        fault = self.drive.fault
        if fault is not None:
            onset = self.drive.fault_time or now
            st = self.drive.status()
            if st.last_ack_age_s < 10.0 and "silent" in fault:
                onset = now - st.last_ack_age_s  # the silence began at the last valid ack
            return "drive", f"drive link fault: {fault}", onset
        with self._lock:
            err, last_valid, last_frame = self._sensor_error, self._last_valid_t, self._last_frame_t
            last_any = self._last_any_valid_t
        if err is not None:
            return "sensor", f"sensor failed: {err}", now
        if last_valid is None or now - last_valid > self.sensor_timeout_s:
            onset = last_valid if last_valid is not None else now
            if self.source.ended:
                return "sensor", "sensor ended: the source has no more frames", onset
            if last_frame is not None and (last_valid is None or last_frame > last_valid):
                # Frames arrive, all with too few valid pixels: a sensor facing something nearer than its
                # minimum range sees that too. While the navigator says so (it then never drives on), it has
                # the say, for at most blocked_timeout_s - but only while some pixels stay valid: none valid
                # for sensor_timeout_s is a stale sensor (DESIGN.md, Safety rules), as is a frame gap.
                near = self._last_result is not None and self._last_result.info.too_near
                grace = self.params.supervisor.blocked_timeout_s + self.sensor_timeout_s
                some = last_any is not None and now - last_any <= self.sensor_timeout_s
                if near and some and last_valid is not None and now - last_valid <= grace:
                    return None
                return "sensor", (f"sensor stale: frames arrive but none valid for "
                                  f"{1000 * (now - onset):.0f} ms"), onset
            return "sensor", f"sensor stale: no frame for {1000 * (now - onset):.0f} ms", onset
        return None

    # ----- the loop ------------------------------------------------------------------------
    def _wait_first_frame(self, deadline: float) -> bool:
        while self.clock() < deadline:
            if self._stop_request is not None:
                return True  # let the tick handle it
            with self._lock:
                if self._last_valid_t is not None and self.clock() - self._last_valid_t <= self.sensor_timeout_s:
                    return True
                if self._sensor_error is not None:
                    return False
            if self.source.ended:
                return False
            time.sleep(0.005)
        return False

    def pose(self) -> Pose:
        return compose(self.origin, self.drive.odometry())

    def latest_cloud(self, max_points: int = CLOUD_MAX_POINTS, *, frame: str = "world",
                     since: int = -1) -> LiveCloud | None:
        """The newest observation's obstacle points, for a view; safe from any thread.

        At most ``max_points`` points (an even stride over the cloud), float32, in the world frame (the
        pose the frame was observed from) or the wheelchair frame (``frame="chair"``). None before the
        first observation, or when there is none newer than ``since`` (a ``LiveCloud.seq``). The copy,
        decimation and transform are done in the caller's thread, never in the control tick.
        """
        if frame not in ("world", "chair"):
            raise ValueError(f"frame: expected 'world' or 'chair', got {frame!r}")
        with self._lock:
            latest = self._cloud
        if latest is None or latest[3] <= since:
            return None
        points, pose, stamp, seq = latest
        pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
        if len(pts) > max_points:
            pts = pts[:: math.ceil(len(pts) / max_points)][:max_points]
        if frame == "world":
            pts = chair_to_world(pts, pose)
        return LiveCloud(np.array(pts, dtype=np.float32, order="C"), float(stamp), seq, frame)

    @property
    def last_mode(self) -> Mode:
        """The mode of the last command the controller decided (STOP before the first)."""
        return self._last_cmd.mode

    @property
    def status(self) -> LiveStatus:
        """Health at a glance (for the GUI's status line)."""
        with self._lock:
            times = list(self._frame_times)
        hz = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 2 and times[-1] > times[0] else 0.0
        fault = self.drive.fault
        return LiveStatus(sensor_hz=hz, link="ok" if fault is None else fault,
                          fault=self._fault.reason if self._fault else "", frames=self.frames_seen)

    def begin(self, target: tuple[float, float] | None = None, duration_s: float | None = None) -> None:
        """Start a run towards ``target`` (else the constructor's); ``step()`` then does one tick."""
        self.start()
        if target is not None:
            self.target = target
        if duration_s is not None:
            self.duration_s = duration_s
        self._t0 = self.clock()
        self._ticks = 0
        self._first_fault = len(self.faults)
        self._last_result = None
        self._distance_m = 0.0
        self._last_pose = None
        if self.target is not None:
            self.monitor = RunMonitor(self.params, self.target, self.tolerance_m, self.duration_s)
        self._begun, self._waited = True, False
        if self.recorder is not None and self.target is not None:
            self.recorder.event(self._t0, f"run: target {self.target[0]:.3f},{self.target[1]:.3f}")

    def step(self) -> tuple[Sample, None, TickInfo]:
        """One control tick (no pacing: the caller calls it at ``control_hz``).

        Returns the tick's sample (pose and the wheel speeds sent), no cloud (a view reads
        ``latest_cloud()`` at its own rate, from its own thread), and the tick's info: ``outcome`` is '' while the run goes on, else one of reached,
        duration, fault, blocked, no_route, interrupted - the chair has been stopped by then.
        """
        if not self._begun:
            self.begin()
        outcome, reason = self._tick()
        now = self.clock()
        pose = self.pose()
        sample = Sample(now - self._t0, pose.x, pose.y, pose.heading, self._sent[0], self._sent[1],
                        self._last_cmd.mode.value, self._intrusion())
        if outcome:
            self._begun = False
            if self.recorder is not None:
                self.recorder.event(now, f"end: {outcome}" + (f" ({reason})" if reason else "")
                                    + f"; {self._distance_m:.2f} m driven by odometry")
        return sample, None, TickInfo(outcome, reason, bool(outcome), self._fault)

    def run(self, target: tuple[float, float] | None = None, duration_s: float | None = None) -> LiveResult:
        """Drive towards ``target`` until reached, the duration ends, a fault or a stop request."""
        self.begin(target, duration_s)
        next_tick = self.clock()
        try:
            while True:
                _, _, info = self.step()
                if info.outcome:
                    return self._result(info.outcome, info.reason)
                next_tick += self.period
                delay = next_tick - self.clock()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_tick = self.clock()  # overran: do not try to catch up in a burst
        except KeyboardInterrupt:
            self._stop("signal", "interrupted (Ctrl-C)", self.clock())
            self._begun = False
            return self._result("interrupted", "interrupted (Ctrl-C)")
        except BaseException:
            self._stop("controller", "internal error", self.clock())
            self._begun = False
            raise

    def _tick(self) -> tuple[str, str]:
        """The body of one tick: (outcome, reason), outcome '' while running."""
        t0 = self._t0
        if self.target is None:
            self._stop("controller", "no target", self.clock())
            return "fault", "no target given"
        target = self.target
        if not self._waited:
            self._waited = True
            if self._fault is not None:
                self._send_stop("fault latched", self.clock())
                return "fault", f"fault latched, re-arm first: {self._fault.reason}"
            if not self._wait_first_frame(t0 + self.startup_timeout_s):
                with self._lock:
                    err = self._sensor_error
                reason = f"sensor failed: {err}" if err else (
                    "sensor ended: the source has no more frames" if self.source.ended
                    else f"sensor: no valid frame within {self.startup_timeout_s:g} s of the start")
                self._stop("sensor", reason, t0)
                return "fault", reason
        now = self.clock()
        t = now - t0
        if self._fault is not None:  # latched mid-run (the operator's stop()): stay stopped
            self._send_stop("fault latched", now)
            return ("interrupted" if self._fault.kind == "signal" else "fault"), self._fault.reason
        hit = self._check_watchdogs(now)
        if hit is not None:
            kind, reason, onset = hit
            self._stop(kind, reason, onset)
            return ("interrupted" if kind == "signal" else "fault"), reason
        pose = self.pose()
        if self._last_pose is not None:
            self._distance_m += math.hypot(pose.x - self._last_pose.x, pose.y - self._last_pose.y)
        self._last_pose = pose
        if self.recorder is not None:
            self.recorder.pose(now, pose)
        obs = self._observation(pose, now)
        try:
            res = self.controller.step(obs, pose, target, t)
            if not isinstance(res, StepResult):
                raise TypeError(f"the controller returned {type(res).__name__}, not a StepResult")
        except Exception as e:
            reason = f"controller error: {type(e).__name__}: {e}"
            self._stop("controller", reason, now)
            return "fault", reason
        self._last_result = res
        cmd = res.command
        if res.status == StepStatus.FAULT or not cmd.is_finite():
            why = res.info.fault or res.info.reason or f"non-finite command ({cmd.v_left}, {cmd.v_right})"
            reason = f"controller fault: {why}"
            self._stop("controller", reason, now)
            return "fault", reason
        assert self.monitor is not None
        verdict = self.monitor.update(t, pose, res)
        if verdict is not None:
            words = {RunEnd.REACHED: "target reached", RunEnd.TIME_LIMIT: "duration ended"}.get(verdict.end, verdict.reason)
            self._send_stop(words, now)
            outcome = {RunEnd.REACHED: "reached", RunEnd.TIME_LIMIT: "duration", RunEnd.NO_ROUTE: "no_route",
                       RunEnd.BLOCKED: "blocked", RunEnd.FAULT: "fault"}[verdict.end]
            return outcome, verdict.reason
        self._last_cmd = cmd
        self._ticks += 1
        if cmd.mode == Mode.STOP or cmd.is_stop:
            self._send_stop(cmd.reason or "navigator stop", now, cmd)
            return "", ""
        # what the controller's gate sent, unchanged: the gate is the one limiter
        self._send(cmd.v_left, cmd.v_right, cmd, now)
        return "", ""

    def _observation(self, pose: Pose, now: float) -> Observation:
        with self._lock:
            frame, new = self._latest, self._latest_new
            self._latest_new = False
        if self.observe_fn is None or frame is None:
            return self._obs if self._obs is not None else Observation.empty(now)
        if new or self._obs is None:
            # The controller's t is loop time (now - t0); the frame's stamp is the source's clock.
            # Rebase it, so that the controllers can find the pose a frame was taken from by its stamp.
            if self.clock is time.monotonic and frame.stamp > self._t0:
                frame = replace(frame, stamp=frame.stamp - self._t0)
            self._obs = self.observe_fn(frame, pose) if self._observe_with_pose else self.observe_fn(frame)
            if self._obs is not None:  # a step function that takes raw frames may observe nothing
                with self._lock:
                    self._cloud_seq += 1
                    self._cloud = (self._obs.points, pose, float(self._obs.stamp), self._cloud_seq)
        return self._obs

    def _send(self, vl: float, vr: float, cmd: WheelCommand, now: float) -> None:
        self.drive.send(vl, vr)
        self._sent = (vl, vr)
        self.commands_sent += 1
        self.max_abs_speed_sent = max(self.max_abs_speed_sent, abs(vl), abs(vr))
        if self.recorder is not None:
            self.recorder.command(now, WheelCommand(vl, vr, cmd.mode, cmd.reason))
            self.recorder.state(now, cmd.mode.value, self._intrusion())

    def _send_stop(self, reason: str, now: float, cmd: WheelCommand | None = None) -> None:
        self.drive.stop(reason)
        self._sent = (0.0, 0.0)
        self.stops_sent += 1
        if self.recorder is not None:
            self.recorder.command(now, WheelCommand.stop(reason))
            self.recorder.state(now, Mode.STOP.value, self._intrusion())

    def _intrusion(self) -> float:
        """The controller's last intrusion I (0 before the first step)."""
        value = self._last_result.info.intrusion if self._last_result is not None else 0.0
        return float(value) if math.isfinite(value) else 0.0

    def _result(self, outcome: str, reason: str) -> LiveResult:
        code = {"reached": EXIT_OK, "duration": EXIT_OK, "fault": EXIT_FAULT, "blocked": EXIT_STOPPED,
                "no_route": EXIT_STOPPED}.get(outcome, EXIT_FAULT)
        if outcome == "interrupted":
            code = EXIT_SIGTERM if "SIGTERM" in reason else EXIT_SIGINT
        now = self.clock()
        return LiveResult(outcome, reason, code, now - self._t0, self.pose(), self._ticks, self.faults[self._first_fault:],
                          self._distance_m)

    def stop(self) -> None:
        """The GUI's Stop: zero speed at once and latch (``rearm`` to move again)."""
        self._stop("signal", "stopped by the operator", self.clock())

    def close(self) -> None:
        """Stop the chair, the sensor thread and the source (the drive and recorder stay the caller's)."""
        self.drive.stop("loop closed")
        self._closing.set()
        self.source.close()
        if self._sensor_thread is not None:
            self._sensor_thread.join(timeout=0.5)


# ----- wcnav run -------------------------------------------------------------------------
def adopt_stream_model(params: Params, source: FrameSource) -> tuple[Params, str]:
    """The one sensor model of a run: ``params`` with ``params.sensor`` rebuilt from what the started
    ``source``'s camera reports for its stream (``FrameSource.stream_model``: a live or recorded RealSense
    gives its intrinsics, and its depth range where it has one), and a line for the user saying so when
    that differs from the nominal ``sensor.model`` ('' when it does not, or the source reports nothing).

    Every consumer is then built from the returned ``Params``: perception, the navigator's world model
    (what it may clear as seen), the mount check and the loop's own valid-pixel count. SensorError when
    the camera reports figures outside the ``sensor`` parameters' bounds."""
    stream = source.stream_model
    if stream is None:
        return params, ""
    old = params.sensor
    new = sensor_from_stream(old, stream)
    # a camera stores its intrinsics as float32 (594.21 comes back as 594.2100219...): within a thousandth
    # of a pixel (and a tenth of a millimetre) it agrees with the model, whose exact figures then stand
    if (new.width_px, new.height_px) == (old.width_px, old.height_px) and all(
            abs(getattr(new, k) - getattr(old, k)) <= 1e-3 for k in ("fx", "fy", "cx", "cy")) and all(
            abs(getattr(new, k) - getattr(old, k)) <= 1e-4 for k in ("min_range", "max_range")):
        return params, ""
    i = stream.intrinsics
    said = (f"{i.width}x{i.height}, fx {i.fx:.1f}, fy {i.fy:.1f}, cx {i.cx:.1f}, cy {i.cy:.1f} px"
            + (f", {new.min_range:g}-{new.max_range:g} m" if stream.depth_range_m is not None else ""))
    nominal = (f"{old.width_px}x{old.height_px}, fx {old.fx:.1f}, fy {old.fy:.1f}, cx {old.cx:.1f}, cy {old.cy:.1f} px"
               + (f", {old.min_range:g}-{old.max_range:g} m" if stream.depth_range_m is not None else ""))
    note = f"the camera's own intrinsics ({said}) replace the {old.model} model's nominal ones ({nominal})"
    return replace(params, sensor=new), note


def _default_step_fn(params: Params, floor_plan: Any = None) -> Controller:
    # the same controller as the preview: the route planner over the reactive FLC + DVZ, so a
    # target with no way to it ends as "no route to the target" (exit 4) instead of wandering
    from .planner import PlanningNavigator

    return PlanningNavigator(params, floor_plan=floor_plan)


def _default_observe_fn(params: Params) -> ObserveFn:
    from .perception.pipeline import Perception

    return Perception(params).fast  # a bound method: its ``__self__`` is the perception the loop uses


_OUTCOME_WORDS = {
    "reached": "reached the target",
    "fault": "stopped by a fault",
    "blocked": "stopped: the way stayed blocked",
    "no_route": "stopped: no route to the target",
    "interrupted": "interrupted",
}


def outcome_words(outcome: str, duration: float | None = None) -> str:
    """A run's outcome in plain words for the user (the codes are for scripts and recordings)."""
    if outcome == "duration":
        return f"the {duration:g} s of --duration ended" if duration else "the duration ended"
    return _OUTCOME_WORDS.get(outcome, outcome.replace("_", " "))


def _is_terminal(stream: TextIO) -> bool:
    try:
        return stream.isatty() and sys.stdout.isatty()
    except (AttributeError, ValueError):
        return False


class _LiveStatusLine:
    """One status line, rewritten in place twice a second while ``run`` drives (on a terminal only):
    time, distance to go, mode and speed. The loop is only read (its pose, its last command)."""

    def __init__(self, loop: LiveLoop, target: tuple[float, float], stream: TextIO, period_s: float = 0.5) -> None:
        self.loop, self.target, self.stream, self.period_s = loop, target, stream, period_s
        self._done = threading.Event()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="run-status", daemon=True)
        self._thread.start()

    def line(self) -> str:
        p = self.loop.pose()
        to_go = math.hypot(self.target[0] - p.x, self.target[1] - p.y)
        vl, vr = self.loop.drive.wheel_speeds()
        mode = self.loop.last_mode.value
        return (f"  {time.monotonic() - self._t0:6.1f} s   {to_go:6.2f} m to go   {mode:<4}   "
                f"{0.5 * (vl + vr):+.2f} m/s")

    def _run(self) -> None:
        while not self._done.wait(self.period_s):
            try:
                self.stream.write("\r" + self.line() + "\033[K")
                self.stream.flush()
            except (OSError, ValueError):  # the terminal went away: the run goes on without a status
                return

    def close(self) -> None:
        self._done.set()
        self._thread.join(timeout=1.0)
        try:
            self.stream.write("\r\033[K")
            self.stream.flush()
        except (OSError, ValueError):
            pass


def replay_target_hint(sensor: str) -> str | None:
    """For ``--sensor replay:FILE.mcap``: which target the replay takes, and where the recorded run's
    target lies in it (the replay's odometry starts at the recording's first pose, facing +x)."""
    kind, _, arg = sensor.partition(":")
    if kind != "replay" or not arg.endswith(".mcap"):
        return None
    from .record import RecordingError, iter_messages

    first: Pose | None = None
    recorded: tuple[float, float] | None = None
    try:
        for msg in iter_messages(arg, {"/pose", "/event"}):
            if msg.topic == "/pose" and first is None:
                pos = msg.data.get("pose", {}).get("position", {})
                first = Pose(float(pos.get("x", 0.0)), float(pos.get("y", 0.0)), float(msg.data.get("heading", 0.0)))
            elif msg.topic == "/event" and recorded is None:
                text = str(msg.data.get("text", ""))
                if text.startswith("run: target "):
                    try:
                        x, y = (float(v) for v in text[len("run: target "):].split(","))
                        recorded = (x, y)
                    except ValueError:
                        pass
            if first is not None and recorded is not None:
                break
    except RecordingError:
        return None  # the source reports an unreadable file itself
    frame = "--target is in the replay's odometry frame: origin at the recording's first pose, x forward, y left"
    if first is None or recorded is None:
        return f"replaying {arg}: {frame}"
    c, s = math.cos(first.heading), math.sin(first.heading)
    dx, dy = recorded[0] - first.x, recorded[1] - first.y
    lx, ly = round(c * dx + s * dy, 2) + 0.0, round(-s * dx + c * dy, 2) + 0.0  # + 0.0: no "-0.00"
    return (f"replaying {arg}: {frame}; the recorded run's target {recorded[0]:g},{recorded[1]:g} is "
            f"--target={lx:.2f},{ly:.2f} here")


def run_main(*, sensor: str, drive: str, target: tuple[float, float], params: Params, duration: float | None = None,
             record: str | None = None, bench_test: bool = False, stderr: TextIO | None = None,
             step_fn: Controller | StepFn | None = None, observe_fn: ObserveFn | None = None,
             install_signals: bool = True, floor_plan: Any = None, start: Pose | None = None,
             on_loop: Callable[[LiveLoop], None] | None = None) -> int:
    """``wcnav run``: exit 0 reached or duration ended, 2 bad usage, 3 fault (reason on stderr),
    4 stopped without reaching, 130 Ctrl-C, 143 SIGTERM - always after a stop command was sent.
    ``floor_plan`` (a planner FloorPlan) and ``start`` (the chair's pose in its frame) make a run in the
    plan's frame: the planner starts from the plan, the target and the poses are in its frame.
    The sensor model is ``params.sensor`` updated from the opened camera's own stream
    (``adopt_stream_model``; one line on stderr when that changes it). ``on_loop`` is called with the
    loop once it is built, before it runs (a caller that watches the run)."""
    err = stderr or sys.stderr

    def usage(msg: str) -> int:
        print(f"wcnav run: {msg}", file=err)
        return EXIT_USAGE

    def fault(msg: str) -> int:
        print(f"wcnav run: {msg}", file=err)
        return EXIT_FAULT

    if not all(math.isfinite(v) for v in target):
        return usage("--target: expected two finite numbers X,Y")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        return usage("--duration: must be a positive number of seconds")
    drive_name = drive.partition(":")[0]
    sensor_name = sensor.partition(":")[0]
    if drive_name not in drive_names():
        return usage(f"--drive {drive}: unknown drive (expected one of {', '.join(drive_names())})")
    if sensor_name not in source_names():
        return usage(f"--sensor {sensor}: unknown sensor (expected one of {', '.join(source_names())})")
    if is_real_drive(drive) and not is_live_source(sensor) and not bench_test:
        return usage(f"a real drive ({drive}) with a sensor that does not see the room ({sensor}) needs "
                     "--bench-test (the chair on blocks)")
    from .commission import commissioning_refusal

    if refusal := commissioning_refusal(drive, params, bench_test):  # the gate's chair model must be measured
        return usage(refusal)

    try:
        link = open_drive(drive, params)
    except DriveError as e:
        msg = str(e)
        return usage(msg) if "expected" in msg or "unknown drive" in msg else fault(msg)
    source: FrameSource | None = None
    recorder: Recorder | None = None
    loop: LiveLoop | None = None
    old_handlers: dict[int, Any] = {}
    try:
        holder: dict[str, LiveLoop] = {}

        def pose_fn() -> Pose:
            lp = holder.get("loop")
            return lp.pose() if lp is not None else link.odometry()

        try:
            source = open_source(sensor, params, SourceContext(pose_fn=pose_fn))
            source.start()
        except NoDeviceError as e:
            return fault(str(e))
        except SensorError as e:
            return fault(str(e)) if is_live_source(sensor) else usage(str(e))
        try:
            params, model_note = adopt_stream_model(params, source)
        except SensorError as e:
            return fault(str(e))
        if model_note:
            print(f"wcnav run: {model_note}", file=err)
        try:
            step = step_fn or _default_step_fn(params, floor_plan)
            observe = observe_fn or _default_observe_fn(params)
        except ImportError as e:
            return fault(f"the navigator is not available ({e})")
        if record:
            try:
                recorder = Recorder(record, disparity_a=params.sensor.disparity_a,
                                    disparity_b=params.sensor.disparity_b,
                                    metadata={"sensor": sensor, "drive": drive, "target": f"{target[0]},{target[1]}"})
            except RecordingError as e:
                return usage(str(e))
            if model_note:
                recorder.event(time.monotonic(), f"sensor: {model_note}")
        loop = LiveLoop(source, link, step, params, recorder, observe_fn=observe, origin=start)
        holder["loop"] = loop
        if on_loop is not None:
            on_loop(loop)
        if install_signals and threading.current_thread() is threading.main_thread():
            def on_signal(signum: int, frame: object) -> None:
                loop_ = holder["loop"]
                loop_.request_stop("interrupted (SIGTERM)" if signum == signal.SIGTERM else "interrupted (Ctrl-C)")

            for sig in (signal.SIGINT, signal.SIGTERM):
                old_handlers[sig] = signal.signal(sig, on_signal)
        if (hint := replay_target_hint(sensor)) is not None:
            print(f"wcnav run: {hint}", file=err)
        status = _LiveStatusLine(loop, target, err) if _is_terminal(err) else None
        try:
            result = loop.run(target, duration)
        finally:
            if status is not None:
                status.close()
        p = result.pose
        to_go = math.hypot(target[0] - p.x, target[1] - p.y)
        print(f"wcnav run: {outcome_words(result.outcome, duration)} after {result.time_s:.1f} s; the chair stopped "
              f"at x {p.x:.2f} m, y {p.y:.2f} m, heading {math.degrees(p.heading):.0f}°, {to_go:.2f} m from the target "
              f"({result.distance_m:.1f} m driven by odometry: its drift grows with the distance)")
        if result.exit_code == EXIT_FAULT:
            print(f"wcnav run: stopped: {result.reason}", file=err)
        elif result.exit_code == EXIT_STOPPED:
            print(f"wcnav run: stopped without reaching the target: {result.reason}", file=err)
        elif result.exit_code in (EXIT_SIGINT, EXIT_SIGTERM):
            print(f"wcnav run: {result.reason}; the chair was stopped", file=err)
        return result.exit_code
    finally:
        # every path: stop first, then release
        link.stop("run ended")
        for sig, h in old_handlers.items():
            signal.signal(sig, h)
        if loop is not None:
            loop.close()
        elif source is not None:
            source.close()
        link.close()
        if recorder is not None:
            recorder.close()
