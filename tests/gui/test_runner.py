"""The child-process side (no Qt): a Stop, and a GUI that disappears, both end the loop."""

from __future__ import annotations

import os
from pathlib import Path

from wcnav_app.runner import PREVIEW_NICENESS, RunSpec, Telemetry, execute_main, preview_main
from wcnav_app.workers import mp_context
from wcnav_core.config import Params
from wcnav_core.scenario import load_scenario


def _start(world_file: Path, realtime: float = 1.0):
    s = load_scenario(world_file)
    ctx = mp_context()
    parent, child = ctx.Pipe(duplex=False)
    stop, hold, ticks = ctx.Event(), ctx.Event(), ctx.RawValue("l", 0)
    spec = RunSpec(s, s.params(Params()), (2.0, 0.0), realtime=realtime)
    proc = ctx.Process(target=execute_main, args=(child, stop, hold, ticks, spec), daemon=True)
    proc.start()
    child.close()
    # keep every shared object referenced until the child has them (start() drops its own references)
    return proc, parent, stop, ticks, hold


def _first_ticks(parent) -> list[Telemetry]:
    while True:
        assert parent.poll(60), "no message from the execution child"
        msg = parent.recv()
        if msg[0] == "ticks":
            return msg[1]


def test_the_child_stops_at_the_flag_and_says_when(world_file: Path) -> None:
    proc, parent, stop, ticks, _hold = _start(world_file)
    rows = _first_ticks(parent)
    assert rows and isinstance(rows[0], Telemetry)
    at_press = ticks.value
    stop.set()
    while True:
        assert parent.poll(30)
        msg = parent.recv()
        if msg[0] == "ended":
            break
    _, outcome, _reason, fault, stop_tick = msg
    assert outcome == "stopped" and fault
    assert stop_tick - at_press <= 1  # no control tick began after the Stop
    proc.join(10)
    assert proc.exitcode == 0


def test_the_child_ends_when_the_gui_goes_away(world_file: Path) -> None:
    proc, parent, _stop, _ticks, _hold = _start(world_file)
    _first_ticks(parent)
    parent.close()  # the GUI's end of the pipe is gone, as when the GUI process dies
    proc.join(30)
    assert not proc.is_alive()
    assert proc.exitcode == 0


def test_the_preview_child_runs_at_a_lower_priority_than_the_gui() -> None:
    """The preview is background work: its child's nice value is above the GUI process's (the kernel
    gives the GUI the CPU first when both want it)."""
    s = load_scenario("paper-static")  # a few seconds of simulation: the child is still running when asked
    ctx = mp_context()
    parent, child = ctx.Pipe(duplex=False)
    cancel = ctx.Event()
    proc = ctx.Process(target=preview_main, args=(child, cancel, RunSpec(s, s.params(Params()), (s.target.x, s.target.y))),
                       daemon=True)
    proc.start()
    child.close()
    try:
        assert parent.poll(60), "no message from the preview child"
        assert parent.recv()[0] == "progress"  # sent after the child lowered its priority
        mine = os.getpriority(os.PRIO_PROCESS, 0)
        assert os.getpriority(os.PRIO_PROCESS, proc.pid) == min(mine + PREVIEW_NICENESS, 19) > mine
    finally:
        cancel.set()
        proc.join(30)
        parent.close()


def test_the_execution_child_keeps_the_gui_s_priority(world_file: Path) -> None:
    """The execution child's control loop drives the chair: its priority is never lowered."""
    proc, parent, stop, _ticks, _hold = _start(world_file)
    try:
        _first_ticks(parent)
        assert os.getpriority(os.PRIO_PROCESS, proc.pid) == os.getpriority(os.PRIO_PROCESS, 0)
    finally:
        stop.set()
        # nobody reads the pipe any more: closed, the child's next send ends it (open, a full pipe held the
        # child's send, and this join, for its whole 30 s)
        parent.close()
        proc.join(30)


def test_warm_up_starts_the_fork_server_in_the_background() -> None:
    """MainWindow calls warm_up(): the children's fork server starts at once, before any preview (in a
    fresh interpreter, so no earlier test has started it)."""
    import subprocess
    import sys

    code = (
        "import time\n"
        "from multiprocessing import forkserver\n"
        "from wcnav_app.workers import warm_up\n"
        "assert forkserver._forkserver._forkserver_pid is None\n"
        "warm_up()\n"
        "t_end = time.monotonic() + 60\n"
        "while forkserver._forkserver._forkserver_pid is None and time.monotonic() < t_end:\n"
        "    time.sleep(0.01)\n"
        "print('started' if forkserver._forkserver._forkserver_pid else 'not started')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "started"
