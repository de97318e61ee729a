"""The frame ring: a small shared-memory segment through which a driver child hands depth frames
to the parent (``driverproc``). No process handling here, only the layout, the writer and the
reader with its checks.

Layout (little-endian)::

    ring header  64 bytes   magic "WCNVRNG1", u32 slots, u32 slot header size, u64 slot data bytes
    slot 0       header (SLOT_HEADER bytes) + data (data bytes, rounded up to 64)
    slot 1 ...

A slot header holds what any depth camera needs to describe a frame, so the Kinect and the
RealSense write the same thing: the sequence number (twice: ``begin`` is written before the
frame, ``commit`` after it, a seqlock), the capture stamp (``time.monotonic()`` of the child:
CLOCK_MONOTONIC is one clock for every process of the machine), the shape, the numpy dtype
(``<u2``: integer units, 0 = no return; ``<f4``: NaN or <= 0 = no return), the byte count,
the pinhole intrinsics at that shape, the depth units (metres per unit), the device's own frame
counter and eight driver-specific values (the Kinect: accelerometer and tilt).

Ordering: frame number N is announced to the parent on a pipe only after its commit, and a pipe
write and read are full barriers, so a reader that reads slot N after the announcement sees all
of it. The seqlock only tells the reader that the writer has lapped the ring meanwhile (a parent
more than ``slots - 1`` frames behind): that frame is dropped, not garbage.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from ..types import DepthFrame, Intrinsics

MAGIC = b"WCNVRNG1"
RING_HEADER = struct.Struct("<8sIIQ")  # magic, slots, slot header size, slot data bytes
RING_HEADER_BYTES = 64
# begin, commit, stamp, height, width, dtype, nbytes, fx, fy, cx, cy, depth units, device counter, aux[8]
SLOT = struct.Struct("<QQdII8sQdddddQ8d")
SLOT_HEADER = 192  # SLOT.size (160) rounded up, room to grow
AUX_LEN = 8
DTYPES = {"<u2": np.dtype("<u2"), "<f4": np.dtype("<f4")}
MAX_SIDE = 4096  # [px] no depth camera we know of is larger


class RingError(ValueError):
    """A slot that does not hold a well-formed frame (the child sent garbage); one line."""


@dataclass(frozen=True)
class RingLayout:
    slots: int
    data_bytes: int  # per slot, rounded up to 64

    @staticmethod
    def for_frames(max_frame_bytes: int, slots: int = 4) -> RingLayout:
        if slots < 2 or max_frame_bytes <= 0:
            raise ValueError("a ring needs at least two slots and a positive frame size")
        return RingLayout(slots, -(-max_frame_bytes // 64) * 64)

    @property
    def slot_bytes(self) -> int:
        return SLOT_HEADER + self.data_bytes

    @property
    def size(self) -> int:
        return RING_HEADER_BYTES + self.slots * self.slot_bytes

    def slot_offset(self, seq: int) -> int:
        return RING_HEADER_BYTES + (seq % self.slots) * self.slot_bytes

    def write_header(self, buf: memoryview) -> None:
        RING_HEADER.pack_into(buf, 0, MAGIC, self.slots, SLOT_HEADER, self.data_bytes)

    @staticmethod
    def read_header(buf: memoryview) -> RingLayout:
        magic, slots, slot_header, data_bytes = RING_HEADER.unpack_from(buf, 0)
        if magic != MAGIC or slot_header != SLOT_HEADER or slots < 2:
            raise RingError("not a wcnav frame ring (bad magic or version)")
        layout = RingLayout(slots, data_bytes)
        if layout.size > len(buf):
            raise RingError(f"the ring's header claims {layout.size} bytes, the segment has {len(buf)}")
        return layout


class RingWriter:
    """The child's side: ``publish`` copies one frame into the next slot and returns its number."""

    def __init__(self, buf: memoryview) -> None:
        self.buf = buf
        self.layout = RingLayout.read_header(buf)
        self.seq = 0

    def publish(self, image: np.ndarray, stamp: float, intrinsics: tuple[float, float, float, float],
                depth_units: float, device_counter: int = 0, aux: tuple[float, ...] = ()) -> int:
        img = np.asarray(image)
        code = img.dtype.newbyteorder("<").str if img.dtype.byteorder in "=|" else img.dtype.str
        if code not in DTYPES or img.ndim != 2:
            raise ValueError(f"a frame is a 2-D array of {' or '.join(DTYPES)}, got {img.dtype.str} {img.shape}")
        nbytes = img.size * img.itemsize
        if nbytes > self.layout.data_bytes:
            raise ValueError(f"a {img.shape} frame ({nbytes} bytes) does not fit a {self.layout.data_bytes}-byte slot")
        self.seq += 1
        seq = self.seq
        off = self.layout.slot_offset(seq)
        values = (tuple(float(v) for v in aux) + (math.nan,) * AUX_LEN)[:AUX_LEN]
        struct.pack_into("<Q", self.buf, off, seq)  # begin: the slot is being written
        SLOT.pack_into(self.buf, off, seq, 0, stamp, img.shape[0], img.shape[1], code.encode("ascii"), nbytes,
                       *intrinsics, depth_units, device_counter & 0xFFFFFFFFFFFFFFFF, *values)
        dst = np.frombuffer(self.buf, dtype=DTYPES[code], count=img.size, offset=off + SLOT_HEADER)
        dst[:] = img.reshape(-1)
        del dst
        struct.pack_into("<Q", self.buf, off + 8, seq)  # commit: the frame is whole
        return seq


@dataclass(frozen=True)
class SlotFrame:
    frame: DepthFrame
    device_counter: int
    aux: tuple[float, ...]


def read_slot(buf: memoryview, layout: RingLayout, seq: int, now: float) -> SlotFrame | None:
    """Copy frame ``seq`` out of the ring and check it: a ``SlotFrame`` with depth in metres
    (float32, NaN = no return); None when the writer has lapped the ring and overwritten it;
    RingError when the slot does not hold a well-formed frame ``seq``."""
    off = layout.slot_offset(seq)
    fields = SLOT.unpack_from(buf, off)
    begin, commit, stamp, h, w, code_b, nbytes, fx, fy, cx, cy, units, counter = fields[:13]
    aux = tuple(fields[13:])
    if begin > seq or commit > seq:
        return None  # a later frame is (being) written here: ours is gone
    if begin != seq or commit != seq:
        raise RingError(f"frame {seq} announced but slot holds frame {commit} (begun {begin})")
    code = code_b.rstrip(b"\0").decode("ascii", "replace")
    if code not in DTYPES:
        raise RingError(f"frame {seq}: unknown pixel type {code!r}")
    dtype = DTYPES[code]
    if not (0 < h <= MAX_SIDE and 0 < w <= MAX_SIDE):
        raise RingError(f"frame {seq}: impossible size {w}x{h}")
    if nbytes != h * w * dtype.itemsize or nbytes > layout.data_bytes:
        raise RingError(f"frame {seq}: {nbytes} bytes for a {w}x{h} {code} image (slot {layout.data_bytes})")
    if not all(math.isfinite(v) and v > 0 for v in (fx, fy, units)) or not (
            math.isfinite(cx) and math.isfinite(cy)):
        raise RingError(f"frame {seq}: bad intrinsics or depth units (fx {fx}, fy {fy}, cx {cx}, cy {cy}, "
                        f"units {units})")
    # a stamp from another clock or a wild value: garbage (5 s back covers a parent that paused)
    if not (math.isfinite(stamp) and now - 5.0 <= stamp <= now + 0.5):
        raise RingError(f"frame {seq}: capture stamp {stamp} is not the machine's monotonic clock now ({now:.3f})")
    raw = bytearray(buf[off + SLOT_HEADER: off + SLOT_HEADER + nbytes])
    if struct.unpack_from("<Q", buf, off)[0] != seq:
        return None  # lapped while we copied
    img = np.frombuffer(raw, dtype=dtype).reshape(h, w)
    if code == "<u2":
        depth = img.astype(np.float32) * np.float32(units)
        depth[img == 0] = np.nan
    else:
        depth = img if units == 1.0 else img * np.float32(units)
        with np.errstate(invalid="ignore"):
            depth[~(depth > 0) | ~np.isfinite(depth)] = np.nan
    intr = Intrinsics(int(w), int(h), float(fx), float(fy), float(cx), float(cy))
    return SlotFrame(DepthFrame(depth=depth, stamp=float(stamp), intrinsics=intr, seq=int(seq)), int(counter), aux)
