"""The child-process side of the preview and the execution: no Qt here.

The simulation and the control loop run in a child process, not a thread of the GUI's process: Python
threads share one interpreter lock, and a busy simulation thread makes every lock hand-over of the GUI
thread (each OpenGL call of a frame releases it) wait up to the switch interval, so the GUI would stall
for hundreds of milliseconds. In a process the loop keeps its own pace, and the GUI reads what it sends.

Messages on the pipe (child -> GUI): ``("progress", f)``, ``("result", SimResult)``, ``("error", line)``,
``("cancelled",)`` for a preview; ``("started",)``, ``("ticks", [Telemetry, ...])``, ``("cloud", CloudFrame)``,
``("ended", outcome, reason, fault, stop_tick)`` for an execution. A cloud is decimated and coloured here,
so the GUI thread only uploads it (at most ``scene.CLOUD_MAX_POINTS`` points, float32: under 1 MB). The GUI -> child direction
is two shared flags (stop, hold) and a shared tick counter, so a Stop needs no message round trip.

Safety: the execution child checks the stop flag before every control tick and sends the stop command
at once; it also stops the chair when the GUI's process disappears (its parent changes or the pipe breaks).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from wcnav_core.config import Params

from .scene import cloud_for_view

CLOUD_MIN_INTERVAL_S = 1.0 / 30.0  # the GUI shows at most this often: older clouds are not sent
TICK_FLUSH_S = 1.0 / 50.0  # ticks are batched this long at most (the plots get every tick)


@dataclass(frozen=True)
class Telemetry:
    """The state of an executing run at one control tick, for the status bar and the views (SI units)."""

    t: float = 0.0  # [s] since the run began
    x: float = 0.0  # [m]
    y: float = 0.0  # [m]
    heading: float = 0.0  # [rad]
    v_left: float = 0.0  # [m/s] sent this tick
    v_right: float = 0.0  # [m/s]
    mode: str = "STOP"
    intrusion: float = 0.0
    sensor_hz: float = 0.0  # frames per second over the last second
    link: str = "—"  # drive link state
    latency_ms: float = math.nan  # compute time of the tick [ms]


@dataclass(frozen=True)
class CloudFrame:
    """A live cloud ready for the 3D view: decimated, float32, with its height colours."""

    points: np.ndarray  # (N, 3) float32 [m], world frame
    colors: np.ndarray  # (N, 4) float32 RGBA
    t: float = 0.0  # [s] when the frame was taken, in the run's time

    @staticmethod
    def of(points: np.ndarray, t: float = 0.0) -> CloudFrame:
        pts, colors = cloud_for_view(points)
        return CloudFrame(pts, colors, t)


@dataclass(frozen=True)
class RunSpec:
    """Everything a child needs (picklable)."""

    scenario: Any
    params: Params
    target: tuple[float, float]
    sensor: str = "sim"
    drive: str = "sim"
    seed: int = 0
    realtime: float = 1.0  # 1 = the control rate; >1 faster (simulated worlds only); 0 unpaced
    resolution: tuple[int, int] = (160, 120)
    sensor_hz: float = 10.0
    max_duration_s: float | None = None
    floor_plan: Any = None  # a planner FloorPlan (in the world's frame) the route planner starts from


def _controller_factory(spec: RunSpec) -> Any:
    """The simulator's controller for this run: the default planner, given the floor plan when there is one."""
    if spec.floor_plan is None:
        return None
    from wcnav_core.planner import PlanningNavigator

    plan = spec.floor_plan
    return lambda params: PlanningNavigator(params, floor_plan=plan)


def one_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return text[0] if text else type(e).__name__


# --------------------------------------------------------------------------- preview
SNAPSHOT_CELL_M = 0.15  # obstacle columns of the live snapshot world [m]
SNAPSHOT_MAX_COLUMNS = 600  # the nearest ones are kept (the simulated Kinect raycasts each)


def snapshot_world(sensor: str, params: Params, target: tuple[float, float], *, frames: int = 10,
                   timeout_s: float = 4.0) -> Any:
    """What a live sensor sees now, as a world to preview in (DESIGN.md, "Safety rules").

    Reads up to ``frames`` valid frames, runs the chair's own perception on each (floor and body removed,
    wheelchair frame) and turns the obstacle points into vertical boxes on a 0.15 m grid, each from the
    lowest to the highest point of its column (so a table top stays a suspended obstacle). The chair stands
    at the origin facing +x: the odometry frame in which a live target is given.
    """
    from wcnav_core.perception.pipeline import Perception
    from wcnav_core.scenario import Obstacle, Scenario, Target
    from wcnav_core.sensors.base import open_source
    from wcnav_core.types import Pose

    source = open_source(sensor, params)
    pts: list[np.ndarray] = []
    try:
        source.start()
        perception = Perception(params)
        t_end = time.monotonic() + timeout_s
        while len(pts) < frames and time.monotonic() < t_end and not source.ended:
            frame = source.read(0.2)
            if frame is None:
                continue
            obs = perception.fast(frame)
            if not obs.blind and len(obs.points):
                pts.append(np.asarray(obs.points, dtype=np.float64))
    finally:
        source.close()
    if not pts:
        raise RuntimeError(f"{sensor}: no valid frame to preview on (is the sensor connected and seeing the room?)")
    cloud = np.vstack(pts)
    cells = np.floor(cloud[:, :2] / SNAPSHOT_CELL_M).astype(np.int64)
    keys, inverse = np.unique(cells, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    zmin = np.full(len(keys), np.inf)
    zmax = np.full(len(keys), -np.inf)
    np.minimum.at(zmin, inverse, cloud[:, 2])
    np.maximum.at(zmax, inverse, cloud[:, 2])
    centres = (keys + 0.5) * SNAPSHOT_CELL_M
    order = np.argsort(np.hypot(centres[:, 0], centres[:, 1]))[:SNAPSHOT_MAX_COLUMNS]
    obstacles = []
    for k in order:
        lo, hi = max(float(zmin[k]), 0.0), max(float(zmax[k]), float(zmin[k]) + 0.05)
        obstacles.append(Obstacle("box", (float(centres[k, 0]), float(centres[k, 1]), (lo + hi) / 2),
                                  (SNAPSHOT_CELL_M, SNAPSHOT_CELL_M, hi - lo), name=f"seen {len(obstacles)}"))
    return Scenario(name="live snapshot", description=f"what {sensor} saw ({len(pts)} frames)", duration_s=120.0,
                    start=Pose(0.0, 0.0, 0.0), target=Target(float(target[0]), float(target[1])),
                    obstacles=tuple(obstacles), source=f"live:{sensor}")


PREVIEW_NICENESS = 10  # added to the preview child's nice value: it is background work (see preview_main)


def lower_priority(increment: int) -> None:
    """Make this process (its calling thread, and the threads it starts later) yield the CPU to others:
    raise its nice value by ``increment``. Never used for the execution child, whose control loop drives
    the chair."""
    if hasattr(os, "nice"):
        try:
            os.nice(increment)
        except OSError:  # not allowed here: run at the normal priority
            pass


def preview_main(conn: Any, cancel: Any, spec: RunSpec) -> None:
    """Run ``simulate`` and send its progress and result. With a live sensor, first build the world from
    what it sees now and send it (``("world", Scenario)``).

    The preview is background work: it runs at a lower priority (``PREVIEW_NICENESS``), so on a machine
    with few cores the GUI thread (and Xvfb/llvmpipe drawing its frames) gets the CPU first when both are
    ready to run; on an idle core the preview still runs at full speed."""
    lower_priority(PREVIEW_NICENESS)
    last = [-1]

    def progress(frac: float) -> None:
        pct = int(100 * min(max(frac, 0.0), 1.0))
        if pct != last[0]:  # at most 101 messages a run
            last[0] = pct
            conn.send(("progress", pct / 100.0))

    try:
        from wcnav_core.sim.loop import simulate

        scenario = spec.scenario
        if spec.sensor.partition(":")[0] != "sim":
            scenario = snapshot_world(spec.sensor, spec.params, spec.target)
            conn.send(("world", scenario))
        result = simulate(scenario, spec.params, seed=spec.seed, resolution=spec.resolution,
                          sensor_hz=spec.sensor_hz, progress=progress, cancel=cancel.is_set, target=spec.target,
                          controller_factory=_controller_factory(spec))
        conn.send(("cancelled",) if cancel.is_set() else ("result", result))
    except (BrokenPipeError, EOFError):
        return
    except Exception as e:  # reported as one line; the GUI shows it
        conn.send(("error", one_line(e)))
    finally:
        conn.close()


# --------------------------------------------------------------------------- execution
class SensorTap:
    """Keeps the simulated Kinect's latest depth frame and turns it into the cloud the operator sees.

    Perception hands the navigator only the obstacle points; the 3D view shows the whole cloud, floor
    included, as the Kinect delivers it. The tap wraps the session's ``kinect.render`` so nothing is
    rendered twice.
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

    def has_new(self) -> bool:
        return self._latest is not None

    def drop(self) -> None:
        self._latest = None

    def take_cloud(self) -> np.ndarray | None:
        """The newest frame as world points (N, 3) float32 [m], or None when no new frame came."""
        if self._latest is None:
            return None
        frame, pose = self._latest
        self._latest = None
        if self._rays is None or self._rays.shape[0] != frame.depth.size:
            from wcnav_core.geometry import pixel_rays

            self._rays = pixel_rays(frame.intrinsics).reshape(-1, 3).astype(np.float32)
        depth = frame.depth.reshape(-1)
        ok = np.isfinite(depth)
        cam = self._rays[ok] * depth[ok, None]
        origin, rot = self.kinect.camera_pose(pose)
        return (cam @ rot.T.astype(np.float32) + origin.astype(np.float32)).astype(np.float32)


class _Outbox:
    """Batches ticks and rate-limits clouds towards the GUI; a broken pipe means the GUI is gone."""

    def __init__(self, conn: Any) -> None:
        self.conn = conn
        self.ticks: list[Telemetry] = []
        self.last_flush = time.monotonic()
        self.last_cloud = -math.inf
        self.parent = os.getppid()

    def gui_alive(self) -> bool:
        return os.getppid() == self.parent

    def tick(self, tel: Telemetry) -> None:
        self.ticks.append(tel)
        now = time.monotonic()
        if now - self.last_flush >= TICK_FLUSH_S:
            self.flush(now)

    def flush(self, now: float | None = None) -> None:
        if self.ticks:
            self.conn.send(("ticks", self.ticks))
            self.ticks = []
        self.last_flush = now if now is not None else time.monotonic()

    def cloud_due(self) -> bool:
        return time.monotonic() - self.last_cloud >= CLOUD_MIN_INTERVAL_S

    def cloud(self, pts: np.ndarray, t: float = 0.0) -> None:
        self.last_cloud = time.monotonic()
        self.conn.send(("cloud", CloudFrame.of(pts, t)))

    def end(self, outcome: str, reason: str, fault: bool, stop_tick: int | None) -> None:
        try:
            self.flush()
            self.conn.send(("ended", outcome, reason, fault, stop_tick))
        except (BrokenPipeError, EOFError, OSError):
            pass


def execute_main(conn: Any, stop: Any, hold: Any, ticks: Any, spec: RunSpec) -> None:
    """The execution loop: the simulated world, or the live loop on a real sensor and drive."""
    out = _Outbox(conn)
    try:
        if spec.sensor.partition(":")[0] == "sim" and spec.drive == "sim":
            _execute_sim(out, stop, hold, ticks, spec)
        else:
            _execute_live(out, stop, ticks, spec)
    finally:
        conn.close()


def _pace(wall0: float, n: int, dt: float, realtime: float, stop: Any) -> None:
    """Wait for tick n's due time, in short slices so a Stop is seen at once."""
    if realtime <= 0:
        return
    due = wall0 + n * dt / realtime
    while not stop.is_set() and (rest := due - time.monotonic()) > 0:
        stop.wait(min(rest, 0.01))


def _execute_sim(out: _Outbox, stop: Any, hold: Any, ticks: Any, spec: RunSpec) -> None:
    try:
        from wcnav_core.sim.loop import SimSession

        session = SimSession(spec.scenario, spec.params, seed=spec.seed, resolution=spec.resolution,
                             sensor_hz=spec.sensor_hz, target=spec.target, controller_factory=_controller_factory(spec))
        tap = SensorTap(session)
    except Exception as e:
        out.end("stopped", f"cannot start the simulated world: {one_line(e)}", True, None)
        return
    dt = 1.0 / spec.params.supervisor.control_hz
    wall0 = time.monotonic()
    frame_times: list[float] = []
    n = 0
    try:
        out.conn.send(("started",))
        while True:
            while hold.is_set() and not stop.is_set():
                stop.wait(0.01)
            if stop.is_set() or not out.gui_alive():
                # the stop command: the simulated chair gets no motion command after it and stands still
                # from this tick; it is sent as a tick of its own, so the GUI's record of the commands shows it
                pose = session.pose
                out.tick(Telemetry(session.t, pose.x, pose.y, pose.heading, 0.0, 0.0, "STOP", 0.0,
                                   float(len(frame_times)), "simulated: stopped", 0.0))
                out.end("stopped", "the GUI went away" if not stop.is_set() else "Stop", True, n)
                return
            ticks.value = n + 1  # tick n+1 begins (the GUI reads this when Stop is pressed)
            t_start = time.perf_counter()
            sample = session.step()
            latency_ms = 1e3 * (time.perf_counter() - t_start)
            n += 1
            fresh = tap.has_new()
            if fresh:
                frame_times.append(sample.t)
            frame_times = [t for t in frame_times if t > sample.t - 1.0]
            pose = session.pose
            out.tick(Telemetry(session.t, pose.x, pose.y, pose.heading, sample.v_left, sample.v_right, sample.mode,
                               sample.intrusion, float(len(frame_times)), "simulated: ok", latency_ms))
            if fresh:
                if out.cloud_due():
                    cloud = tap.take_cloud()
                    if cloud is not None:
                        out.cloud(cloud, session.t)
                else:
                    tap.drop()  # the GUI would not show it in time: the next frame replaces it
            if session.finished:
                r = session.result
                out.end(r.outcome, "Target reached" if r.reached else (r.reason or r.verdict()), not r.reached, None)
                return
            if spec.max_duration_s is not None and session.t >= spec.max_duration_s:
                out.end("stopped", f"execution limit of {spec.max_duration_s:.0f} s reached", True, n)
                return
            _pace(wall0, n, dt, spec.realtime, stop)
    except (BrokenPipeError, EOFError, OSError):
        return  # the GUI is gone; the simulated chair stands still
    except Exception as e:  # a controller or simulator exception is a fault: stop and latch
        out.end("stopped", f"fault: {one_line(e)}", True, n)


def _execute_live(out: _Outbox, stop: Any, ticks: Any, spec: RunSpec) -> None:
    """A real (or replayed) sensor and drive through ``wcnav_core.live.LiveLoop``; the stop goes out first
    on every path."""
    try:
        from wcnav_core.drive import open_drive
        from wcnav_core.live import LiveLoop, _default_observe_fn, _default_step_fn, adopt_stream_model
        from wcnav_core.sensors.base import SourceContext, open_source
    except ImportError as e:
        out.end("stopped", f"live execution is not available: {one_line(e)}", True, None)
        return
    link = None
    source = None
    loop = None
    n = 0
    try:
        try:
            link = open_drive(spec.drive, spec.params)
            holder: dict[str, Any] = {}
            source = open_source(spec.sensor, spec.params, SourceContext(
                pose_fn=lambda: holder["loop"].pose() if "loop" in holder else link.odometry()))
            source.start()
            params, _note = adopt_stream_model(spec.params, source)  # the camera's own intrinsics, if it has any
            loop = LiveLoop(source, link, _default_step_fn(params), params, None,
                            observe_fn=_default_observe_fn(params))
            holder["loop"] = loop
            loop.begin(spec.target, spec.max_duration_s)
        except Exception as e:
            out.end("stopped", f"cannot start: {one_line(e)}", True, None)
            return
        out.conn.send(("started",))
        dt = loop.period
        wall0 = time.monotonic()
        cloud_seq = -1
        while True:
            if stop.is_set() or not out.gui_alive():
                loop.stop()  # zero speed at once, latched in the loop too
                out.end("stopped", "Stop" if stop.is_set() else "the GUI went away", True, n)
                return
            ticks.value = n + 1
            t_start = time.perf_counter()
            sample, _cloud, info = loop.step()
            n += 1
            status = loop.status
            out.tick(Telemetry(sample.t, sample.x, sample.y, sample.heading_rad, sample.v_left, sample.v_right,
                               sample.mode, sample.intrusion, float(status.sensor_hz), str(status.link),
                               1e3 * (time.perf_counter() - t_start)))
            if out.cloud_due():  # what perception saw last, for the 3D view (obstacle points, world frame)
                cloud = loop.latest_cloud(since=cloud_seq)
                if cloud is not None:
                    cloud_seq = cloud.seq
                    out.cloud(cloud.points, cloud.stamp)
            if info.outcome:
                reached = info.outcome == "reached"
                out.end(info.outcome, "Target reached" if reached else (info.reason or info.outcome),
                        info.outcome not in ("reached", "duration"), None)
                return
            _pace(wall0, n, dt, 1.0, stop)  # a real chair runs at the control rate, never faster
    except (BrokenPipeError, EOFError, OSError) as e:
        if loop is not None:
            loop.stop()
        out.end("stopped", f"fault: {one_line(e)}", True, n)
    except Exception as e:  # port vanished, sensor stale...: stop, latch, say why
        if loop is not None:
            loop.stop()
        out.end("stopped", f"fault: {one_line(e)}", True, n)
    finally:
        if link is not None:
            try:
                link.stop("GUI execution ended")
            except Exception:
                pass
        if loop is not None:
            loop.close()
        elif source is not None:
            source.close()
        if link is not None:
            try:
                link.close()
            except Exception:
                pass
