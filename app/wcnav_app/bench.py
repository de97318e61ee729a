"""GUI benchmarks (issue 7, "Responsiveness"): printed figures, never asserted.

    python -m wcnav_app.bench [--json FILE] [--minutes M] [--quick]

* ``gui_block_ms_preview`` / ``gui_block_ms_execute``: the longest time the GUI thread was busy (a 5 ms
  timer's lateness) while a preview ran and while a simulated execution streamed clouds, poses and speeds
  at the real control rate. Target: ≤ 50 ms. ``gui_block_ms_idle`` is the same meter with nothing running:
  the machine's own scheduling noise (large on a loaded machine; compare against it).
* ``view3d_fps_30k``: frames per second of the 3D view when every frame brings a new 30,000-point cloud
  (upload included), under Mesa's software OpenGL. Target: ≥ 15. Needs an X display (run it under
  ``xvfb-run``); skipped on the offscreen platform, which has no OpenGL widgets.
* ``rss_mb_*``: resident memory over M minutes (default 10) of simulated execution run back to back in the
  window, sampled after each run. Target: flat.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any


def _rss_mb() -> float:
    with open("/proc/self/statm", encoding="ascii") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


class BlockMeter:
    """Measures how late a 5 ms timer fires on the GUI thread: the GUI thread's longest block."""

    def __init__(self, interval_ms: int = 5) -> None:
        from PySide6.QtCore import Qt, QTimer

        self.interval = interval_ms / 1000.0
        self.gaps: list[float] = []
        self._last = time.perf_counter()
        self.timer = QTimer()
        self.timer.setInterval(interval_ms)
        self.timer.setTimerType(Qt.TimerType.PreciseTimer)  # a coarse timer may fire up to 5 % late by design
        self.timer.timeout.connect(self._tick)

    def _tick(self) -> None:
        now = time.perf_counter()
        self.gaps.append(max(0.0, now - self._last - self.interval))
        self._last = now

    def start(self) -> None:
        self.gaps.clear()
        self._last = time.perf_counter()
        self.timer.start()

    def stop(self) -> dict[str, float]:
        self.timer.stop()
        g = sorted(self.gaps) or [0.0]
        return {"max": 1e3 * g[-1], "p99": 1e3 * g[int(0.99 * (len(g) - 1))], "samples": float(len(g))}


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


def bench_blocking(app: Any, scenario: str, execute_s: float) -> dict[str, Any]:
    from .main import MainWindow
    from .models import SessionModel

    w = MainWindow(SessionModel(), realtime=1.0)
    w.persist = False
    w.load_scenario(scenario)
    w.show()
    _spin(app, lambda: False, 0.5)
    meter = BlockMeter()
    # the machine's own noise first: the same meter with the window idle (a loaded machine shows up here)
    meter.start()
    _spin(app, lambda: False, 3.0)
    idle = meter.stop()
    meter.start()
    w.start_preview()
    _spin(app, lambda: w.preview_worker is None, 300)
    preview = meter.stop()
    out: dict[str, Any] = {"gui_block_ms_idle": round(idle["max"], 1), "gui_block_p99_ms_idle": round(idle["p99"], 1),
                           "gui_block_ms_preview": round(preview["max"], 1),
                           "gui_block_p99_ms_preview": round(preview["p99"], 1)}
    if w.execute() is not None:
        meter.start()
        _spin(app, lambda: w.model.telemetry.t >= execute_s or w.exec_worker is None, execute_s * 3 + 30)
        ex = meter.stop()
        out |= {"gui_block_ms_execute": round(ex["max"], 1), "gui_block_p99_ms_execute": round(ex["p99"], 1),
                "execute_sim_s": round(w.model.telemetry.t, 1), "with_3d": w.view3d is not None}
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m wcnav_app.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--minutes", type=float, default=10.0, help="simulated minutes of execution for the memory figure")
    ap.add_argument("--execute-s", type=float, default=15.0, help="simulated seconds of paced execution")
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
    app = QApplication.instance() or QApplication(sys.argv[:1])
    results: dict[str, Any] = {"platform": app.platformName(), "load_avg_1min_start": round(os.getloadavg()[0], 2),
                               "cpus": os.cpu_count()}
    results |= bench_blocking(app, args.scenario, args.execute_s)
    results |= bench_fps(app)
    results |= bench_memory(app, args.minutes, args.scenario)
    results["load_avg_1min_end"] = round(os.getloadavg()[0], 2)
    for k, v in results.items():
        print(f"{k:32s} {v}")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
