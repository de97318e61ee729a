"""``wcnav commission``: measure a real chair's latency and stopping deceleration (README, "Commissioning").

The safety gate rolls every command forward with the chair's ``wheelchair.latency_s`` (command sent to the
wheels answering it) and brakes it at ``wheelchair.stop_decel``; on a real chair those are measured, not
assumed, and ``wcnav run`` refuses a real drive whose profile was not commissioned.

The procedure, on a clear, level stretch of at least 3 m with a wall (or any flat obstacle) 3.5 to 5 m
ahead of the chair, and a person at the chair's own emergency stop:

1. the sensor must see the stretch clear: the nearest thing ahead is farther than the whole run needs;
2. for each of two speeds (the slow one first): accelerate straight ahead at ``max_accel``, cruise for
   ``CRUISE_S``, send a stop and keep sending stops until the wheels have been still for ``STILL_S``;
   odometry (the board's reported wheel speeds) is logged throughout, the sensor's distance to the wall
   before and after;
3. from each stop: the braking line (the speeds between 85 % and 15 % of the cruise speed, fitted by least
   squares) gives the deceleration, and where that line meets the cruise speed, the latency;
4. the sensor's wall must have come closer by what odometry says the chair drove (within 10 %, or 0.1 m):
   otherwise a wheel slips, the wheel size is wrong or the sensor is frozen, and nothing is written;
5. the profile gets the worst of the runs (the longest latency, the weakest braking), ``commissioned = true``
   and the date; a bench test (``--bench-test``, the wheels in the air) writes the figures but not
   ``commissioned``, since braking on blocks is not braking on the floor.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TextIO

import numpy as np

from .config import ConfigError, Params, load_profile, save_profile
from .drive.base import DriveLink
from .sensors.base import FrameSource
from .types import Pose

PROCEDURE = "wcnav commission (README, 'Commissioning a chair')"
RUN_STRETCH_M = 3.0  # [m] the clear stretch the procedure needs
CRUISE_S = 1.0  # [s] at the test speed before the stop: the speed settles, the stop starts from cruise
STILL_S = 0.5  # [s] the wheels at rest that end a run
STILL_MPS = 0.01  # [m/s] below this a wheel counts as at rest
WALL_MARGIN_M = 0.5  # [m] the wall must stay at least this far beyond the run
MAX_RUN_S = 12.0  # [s] a run that has not ended by then is aborted (the chair does not answer)
POLL_HZ = 200.0  # how often the odometry is sampled (the board reports at the command rate or its own)
EXIT_OK, EXIT_USAGE, EXIT_FAULT = 0, 2, 3


class CommissionError(RuntimeError):
    """The procedure could not measure (one line; the chair was stopped)."""


@dataclass(frozen=True)
class StopRun:
    """One straight run and its stop."""

    speed_mps: float  # the commanded cruise speed
    cruise_mps: float  # the measured one, before the stop
    latency_s: float  # stop sent -> the wheels braking
    decel_mps2: float  # the braking line's slope
    stop_distance_m: float  # odometry from the stop sent to standstill
    odometry_m: float  # the whole run's odometry distance
    wall_before_m: float | None  # the sensor's distance to the wall ahead, before and after the run
    wall_after_m: float | None
    samples: tuple[tuple[float, float], ...]  # (t since the stop [s], mean wheel speed [m/s]): the whole run


def commissioning_refusal(drive: str, params: Params, bench_test: bool) -> str:
    """Why ``wcnav run`` must not drive this chair ('' when it may): a real drive whose profile's latency and
    braking were never measured. ``--bench-test`` (the chair on blocks) is exempt: nothing can be hit."""
    from .drive import is_real_drive

    if bench_test or not is_real_drive(drive) or params.wheelchair.commissioned:
        return ""
    return (f"the profile of this chair is not commissioned (wheelchair.commissioned = false): measure its "
            f"latency and braking first with {PROCEDURE}, or test on blocks with --bench-test")


def default_speeds(params: Params) -> tuple[float, float]:
    """The two test speeds [m/s]: a walking pace and a brisk one, within the chair's limit."""
    top = params.wheelchair.max_wheel_speed
    return (round(min(0.4, 0.5 * top), 2), round(min(0.7, top), 2))


def run_length_m(speed: float, params: Params) -> float:
    """Distance one run needs [m]: the ramp, the cruise, the latency and braking (at the conservative
    defaults of the profile, which a chair that passes commissioning does better than)."""
    wc = params.wheelchair
    ramp = speed * speed / (2.0 * wc.max_accel)
    brake = speed * wc.latency_s + speed * speed / (2.0 * wc.stop_decel)
    return ramp + speed * CRUISE_S + brake


def fit_stop(samples: list[tuple[float, float]], cruise: float) -> tuple[float, float]:
    """(latency [s], deceleration [m/s²]) from speeds (t since the stop was sent, speed) after a stop."""
    pts = [(t, v) for t, v in samples if t >= 0.0 and 0.15 * cruise < v < 0.85 * cruise]
    if len(pts) < 3:
        raise CommissionError(f"too few odometry reports while braking ({len(pts)}; at least 3 needed): "
                              "the drive reports its wheel speeds too rarely, or the chair did not brake")
    t = np.array([p[0] for p in pts])
    v = np.array([p[1] for p in pts])
    slope, intercept = np.polyfit(t, v, 1)
    if not slope < 0.0:
        raise CommissionError("the wheels did not slow down after the stop")
    return float((cruise - intercept) / slope), float(-slope)


def wall_ahead(obs_points: np.ndarray, params: Params) -> float | None:
    """Distance [m] from the axle to the nearest obstacle point in the chair's path (its width plus 0.1 m
    either side), or None when nothing is seen there. Drop-off markers (z = 0) do not count."""
    if obs_points is None or len(obs_points) == 0:
        return None
    p = np.asarray(obs_points)
    half = params.wheelchair.width / 2 + 0.1
    m = (p[:, 0] > params.wheelchair.front) & (np.abs(p[:, 1]) <= half) & (p[:, 2] > 0.05)
    return float(p[m, 0].min()) if m.any() else None


class _Sensor:
    """The sensor's view of the wall ahead: a median over a few frames (one frame's noise is not a wall)."""

    def __init__(self, source: FrameSource, params: Params) -> None:
        from .perception.pipeline import Perception

        self.source = source
        self.params = params
        self.perception = Perception(params)

    def wall(self, keepalive: Callable[[], None] = lambda: None, frames: int = 5,
             timeout_s: float = 3.0) -> float | None:
        """The median distance to the wall over ``frames`` frames; ``keepalive`` is called at least every
        50 ms meanwhile (the drive link counts silence as a fault: the standing chair is told to stand)."""
        seen: list[float] = []
        got = 0
        t_end = time.monotonic() + timeout_s
        while got < frames and time.monotonic() < t_end:
            keepalive()
            frame = self.source.read(0.05)
            if frame is None:
                if self.source.ended:
                    raise CommissionError("the sensor's stream ended")
                continue
            got += 1
            obs = self.perception.fast(frame)
            keepalive()
            if obs.blind:
                continue
            d = wall_ahead(obs.points, self.params)
            if d is not None:
                seen.append(d)
        if got == 0:
            raise CommissionError("the sensor sends no frames")
        return float(np.median(seen)) if seen else None


def measure(link: DriveLink, sensor: _Sensor | None, params: Params, speeds: tuple[float, ...],
            say: Callable[[str], None] = lambda s: None, clock: Callable[[], float] = time.monotonic
            ) -> list[StopRun]:
    """Drive the procedure's runs on ``link`` (a DriveLink); the chair is stopped on every way out."""
    runs: list[StopRun] = []
    period = 1.0 / params.supervisor.control_hz
    need = sum(run_length_m(v, params) for v in speeds)
    if need > RUN_STRETCH_M:
        raise CommissionError(f"the runs need {need:.1f} m, more than the {RUN_STRETCH_M:g} m stretch: "
                              "choose lower speeds")
    def keepalive() -> None:
        link.stop("commissioning: standing")
        _check(link)

    try:
        driven = 0.0
        for speed in speeds:
            before = sensor.wall(keepalive) if sensor is not None else None
            left = need - driven
            if sensor is not None:
                if before is None:
                    raise CommissionError("the sensor sees no wall ahead: face the chair to a wall 3.5 to 5 m "
                                          "away (the wall also checks the odometry)")
                if before < left + WALL_MARGIN_M:
                    raise CommissionError(f"the wall ahead is {before:.2f} m away; the runs need "
                                          f"{left + WALL_MARGIN_M:.1f} m clear: move the chair back")
            say(f"run at {speed:.2f} m/s: driving ...")
            run = _one_run(link, params, speed, period, clock)
            after = sensor.wall(keepalive) if sensor is not None else None
            run = replace(run, wall_before_m=before, wall_after_m=after)
            driven += run.odometry_m
            runs.append(run)
            say(f"run at {speed:.2f} m/s: latency {run.latency_s * 1000:.0f} ms, braking "
                f"{run.decel_mps2:.2f} m/s², stopping distance {run.stop_distance_m:.2f} m")
            if before is not None and after is not None:
                seen = before - after
                if abs(seen - run.odometry_m) > max(0.1, 0.1 * run.odometry_m):
                    raise CommissionError(
                        f"odometry says the chair drove {run.odometry_m:.2f} m, the sensor saw the wall come "
                        f"{seen:.2f} m closer: check the wheel size, slipping wheels and the sensor")
    finally:
        link.stop("commissioning")
    return runs


def _mean_speed(link: DriveLink) -> float:
    vl, vr = link.wheel_speeds()
    return 0.5 * (vl + vr)


def _check(link: DriveLink) -> None:
    fault = link.fault
    if fault:
        raise CommissionError(f"drive fault: {fault}")


def _one_run(link: DriveLink, params: Params, speed: float, period: float, clock: Callable[[], float]) -> StopRun:
    wc = params.wheelchair
    poll = 1.0 / POLL_HZ
    t0 = clock()
    next_cmd = t0
    start_pose: Pose = link.odometry()
    cruise_since: float | None = None
    cruise_samples: list[float] = []
    before: list[tuple[float, float]] = []  # (time, mean wheel speed) of every new report before the stop
    last_before = None
    # accelerate at max_accel, then cruise for CRUISE_S once the wheels report the speed
    while True:
        now = clock()
        _check(link)
        if now - t0 > MAX_RUN_S:
            raise CommissionError(f"the wheels never reached {speed:.2f} m/s (the chair does not answer)")
        if now >= next_cmd:
            v = min(speed, wc.max_accel * (now - t0))
            link.send(v, v)
            next_cmd += period
        measured = _mean_speed(link)
        if measured != last_before:
            before.append((now, measured))
            last_before = measured
        if cruise_since is None and measured >= 0.97 * speed:
            cruise_since = now
        if cruise_since is not None:
            cruise_samples.append(measured)
            if now - cruise_since >= CRUISE_S:
                break
        time.sleep(poll)
    cruise = float(np.mean(cruise_samples[len(cruise_samples) // 2 :]))
    stop_pose: Pose = link.odometry()
    t_stop = clock()
    link.stop("commissioning: the measured stop")
    samples: list[tuple[float, float]] = [(t - t_stop, v) for t, v in before] + [(0.0, cruise)]
    last = None
    still_since: float | None = None
    next_cmd = t_stop + period / 2  # stops at twice the command rate: more odometry reports while braking
    while True:
        now = clock()
        _check(link)
        if now - t_stop > MAX_RUN_S:
            raise CommissionError("the chair did not come to rest after the stop")
        if now >= next_cmd:
            link.stop("commissioning")
            next_cmd += period / 2
        v = _mean_speed(link)
        if v != last:  # a new report: stamped when first seen
            samples.append((now - t_stop, v))
            last = v
        if abs(v) < STILL_MPS:
            still_since = still_since if still_since is not None else now
            if now - still_since >= STILL_S:
                break
        else:
            still_since = None
        time.sleep(poll)
    end_pose: Pose = link.odometry()
    latency, decel = fit_stop(samples, cruise)
    return StopRun(
        speed_mps=speed, cruise_mps=cruise, latency_s=max(0.0, latency), decel_mps2=decel,
        stop_distance_m=math.dist((stop_pose.x, stop_pose.y), (end_pose.x, end_pose.y)),
        odometry_m=math.dist((start_pose.x, start_pose.y), (end_pose.x, end_pose.y)),
        wall_before_m=None, wall_after_m=None, samples=tuple(samples),
    )


def commissioned_params(params: Params, runs: list[StopRun], on: _dt.date, bench_test: bool) -> Params:
    """``params`` with the worst of the runs as the chair's model, and the commissioning record."""
    latency = max(r.latency_s for r in runs)
    decel = min(r.decel_mps2 for r in runs)
    wc = params.wheelchair
    lat_lo, lat_hi = 0.0, 1.0
    if not lat_lo <= latency <= lat_hi:
        raise CommissionError(f"measured latency {latency:.2f} s is outside {lat_lo:g}..{lat_hi:g} s: the chair "
                              "is not fit to drive autonomously")
    if not 0.05 <= decel <= 8.0:
        raise CommissionError(f"measured braking {decel:.2f} m/s² is outside 0.05..8 m/s²")
    new_wc = replace(wc, latency_s=round(latency, 3), stop_decel=round(decel, 3),
                     commissioned=not bench_test, commissioned_on=on.isoformat() if not bench_test else "")
    return replace(params, wheelchair=new_wc)


def commission_main(*, drive: str, sensor: str | None, profile: str | None, params: Params,
                    bench_test: bool = False, speeds: tuple[float, ...] | None = None, log: str | None = None,
                    today: _dt.date | None = None, out: TextIO | None = None, err: TextIO | None = None) -> int:
    """``wcnav commission``: 0 measured and written, 2 bad usage, 3 the chair or sensor failed (one line)."""
    from .drive import DriveError, is_real_drive, open_drive
    from .sensors import NoDeviceError, SensorError, SourceContext, is_live_source, open_source

    out = out or sys.stdout
    err = err or sys.stderr

    def fail(code: int, msg: str) -> int:
        print(f"wcnav commission: {msg}", file=err)
        return code

    if not is_real_drive(drive):
        return fail(EXIT_USAGE, f"--drive {drive}: commissioning measures a real chair (bridge:PORT or whill:PORT)")
    if profile is None:
        return fail(EXIT_USAGE, "--profile FILE: the chair's profile the measured values are written into "
                                "(created when missing; give the same file to wcnav run)")
    if sensor is None:
        return fail(EXIT_USAGE, "--sensor: the procedure checks the stretch is clear and the odometry against "
                                "the wall ahead (freenect)")
    if not is_live_source(sensor) and not bench_test:
        return fail(EXIT_USAGE, f"a real drive ({drive}) with a sensor that does not see the room ({sensor}) "
                                "needs --bench-test (the chair on blocks)")
    path = Path(profile)
    if path.exists():
        try:
            params = load_profile(path, params)
        except ConfigError as e:
            return fail(EXIT_USAGE, str(e))
    elif not path.parent.is_dir():
        return fail(EXIT_USAGE, f"--profile {profile}: the folder {path.parent} does not exist")
    speeds = speeds or default_speeds(params)
    if any(not (0.05 <= v <= params.wheelchair.max_wheel_speed) for v in speeds):
        return fail(EXIT_USAGE, f"speeds {speeds}: each 0.05 m/s up to wheelchair.max_wheel_speed")
    try:
        link = open_drive(drive, params)
    except DriveError as e:
        msg = str(e)
        return fail(EXIT_USAGE if "expected" in msg or "unknown drive" in msg else EXIT_FAULT, msg)
    source = None
    old_term = None
    terminated: list[bool] = []
    if threading.current_thread() is threading.main_thread():
        def on_term(signum: int, frame: object) -> None:
            terminated.append(True)
            raise KeyboardInterrupt  # the same way out as Ctrl-C: stop, nothing written

        old_term = signal.signal(signal.SIGTERM, on_term)
    try:
        start: dict[str, Pose] = {}

        def pose_fn() -> Pose:
            o = link.odometry()
            s = start.get("pose")
            if s is None:
                return o
            c, n = math.cos(s.heading), math.sin(s.heading)
            return Pose(s.x + c * o.x - n * o.y, s.y + n * o.x + c * o.y, s.heading + o.heading)

        try:
            source = open_source(sensor, params, SourceContext(pose_fn=pose_fn))
            sp = getattr(source, "start_pose", None)
            if sp is not None:
                start["pose"] = sp
            source.start()
        except NoDeviceError as e:
            return fail(EXIT_FAULT, str(e))
        except SensorError as e:
            return fail(EXIT_FAULT if is_live_source(sensor) else EXIT_USAGE, str(e))
        print(f"wcnav commission: {len(speeds)} runs straight ahead at "
              f"{', '.join(f'{v:.2f}' for v in speeds)} m/s on the clear {RUN_STRETCH_M:g} m stretch; "
              "keep a hand on the chair's emergency stop", file=out)
        try:
            # on blocks the wheels turn but the chair stays: the wall cannot come closer, nor the stretch matter
            runs = measure(link, None if bench_test else _Sensor(source, params), params, tuple(speeds),
                           say=lambda s: print(f"wcnav commission: {s}", file=out))
            new = commissioned_params(params, runs, today or _dt.date.today(), bench_test)
        except (CommissionError, SensorError) as e:
            return fail(EXIT_FAULT, f"{e}; the chair was stopped and nothing was written")
        except KeyboardInterrupt:
            how, code = ("terminated (SIGTERM)", 143) if terminated else ("interrupted (Ctrl-C)", 130)
            return fail(code, f"{how}; the chair was stopped and nothing was written")
        if log:
            try:
                Path(log).write_text(json.dumps([asdict(r) for r in runs], indent=1), encoding="utf-8")
            except OSError as e:
                return fail(EXIT_USAGE, f"--log {log}: cannot write ({e.strerror})")
        try:
            save_profile(new, path)
        except ConfigError as e:
            return fail(EXIT_USAGE, str(e))
        wc = new.wheelchair
        state = (f"commissioned on {wc.commissioned_on}" if wc.commissioned else
                 "NOT commissioned (a bench test: braking on blocks is not braking on the floor)")
        print(f"wcnav commission: {path}: latency_s = {wc.latency_s:.3f} s, stop_decel = {wc.stop_decel:.2f} m/s², "
              f"{state}", file=out)
        return EXIT_OK
    finally:
        link.stop("commissioning ended")
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if source is not None:
            source.close()
        link.close()
