"""The Kinect v1 through the real libfreenect (Debian ``libfreenect0.5``), by ctypes, in a driver
child process (``driverproc``): a crash in the library is a sensor fault, not the controller's end.

Tested without hardware through libfreenect's fakenect replay: with the ``fakenect`` folder first
on ``LD_LIBRARY_PATH`` and ``FAKENECT_PATH=<dump>`` set (the child inherits both), the same calls
return the recorded frames. Why the child uses libfreenect's own event loop, not
``libfreenect_sync``:

- ``freenect_sync_get_depth`` hands out a buffer of the sync wrapper's three-buffer ring, valid
  until the next call - but when the wrapper's thread sees ``freenect_process_events`` fail (the
  end of a fakenect dump, a Kinect unplugged) it frees every buffer at once, the caller's included,
  without any lock the caller could hold (``libfreenect_sync.c``: ``init``, ``free_buffer_ring``).
  Copying the last frame then reads freed memory: SIGSEGV in 3 of 5 replays of a dump that ends on
  a depth frame. The next call then blocks for ever.
- Here the child calls ``freenect_process_events`` itself; the depth callback runs inside that
  call, in the child's thread, with a buffer that we gave the library
  (``freenect_set_depth_buffer``) and that it writes only during a later ``process_events``: the
  frame is copied inside the callback, where it is whole and ours. The end of a recording is a
  failed ``process_events``: the source then ends (``ended``); for a live Kinect that is an error.
- The library is loaded with ``RTLD_LAZY``: the fake libfreenect lacks symbols that the real one's
  users may reference (``freenect_camera_to_world``), and eager binding fails.
- With no Kinect attached ``freenect_num_devices`` is 0 (or libusb cannot start): NoDeviceError
  ("no Kinect found") from ``start``, which the CLI maps to exit 3.

Raw 11-bit disparity is converted to metres in the child by ``1/z = a raw + b``
(``sensor.disparity_a/b``) and handed over as float32 metres. The accelerometer and tilt motor
state are read between frames (at most every 0.2 s) and travel with each frame.
"""

from __future__ import annotations

import ctypes
import math
import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import Params
from ..geometry import sensor_intrinsics
from .base import FrameSource, NoDeviceError, SensorError, SourceContext, register_source
from .driverproc import DriverOutput, DriverProcessSource, DriverSpec
from .fakenect import raw_to_depth

LIBRARY = "libfreenect.so.0.5"
FREENECT_RESOLUTION_MEDIUM = 1
FREENECT_DEPTH_11BIT = 0
FREENECT_DEVICE_MOTOR, FREENECT_DEVICE_CAMERA = 0x01, 0x02
WIDTH, HEIGHT = 640, 480
COUNTS_PER_G = 819.0  # libfreenect's FREENECT_COUNTS_PER_G
GRAVITY = 9.80665  # [m/s²]
TILT_PERIOD_S = 0.2  # [s] how often the child reads the accelerometer (a USB control transfer on a real Kinect)


class _RawTiltState(ctypes.Structure):
    # freenect_raw_tilt_state: int16 accelerometer x, y, z; int8 tilt_angle; enum tilt_status
    _fields_ = [("accelerometer_x", ctypes.c_int16), ("accelerometer_y", ctypes.c_int16),
                ("accelerometer_z", ctypes.c_int16), ("tilt_angle", ctypes.c_int8),
                ("tilt_status", ctypes.c_int)]


class _FrameMode(ctypes.Structure):
    # freenect_frame_mode (libfreenect.h), passed and returned by value
    _fields_ = [("reserved", ctypes.c_uint32), ("resolution", ctypes.c_int), ("format", ctypes.c_int32),
                ("bytes", ctypes.c_int32), ("width", ctypes.c_int16), ("height", ctypes.c_int16),
                ("data_bits_per_pixel", ctypes.c_int8), ("padding_bits_per_pixel", ctypes.c_int8),
                ("framerate", ctypes.c_int8), ("is_valid", ctypes.c_int8)]


class _Timeval(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_usec", ctypes.c_long)]


_DEPTH_CB = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint32)
EVENTS_TIMEOUT_US = 100_000  # [us] a Kinect that goes quiet still lets the driver loop look at its lifeline


@dataclass(frozen=True)
class TiltState:
    accel_mps2: tuple[float, float, float]  # [m/s²] in the Kinect's accelerometer axes
    tilt_deg: float  # motor angle [deg] (the device reports half-degrees)
    status: int


# ----- the child's side ------------------------------------------------------------------------
def _load_library() -> ctypes.CDLL:
    try:
        lib = ctypes.CDLL(LIBRARY, mode=os.RTLD_LAZY)
    except OSError as e:
        raise NoDeviceError(f"no Kinect found: {LIBRARY} cannot be loaded ({e}); install libfreenect0.5") from None
    vp, ci = ctypes.c_void_p, ctypes.c_int
    lib.freenect_init.argtypes = [ctypes.POINTER(vp), vp]
    lib.freenect_shutdown.argtypes = [vp]
    lib.freenect_select_subdevices.argtypes = [vp, ci]
    lib.freenect_select_subdevices.restype = None
    lib.freenect_num_devices.argtypes = [vp]
    lib.freenect_open_device.argtypes = [vp, ctypes.POINTER(vp), ci]
    lib.freenect_close_device.argtypes = [vp]
    lib.freenect_find_depth_mode.argtypes = [ci, ci]
    lib.freenect_find_depth_mode.restype = _FrameMode
    lib.freenect_set_depth_mode.argtypes = [vp, _FrameMode]
    lib.freenect_set_depth_buffer.argtypes = [vp, vp]
    lib.freenect_set_depth_callback.argtypes = [vp, _DEPTH_CB]
    lib.freenect_set_depth_callback.restype = None
    lib.freenect_start_depth.argtypes = [vp]
    lib.freenect_stop_depth.argtypes = [vp]
    lib.freenect_process_events_timeout.argtypes = [vp, ctypes.POINTER(_Timeval)]
    lib.freenect_update_tilt_state.argtypes = [vp]
    lib.freenect_get_tilt_state.argtypes = [vp]
    lib.freenect_get_tilt_state.restype = ctypes.POINTER(_RawTiltState)
    lib.freenect_set_tilt_degs.argtypes = [vp, ctypes.c_double]
    return lib


def _tilt(lib: ctypes.CDLL, dev: ctypes.c_void_p) -> tuple[float, ...]:
    if lib.freenect_update_tilt_state(dev) < 0:
        return ()
    ptr = lib.freenect_get_tilt_state(dev)
    if not ptr:
        return ()
    st = ptr.contents
    k = GRAVITY / COUNTS_PER_G
    return (st.accelerometer_x * k, st.accelerometer_y * k, st.accelerometer_z * k, st.tilt_angle / 2.0,
            float(st.tilt_status))


def run_driver(args: dict[str, Any], out: DriverOutput) -> None:
    """The Kinect's driver loop, run in the child (``driverproc.child_main``)."""
    index = int(args.get("index", 0))
    a, b = float(args["disparity_a"]), float(args["disparity_b"])
    intr = tuple(float(v) for v in args["intrinsics"])
    replay = bool(os.environ.get("FAKENECT_PATH"))
    lib = _load_library()
    ctx = ctypes.c_void_p()
    if lib.freenect_init(ctypes.byref(ctx), None) < 0:
        raise NoDeviceError("no Kinect found (libfreenect cannot start: no USB access?)")
    try:
        lib.freenect_select_subdevices(ctx, FREENECT_DEVICE_MOTOR | FREENECT_DEVICE_CAMERA)
        n = lib.freenect_num_devices(ctx)
        if n <= index:
            raise NoDeviceError(f"no Kinect found (libfreenect sees {max(0, n)} device{'' if n == 1 else 's'}, "
                                f"device {index} asked for)")
        dev = ctypes.c_void_p()
        if lib.freenect_open_device(ctx, ctypes.byref(dev), index) < 0:
            raise NoDeviceError(f"no Kinect found (libfreenect could not open device {index})")
        try:
            _stream(lib, ctx, dev, out, a, b, intr, replay)
        finally:
            lib.freenect_close_device(dev)
    finally:
        lib.freenect_shutdown(ctx)


def _stream(lib: ctypes.CDLL, ctx: ctypes.c_void_p, dev: ctypes.c_void_p, out: DriverOutput, a: float, b: float,
            intr: tuple[float, ...], replay: bool) -> None:
    mode = lib.freenect_find_depth_mode(FREENECT_RESOLUTION_MEDIUM, FREENECT_DEPTH_11BIT)
    if not mode.is_valid or (mode.width, mode.height) != (WIDTH, HEIGHT) or mode.bytes != WIDTH * HEIGHT * 2:
        raise SensorError(f"the Kinect offers no 640x480 11-bit depth mode (got {mode.width}x{mode.height})")
    lib.freenect_set_depth_mode(dev, mode)
    frame_buf = (ctypes.c_uint16 * (WIDTH * HEIGHT))()  # ours: the library writes into it, never frees it
    lib.freenect_set_depth_buffer(dev, ctypes.addressof(frame_buf))
    tilt: tuple[float, ...] = ()
    failure: list[BaseException] = []

    def on_depth(_dev: int, data: int, timestamp: int) -> None:
        # inside freenect_process_events, in this thread: the frame is whole until we return
        stamp = time.monotonic()
        try:
            raw = np.empty((HEIGHT, WIDTH), dtype="<u2")
            ctypes.memmove(raw.ctypes.data, data or ctypes.addressof(frame_buf), WIDTH * HEIGHT * 2)
            out.publish(raw_to_depth(raw, a, b), stamp, intr, 1.0, int(timestamp), tilt)
        except BaseException as e:  # ctypes would print and drop it: re-raised after process_events
            failure.append(e)

    callback = _DEPTH_CB(on_depth)  # kept referenced for as long as the library may call it
    lib.freenect_set_depth_callback(dev, callback)
    out.ready(device="Kinect v1", replay=replay, width=WIDTH, height=HEIGHT)
    if not out.wait_go():
        return
    if lib.freenect_start_depth(dev) < 0:
        raise SensorError("the Kinect did not start its depth stream")
    last_tilt = -math.inf
    timeout = _Timeval(0, EVENTS_TIMEOUT_US)
    try:
        while not out.stopping.is_set():
            for cmd in out.commands():
                if "tilt_deg" in cmd:
                    lib.freenect_set_tilt_degs(dev, max(-30.0, min(30.0, float(cmd["tilt_deg"]))))
            if lib.freenect_process_events_timeout(ctx, ctypes.byref(timeout)) < 0:
                if replay:
                    return  # the recording's end
                raise SensorError("the Kinect stopped delivering frames (unplugged?)")
            if failure:
                raise failure[0]
            now = time.monotonic()
            # at most every TILT_PERIOD_S, and after each event until the first frames have gone out
            # with it (a replay's accelerometer records come just before its first depth frames)
            if now - last_tilt >= TILT_PERIOD_S or out.ring.seq < 3:
                tilt, last_tilt = _tilt(lib, dev), now
    finally:
        lib.freenect_stop_depth(dev)


# ----- the parent's side -----------------------------------------------------------------------
class FreenectSource(DriverProcessSource):
    """Depth frames from Kinect ``index`` through libfreenect in a driver child, in metres."""

    name = "freenect"

    def __init__(self, params: Params, index: int = 0) -> None:
        s = params.sensor
        self.params = params
        self.index = index
        intr = sensor_intrinsics(s)
        self.intrinsics = intr if s.width_px == WIDTH else intr.scaled(WIDTH, HEIGHT)
        i = self.intrinsics
        super().__init__(DriverSpec(
            entry="wcnav_core.sensors.freenect:run_driver", label="Kinect driver", max_frame_bytes=WIDTH * HEIGHT * 4,
            args={"index": index, "disparity_a": s.disparity_a, "disparity_b": s.disparity_b,
                  "intrinsics": [i.fx, i.fy, i.cx, i.cy]}))

    @property
    def device_timestamps(self) -> list[int]:
        """The Kinect's own frame counters, newest last (at most 64)."""
        return self.device_counters

    def read_tilt(self) -> TiltState | None:
        """The accelerometer and tilt motor state as of the newest frame, or None when unknown."""
        aux = self.last_aux
        if len(aux) < 5 or not all(math.isfinite(v) for v in aux[:5]):
            return None
        return TiltState((aux[0], aux[1], aux[2]), aux[3], int(aux[4]))

    def set_tilt(self, degrees: float) -> None:
        """Move the Kinect's tilt motor (-30..30 deg); applied by the driver between frames."""
        if not self.command({"tilt_deg": max(-30.0, min(30.0, float(degrees)))}):
            raise SensorError("freenect: cannot set the tilt (the Kinect driver is not running)")


def _open_freenect(arg: str, params: Params, context: SourceContext) -> FrameSource:
    try:
        index = int(arg) if arg else 0
    except ValueError:
        raise SensorError(f"--sensor freenect:{arg}: expected a device index") from None
    return FreenectSource(params, index=index)


register_source("freenect", _open_freenect)
