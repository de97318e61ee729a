"""Session recording in MCAP (the robotics log format Foxglove opens), and its reader for replay.

Topics (JSON message encoding, JSON Schema schemas; Foxglove's well-known schemas where one fits):

- ``/depth``  ``foxglove.CompressedImage``: a 16-bit grayscale PNG, decimated by ``decimate``
  (block minimum: the nearest return survives, as the obstacle check wants). ``depth_encoding``
  says what a pixel holds: ``disparity11`` (default: the Kinect's raw 11-bit disparity, 2047 = no
  return, ``1/z = disparity_a * raw + disparity_b``; lossless for a real Kinect, and quantised to
  the Kinect's own step for simulated frames - it compresses twice as well as millimetres) or
  ``mm`` (depth_scale 0.001 m per unit, 0 = no return). Extra fields ``seq``, ``stamp`` [s],
  ``width``, ``height``, ``fx``, ``fy``, ``cx``, ``cy`` (the decimated image's intrinsics) and
  ``valid_fraction`` let replay rebuild the ``DepthFrame``.
- ``/pose``   ``foxglove.PoseInFrame`` in frame ``odom`` (extra: ``heading`` [rad], ``stamp``).
- ``/cmd``    ``wcnav.WheelCommand``: ``v_left``, ``v_right`` [m/s], ``mode``, ``reason``, ``stamp``.
- ``/state``  ``wcnav.State``: ``mode``, ``intrusion``, ``stamp``.
- ``/fault``  ``wcnav.Fault``: ``reason``, ``source``, ``stamp``.
- ``/event``  ``wcnav.Event``: ``text``, ``stamp`` (start, re-arm, end of run).

``log_time`` is wall-clock nanoseconds (Foxglove's timeline); ``stamp`` is the loop's monotonic
clock [s]. Chunks are zstd-compressed and the writer flushes a chunk at least every
``flush_interval_s`` (1 s), so a killed process loses at most the last second.

View a recording: open the ``.mcap`` file in Foxglove (app or https://app.foxglove.dev, "Open
local file"); add an Image panel on ``/depth`` (a colour map such as "turbo" with a value range
of 0-4000 shows metres in mm), a Plot panel on ``/cmd.v_left`` / ``/cmd.v_right`` and
``/state.intrusion``, and a Raw Messages panel on ``/fault``.
"""

from __future__ import annotations

import base64
import json
import math
import queue
import struct
import threading
import time
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from .sensors.fakenect import depth_to_raw, raw_to_depth
from .types import DepthFrame, Intrinsics, Pose, WheelCommand

_SENTINEL = object()


class RecordingError(RuntimeError):
    """A recording cannot be written or read; one line for the user."""


# ----- 16-bit grayscale PNG (encoder and a decoder for our own files) ----------------------
_PNG_SIG = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def encode_png16(img: np.ndarray, level: int = 6) -> bytes:
    """A (H, W) uint16 image as a 16-bit grayscale PNG, every row with the 'Up' filter.

    The filter subtracts the row above byte by byte (PNG's definition), which turns a smooth
    depth image into mostly small numbers that deflate well.
    """
    a = np.ascontiguousarray(img, dtype=">u2")
    h, w = a.shape
    rows = a.view(np.uint8).reshape(h, 2 * w)
    up = rows.copy()
    up[1:] = rows[1:] - rows[:-1]  # uint8 arithmetic wraps mod 256, as PNG's filter does
    raw = np.empty((h, 2 * w + 1), dtype=np.uint8)
    raw[:, 0] = 2  # filter type Up (the first row's "above" is zero)
    raw[:, 1:] = up
    ihdr = struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0)
    return _PNG_SIG + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", zlib.compress(raw.tobytes(), level)) + _chunk(b"IEND", b"")


def decode_png16(data: bytes) -> np.ndarray:
    """Decode a 16-bit grayscale PNG with filters None/Sub/Up (what ``encode_png16`` writes)."""
    if not data.startswith(_PNG_SIG):
        raise RecordingError("depth image: not a PNG")
    pos, idat, w = 8, [], 0
    h = 0
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + n]
        pos += 12 + n
        if kind == b"IHDR":
            w, h, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", body)
            if depth != 16 or colour != 0 or interlace != 0:
                raise RecordingError("depth image: expected a 16-bit grayscale PNG")
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
    raw = np.frombuffer(zlib.decompress(b"".join(idat)), dtype=np.uint8).reshape(h, 2 * w + 1)
    rows = raw[:, 1:].copy()
    for y in range(h):
        f = raw[y, 0]
        if f == 0:
            continue
        if f == 1:
            r = rows[y].astype(np.uint32)
            for x in range(2, 2 * w):
                r[x] = (r[x] + r[x - 2]) & 0xFF
            rows[y] = r.astype(np.uint8)
        elif f == 2:
            if y > 0:
                rows[y] = rows[y] + rows[y - 1]
        else:
            raise RecordingError(f"depth image: PNG filter {f} not supported")
    return rows.view(">u2").reshape(h, w).astype(np.uint16)


def decimate_min(depth_m: np.ndarray, k: int) -> np.ndarray:
    """Block minimum of valid depths over k x k blocks [m]; NaN where a block has no return."""
    if k <= 1:
        return depth_m.astype(np.float32, copy=False)
    h, w = depth_m.shape
    d = depth_m[: h - h % k, : w - w % k].astype(np.float32)
    d = np.where(np.isfinite(d) & (d > 0), d, np.inf)
    d = d.reshape(h // k, k, w // k, k).min(axis=(1, 3))
    d[np.isinf(d)] = np.nan
    return d


def depth_to_mm(depth_m: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        mm = np.rint(np.nan_to_num(depth_m, nan=0.0, posinf=0.0, neginf=0.0) * 1000.0)
    return np.clip(mm, 0, 65535).astype(np.uint16)


# ----- schemas ---------------------------------------------------------------------------
_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_SCHEMAS: dict[str, tuple[str, dict[str, Any]]] = {
    "/depth": ("foxglove.CompressedImage", {
        "type": "object", "properties": {
            "timestamp": _TIME, "frame_id": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"}, "format": {"type": "string"},
            "seq": {"type": "integer"}, "stamp": {"type": "number"}, "width": {"type": "integer"},
            "height": {"type": "integer"}, "fx": {"type": "number"}, "fy": {"type": "number"},
            "cx": {"type": "number"}, "cy": {"type": "number"}, "depth_encoding": {"type": "string"},
            "depth_scale": {"type": "number"}, "disparity_a": {"type": "number"},
            "disparity_b": {"type": "number"}, "valid_fraction": {"type": "number"}}}),
    "/pose": ("foxglove.PoseInFrame", {
        "type": "object", "properties": {
            "timestamp": _TIME, "frame_id": {"type": "string"},
            "pose": {"type": "object", "properties": {
                "position": {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}},
                "orientation": {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}}},
            "heading": {"type": "number"}, "stamp": {"type": "number"}}}),
    "/cmd": ("wcnav.WheelCommand", {
        "type": "object", "properties": {
            "v_left": {"type": "number"}, "v_right": {"type": "number"}, "mode": {"type": "string"},
            "reason": {"type": "string"}, "stamp": {"type": "number"}}}),
    "/state": ("wcnav.State", {
        "type": "object", "properties": {
            "mode": {"type": "string"}, "intrusion": {"type": "number"}, "stamp": {"type": "number"}}}),
    "/fault": ("wcnav.Fault", {
        "type": "object", "properties": {
            "reason": {"type": "string"}, "source": {"type": "string"}, "stamp": {"type": "number"}}}),
    "/event": ("wcnav.Event", {
        "type": "object", "properties": {"text": {"type": "string"}, "stamp": {"type": "number"}}}),
}


def _finite(x: float) -> float | None:
    # JSON has no NaN: a non-finite number is written as null
    return x if math.isfinite(x) else None


class Recorder:
    """Writes one session incrementally. Thread-safe; every method returns quickly.

    ``decimate`` (1, 2, 4...) trades depth resolution for size: at 2 (320x240 at 30 Hz) a
    recording stays near 1 MB/s (measured in ``tests/integration/test_record.py``).
    """

    def __init__(self, path: str | Path, *, decimate: int = 2, flush_interval_s: float = 1.0,
                 png_level: int = 3, chunk_size: int = 512 * 1024, depth_encoding: str = "disparity11",
                 disparity_a: float = -0.0030711, disparity_b: float = 3.3309495,
                 max_pending_frames: int = 90, metadata: dict[str, str] | None = None) -> None:
        if decimate < 1:
            raise RecordingError(f"decimate must be at least 1, got {decimate}")
        self.path = Path(path)
        self.decimate = decimate
        self.flush_interval_s = flush_interval_s
        self.png_level = png_level
        if depth_encoding not in ("disparity11", "mm"):
            raise RecordingError(f"depth_encoding must be 'disparity11' or 'mm', got {depth_encoding!r}")
        self.depth_encoding = depth_encoding
        self.disparity_a, self.disparity_b = disparity_a, disparity_b
        try:
            self._file = open(self.path, "wb")
        except OSError as e:
            raise RecordingError(f"{self.path}: cannot write ({e.strerror})") from None
        self._lock = threading.Lock()
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="wcnav")
        self._channels: dict[str, int] = {}
        for topic, (name, schema) in _SCHEMAS.items():
            sid = self._writer.register_schema(name=name, encoding="jsonschema", data=json.dumps(schema).encode())
            self._channels[topic] = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        if metadata:
            self._writer.add_metadata("wcnav", dict(metadata))
        self._t0_wall = time.time()
        self._t0_mono = time.monotonic()
        self._last_flush = time.monotonic()
        self._seq: dict[str, int] = dict.fromkeys(self._channels, 0)
        self.counts: dict[str, int] = dict.fromkeys(self._channels, 0)
        self._closed = False
        self._error: BaseException | None = None
        self._queue: queue.Queue[Any] = queue.Queue()
        self._pending_lock = threading.Lock()
        self._pending_frames = 0
        self.max_pending_frames = max_pending_frames
        self.frames_dropped = 0
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    def _wall_ns(self, stamp: float) -> int:
        return round((self._t0_wall + (stamp - self._t0_mono)) * 1e9)

    def _put(self, topic: str, stamp: float, payload: Any) -> None:
        """Queue a message; never blocks the caller (the loop's safety paths call this).

        Small messages always queue. Depth frames queue up to ``max_pending_frames``; beyond that
        (a machine too loaded to encode them) a frame is dropped and counted in ``frames_dropped``
        rather than stalling the sensor thread and so the sensor watchdog.
        """
        if self._closed:
            return
        if self._error is not None:
            raise RecordingError(f"{self.path}: recording failed ({self._error})")
        if topic == "/depth":
            with self._pending_lock:
                if self._pending_frames >= self.max_pending_frames:
                    self.frames_dropped += 1
                    return
                self._pending_frames += 1
        self._queue.put((topic, stamp, payload))

    def _run(self) -> None:
        while True:
            try:
                item = self._queue.get(timeout=self.flush_interval_s / 4)
            except queue.Empty:
                item = None
            now = time.monotonic()
            if item is _SENTINEL:
                self._queue.task_done()
                return
            try:
                if item is not None:
                    topic, stamp, payload = item
                    if topic == "/depth":
                        try:
                            msg = self._depth_message(*payload)
                        finally:
                            with self._pending_lock:
                                self._pending_frames -= 1
                    else:
                        msg = payload
                    self._write(topic, stamp, msg)
                with self._lock:
                    if now - self._last_flush >= self.flush_interval_s:
                        self._flush_locked(now)
            except Exception as e:  # a full disk: remembered, raised to the next caller
                self._error = e
            finally:
                if item is not None:
                    self._queue.task_done()

    def _write(self, topic: str, stamp: float, msg: dict[str, Any]) -> None:
        data = json.dumps(msg, separators=(",", ":")).encode()
        t = self._wall_ns(stamp)
        with self._lock:
            self._writer.add_message(channel_id=self._channels[topic], log_time=t, publish_time=t, data=data,
                                     sequence=self._seq[topic])
            self._seq[topic] += 1
            self.counts[topic] += 1

    def _flush_locked(self, now: float) -> None:
        self._writer.flush()  # closes the chunk in progress and writes it to the OS
        self._last_flush = now

    def flush(self, timeout_s: float = 5.0) -> None:
        """Wait until everything queued so far is written and handed to the OS."""
        deadline = time.monotonic() + timeout_s
        while self._queue.unfinished_tasks and time.monotonic() < deadline and self._thread.is_alive():
            time.sleep(0.005)
        with self._lock:
            if not self._closed:
                self._flush_locked(time.monotonic())

    def _stamp_time(self, stamp: float) -> dict[str, int]:
        ns = self._wall_ns(stamp)
        return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}

    def depth(self, frame: DepthFrame, valid_fraction: float | None = None) -> None:
        """Queue a depth frame; it is decimated and encoded in the writer thread."""
        self._put("/depth", frame.stamp, (frame, valid_fraction))

    def _depth_message(self, frame: DepthFrame, valid_fraction: float | None) -> dict[str, Any]:
        d = decimate_min(frame.depth, self.decimate)
        intr = frame.intrinsics.scaled(d.shape[1], d.shape[0]) if self.decimate > 1 else frame.intrinsics
        if self.depth_encoding == "disparity11":
            img = depth_to_raw(d, self.disparity_a, self.disparity_b)
        else:
            img = depth_to_mm(d)
        png = encode_png16(img, self.png_level)
        return {
            "timestamp": self._stamp_time(frame.stamp), "frame_id": "kinect", "format": "png",
            "data": base64.b64encode(png).decode("ascii"), "seq": int(frame.seq), "stamp": frame.stamp,
            "width": intr.width, "height": intr.height, "fx": intr.fx, "fy": intr.fy, "cx": intr.cx,
            "cy": intr.cy, "depth_encoding": self.depth_encoding, "depth_scale": 0.001,
            "disparity_a": self.disparity_a, "disparity_b": self.disparity_b,
            "valid_fraction": -1.0 if valid_fraction is None else float(valid_fraction),
        }

    def pose(self, stamp: float, pose: Pose) -> None:
        h = pose.heading
        self._put("/pose", stamp, {
            "timestamp": self._stamp_time(stamp), "frame_id": "odom",
            "pose": {"position": {"x": pose.x, "y": pose.y, "z": 0.0},
                     "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(h / 2), "w": math.cos(h / 2)}},
            "heading": h, "stamp": stamp,
        })

    def command(self, stamp: float, cmd: WheelCommand) -> None:
        self._put("/cmd", stamp, {"v_left": _finite(cmd.v_left), "v_right": _finite(cmd.v_right),
                                    "mode": cmd.mode.value, "reason": cmd.reason, "stamp": stamp})

    def state(self, stamp: float, mode: str, intrusion: float) -> None:
        self._put("/state", stamp, {"mode": mode, "intrusion": _finite(float(intrusion)), "stamp": stamp})

    def fault(self, stamp: float, reason: str, source: str = "") -> None:
        self._put("/fault", stamp, {"reason": reason, "source": source, "stamp": stamp})

    def event(self, stamp: float, text: str) -> None:
        self._put("/event", stamp, {"text": text, "stamp": stamp})

    @property
    def bytes_written(self) -> int:
        with self._lock:
            return self.path.stat().st_size

    def close(self) -> None:
        """Write what is queued, the summary and the footer; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(_SENTINEL)
        self._thread.join()
        with self._lock:
            try:
                self._writer.finish()
            finally:
                self._file.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ----- reading ---------------------------------------------------------------------------
@dataclass(frozen=True)
class RecordedMessage:
    topic: str
    log_time_ns: int
    data: dict[str, Any]


def iter_messages(path: str | Path, topics: set[str] | None = None) -> Iterator[RecordedMessage]:
    """Every message of a recording in file order. A file cut short (a killed writer) yields
    what was complete; the partial chunk at its end is skipped."""
    p = Path(path)
    try:
        f = open(p, "rb")
    except OSError as e:
        raise RecordingError(f"{p}: cannot read ({e.strerror})") from None
    channels: dict[int, str] = {}
    try:
        reader = StreamReader(f, validate_crcs=False)
        records = reader.records
        while True:
            try:
                rec = next(records)
            except StopIteration:
                return
            except EndOfFile:
                return  # a file cut short (a killed writer): what was complete has been yielded
            except (McapError, struct.error, ValueError, zlib.error, zstandard.ZstdError) as e:
                raise RecordingError(f"{p}: not a readable MCAP recording ({e})") from None
            if isinstance(rec, Channel):
                channels[rec.id] = rec.topic
            elif isinstance(rec, Message):
                topic = channels.get(rec.channel_id, "")
                if topics is None or topic in topics:
                    yield RecordedMessage(topic, rec.log_time, json.loads(rec.data))
            elif isinstance(rec, Schema):
                continue
    finally:
        f.close()


def depth_from_message(msg: RecordedMessage) -> DepthFrame:
    """Rebuild the (decimated) depth frame [m] of a ``/depth`` message."""
    d = msg.data
    img = decode_png16(base64.b64decode(d["data"]))
    if d.get("depth_encoding", "mm") == "disparity11":
        depth = raw_to_depth(img, float(d["disparity_a"]), float(d["disparity_b"]))
    else:
        depth = img.astype(np.float32) * np.float32(d.get("depth_scale", 0.001))
        depth[img == 0] = np.nan
    intr = Intrinsics(int(d["width"]), int(d["height"]), float(d["fx"]), float(d["fy"]), float(d["cx"]),
                      float(d["cy"]))
    return DepthFrame(depth=depth, stamp=float(d["stamp"]), intrinsics=intr, seq=int(d["seq"]))
