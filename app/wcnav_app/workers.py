"""Work off the GUI thread — and off the GUI's process: the preview simulation and the execution loop.

Each worker is a ``QThread`` that starts a child process (``wcnav_app.runner``, no Qt) and relays what
it sends as Qt signals and mailboxes. Why a process: see ``runner``'s docstring (the interpreter lock).
The GUI reads the newest telemetry and cloud from one-slot mailboxes on its own timer, so stale frames are
dropped (STYLE.md rule 7), and every tick goes to a bounded history for the plots. Stop is a shared flag the
child checks before every control tick, so the stop command goes out within one tick.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
from collections import deque
from typing import Any

from PySide6.QtCore import QThread, Signal

from wcnav_core.config import Params

from .models import Fingerprint, Preview
from .runner import RunSpec, Telemetry, execute_main, one_line, preview_main

_CTX: Any = None
_CTX_LOCK = threading.Lock()
# the forkserver imports these once; every preview or execution then forks from it in milliseconds
_PRELOAD = ["wcnav_app.runner", "wcnav_core.sim.loop", "wcnav_core.navigator", "wcnav_core.perception.pipeline"]


def mp_context() -> Any:
    """The multiprocessing context for the children: a fork server (never a fork of the GUI's process,
    whose Qt and OpenGL threads make forking unsafe)."""
    global _CTX
    with _CTX_LOCK:
        if _CTX is None:
            ctx = mp.get_context("forkserver")
            ctx.set_forkserver_preload(_PRELOAD)
            _CTX = ctx
        return _CTX


def warm_up() -> None:
    """Start the fork server now, from a background thread: its interpreter start and the imports it
    preloads (about a second of CPU) then run while the operator sets up, instead of competing with the
    GUI during the first preview (which then waited ~0.5 s for the server to answer)."""
    def start() -> None:
        try:
            from multiprocessing import forkserver

            mp_context()  # the preload list is set before the server starts
            forkserver.ensure_running()
        except Exception:  # the first preview starts it then, as before
            pass

    threading.Thread(target=start, name="wcnav-forkserver-warm-up", daemon=True).start()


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
    """Runs ``wcnav_core.sim.loop.simulate`` in a child process for the inputs of its fingerprint."""

    progressed = Signal(float)  # 0..1
    done = Signal(object)  # Preview
    failed = Signal(str)  # one line
    cancelled = Signal()
    world = Signal(object)  # the world a live sensor's snapshot made (before ``done``)

    def __init__(self, scenario: Any, params: Params, fingerprint: Fingerprint, *, seed: int = 0,
                 resolution: tuple[int, int] = (160, 120), sensor_hz: float = 10.0, floor_plan: Any = None) -> None:
        super().__init__()
        self.fingerprint = fingerprint
        self.spec = RunSpec(scenario, params, fingerprint.target, sensor=fingerprint.sensor, seed=seed,
                            resolution=resolution, sensor_hz=sensor_hz, floor_plan=floor_plan)
        ctx = mp_context()
        self._cancel = ctx.Event()

    def cancel(self) -> None:
        self._cancel.set()

    def run(self) -> None:
        ctx = mp_context()
        parent, child = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=preview_main, args=(child, self._cancel, self.spec), daemon=True,
                           name="wcnav-preview")
        try:
            proc.start()
        except Exception as e:
            self.failed.emit(f"cannot start the preview: {one_line(e)}")
            return
        finally:
            child.close()
        try:
            while True:
                if not parent.poll(0.1):
                    if not proc.is_alive() and not parent.poll(0):
                        self.failed.emit(f"the preview process ended unexpectedly (exit {proc.exitcode})")
                        return
                    continue
                msg = parent.recv()
                kind = msg[0]
                if kind == "progress":
                    self.progressed.emit(msg[1])
                elif kind == "world":
                    self.world.emit(msg[1])
                elif kind == "result":
                    self.done.emit(Preview(msg[1], self.fingerprint))
                    return
                elif kind == "error":
                    self.failed.emit(msg[1])
                    return
                elif kind == "cancelled":
                    self.cancelled.emit()
                    return
        except (EOFError, OSError):
            self.failed.emit(f"the preview process ended unexpectedly (exit {proc.exitcode})")
        finally:
            parent.close()
            proc.join(5.0)
            if proc.is_alive():
                proc.terminate()
                proc.join(1.0)


class ExecutionWorker(QThread):
    """Runs the execution loop in a child process until the target is reached, a Stop, or a fault.

    ``realtime``: 1.0 paces the loop at the control rate (what a real chair needs, and always used on
    hardware); larger values run a simulated world faster (tests, benchmarks); 0 runs it unpaced.
    """

    ended = Signal(str, str, bool)  # outcome, reason, fault (a fault latches like a Stop)
    started_run = Signal()

    def __init__(self, scenario: Any, params: Params, target: tuple[float, float], *, sensor: str = "sim",
                 drive: str = "sim", seed: int = 0, realtime: float = 1.0, resolution: tuple[int, int] = (160, 120),
                 sensor_hz: float = 10.0, max_duration_s: float | None = None, floor_plan: Any = None) -> None:
        super().__init__()
        self.spec = RunSpec(scenario, params, target, sensor, drive, seed, realtime, resolution, sensor_hz,
                            max_duration_s, floor_plan)
        ctx = mp_context()
        self._stop = ctx.Event()
        self._hold = ctx.Event()
        self._ticks = ctx.RawValue("l", 0)  # the child's tick counter, read when Stop is pressed
        self.mailbox = Mailbox()  # the latest telemetry (the views show only the newest state)
        self.clouds = Mailbox()  # the latest sensor cloud, world frame (N, 3): stale clouds are dropped
        # every tick for the plots; bounded, so a GUI that falls behind loses old rows, never memory
        self.history: deque[Telemetry] = deque(maxlen=4096)
        # what the drive was told, tick by tick (v_left, v_right [m/s], mode), in the order sent; never drained,
        # bounded: the last 20 minutes at 20 Hz. The stop command is the last row of a stopped run.
        self.commands: deque[tuple[float, float, str]] = deque(maxlen=24_000)
        self.stop_reason = ""
        self.ticks_at_stop: int | None = None  # the child's tick when Stop was pressed
        self.stop_sent_tick: int | None = None  # the child's tick when it sent the stop command
        self.ticks = 0  # ticks received
        self.proc: Any = None

    @property
    def child_ticks(self) -> int:
        return int(self._ticks.value)

    def request_stop(self, reason: str = "Stop pressed") -> None:
        """Thread-safe and immediate: the child sends the stop command before its next tick."""
        if not self._stop.is_set():
            self.stop_reason = reason
            self.ticks_at_stop = int(self._ticks.value)
            self._stop.set()

    def hold_simulation(self) -> None:
        """Freeze the simulated world where it is (the screenshot of an execution); Stop still works."""
        self._hold.set()

    @property
    def stop_requested(self) -> bool:
        return self._stop.is_set()

    def drain_history(self) -> list[Telemetry]:
        """The ticks since the last call (GUI thread)."""
        out: list[Telemetry] = []
        while True:
            try:
                out.append(self.history.popleft())
            except IndexError:
                return out

    def run(self) -> None:
        ctx = mp_context()
        parent, child = ctx.Pipe(duplex=False)
        self.proc = proc = ctx.Process(target=execute_main, args=(child, self._stop, self._hold, self._ticks, self.spec),
                                       daemon=True, name="wcnav-execute")
        try:
            proc.start()
        except Exception as e:
            self.ended.emit("stopped", f"cannot start the execution: {one_line(e)}", True)
            return
        finally:
            child.close()
        ended = False
        try:
            while True:
                if not parent.poll(0.1):
                    if not proc.is_alive() and not parent.poll(0):
                        break
                    continue
                msg = parent.recv()
                kind = msg[0]
                if kind == "ticks":
                    rows = msg[1]
                    self.ticks += len(rows)
                    self.history.extend(rows)
                    self.commands.extend((r.v_left, r.v_right, r.mode) for r in rows)
                    self.mailbox.put(rows[-1])
                elif kind == "cloud":
                    self.clouds.put(msg[1])
                elif kind == "started":
                    self.started_run.emit()
                elif kind == "ended":
                    _, outcome, reason, fault, stop_tick = msg
                    self.stop_sent_tick = stop_tick
                    if outcome == "stopped" and reason == "Stop":
                        reason = self.stop_reason or "Stop pressed"
                    self.ended.emit(outcome, reason, bool(fault))
                    ended = True
                    break
        except (EOFError, OSError):
            pass
        finally:
            parent.close()
            proc.join(5.0)
            if proc.is_alive():  # it did not stop by itself: SIGTERM (the live loop stops the chair on it)
                proc.terminate()
                proc.join(2.0)
        if not ended:
            self.ended.emit("stopped", f"the execution process ended unexpectedly (exit {proc.exitcode})", True)
