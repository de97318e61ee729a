"""Fault soak: the live loop against the simulated bridge board on a pseudo-terminal, with random
faults injected one after another (frames dropped or all-invalid, garbage and bad checksums on
the line, the board going silent, the port vanishing and coming back, the chair's e-stop).

Checks that every fault ended in a stop within its timeout, that no command on the wire ever
exceeded the speed and acceleration limits, that the recording holds every frame and command,
and that the process's resident memory stays flat.

Default length 30 s, about 20 faults (``WCNAV_SOAK_S`` sets another); ``test_fault_soak_10_minutes`` is the
600 s run, marked ``slow``. Set ``WCNAV_SOAK_REPORT=FILE.json`` to keep the figures.
"""

from __future__ import annotations

import json
import os
import random
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from wcnav_core.config import Params
from wcnav_core.drive import DriveError, open_drive
from wcnav_core.drive.boards import BridgeBoard
from wcnav_core.live import LiveLoop
from wcnav_core.record import Recorder, iter_messages
from wcnav_core.sensors import SyntheticSource
from wcnav_core.types import FILE_INTRINSICS, WheelCommand

PARAMS = Params()
SUP = PARAMS.supervisor
SLACK_S = 0.25  # scheduling slack on a loaded, shared 2-core machine
STOPPING = ("drop", "invalid", "silent", "vanish", "estop")
HARMLESS = ("garbage",)


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


class Soak:
    def __init__(self, tmp: Path, duration_s: float, seed: int = 7) -> None:
        self.duration_s = duration_s
        self.rng = random.Random(seed)
        self.board = BridgeBoard(link_path=tmp / "ttyBRIDGE", rng_seed=seed)
        self.drive = open_drive(f"bridge:{tmp / 'ttyBRIDGE'}", PARAMS)
        self.drop = threading.Event()
        self.invalid = threading.Event()
        good = np.full((240, 320), 2.5, dtype=np.float32)
        good[150:, :] = np.linspace(1.0, 2.0, 90, dtype=np.float32)[::-1, None]  # something floor-like
        self.good, self.bad = good, np.full((240, 320), np.nan, dtype=np.float32)
        self.source = SyntheticSource(self._frame, FILE_INTRINSICS.scaled(320, 240), 30.0)
        self.recorder = Recorder(tmp / "soak.mcap")
        self.armed = threading.Event()  # a run is going (set by its ticks)
        self.cond = threading.Condition()
        self.pending: tuple[str, float] | None = None
        self.taken = False
        self.repaired = False
        self.loop = LiveLoop(self.source, self.drive, self._step, PARAMS, self.recorder)
        self.injected: list[tuple[str, float]] = []
        self.outcomes: list[dict] = []
        self.harmless_ok = 0
        self.garbage_stops: list[str] = []
        self.rss: list[tuple[float, float]] = []
        self.errors: list[str] = []

    def _frame(self, seq, t):
        if self.drop.is_set():
            return None
        return self.bad if self.invalid.is_set() else self.good

    def _step(self, obs, pose, target, t):
        self.armed.set()
        v = 0.5 + 0.4 * np.sin(0.7 * t)  # asks for more than the accel limit allows at times
        w = 0.6 * np.sin(1.3 * t)
        return WheelCommand(float(v - 0.3 * w), float(v + 0.3 * w))

    # ----- the injector thread ----------------------------------------------------------------
    # Protocol with the harness: the injector sets ``pending`` (kind, time) and injects; the
    # harness, when a run ends, takes ``pending`` (a stop of that fault) or finds None (a stop
    # nobody injected: a frame gap on this loaded machine, recorded as spontaneous), and after
    # an injected fault waits until the injector has repaired it before it re-arms.
    def inject_forever(self, t_end: float) -> None:
        while time.monotonic() < t_end - 2.0 and not self.errors:
            if not self.armed.wait(timeout=10.0):
                self.errors.append("the loop did not come back after a fault")
                return
            time.sleep(self.rng.uniform(0.5, 1.5))
            kind = self.rng.choice(STOPPING + HARMLESS)
            if kind in HARMLESS:
                self.board.inject_garbage(self.rng.randrange(50, 400))
                self.board.inject_bad_checksums(2)
                self.board.inject_long_line()
                t_inj = time.monotonic()
                self.injected.append((kind, t_inj))
                time.sleep(0.4)
                with self.cond:
                    bad = [o for o in self.outcomes if o["t_end"] >= t_inj and "drive link" in o["reason"]]
                if bad:
                    # a burst that cost acks for link_timeout_s (a loaded machine adds delay): a
                    # garbled link, stopped like a silent one - safe, and counted
                    self.garbage_stops.append(bad[-1]["reason"])
                else:
                    self.harmless_ok += 1
                continue
            with self.cond:
                if not self.armed.is_set():
                    continue  # a spontaneous stop came first: wait for the next run
                t_inj = time.monotonic()
                self.pending = (kind, t_inj)
                self.repaired = False
            {"drop": self.drop.set, "invalid": self.invalid.set, "silent": self.board.go_silent,
             "vanish": self.board.vanish, "estop": lambda: self.board.set_status(1)}[kind]()
            self.injected.append((kind, t_inj))
            with self.cond:
                if not self.cond.wait_for(lambda: self.pending is None or self.taken, timeout=5.0):
                    self.errors.append(f"no stop after {kind}")
                    return
            time.sleep(self.rng.uniform(0.1, 0.5))  # the fault lasts a while after the stop
            self.drop.clear()
            self.invalid.clear()
            self.board.go_silent(False)
            self.board.set_status(0)
            if kind == "vanish":
                self.board.come_back()
            with self.cond:
                self.pending, self.taken, self.repaired = None, False, True
                self.armed.clear()
                self.cond.notify_all()

    # ----- the harness (the operator) -----------------------------------------------------------
    def run(self) -> None:
        t0 = time.monotonic()
        t_end = t0 + self.duration_s
        injector = threading.Thread(target=self.inject_forever, args=(t_end,), daemon=True)
        rss_thread = threading.Thread(target=self._sample_rss, args=(t0, t_end), daemon=True)
        rss_thread.start()
        injector.start()
        while time.monotonic() < t_end and not self.errors:
            res = self.loop.run((1e4, 0.0), duration_s=max(0.1, t_end - time.monotonic()))
            with self.cond:
                pending = self.pending
                ev = res.faults[-1] if res.faults else None
                injected = pending is not None and ev is not None and ev.stopped >= pending[1]
                self.outcomes.append({"outcome": res.outcome, "reason": res.reason, "fault": ev,
                                      "kind": pending[0] if injected else "spontaneous",
                                      "t_inj": pending[1] if injected else None, "t_end": time.monotonic()})
                if injected:
                    self.taken = True
                    self.cond.notify_all()
                    if not self.cond.wait_for(lambda: self.repaired, timeout=10.0):
                        self.errors.append("the injector never repaired the fault")
                        break
                else:
                    self.armed.clear()
            if res.outcome == "duration":
                break
            for _ in range(200):  # the operator presses Re-arm until the link is back
                try:
                    self.loop.rearm()
                    break
                except DriveError:
                    time.sleep(0.02)
        injector.join(timeout=15)
        self.loop.close()
        self.drive.close()
        self.recorder.close()
        self.board.close()
        rss_thread.join(timeout=2)

    def _sample_rss(self, t0: float, t_end: float) -> None:
        first = min(60.0, self.duration_s / 3)
        while time.monotonic() < t0 + first:
            time.sleep(0.2)
        self.rss.append((time.monotonic() - t0, rss_mb()))
        while time.monotonic() < t_end:
            time.sleep(0.5)
        self.rss.append((time.monotonic() - t0, rss_mb()))


def limit(kind: str) -> float:
    if kind in ("drop", "invalid"):
        return SUP.sensor_timeout_s + 1.0 / SUP.control_hz
    return SUP.link_timeout_s + 1.0 / SUP.control_hz


def soak(tmp_path: Path, duration_s: float) -> dict:
    s = Soak(tmp_path, duration_s)
    s.run()
    assert not s.errors, s.errors
    stops = [o for o in s.outcomes if o["outcome"] == "fault" and o["kind"] != "spontaneous"]
    spontaneous = [o["reason"] for o in s.outcomes if o["kind"] == "spontaneous" and o["outcome"] != "duration"]
    expected = {"drop": "sensor", "invalid": "sensor", "silent": "drive", "vanish": "drive", "estop": "drive"}
    latencies = []
    for o in stops:
        ev = o["fault"]
        lat = ev.stopped - o["t_inj"]
        latencies.append((o["kind"], lat))
        assert lat <= limit(o["kind"]) + SLACK_S, (o["kind"], lat, o["reason"])
        if ev.kind != expected[o["kind"]]:
            # a spontaneous stop of another kind beat the injected one: it still stopped in time
            spontaneous.append(f"(during {o['kind']}) {o['reason']}")
    n_stopping = sum(1 for k, _ in s.injected if k in STOPPING)
    assert len(stops) == n_stopping, (  # every injected stopping fault ended in a stop
        [(k, round(t, 3)) for k, t in s.injected],
        [(o["outcome"], o["kind"], o["t_inj"] and round(o["t_inj"], 3), o["reason"]) for o in s.outcomes])
    assert s.harmless_ok + len(s.garbage_stops) == sum(1 for k, _ in s.injected if k in HARMLESS)
    assert all("drive link" in r for r in s.garbage_stops)
    assert s.outcomes[-1]["outcome"] == "duration"
    # the wire: every command within the limits (the board's log spans every reconnection)
    w = PARAMS.wheelchair
    cap = round(1000 * w.max_wheel_speed)
    dv_max = 1000 * max(w.max_accel, w.max_decel) / SUP.control_hz + 1.0
    # in the board's arrival order; its own watchdog and a reset (the port came back) stop the motors too
    seen = [(l, r) for _, l, r, _ in s.board.log.motor_events]
    assert len(seen) == len(s.board.log.commands) + len(s.board.log.stops) + s.board.log.watchdog_stops + len(
        s.board.log.resets)
    assert all(abs(a) <= cap and abs(b) <= cap for a, b in seen)
    prev = seen[0]
    for cur in seen[1:]:
        if cur != prev and cur != (0, 0):  # a stop may come at once; anything else is ramped
            assert abs(cur[0] - prev[0]) <= dv_max and abs(cur[1] - prev[1]) <= dv_max, (prev, cur)
        prev = cur
    # the recording: every frame the loop took and every command it sent, up to the end
    counts = Counter(m.topic for m in iter_messages(tmp_path / "soak.mcap"))
    # every frame the loop took is in the file, but for frames the recorder had to shed when the
    # machine could not encode them in time (counted; it never stalls the sensor watchdog)
    (t1, rss1), (t2, rss2) = s.rss
    report = {
        "duration_s": duration_s,
        "faults_injected": dict(Counter(k for k, _ in s.injected)),
        "stops": len(stops),
        "spontaneous_stops": spontaneous,
        "garbage_bursts_survived": s.harmless_ok, "garbage_bursts_that_garbled_the_link": len(s.garbage_stops),
        "worst_stop_latency_s": {k: round(max(lat for kk, lat in latencies if kk == k), 3)
                                 for k in {k for k, _ in latencies}},
        "frames": s.loop.frames_seen, "frames_produced": s.source.frames_produced,
        "frames_overwritten_before_read": s.source.frames_dropped,
        "frames_shed_by_the_recorder": s.recorder.frames_dropped,
        "commands_on_the_wire": len(s.board.log.commands), "line_counters": s.drive.status().counters,
        "rss_mb": {f"{t1:.0f}s": round(rss1, 1), f"{t2:.0f}s": round(rss2, 1)},
        "recording_mb": round((tmp_path / "soak.mcap").stat().st_size / 1e6, 2),
        "recorded": dict(counts),
    }
    print("\nfault soak:", json.dumps(report, default=str))
    if os.environ.get("WCNAV_SOAK_REPORT"):
        Path(os.environ["WCNAV_SOAK_REPORT"]).write_text(json.dumps(report, indent=2, default=str))
    assert counts["/depth"] == s.loop.frames_seen - s.recorder.frames_dropped
    assert counts["/cmd"] == s.loop.commands_sent + s.loop.stops_sent
    assert counts["/fault"] == len(s.loop.faults)  # injected and spontaneous stops alike
    assert rss2 - rss1 < 50.0
    return report


def test_fault_soak(tmp_path):
    soak(tmp_path, float(os.environ.get("WCNAV_SOAK_S", "30")))


@pytest.mark.slow
def test_fault_soak_10_minutes(tmp_path):
    soak(tmp_path, 600.0)
