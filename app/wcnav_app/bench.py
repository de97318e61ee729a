"""GUI benchmarks (issue 7, "Responsiveness"): printed figures, never asserted.

    python -m wcnav_app.bench [--json FILE] [--minutes M] [--quick]

* ``gui_block_ms_preview`` / ``gui_block_ms_execute``: the longest time the GUI thread was busy (a 5 ms
  timer's lateness) while a preview ran and while a simulated execution streamed clouds, poses and speeds
  at the real control rate. Target: ≤ 50 ms. ``gui_block_ms_idle`` is the same meter with nothing running,
  for as long as the execution (``--idle-s``): the machine's own scheduling noise (large on a loaded
  machine; compare against it).
* The lateness mixes two things, so each phase (idle, preview, execute) also reports them apart:

  - ``gui_dispatch_ms_*`` / ``gui_dispatch_p99_ms_*``: the longest single event dispatch on the GUI thread
    (every event, timer and queued slot goes through ``QApplication.notify``, which the benchmark's own
    application class times; nested dispatches count in the outermost one). ``gui_dispatch_longest_*``
    names the longest ones: the event type, the receiver (class:objectName) and the first Python function
    the dispatch entered (the slot or handler), each with the GUI thread's CPU time, run-queue wait and
    cyclic-collector time inside it (``gui_gc_max_ms_*``: the longest collector pass on the GUI thread).
    This is the time spent in the handlers: what our code controls. ``gui_dispatch_cpu_ms_*``: the same
    per-dispatch figures in GUI-thread CPU time. ``gui_dispatch_kinds_*``: per kind of dispatch (event
    type, receiver, slot) its count, median, p99 and longest time: a kind with a small median and a
    large maximum was stretched by the machine, not by its own work.
  - ``gui_paintgl_ms_*``: the longest ``paintGL`` of the 3D view (part of an UpdateRequest dispatch,
    which also swaps the buffers).
  - ``gui_thread_cpu_s_*`` against ``gui_thread_wall_s_*``: the GUI thread's CPU time (``time.thread_time``)
    over the phase's wall time; ``gui_runqueue_wait_s_*``: the time the kernel kept the runnable GUI thread
    waiting for a CPU (``/proc/self/task/<tid>/schedstat``), and ``gui_worst_late_runqueue_ms_*`` that wait
    inside the worst lateness, next to ``gui_worst_late_dispatch_ms_*``, the longest dispatch overlapping it,
    and ``gui_worst_late_busy_ms_*``, all the dispatching inside it. ``gui_busy_stretch_ms_*``: the
    longest run of dispatches back to back (several queued handlers block like one long one).
    ``machine_busy_pct_*`` / ``machine_steal_pct_*``: all CPUs' busy and hypervisor-steal share (``/proc/stat``);
    ``cpu_s_{gui,children,xvfb,other}_*``: who used that CPU time: the GUI's process, its child processes
    (the preview or execution child), the X server, everything else on the machine.
    A lateness made of run-queue wait, with short dispatches, is CPU contention, not a blocked GUI thread.
  - ``machine_chunk_ms_*``: the same ~1 ms of pure Python run back to back before the phases: its median
    and its longest wall and CPU time (a virtual machine's host may stop the guest's CPU, and the guest
    counts that time as CPU time too): the floor under the per-dispatch figures.
* ``view3d_fps_30k``: frames per second of the 3D view when every frame brings a new 30,000-point cloud
  (upload included), under Mesa's software OpenGL. Target: ≥ 15. Needs an X display (run it under
  ``xvfb-run``); skipped on the offscreen platform, which has no OpenGL widgets.
* ``rss_mb_*``: resident memory over M minutes (default 10) of simulated execution run back to back in the
  window, sampled after each run. Target: flat.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import statistics
import sys
import threading
import time
from pathlib import Path
from typing import Any


def _rss_mb() -> float:
    with open("/proc/self/statm", encoding="ascii") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _percentiles(values: list[float]) -> tuple[float, float]:
    """(max, p99) of durations in seconds, as milliseconds."""
    v = sorted(values) or [0.0]
    return 1e3 * v[-1], 1e3 * v[int(0.99 * (len(v) - 1))]


def _schedstat_reader() -> Any:
    """A function giving this thread's (CPU time, run-queue wait) [s] from the kernel's schedstat, or
    None where there is none. Call it on the thread to measure; the file stays open for cheap re-reads."""
    try:
        fd = os.open(f"/proc/self/task/{threading.get_native_id()}/schedstat", os.O_RDONLY)
    except OSError:
        return None

    def read() -> tuple[float, float]:
        f = os.pread(fd, 128, 0).split()
        return int(f[0]) / 1e9, int(f[1]) / 1e9

    try:
        read()
    except (OSError, ValueError, IndexError):
        os.close(fd)
        return None
    return read


def _process_runqueue_wait() -> float:
    """The run-queue wait [s] summed over this process's threads now (schedstat; 0 where unreadable)."""
    total = 0.0
    try:
        tids = os.listdir("/proc/self/task")
    except OSError:
        return 0.0
    for tid in tids:
        try:
            with open(f"/proc/self/task/{tid}/schedstat", encoding="ascii") as f:
                total += int(f.read().split()[1]) / 1e9
        except (OSError, ValueError, IndexError):
            pass
    return total


def _cpu_by_owner() -> dict[str, float]:
    """CPU time [s] used so far by: this process (``gui``), its descendants (``children``: the fork server
    and the preview and execution children, with the children it has reaped), the X servers (``xvfb``),
    from /proc/<pid>/stat. Zeros where unreadable."""
    hz = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    procs: dict[int, tuple[int, str, float]] = {}  # pid -> (ppid, comm, own + reaped children's CPU)
    try:
        pids = [int(p) for p in os.listdir("/proc") if p.isdigit()]
    except OSError:
        return {"gui": 0.0, "children": 0.0, "xvfb": 0.0}
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as f:
                text = f.read()
        except OSError:
            continue
        comm = text[text.index("(") + 1 : text.rindex(")")]
        f2 = text[text.rindex(")") + 2 :].split()
        # fields after comm: state(0) ppid(1) ... utime(11) stime(12) cutime(13) cstime(14)
        procs[pid] = (int(f2[1]), comm, sum(int(x) for x in f2[11:15]) / hz)
    me = os.getpid()
    children = 0.0
    for pid, (_ppid, _comm, cpu) in procs.items():
        q, seen = pid, 0
        while q in procs and q != me and seen < 64:
            q, seen = procs[q][0], seen + 1
        if q == me and pid != me:
            children += cpu
    gui = procs.get(me, (0, "", 0.0))[2]
    xvfb = sum(cpu for _pp, comm, cpu in procs.values() if comm.startswith("Xvfb"))
    return {"gui": gui, "children": children, "xvfb": xvfb}


def _cpu_ticks() -> tuple[int, int, int]:
    """(busy, steal, total) clock ticks of all CPUs since boot (/proc/stat); zeros where unreadable."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return 0, 0, 0
    idle = v[3] + (v[4] if len(v) > 4 else 0)
    steal = v[7] if len(v) > 7 else 0
    total = sum(v[:8])
    return total - idle - steal, steal, total


class BlockMeter:
    """Measures how late a 5 ms timer fires on the GUI thread: the GUI thread's longest block.

    Each tick also notes how long the kernel kept the thread waiting for a CPU since the last tick, so the
    worst lateness can be split into run-queue wait and the rest."""

    def __init__(self, interval_ms: int = 5) -> None:
        from PySide6.QtCore import Qt, QTimer

        self.interval = interval_ms / 1000.0
        self.gaps: list[float] = []
        self.waits: list[float] = []  # run-queue wait [s] between the tick before and this one
        self.ends: list[float] = []  # perf_counter of each tick
        self._sched = _schedstat_reader()
        self._last = time.perf_counter()
        self._last_wait = 0.0
        self.timer = QTimer()
        self.timer.setObjectName("bench_block_meter")
        self.timer.setInterval(interval_ms)
        self.timer.setTimerType(Qt.TimerType.PreciseTimer)  # a coarse timer may fire up to 5 % late by design
        self.timer.timeout.connect(self._tick)

    def _wait_now(self) -> float:
        return self._sched()[1] if self._sched is not None else 0.0

    def _tick(self) -> None:
        now = time.perf_counter()
        wait = self._wait_now()
        self.gaps.append(max(0.0, now - self._last - self.interval))
        self.waits.append(wait - self._last_wait)
        self.ends.append(now)
        self._last, self._last_wait = now, wait

    def start(self) -> None:
        self.gaps.clear()
        self.waits.clear()
        self.ends.clear()
        self._last = self._t_start = time.perf_counter()
        self._last_wait = self._wait_now()
        self.timer.start()

    def stop(self) -> dict[str, Any]:
        self.timer.stop()
        mx, p99 = _percentiles(self.gaps)
        out: dict[str, Any] = {"max": mx, "p99": p99, "samples": float(len(self.gaps))}
        if self.gaps:
            k = max(range(len(self.gaps)), key=self.gaps.__getitem__)
            out["worst_wait_ms"] = 1e3 * self.waits[k] if self._sched is not None else None
            out["worst_window"] = (self.ends[k] - self.gaps[k] - self.interval, self.ends[k])
            out["worst_at_s"] = self.ends[k] - self._t_start
            out["ticks"] = list(self.ends)
        return out


class DispatchMeter:
    """Times every event dispatched on the GUI thread (through ``BenchApplication.notify``) and the 3D
    view's ``paintGL``, while ``active``. Only the outermost dispatch is timed: nested ones are inside it.

    Each dispatch is named by its event type, its receiver and the first Python function it entered (the
    slot of a timer or a queued signal, or the event handler), found with a one-shot profile hook that
    removes itself at the first Python call."""

    KEEP_S = 0.002  # dispatches longer than this keep their names and times (for the worst ones and overlaps)

    def __init__(self) -> None:
        self.gui = threading.get_ident()
        self.active = False
        self.depth = 0
        self.durations: list[float] = []
        self.starts: list[float] = []  # perf_counter at the start of each dispatch
        self.paints: list[float] = []
        self.cpu: list[float] = []  # the GUI thread's CPU time in each dispatch [s]
        self.kinds: dict[tuple[str, str, Any], list[tuple[float, float]]] = {}  # (event, receiver, code) -> (s, cpu s)
        # (t0, dt, event, receiver, code, cpu, run-queue wait)
        self.long: list[tuple[float, float, str, str, Any, float, float, float]] = []
        self._first: Any = None
        self._inside = 0  # event filters being run by the dispatch being timed
        self._filters: set[Any] = set()
        self._wrappers: set[Any] = set()
        # the GUI thread's run-queue wait (its CPU time comes from time.thread_time: schedstat's own CPU
        # figure is only brought up to date at the scheduler's ticks)
        self._sched = _schedstat_reader()
        self.gc_pauses: list[tuple[int, float]] = []  # (generation, seconds) of the collector on the GUI thread
        self._gc_t0 = 0.0
        self._gc_in_dispatch = 0.0
        gc.callbacks.append(self._on_gc)
        self.pass_through(self.dispatch, self._paint_wrapper)

    def close(self) -> None:
        """Stop listening to the collector."""
        self.active = False
        if self._on_gc in gc.callbacks:
            gc.callbacks.remove(self._on_gc)

    def reset(self) -> None:
        self.durations, self.paints, self.long, self.cpu, self.gc_pauses = [], [], [], [], []
        self.starts = []
        self.kinds = {}

    def _on_gc(self, phase: str, info: dict[str, int]) -> None:
        if not self.active or threading.get_ident() != self.gui:
            return
        now = time.perf_counter()
        if phase == "start":
            self._gc_t0 = now
        else:
            dt = now - self._gc_t0
            self.gc_pauses.append((info["generation"], dt))
            self._gc_in_dispatch += dt

    def pass_through(self, *functions: Any, filters: bool = False) -> None:
        """Functions a dispatch may go through before its handler: this meter's own wrappers, and
        (``filters``) application-wide event filters, whose own calls are not the handler either. The
        dispatch is named after the first Python call outside them."""
        codes = {getattr(f, "__code__", None) for f in functions} - {None}
        if filters:
            self._filters |= codes
        else:
            self._wrappers |= codes

    def _profile(self, frame: Any, event: str, _arg: Any) -> None:
        if event == "call":
            code = frame.f_code
            if code in self._filters:
                self._inside += 1
            elif not self._inside and code not in self._wrappers:
                self._first = code
                sys.setprofile(None)
        elif event == "return" and frame.f_code in self._filters:
            self._inside -= 1

    def dispatch(self, notify: Any, obj: Any, ev: Any) -> bool:
        if self.depth or not self.active or threading.get_ident() != self.gui:
            return notify(obj, ev)
        etype = ev.type()
        try:
            receiver = type(obj).__name__
            name = obj.objectName()
            if name:
                receiver = f"{receiver}:{name}"
        except (RuntimeError, AttributeError):
            receiver = "?"
        self.depth = 1
        self._first, self._inside, self._gc_in_dispatch = None, 0, 0.0
        sched = self._sched
        c0, w0 = time.thread_time(), sched()[1] if sched is not None else 0.0
        sys.setprofile(self._profile)
        t0 = time.perf_counter()
        try:
            return notify(obj, ev)
        finally:
            dt = time.perf_counter() - t0
            sys.setprofile(None)
            c1, w1 = time.thread_time(), sched()[1] if sched is not None else 0.0
            self.depth = 0
            self.durations.append(dt)
            self.starts.append(t0)
            self.cpu.append(c1 - c0)
            ename = getattr(etype, "name", str(etype))
            self.kinds.setdefault((ename, receiver, self._first), []).append((dt, c1 - c0))
            if dt > self.KEEP_S:
                self.long.append((t0, dt, ename, receiver, self._first, c1 - c0, w1 - w0, self._gc_in_dispatch))

    def _paint_wrapper(self, paint: Any, view: Any) -> None:
        t0 = time.perf_counter()
        try:
            paint(view)
        finally:
            if self.active and threading.get_ident() == self.gui:
                self.paints.append(time.perf_counter() - t0)

    def timed_paint(self, paint: Any) -> Any:
        def paintGL(view: Any) -> None:
            self._paint_wrapper(paint, view)

        self.pass_through(paintGL)
        return paintGL

    @staticmethod
    def _slot_name(code: Any) -> str | None:
        if code is None:
            return None
        return f"{getattr(code, 'co_qualname', code.co_name)} ({Path(code.co_filename).name}:{code.co_firstlineno})"

    def by_kind(self, n: int = 6) -> list[dict[str, Any]]:
        """The kinds of dispatch (event type, receiver, slot) with the longest single dispatch, each with its
        count and typical (median) cost: a kind whose median is small and whose maximum is large was
        stretched by the machine, not by its own work."""
        rows = []
        for (etype, receiver, code), v in self.kinds.items():
            d = sorted(x[0] for x in v)
            c = sorted(x[1] for x in v)
            rows.append({"event": etype, "receiver": receiver, "slot": self._slot_name(code), "n": len(v),
                         "median_ms": round(1e3 * d[len(d) // 2], 2), "p99_ms": round(1e3 * d[int(0.99 * (len(d) - 1))], 1),
                         "max_ms": round(1e3 * d[-1], 1), "cpu_median_ms": round(1e3 * c[len(c) // 2], 2),
                         "cpu_max_ms": round(1e3 * c[-1], 1)})
        return sorted(rows, key=lambda r: -r["max_ms"])[:n]

    @staticmethod
    def describe(entry: tuple[float, float, str, str, Any, float, float, float]) -> dict[str, Any]:
        """A dispatch by name, with its wall time, the GUI thread's CPU time in it and the time the kernel
        kept the thread waiting for a CPU in it (the rest it slept: on the X server, llvmpipe's threads,
        the interpreter lock), and the cyclic collector's passes that ran inside it."""
        _t0, dt, etype, receiver, code, cpu, wait, gc_s = entry
        slot = DispatchMeter._slot_name(code)
        return {"ms": round(1e3 * dt, 1), "cpu_ms": round(1e3 * cpu, 1), "runqueue_ms": round(1e3 * wait, 1),
                "gc_ms": round(1e3 * gc_s, 1), "event": etype, "receiver": receiver, "slot": slot}

    def longest(self, n: int = 5) -> list[dict[str, Any]]:
        return [self.describe(e) for e in sorted(self.long, key=lambda e: -e[1])[:n]]

    STRETCH_GAP_S = 0.001  # dispatches less than this apart make one busy stretch (no timer can fire between)

    def busy_in(self, window: tuple[float, float]) -> float:
        """The time [s] the GUI thread spent dispatching inside ``window``."""
        a, b = window
        return sum(max(0.0, min(t0 + dt, b) - max(t0, a)) for t0, dt in zip(self.starts, self.durations)
                   if t0 < b and t0 + dt > a)

    def longest_stretch(self, ticks: list[float] | None = None) -> dict[str, Any]:
        """The longest run of dispatches back to back (less than ``STRETCH_GAP_S`` apart, and no tick of
        the lateness meter in between, at the perf_counter times ``ticks``): several short handlers queued
        together block the GUI thread as long as one long one. With the longest dispatch inside it."""
        best = (0.0, 0.0, 0)  # (length, start, count)
        start = end = None
        count = 0
        tick_list = sorted(ticks or [])
        k = 0
        for t0, dt in sorted(zip(self.starts, self.durations)):
            ticked = False
            while k < len(tick_list) and tick_list[k] <= t0:
                ticked = ticked or (start is not None and tick_list[k] >= start)  # the meter's timer was served
                k += 1
            if start is None or t0 - end > self.STRETCH_GAP_S or ticked:
                if start is not None and end - start > best[0]:
                    best = (end - start, start, count)
                start, end, count = t0, t0 + dt, 0
            end = max(end, t0 + dt)
            count += 1
        if start is not None and end - start > best[0]:
            best = (end - start, start, count)
        length, t_start, n = best
        inside = self.longest_overlapping((t_start, t_start + length)) if length else None
        return {"ms": round(1e3 * length, 1), "dispatches": n, "longest": inside}

    def longest_overlapping(self, window: tuple[float, float]) -> dict[str, Any] | None:
        a, b = window
        hits = [e for e in self.long if e[0] < b and e[0] + e[1] > a]
        return self.describe(max(hits, key=lambda e: e[1])) if hits else None


class Phase:
    """One measured phase (idle, preview, execute): the timer lateness, the dispatches, and the GUI
    thread's CPU and run-queue time over it."""

    def __init__(self, dispatch: DispatchMeter | None) -> None:
        self.block = BlockMeter()
        self.dispatch = dispatch
        self._sched = _schedstat_reader()

    def start(self) -> None:
        if self.dispatch is not None:
            self.dispatch.reset()
            self.dispatch.active = True
        self._t0 = (time.perf_counter(), time.thread_time(), self._sched()[1] if self._sched else 0.0, _cpu_ticks(),
                    time.process_time(), _process_runqueue_wait(), _cpu_by_owner())
        self.block.start()

    def stop(self, name: str) -> dict[str, Any]:
        b = self.block.stop()
        wall0, cpu0, wait0, ticks0, pcpu0, pwait0, owners0 = self._t0
        wall, cpu = time.perf_counter() - wall0, time.thread_time() - cpu0
        ticks = _cpu_ticks()
        d_total = max(ticks[2] - ticks0[2], 1)
        owners = {k: v - owners0[k] for k, v in _cpu_by_owner().items()}
        busy_s = (ticks[0] - ticks0[0]) / (os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100)
        out: dict[str, Any] = {
            f"gui_block_ms_{name}": round(b["max"], 1), f"gui_block_p99_ms_{name}": round(b["p99"], 1),
            f"gui_worst_late_runqueue_ms_{name}": None if b.get("worst_wait_ms") is None
            else round(b["worst_wait_ms"], 1),
            f"gui_worst_late_at_s_{name}": round(b["worst_at_s"], 2) if "worst_at_s" in b else None,
            f"gui_thread_cpu_s_{name}": round(cpu, 2), f"gui_thread_wall_s_{name}": round(wall, 2),
            f"gui_runqueue_wait_s_{name}": round(self._sched()[1] - wait0, 2) if self._sched else None,
            # all of the GUI's process: llvmpipe's rasteriser threads work for the GUI thread's paintGL
            f"gui_process_cpu_s_{name}": round(time.process_time() - pcpu0, 2),
            f"gui_process_runqueue_wait_s_{name}": round(_process_runqueue_wait() - pwait0, 2),
            f"machine_busy_pct_{name}": round(100.0 * (ticks[0] - ticks0[0]) / d_total, 1),
            f"machine_steal_pct_{name}": round(100.0 * (ticks[1] - ticks0[1]) / d_total, 1),
            # who used the CPUs over the phase [s of CPU]: the GUI's process, its child processes (the
            # preview or execution child), the X server, and everything else on the machine
            f"cpu_s_gui_{name}": round(owners["gui"], 2), f"cpu_s_children_{name}": round(owners["children"], 2),
            f"cpu_s_xvfb_{name}": round(owners["xvfb"], 2),
            f"cpu_s_other_{name}": round(max(busy_s - sum(owners.values()), 0.0), 2),
        }
        d = self.dispatch
        if d is not None:
            d.active = False
            mx, p99 = _percentiles(d.durations)
            cmx, cp99 = _percentiles(d.cpu)
            pmx, pp99 = _percentiles(d.paints)
            worst = d.longest_overlapping(b["worst_window"]) if "worst_window" in b else None
            out |= {f"gui_dispatch_ms_{name}": round(mx, 1), f"gui_dispatch_p99_ms_{name}": round(p99, 1),
                    f"gui_dispatch_cpu_ms_{name}": round(cmx, 1), f"gui_dispatch_cpu_p99_ms_{name}": round(cp99, 1),
                    f"gui_dispatches_{name}": len(d.durations),
                    f"gui_paintgl_ms_{name}": round(pmx, 1) if d.paints else None,
                    f"gui_paintgl_p99_ms_{name}": round(pp99, 1) if d.paints else None,
                    f"gui_gc_max_ms_{name}": round(1e3 * max((g[1] for g in d.gc_pauses), default=0.0), 1),
                    f"gui_gc_passes_{name}": [sum(1 for g in d.gc_pauses if g[0] == k) for k in range(3)],
                    f"gui_worst_late_dispatch_ms_{name}": worst["ms"] if worst else 0.0,
                    f"gui_worst_late_busy_ms_{name}": round(1e3 * d.busy_in(b["worst_window"]), 1)
                    if "worst_window" in b else None,
                    f"gui_busy_stretch_ms_{name}": (stretch := d.longest_stretch(b.get("ticks")))["ms"],
                    f"gui_busy_stretch_{name}": stretch,
                    f"gui_worst_late_dispatch_{name}": worst,
                    f"gui_dispatch_longest_{name}": d.longest(),
                    f"gui_dispatch_kinds_{name}": d.by_kind()}
        return out


def bench_application(dispatch: DispatchMeter) -> Any:
    """A QApplication whose ``notify`` is timed by ``dispatch`` (the benchmark's own: the application
    never pays for it), and whose 3D views' ``paintGL`` is timed too."""
    from PySide6.QtWidgets import QApplication

    try:
        from .view3d import GLViewWindow

        GLViewWindow.paintGL = dispatch.timed_paint(GLViewWindow.paintGL)  # type: ignore[method-assign]
    except ImportError:  # no OpenGL bindings: no 3D view to time
        pass

    class BenchApplication(QApplication):
        def notify(self, obj: Any, ev: Any) -> bool:
            return dispatch.dispatch(super().notify, obj, ev)

    dispatch.pass_through(BenchApplication.notify)
    from .main import StopKeyFilter

    dispatch.pass_through(StopKeyFilter.eventFilter, filters=True)  # the application-wide key filter sees every event
    return BenchApplication(sys.argv[:1])


def _spin(app: Any, predicate: Any, timeout_s: float, wake: Any = None) -> bool:
    """Run the event loop until ``predicate()`` holds (checked every 10 ms, and at once when the signal
    ``wake`` fires), or ``timeout_s`` passes.

    The loop blocks in Qt's event dispatcher between events, as ``app.exec()`` does in the application.
    (A loop of ``processEvents`` calls would keep the GUI thread busy at 100 % of a core: the kernel then
    treats it as a CPU hog and, on a loaded machine, leaves it waiting for a core for 100-200 ms at a time,
    which the meter would count as the GUI's own blocking.)
    """
    from PySide6.QtCore import QEventLoop, QTimer

    if predicate():
        return True
    t_end = time.monotonic() + timeout_s
    loop = QEventLoop()
    done = [False]

    def check() -> None:
        if predicate():
            done[0] = True
            loop.quit()
        elif time.monotonic() > t_end:
            loop.quit()

    timer = QTimer()
    timer.setInterval(10)
    timer.timeout.connect(check)
    if wake is not None:
        wake.connect(check)
    timer.start()
    try:
        loop.exec()
    finally:
        timer.stop()
        if wake is not None:
            wake.disconnect(check)
    return done[0]


def machine_hiccups(seconds: float = 2.0) -> dict[str, Any]:
    """The machine's own stalls, seen by fixed pure-Python work on this thread: the same ~1 ms chunk run
    back to back, its median and its longest wall and CPU time. On a virtual machine whose host takes the
    CPU away now and then, the longest chunk takes many times the median, in wall *and* in CPU time as the
    guest counts it: a floor under every per-dispatch figure, which no change of the GUI can lower."""

    def chunk() -> int:
        total = 0
        for i in range(20_000):
            total += i * i
        return total

    walls: list[float] = []
    cpus: list[float] = []
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end:
        t0, c0 = time.perf_counter(), time.thread_time()
        chunk()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.thread_time() - c0)
    walls.sort()
    return {"machine_chunk_ms_median": round(1e3 * walls[len(walls) // 2], 2),
            "machine_chunk_ms_max": round(1e3 * walls[-1], 2),
            "machine_chunk_cpu_ms_max": round(1e3 * max(cpus), 2), "machine_chunks": len(walls)}


def bench_blocking(app: Any, scenario: str, execute_s: float, dispatch: DispatchMeter | None = None,
                   idle_s: float | None = None) -> dict[str, Any]:
    """The lateness and dispatch figures of three phases: idle (``idle_s``, by default as long as the
    execution, so the floor has as many samples as what it is compared with), a preview, and
    ``execute_s`` simulated seconds of paced execution."""
    from .main import MainWindow
    from .models import SessionModel

    w = MainWindow(SessionModel(), realtime=1.0)
    w.persist = False
    w.load_scenario(scenario)
    w.show()
    _spin(app, lambda: False, 0.5)
    out = machine_hiccups()
    phase = Phase(dispatch)
    # the machine's own noise first: the same meters with the window idle (a loaded machine shows up here)
    phase.start()
    _spin(app, lambda: False, execute_s if idle_s is None else idle_s)
    out |= phase.stop("idle")
    out["idle_s"] = round(execute_s if idle_s is None else idle_s, 1)
    phase.start()
    w.start_preview()
    _spin(app, lambda: w.preview_worker is None, 300)
    out |= phase.stop("preview")
    if w.execute() is not None:
        phase.start()
        _spin(app, lambda: w.model.telemetry.t >= execute_s or w.exec_worker is None, execute_s * 3 + 30)
        out |= phase.stop("execute")
        out |= {"execute_sim_s": round(w.model.telemetry.t, 1), "with_3d": w.view3d is not None}
    else:
        out["gui_block_ms_execute"] = None
    w.close()
    return out


def bench_fps(app: Any, points: int = 30_000, seconds: float = 4.0) -> dict[str, Any]:
    import numpy as np

    from .models import SessionModel
    from .view3d import QtView3D, gl_available

    if not gl_available():
        return {"view3d_fps_30k": None, "view3d_note": "no OpenGL widgets on this platform (run under xvfb-run)"}
    from wcnav_core.scenario import load_scenario

    m = SessionModel()
    s = load_scenario("paper-static")
    m.set_scenario("paper-static", s, s.params())
    v = QtView3D(m)
    v.resize(900, 650)
    v.show()
    _spin(app, lambda: False, 0.3)
    rng = np.random.default_rng(0)
    clouds = [np.column_stack([rng.uniform(-4, 4, points), rng.uniform(-4, 4, points), rng.uniform(0, 2, points)])
              .astype(np.float32) for _ in range(4)]
    frames = [0]
    v.view.frameSwapped.connect(lambda: frames.__setitem__(0, frames[0] + 1))
    t0 = time.perf_counter()
    k = 0
    while time.perf_counter() - t0 < seconds:
        before = frames[0]
        v.set_cloud(clouds[k % len(clouds)])
        k += 1
        v.view.update()
        _spin(app, lambda before=before: frames[0] > before, 5.0, wake=v.view.frameSwapped)
    dt = time.perf_counter() - t0
    v.close()
    return {"view3d_fps_30k": round(frames[0] / dt, 1), "view3d_points": int(v.cloud_points or points)}


def bench_memory(app: Any, minutes: float, scenario: str) -> dict[str, Any]:
    from .main import MainWindow
    from .models import IDLE, SessionModel

    w = MainWindow(SessionModel(), realtime=0.0)  # unpaced: 10 simulated minutes in far less wall time
    w.persist = False
    w.load_scenario(scenario)
    w.show()
    w.start_preview()
    _spin(app, lambda: w.preview_worker is None, 300)
    samples: list[tuple[float, float]] = []
    sim_total = 0.0
    runs = 0
    t0 = time.perf_counter()
    while sim_total < 60.0 * minutes:
        if w.model.state != IDLE or w.execute() is None:
            break
        _spin(app, lambda: w.exec_worker is None, 600)
        sim_total += w.model.telemetry.t
        runs += 1
        samples.append((sim_total, _rss_mb()))
    w.close()
    if not samples:
        return {"rss_mb_start": None}
    first_half = [r for t, r in samples if t <= sim_total / 2]
    second_half = [r for t, r in samples if t > sim_total / 2]
    return {
        "rss_mb_after_first_run": round(samples[0][1], 1),
        "rss_mb_end": round(samples[-1][1], 1),
        "rss_mb_median_first_half": round(statistics.median(first_half or [samples[0][1]]), 1),
        "rss_mb_median_second_half": round(statistics.median(second_half or [samples[-1][1]]), 1),
        "memory_sim_minutes": round(sim_total / 60.0, 1),
        "memory_runs": runs,
        "memory_wall_s": round(time.perf_counter() - t0, 1),
    }


def _print_sides(r: dict[str, Any]) -> None:
    """The phases side by side, and the longest dispatches by name."""
    phases = [p for p in ("idle", "preview", "execute") if f"gui_block_ms_{p}" in r]
    rows = [("timer lateness max / p99 [ms]", "gui_block_ms_{}", "gui_block_p99_ms_{}"),
            ("longest dispatch max / p99 [ms]", "gui_dispatch_ms_{}", "gui_dispatch_p99_ms_{}"),
            ("dispatch CPU max / p99 [ms]", "gui_dispatch_cpu_ms_{}", "gui_dispatch_cpu_p99_ms_{}"),
            ("longest collector pass on the GUI thread [ms]", "gui_gc_max_ms_{}", None),
            ("paintGL max / p99 [ms]", "gui_paintgl_ms_{}", "gui_paintgl_p99_ms_{}"),
            ("longest busy stretch (back-to-back) [ms]", "gui_busy_stretch_ms_{}", None),
            ("worst lateness: run-queue / dispatch [ms]", "gui_worst_late_runqueue_ms_{}", "gui_worst_late_dispatch_ms_{}"),
            ("worst lateness: all dispatching in it [ms]", "gui_worst_late_busy_ms_{}", None),
            ("worst lateness at [s into the phase]", "gui_worst_late_at_s_{}", None),
            ("GUI thread CPU / wall [s]", "gui_thread_cpu_s_{}", "gui_thread_wall_s_{}"),
            ("GUI thread run-queue wait [s]", "gui_runqueue_wait_s_{}", None),
            ("GUI process CPU / run-queue wait [s]", "gui_process_cpu_s_{}", "gui_process_runqueue_wait_s_{}"),
            ("machine busy / steal [%]", "machine_busy_pct_{}", "machine_steal_pct_{}"),
            ("CPU [s]: GUI process / its children", "cpu_s_gui_{}", "cpu_s_children_{}"),
            ("CPU [s]: Xvfb / everything else", "cpu_s_xvfb_{}", "cpu_s_other_{}")]
    print()
    print(f"{'':44s}" + "".join(f"{p:>18s}" for p in phases))
    for label, a, b in rows:
        cells = []
        for p in phases:
            va = r.get(a.format(p))
            vb = r.get(b.format(p)) if b else None
            cells.append(f"{va}" + (f" / {vb}" if b else ""))
        print(f"{label:44s}" + "".join(f"{c:>18s}" for c in cells))
    for p in phases:
        for e in r.get(f"gui_dispatch_longest_{p}") or []:
            print(f"  {p:8s} {e['ms']:7.1f} ms (cpu {e['cpu_ms']:5.1f}, run-queue {e['runqueue_ms']:5.1f}, "
                  f"gc {e['gc_ms']:5.1f})  "
                  f"{e['event']:<14s} {e['receiver']:<26s} {e['slot']}")
    for p in phases:
        st = r.get(f"gui_busy_stretch_{p}")
        if st and st["longest"]:
            e = st["longest"]
            print(f"  {p:8s} longest busy stretch {st['ms']} ms of {st['dispatches']} dispatches; the longest in it "
                  f"{e['ms']} ms {e['event']} {e['receiver']} {e['slot']}")
    print("\nby kind: n, median / p99 / max [ms], CPU median / max [ms]")
    for p in phases:
        for k in r.get(f"gui_dispatch_kinds_{p}") or []:
            print(f"  {p:8s} n={k['n']:5d} {k['median_ms']:6.2f} / {k['p99_ms']:6.1f} / {k['max_ms']:6.1f}   "
                  f"cpu {k['cpu_median_ms']:6.2f} / {k['cpu_max_ms']:6.1f}  {k['event']:<14s} {k['receiver']:<26s} {k['slot']}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m wcnav_app.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--minutes", type=float, default=10.0, help="simulated minutes of execution for the memory figure")
    ap.add_argument("--execute-s", type=float, default=15.0, help="simulated seconds of paced execution")
    ap.add_argument("--idle-s", type=float, default=None,
                    help="seconds of the idle phase (default: as long as the execution)")
    ap.add_argument("--scenario", default="paper-static")
    ap.add_argument("--quick", action="store_true", help="1 minute of memory run, 8 s of execution")
    args = ap.parse_args(argv)
    if args.quick:
        args.minutes, args.execute_s = 1.0, 8.0
    if "QT_QPA_PLATFORM" not in os.environ:
        os.environ["QT_QPA_PLATFORM"] = "xcb" if os.environ.get("DISPLAY") else "offscreen"
    os.environ.setdefault("LIBGL_ALWAYS_SOFTWARE", "1")
    from PySide6.QtWidgets import QApplication

    from .main import prepare_application

    prepare_application()
    dispatch = None
    app = QApplication.instance()
    if app is None:
        dispatch = DispatchMeter()
        app = bench_application(dispatch)
    results: dict[str, Any] = {"platform": app.platformName(), "load_avg_1min_start": round(os.getloadavg()[0], 2),
                               "cpus": os.cpu_count()}
    results |= bench_blocking(app, args.scenario, args.execute_s, dispatch, args.idle_s)
    results |= bench_fps(app)
    results |= bench_memory(app, args.minutes, args.scenario)
    results["load_avg_1min_end"] = round(os.getloadavg()[0], 2)
    for k, v in results.items():
        if not isinstance(v, (list, dict)):
            print(f"{k:36s} {v}")
    _print_sides(results)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
