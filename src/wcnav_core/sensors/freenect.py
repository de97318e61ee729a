"""The Kinect v1 through the real libfreenect (``libfreenect_sync``, Debian ``libfreenect0.5``), by ctypes.

Tested without hardware through libfreenect's fakenect replay: with the ``fakenect`` folder first
on ``LD_LIBRARY_PATH`` and ``FAKENECT_PATH=<dump>`` set *before the process starts*, the same
calls return the recorded frames. Notes from ``data/README.md`` that shape this module:

- The library is loaded with ``RTLD_LAZY``: the fake libfreenect lacks symbols that
  libfreenect_sync references (``freenect_camera_to_world``), and eager binding fails.
- After a dump's last frame the next ``freenect_sync_get_depth`` blocks for ever, so frames are
  read in a daemon worker thread; the loop's sensor watchdog declares the source stale, and the
  process can still exit.
- At the end of a dump fakenect's native thread shuts down; if that happens while the last
  depth buffer is still being copied, the copy reads freed memory. Our dump writer therefore ends
  every dump on tilt records (``fakenect.write_dump``); a live Kinect never ends its stream.
- With no Kinect attached the call returns -1 at once: reported as NoDeviceError ("no Kinect
  found"), which the CLI maps to exit 3.

Raw 11-bit disparity is converted to metres by ``1/z = a raw + b`` (``sensor.disparity_a/b``).
"""

from __future__ import annotations

import ctypes
import os
import threading
import time
from dataclasses import dataclass

import numpy as np

from ..config import Params
from ..geometry import sensor_intrinsics
from ..types import DepthFrame
from .base import FrameSource, NoDeviceError, SensorError, SourceContext, ThreadedSource, register_source
from .fakenect import raw_to_depth

LIBRARY = "libfreenect_sync.so.0.5"
FREENECT_DEPTH_11BIT = 0
WIDTH, HEIGHT = 640, 480
COUNTS_PER_G = 819.0  # libfreenect's FREENECT_COUNTS_PER_G
GRAVITY = 9.80665  # [m/s²]

_lib_lock = threading.Lock()
_lib: ctypes.CDLL | None = None


class _RawTiltState(ctypes.Structure):
    # freenect_raw_tilt_state: int16 accelerometer x, y, z; int8 tilt_angle; enum tilt_status
    _fields_ = [("accelerometer_x", ctypes.c_int16), ("accelerometer_y", ctypes.c_int16),
                ("accelerometer_z", ctypes.c_int16), ("tilt_angle", ctypes.c_int8),
                ("tilt_status", ctypes.c_int)]


@dataclass(frozen=True)
class TiltState:
    accel_mps2: tuple[float, float, float]  # [m/s²] in the Kinect's accelerometer axes
    tilt_deg: float  # motor angle [deg] (the device reports half-degrees)
    status: int


def load_library() -> ctypes.CDLL:
    """libfreenect_sync, loaded once per process (RTLD_LAZY, see the module doc)."""
    global _lib
    with _lib_lock:
        if _lib is None:
            try:
                lib = ctypes.CDLL(LIBRARY, mode=os.RTLD_LAZY)
            except OSError as e:
                raise NoDeviceError(f"no Kinect found: {LIBRARY} cannot be loaded ({e}); install libfreenect0.5") from None
            lib.freenect_sync_get_depth.argtypes = [ctypes.POINTER(ctypes.c_void_p), ctypes.POINTER(ctypes.c_uint32),
                                                    ctypes.c_int, ctypes.c_int]
            lib.freenect_sync_get_depth.restype = ctypes.c_int
            lib.freenect_sync_get_tilt_state.argtypes = [ctypes.POINTER(ctypes.POINTER(_RawTiltState)), ctypes.c_int]
            lib.freenect_sync_get_tilt_state.restype = ctypes.c_int
            lib.freenect_sync_set_tilt_degs.argtypes = [ctypes.c_int, ctypes.c_int]
            lib.freenect_sync_set_tilt_degs.restype = ctypes.c_int
            _lib = lib
        return _lib


class FreenectSource(ThreadedSource):
    """Depth frames from Kinect ``index`` through libfreenect_sync, in metres."""

    name = "freenect"

    def __init__(self, params: Params, index: int = 0, first_frame_timeout_s: float = 3.0) -> None:
        super().__init__()
        self.params = params
        self.index = index
        self.first_frame_timeout_s = first_frame_timeout_s
        s = params.sensor
        self.a, self.b = s.disparity_a, s.disparity_b
        self.intrinsics = sensor_intrinsics(s) if s.width_px == WIDTH else sensor_intrinsics(s).scaled(WIDTH, HEIGHT)
        self._first = threading.Event()
        self._seq = 0
        self.device_timestamps: list[int] = []  # the Kinect's own counters, newest last (bounded)

    def start(self) -> None:
        self._lib = load_library()
        super().start()
        # report a missing device here, synchronously, rather than as a stale sensor later
        self._first.wait(self.first_frame_timeout_s)
        with self._cond:
            err = self._error
        if isinstance(err, NoDeviceError):
            with self._cond:
                self._error = None
            raise err

    def _produce(self) -> DepthFrame | None:
        buf = ctypes.c_void_p()
        ts = ctypes.c_uint32()
        rc = self._lib.freenect_sync_get_depth(ctypes.byref(buf), ctypes.byref(ts), self.index, FREENECT_DEPTH_11BIT)
        now = time.monotonic()
        if rc != 0 or not buf.value:
            first = self._seq == 0
            self._first.set()
            if first:
                raise NoDeviceError(f"no Kinect found (libfreenect could not open device {self.index})")
            raise SensorError("freenect: the Kinect stopped delivering frames (unplugged?)")
        raw = np.frombuffer(ctypes.string_at(buf.value, WIDTH * HEIGHT * 2), dtype="<u2").reshape(HEIGHT, WIDTH)
        depth = raw_to_depth(raw, self.a, self.b)
        self._seq += 1
        self._first.set()
        self.device_timestamps.append(ts.value)
        del self.device_timestamps[:-64]
        return DepthFrame(depth=depth, stamp=now, intrinsics=self.intrinsics, seq=self._seq)

    def read_tilt(self) -> TiltState | None:
        """The accelerometer and tilt motor state, or None when the device does not report it."""
        lib = load_library()
        ptr = ctypes.POINTER(_RawTiltState)()
        if lib.freenect_sync_get_tilt_state(ctypes.byref(ptr), self.index) != 0 or not ptr:
            return None
        st = ptr.contents
        k = GRAVITY / COUNTS_PER_G
        return TiltState((st.accelerometer_x * k, st.accelerometer_y * k, st.accelerometer_z * k),
                         st.tilt_angle / 2.0, int(st.tilt_status))

    def set_tilt(self, degrees: float) -> None:
        """Move the Kinect's tilt motor (-30..30 deg)."""
        d = round(max(-30.0, min(30.0, degrees)))
        if load_library().freenect_sync_set_tilt_degs(d, self.index) != 0:
            raise SensorError("freenect: cannot set the tilt")


def _open_freenect(arg: str, params: Params, context: SourceContext) -> FrameSource:
    try:
        index = int(arg) if arg else 0
    except ValueError:
        raise SensorError(f"--sensor freenect:{arg}: expected a device index") from None
    return FreenectSource(params, index=index)


register_source("freenect", _open_freenect)
