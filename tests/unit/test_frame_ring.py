"""The frame ring's layout and checks (``sensors.ring``), on a plain buffer: writer and reader as the
driver child and the parent use them, without the processes."""

from __future__ import annotations

import math
import struct
import time

import numpy as np
import pytest

from wcnav_core.sensors.ring import SLOT, SLOT_HEADER, RingError, RingLayout, RingWriter, read_slot

INTR = (500.0, 501.0, 319.5, 239.5)


def ring(slots: int = 4, frame_bytes: int = 64 * 48 * 4) -> tuple[memoryview, RingLayout, RingWriter]:
    layout = RingLayout.for_frames(frame_bytes, slots)
    buf = memoryview(bytearray(layout.size))
    layout.write_header(buf)
    return buf, layout, RingWriter(buf)


def test_the_header_fits_its_room():
    assert SLOT.size <= SLOT_HEADER
    assert RingLayout.for_frames(100, 3).data_bytes == 128  # rounded up to 64


def test_float_metres_and_integer_units_round_trip():
    buf, layout, w = ring()
    d = np.linspace(0.3, 5.0, 48 * 64, dtype=np.float32).reshape(48, 64)
    d[0, :5] = np.nan
    now = time.monotonic()
    seq = w.publish(d, now, INTR, 1.0, device_counter=77, aux=(1.0, 2.0))
    got = read_slot(buf, layout, seq, now)
    assert got is not None and got.frame.seq == 1 and got.device_counter == 77
    assert np.array_equal(got.frame.depth, d, equal_nan=True)
    assert got.aux[:2] == (1.0, 2.0) and all(math.isnan(v) for v in got.aux[2:])
    i = got.frame.intrinsics
    assert (i.width, i.height, i.fx, i.fy, i.cx, i.cy) == (64, 48, *INTR)
    z16 = np.array([[0, 1000], [2500, 65535]], dtype=np.uint16)
    seq = w.publish(z16, now, INTR, 0.0001)
    got = read_slot(buf, layout, seq, now).frame.depth
    assert np.isnan(got[0, 0]) and got[0, 1] == pytest.approx(0.1) and got[1, 1] == pytest.approx(6.5535)
    assert got.dtype == np.float32


def test_a_lapped_slot_is_a_dropped_frame_not_garbage():
    buf, layout, w = ring(slots=2)
    now = time.monotonic()
    seqs = [w.publish(np.ones((4, 4), np.float32), now, INTR, 1.0) for _ in range(3)]
    assert read_slot(buf, layout, seqs[0], now) is None  # frame 3 took its slot
    assert read_slot(buf, layout, seqs[2], now) is not None


@pytest.mark.parametrize("field_offset, fmt, value, words", [
    (32, "8s", b"<i8", "unknown pixel type"),
    (24, "<I", 0, "impossible size"),
    (40, "<Q", 12345, "bytes for a"),
    (56, "<d", math.inf, "bad intrinsics"),
    (80, "<d", -1.0, "bad intrinsics or depth units"),
    (16, "<d", math.nan, "capture stamp"),
    (8, "<Q", 0, "announced but slot holds frame 0"),
])
def test_a_bad_header_is_garbage(field_offset, fmt, value, words):
    buf, layout, w = ring()
    now = time.monotonic()
    seq = w.publish(np.ones((48, 64), np.float32), now, INTR, 1.0)
    struct.pack_into(fmt, buf, layout.slot_offset(seq) + field_offset, value)
    with pytest.raises(RingError, match=words):
        read_slot(buf, layout, seq, now)


def test_the_writer_refuses_what_the_reader_could_not_read():
    _, _, w = ring(frame_bytes=16)
    with pytest.raises(ValueError, match="does not fit"):
        w.publish(np.ones((8, 8), np.float32), 0.0, INTR, 1.0)  # 256 bytes in a 64-byte slot
    with pytest.raises(ValueError, match="2-D array"):
        w.publish(np.ones((2, 2), np.float64), 0.0, INTR, 1.0)
    with pytest.raises(RingError, match="not a wcnav frame ring"):
        RingWriter(memoryview(bytearray(1024)))
