"""Intel RealSense D400 depth cameras through the vendor's SDK (``pyrealsense2``), in the driver
child process of ``driverproc`` (the same one as the Kinect's: a crash in the SDK is a sensor fault).

``--sensor realsense`` opens the first camera, ``realsense:SERIAL`` a given one, and
``realsense:FILE.db3`` (or ``.bag``) plays back one of librealsense's own recordings (what
``rs.recorder`` writes) once, every frame, paced by its recorded timestamps; the source then ends. A live camera streams z16
depth at 848x480 (640x480 when it offers no 848x480) at 30 Hz.

The intrinsics and the depth units come from the stream (``get_intrinsics``, the depth sensor's
``depth_units``), not from constants: a D435 counts millimetres, a D455 can be set to 0.1 mm. Frames
travel as z16 with their units, 0 = no return, and become metres in the parent.

The camera's post-processing filters are ``sensor.rs_*`` parameters, all off by default: hole
filling and temporal filtering paint over the no-return pixels that mark a drop-off or a glass door
and smear a walker; decimation takes the median of the returns in each block (holes shrink too), and
the spatial filter smooths across edges. Each is applied in the child, in librealsense's order.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Params
from ..types import DepthFrame
from .base import FrameSource, NoDeviceError, SensorError, SourceContext, StreamModel, register_source
from .driverproc import DriverOutput, DriverProcessSource, DriverSpec

RECORDING_SUFFIXES = (".db3", ".bag")
LIVE_MODES = ((848, 480), (640, 480))
MAX_FRAME_BYTES = 1280 * 720 * 2  # the D400s' largest depth mode
WAIT_MS = 50  # [ms] one wait for a frame in the child; a playback reports its end ~20 ms after its last frame


def is_recording(arg: str) -> bool:
    """``realsense:ARG`` names a recording (not a serial number)."""
    return arg.lower().endswith(RECORDING_SUFFIXES)


# ----- the child's side ------------------------------------------------------------------------
def _import_sdk() -> Any:
    try:
        import pyrealsense2 as rs
    except ImportError as e:
        raise NoDeviceError(f"no RealSense camera: the RealSense SDK (pyrealsense2) is not installed ({e})") from None
    return rs


def _filters(rs: Any, args: dict[str, Any]) -> list[Any]:
    out = []
    if int(args.get("decimation", 1)) > 1:
        f = rs.decimation_filter()
        f.set_option(rs.option.filter_magnitude, int(args["decimation"]))
        out.append(f)
    if args.get("spatial"):
        out.append(rs.spatial_filter())
    if args.get("temporal"):
        out.append(rs.temporal_filter())
    if args.get("hole_filling"):
        out.append(rs.hole_filling_filter())
    return out


def run_driver(args: dict[str, Any], out: DriverOutput) -> None:
    """The RealSense driver loop, run in the child (``driverproc.child_main``)."""
    rs = _import_sdk()
    file = str(args.get("file") or "")
    serial = str(args.get("serial") or "")
    cfg = rs.config()
    if file:
        cfg.enable_device_from_file(file, repeat_playback=False)
    else:
        devices = rs.context().query_devices()
        serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
        if not serials:
            raise NoDeviceError("no RealSense camera found")
        if serial and serial not in serials:
            raise NoDeviceError(f"no RealSense camera with serial number {serial} (found {', '.join(serials)})")
        cfg.enable_device(serial or serials[0])
    pipe = rs.pipeline()
    stream, errors = _resolve_stream(rs, cfg, pipe, bool(file))
    # the stream's own intrinsics before the first frame: the parent builds its sensor model from them
    out.ready(device="RealSense", file=file, serial=serial, **({"stream": stream} if stream else {}))
    if not out.wait_go():
        return
    profile = None
    try:
        profile = pipe.start(cfg)
    except RuntimeError as e:
        errors.append(str(e))
    if profile is None:
        what = "recording cannot be played" if file else "camera offers no 848x480 or 640x480 z16 depth at 30 Hz"
        raise SensorError(f"the RealSense {what} ({'; '.join(errors)})")
    try:
        only = args.get("only_frame")
        _stream(rs, pipe, profile, out, _filters(rs, args), bool(file), None if only is None else int(only))
    finally:
        pipe.stop()


def _resolve_stream(rs: Any, cfg: Any, pipe: Any, playback: bool) -> tuple[dict[str, Any] | None, list[str]]:
    """Pick the depth stream ``pipe.start(cfg)`` will open (a live camera: the first of ``LIVE_MODES`` it
    offers; a recording: its own) and describe it for ``StreamModel.from_message``: its intrinsics and, where
    the depth sensor has the options, its valid depth range. (None, why) when it cannot be resolved - a
    recording that is no recording then fails at the start, as before."""
    errors: list[str] = []
    wrapper = rs.pipeline_wrapper(pipe)
    for w, h in ((0, 0),) if playback else LIVE_MODES:
        if not playback:
            cfg.enable_stream(rs.stream.depth, w, h, rs.format.z16, 30)
        try:
            profile = cfg.resolve(wrapper)
        except RuntimeError as e:
            errors.append(str(e))
            if not playback:
                cfg.disable_stream(rs.stream.depth)
            continue
        intr = profile.get_stream(rs.stream.depth).as_video_stream_profile().get_intrinsics()
        out: dict[str, Any] = {"width": int(intr.width), "height": int(intr.height), "fx": float(intr.fx),
                               "fy": float(intr.fy), "cx": float(intr.ppx), "cy": float(intr.ppy)}
        try:
            ds = profile.get_device().first_depth_sensor()
            if ds.supports(rs.option.min_distance) and ds.supports(rs.option.max_distance):
                out["min_range_m"] = float(ds.get_option(rs.option.min_distance))
                out["max_range_m"] = float(ds.get_option(rs.option.max_distance))
        except RuntimeError:
            pass  # no depth sensor options: the model's range stands
        return out, errors
    if not playback:
        raise SensorError("the RealSense camera offers no 848x480 or 640x480 z16 depth at 30 Hz "
                          f"({'; '.join(errors)})")
    return None, errors


def _stream(rs: Any, pipe: Any, profile: Any, out: DriverOutput, filters: list[Any], playback: bool,
            only_frame: int | None = None) -> None:
    """Frames until the end or ``out.stopping``; ``only_frame`` (a recording): that one (0 = first), unpaced."""
    device = profile.get_device()
    units = float(device.first_depth_sensor().get_depth_scale())
    if not (math.isfinite(units) and units > 0):
        raise SensorError(f"the RealSense camera reports depth units of {units} m")
    pb = device.as_playback() if playback else None
    if pb is not None:
        # the SDK's real-time playback drops frames when its reader is late (a loaded machine): read every
        # frame as fast as wanted and pace them here, by their recorded timestamps, as the camera did
        pb.set_real_time(False)
    first: tuple[float, float] | None = None  # (recorded [ms], monotonic [s]) of the first frame
    index = -1
    while not out.stopping.is_set():
        ok, frames = pipe.try_wait_for_frames(WAIT_MS)
        if not ok:
            if pb is not None and pb.current_status() == rs.playback_status.stopped:
                return  # the recording's end
            continue
        depth = frames.get_depth_frame()
        if not depth:
            continue
        index += 1
        if only_frame is not None and index != only_frame:
            continue
        if pb is not None and only_frame is None:
            t_rec = float(depth.get_timestamp())
            if first is None:
                first = (t_rec, time.monotonic())
            due = first[1] + (t_rec - first[0]) / 1000.0
            while not out.stopping.is_set() and (left := due - time.monotonic()) > 0:
                time.sleep(min(left, 0.05))
        stamp = time.monotonic()
        for f in filters:
            depth = f.process(depth)
        vp = depth.get_profile().as_video_stream_profile()
        intr = vp.get_intrinsics()
        # the frame's memory is the SDK's while ``depth`` lives: copied here, before it is released
        image = np.array(np.asanyarray(depth.get_data()), dtype="<u2", copy=True)
        out.publish(image, stamp, (intr.fx, intr.fy, intr.ppx, intr.ppy), units,
                    device_counter=int(depth.get_frame_number()))
        if only_frame is not None:
            return


# ----- the parent's side -----------------------------------------------------------------------
class RealSenseSource(DriverProcessSource):
    """Depth frames from a RealSense D400 (live, or a librealsense recording), in metres."""

    name = "realsense"

    def __init__(self, params: Params, serial: str = "", file: str | Path | None = None,
                 only_frame: int | None = None) -> None:
        s = params.sensor
        self.file = Path(file) if file else None
        self.serial = serial
        args: dict[str, Any] = {"serial": serial, "file": str(self.file.resolve()) if self.file else "",
                                "decimation": s.rs_decimation, "spatial": s.rs_spatial, "temporal": s.rs_temporal,
                                "hole_filling": s.rs_hole_filling}
        if only_frame is not None:
            args["only_frame"] = int(only_frame)
        super().__init__(DriverSpec(entry="wcnav_core.sensors.realsense:run_driver", label="RealSense driver",
                                    max_frame_bytes=MAX_FRAME_BYTES, args=args))

    @property
    def stream_model(self) -> StreamModel | None:
        """The depth stream's intrinsics (and range) as the camera or the recording reports them at ``start``
        (before any filter: decimation scales the frames' intrinsics, not the field of view)."""
        return StreamModel.from_message(self.info.get("stream"))


def read_recording_frame(path: str | Path, index: int = 0, params: Params | None = None,
                         timeout_s: float = 60.0) -> DepthFrame:
    """Frame ``index`` (0 = the first) of a librealsense recording, in metres (``wcnav perceive``);
    SensorError (one line) when the file has no such frame or cannot be read."""
    p = Path(path)
    if not p.is_file():
        raise SensorError(f"{p}: no such recording")
    if index < 0:
        raise SensorError(f"{p}: frame {index}: frames count from 0")
    src = RealSenseSource(params or Params(), file=p, only_frame=index)
    try:
        src.start()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            frame = src.read(0.5)
            if frame is not None:
                return frame
            if src.ended:
                raise SensorError(f"{p}: the recording has no depth frame {index} (it has {index} or fewer; "
                                  "frames count from 0)" if index else f"{p}: the recording has no depth frame")
        raise SensorError(f"{p}: no frame {index} within {timeout_s:g} s")
    finally:
        src.close()


def _open_realsense(arg: str, params: Params, context: SourceContext) -> FrameSource:
    if arg and is_recording(arg):
        p = Path(arg)
        if not p.is_file():
            raise SensorError(f"--sensor realsense:{arg}: no such recording")
        return RealSenseSource(params, file=p)
    return RealSenseSource(params, serial=arg)


register_source("realsense", _open_realsense)
