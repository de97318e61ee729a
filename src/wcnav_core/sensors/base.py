"""Frame sources: the one interface between a depth camera (real, replayed or simulated) and the loop.

A source delivers ``DepthFrame``s (metres, NaN = no return). ``read(timeout_s)`` returns the
newest frame not returned before (a source with a backlog, such as a driver child's, the oldest
of the few frames it holds, so that a reader a little behind loses none), or None when none came
within the timeout; the loop's sensor
watchdog decides what "stale" means, not the source. Finite sources (a replay, a fakenect dump)
set ``ended`` after their last frame.

Sources are chosen by name (DESIGN.md's ``--sensor``): ``sim[:SCENARIO]``, ``freenect``,
``realsense[:SERIAL|:FILE.db3]``, ``replay:PATH``; ``register_source`` adds or replaces one (the simulator plugs its Kinect in
under ``sim``).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..config import Params, SensorParams
from ..types import DepthFrame, Intrinsics, Pose


class SensorError(RuntimeError):
    """A frame source cannot be opened or failed; the message is one line for the user."""


class NoDeviceError(SensorError):
    """The hardware is not attached ("no Kinect found"); the CLI maps it to exit 3."""


@dataclass(frozen=True)
class SourceContext:
    """What a source may need from the loop: ``pose_fn`` gives the chair's current pose (the
    simulated Kinect raycasts its world from it; real sensors ignore it)."""

    pose_fn: Callable[[], Pose] | None = None
    seed: int = 0


@dataclass(frozen=True)
class StreamModel:
    """What a camera reports about its own depth stream once opened (live or recorded): the intrinsics
    of the frames it will send and, where the device has them, its valid depth range. The loop puts them
    into ``Params.sensor`` in place of the ``sensor.model``'s nominal figures (``sensor_from_stream``)."""

    intrinsics: Intrinsics
    depth_range_m: tuple[float, float] | None = None  # [m] (min, max); None: the device does not say

    @classmethod
    def from_message(cls, msg: object) -> StreamModel | None:
        """From a driver child's ``{"width", "height", "fx", "fy", "cx", "cy"[, "min_range_m", "max_range_m"]}``;
        None unless every intrinsic is there, finite and positive (a child's garbage never becomes a model)."""
        if not isinstance(msg, dict):
            return None
        try:
            w, h = int(msg["width"]), int(msg["height"])
            fx, fy, cx, cy = (float(msg[k]) for k in ("fx", "fy", "cx", "cy"))
        except (KeyError, TypeError, ValueError):
            return None
        if not (w > 0 and h > 0 and all(math.isfinite(v) and v > 0 for v in (fx, fy, cx, cy))):
            return None
        rng: tuple[float, float] | None = None
        try:
            lo, hi = float(msg["min_range_m"]), float(msg["max_range_m"])
            if math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi:
                rng = (lo, hi)
        except (KeyError, TypeError, ValueError):
            pass
        return cls(Intrinsics(w, h, fx, fy, cx, cy), rng)


def sensor_from_stream(sensor: SensorParams, stream: StreamModel) -> SensorParams:
    """``sensor`` with the camera's reported intrinsics (and depth range, where reported) in place of its
    model's nominal ones; the mount, noise, filters and everything else stay as configured. SensorError
    (one line) when the camera reports figures no ``sensor`` parameter may take."""
    from ..config import ConfigError

    i = stream.intrinsics
    try:
        out = replace(sensor, width_px=i.width, height_px=i.height, fx=i.fx, fy=i.fy, cx=i.cx, cy=i.cy)
        if stream.depth_range_m is not None:
            out = replace(out, min_range=stream.depth_range_m[0], max_range=stream.depth_range_m[1])
    except ConfigError as e:
        raise SensorError(f"the camera reports a stream the sensor model cannot take ({e})") from None
    return out


class FrameSource:
    """Base class of frame sources. Thread safety: ``read`` from one consumer thread."""

    name = "source"

    def start(self) -> None:
        """Begin producing frames (idempotent). May raise SensorError / NoDeviceError."""

    @property
    def stream_model(self) -> StreamModel | None:
        """The intrinsics (and range) the opened camera reports for its stream, known after ``start``;
        None for a source without its own (the simulated Kinect, a file replay: ``sensor.*`` stands)."""
        return None

    def read(self, timeout_s: float) -> DepthFrame | None:
        """The newest frame not returned before (see the module doc for a backlog), waiting up to
        ``timeout_s`` [s]; None if none came."""
        raise NotImplementedError

    @property
    def ended(self) -> bool:
        """True when a finite source has delivered its last frame."""
        return False

    def close(self) -> None:
        """Release the device (idempotent)."""

    def __enter__(self) -> FrameSource:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ThreadedSource(FrameSource):
    """A source whose frames come from a blocking producer run in a worker thread.

    ``_produce()`` returns the next frame (blocking as long as it must), or None when the
    source has ended. The worker is a daemon thread: a producer stuck in a C call never keeps the
    process from exiting.

    ``backlog`` frames are held for the reader: 1 (the default) gives it the newest frame only;
    more lets a reader that fell a few frames behind (a loaded machine) still get every frame, in
    order - what a recording wants - and never more than ``backlog`` frames late. Beyond that
    the oldest is dropped (``frames_dropped``).
    """

    def __init__(self, backlog: int = 1) -> None:
        self._cond = threading.Condition()
        self._queue: deque[DepthFrame] = deque()
        self.backlog = max(1, backlog)
        self._ended = False
        self._error: BaseException | None = None
        self._closed = threading.Event()
        self._thread: threading.Thread | None = None
        self.frames_produced = 0
        self.frames_dropped = 0  # produced but overwritten before anyone read them

    def start(self) -> None:
        if self._thread is not None:
            return
        self._thread = threading.Thread(target=self._worker, name=f"source-{self.name}", daemon=True)
        self._thread.start()

    def _worker(self) -> None:
        try:
            while not self._closed.is_set():
                frame = self._produce()
                if frame is None:
                    break
                with self._cond:
                    if len(self._queue) >= self.backlog:
                        self._queue.popleft()
                        self.frames_dropped += 1
                    self._queue.append(frame)
                    self.frames_produced += 1
                    self._cond.notify_all()
        except BaseException as e:  # reported to the reader, which raises it in its thread
            with self._cond:
                self._error = e
        finally:
            with self._cond:
                self._ended = True
                self._cond.notify_all()

    def read(self, timeout_s: float) -> DepthFrame | None:
        deadline = time.monotonic() + max(0.0, timeout_s)
        with self._cond:
            while not self._queue:
                if self._error is not None:
                    err, self._error = self._error, None
                    if isinstance(err, SensorError):
                        raise err
                    raise SensorError(f"{self.name}: the sensor failed ({err})") from err
                if self._ended:
                    return None
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
            return self._queue.popleft()

    @property
    def ended(self) -> bool:
        with self._cond:
            return self._ended and not self._queue

    def close(self) -> None:
        self._closed.set()

    def _produce(self) -> DepthFrame | None:
        raise NotImplementedError


class SyntheticSource(ThreadedSource):
    """Frames from a function at a fixed rate: ``frame_fn(seq, t) -> depth (H, W) [m]`` or None to
    skip a frame (a dropped frame). Used by tests, bench runs and the soak test."""

    name = "synthetic"

    def __init__(self, frame_fn: Callable[[int, float], np.ndarray | None], intrinsics: Intrinsics,
                 rate_hz: float = 30.0, n_frames: int | None = None) -> None:
        super().__init__()
        self.frame_fn = frame_fn
        self.intrinsics = intrinsics
        self.period = 1.0 / rate_hz
        self.n_frames = n_frames
        self._seq = 0
        self._next = time.monotonic()

    def _produce(self) -> DepthFrame | None:
        while not self._closed.is_set():
            if self.n_frames is not None and self._seq >= self.n_frames:
                return None
            now = time.monotonic()
            if now < self._next:
                self._closed.wait(self._next - now)
                continue
            self._next += self.period
            if self._next < now:  # fell behind (a loaded machine): do not burst
                self._next = now + self.period
            seq = self._seq
            self._seq += 1
            depth = self.frame_fn(seq, now)
            if depth is None:
                continue
            return DepthFrame(depth=depth, stamp=now, intrinsics=self.intrinsics, seq=seq)
        return None


def valid_fraction(frame: DepthFrame, min_range: float, max_range: float) -> float:
    """Fraction of pixels with a depth in [min_range, max_range] [m] (NaN and 0 count as none)."""
    d = frame.depth
    with np.errstate(invalid="ignore"):
        ok = (d >= min_range) & (d <= max_range)
    return float(np.count_nonzero(ok)) / max(1, d.size)


SourceFactory = Callable[[str, Params, SourceContext], FrameSource]
_SOURCES: dict[str, SourceFactory] = {}


def register_source(name: str, factory: SourceFactory) -> None:
    """Add or replace a named source: ``factory(argument_after_colon, params, context)``."""
    _SOURCES[name] = factory


def source_names() -> list[str]:
    _ensure_builtin()
    return sorted(_SOURCES)


def is_live_source(spec: str) -> bool:
    """True for a sensor that sees the real room (not ``sim``, ``replay`` or a camera's recording)."""
    name, _, arg = spec.partition(":")
    if name == "realsense" and arg.lower().endswith((".db3", ".bag")):
        return False
    return name not in ("sim", "replay", "synthetic")


def open_source(spec: str, params: Params, context: SourceContext | None = None) -> FrameSource:
    """Open a frame source by name: ``sim[:SCENARIO]``, ``freenect[:INDEX]``, ``realsense[:SERIAL|:FILE.db3]``,
    ``replay:PATH``.

    The source is returned unstarted; ``start()`` (or ``with``) opens the device.
    """
    _ensure_builtin()
    name, _, arg = spec.partition(":")
    if name not in _SOURCES:
        raise SensorError(f"--sensor {spec}: unknown sensor (expected one of {', '.join(source_names())})")
    return _SOURCES[name](arg, params, context or SourceContext())


def _sim_not_wired(arg: str, params: Params, context: SourceContext) -> FrameSource:
    raise SensorError("--sensor sim: the simulated Kinect is not available in this build")


def _ensure_builtin() -> None:
    if "freenect" in _SOURCES:
        return
    from . import freenect, realsense, replay  # noqa: F401 - registration side effect

    if "sim" not in _SOURCES:
        _SOURCES["sim"] = _sim_not_wired
        try:
            # the simulator's Kinect registers itself under "sim" when its module is importable
            import importlib

            importlib.import_module("wcnav_core.sim.frame_source")
        except ImportError:
            pass
