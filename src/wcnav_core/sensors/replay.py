"""``replay:PATH``: play a recorded session (``.mcap``), a fakenect dump, or a directory of depth
frames back through the loop, at the recorded rate.

- ``.mcap``: the ``/depth`` messages of a recording, paced by their ``stamp``s.
- a fakenect dump (a folder with ``INDEX.txt``): its depth frames, paced by their walltimes,
  converted with ``sensor.disparity_a/b`` - without libfreenect.
- a librealsense recording (``.db3``, ``.bag``): played by the RealSense SDK (``realsense:PATH``).
- any other folder: its depth images (``.npy``, ``.pgm``, ``.png``, ``.tif``/``.tiff``) in name
  order at ``sensor.rate_hz``, read by ``wcnav_core.perception.readers.read_depth_file``.

The source ends after the last frame (``ended``); the loop's sensor watchdog then stops the chair.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

from ..config import Params
from ..types import DepthFrame
from .base import FrameSource, SensorError, SourceContext, ThreadedSource, register_source
from .fakenect import raw_to_depth, read_index, read_pgm16

IMAGE_SUFFIXES = (".npy", ".pgm", ".png", ".tif", ".tiff")


def _read_image(path: Path, params: Params) -> DepthFrame:
    try:
        from ..perception.readers import read_depth_file
    except ImportError as e:  # pragma: no cover - perception is part of the package
        raise SensorError(f"replay: cannot read depth images ({e})") from None
    try:
        return read_depth_file(path, sensor=params.sensor)
    except (ValueError, OSError) as e:
        raise SensorError(f"replay: {e}") from None


class ReplaySource(ThreadedSource):
    """Frames of a recording, released at their recorded spacing (``speed`` times faster)."""

    name = "replay"

    def __init__(self, path: str | Path, params: Params, speed: float = 1.0) -> None:
        super().__init__()
        self.path = Path(path)
        self.params = params
        self.speed = speed
        if not self.path.exists():
            raise SensorError(f"--sensor replay:{path}: no such file or folder")
        self._frames = self._iter_frames()
        self._t_first: float | None = None
        self._wall_first = 0.0
        self._seq = 0

    def _iter_frames(self) -> Iterator[tuple[float, DepthFrame | Path]]:
        """(recorded time [s], frame or the path to read it from), in replay order."""
        p = self.path
        s = self.params.sensor
        if p.is_file() and p.suffix == ".mcap":
            from ..record import RecordingError, depth_from_message, iter_messages

            try:
                for msg in iter_messages(p, {"/depth"}):
                    frame = depth_from_message(msg)
                    yield frame.stamp, frame
            except RecordingError as e:
                raise SensorError(f"replay: {e}") from None
            return
        if p.is_dir() and (p / "INDEX.txt").is_file():
            for f in read_index(p):
                depth = raw_to_depth(read_pgm16(f.path), s.disparity_a, s.disparity_b)
                from ..geometry import sensor_intrinsics

                intr = sensor_intrinsics(s)
                if (intr.width, intr.height) != (depth.shape[1], depth.shape[0]):
                    intr = intr.scaled(depth.shape[1], depth.shape[0])
                yield f.walltime, DepthFrame(depth=depth, stamp=0.0, intrinsics=intr)
            return
        if p.is_dir():
            files = sorted(q for q in p.iterdir() if q.suffix.lower() in IMAGE_SUFFIXES)
            if not files:
                raise SensorError(f"--sensor replay:{p}: no depth frames ({', '.join(IMAGE_SUFFIXES)}) in the folder")
            for i, q in enumerate(files):
                yield i / s.rate_hz, q
            return
        if p.suffix.lower() in IMAGE_SUFFIXES:
            yield 0.0, p
            return
        raise SensorError(f"--sensor replay:{p}: expected a .mcap recording, a fakenect dump or a folder of depth frames")

    def _produce(self) -> DepthFrame | None:
        try:
            t_rec, item = next(self._frames)
        except StopIteration:
            return None
        frame = _read_image(item, self.params) if isinstance(item, Path) else item
        if self._t_first is None:
            self._t_first, self._wall_first = t_rec, time.monotonic()
        due = self._wall_first + (t_rec - self._t_first) / self.speed
        while not self._closed.is_set():
            left = due - time.monotonic()
            if left <= 0:
                break
            self._closed.wait(left)
        self._seq += 1
        return DepthFrame(depth=frame.depth, stamp=time.monotonic(), intrinsics=frame.intrinsics, seq=self._seq)


def _open_replay(arg: str, params: Params, context: SourceContext) -> FrameSource:
    if not arg:
        raise SensorError("--sensor replay:PATH: a recording (.mcap) or a folder of depth frames is required")
    from .realsense import is_recording

    if is_recording(arg):  # a librealsense recording: the RealSense SDK plays it (the GUI's replay field too)
        from .base import open_source

        return open_source(f"realsense:{arg}", params, context)
    return ReplaySource(arg, params)


register_source("replay", _open_replay)
