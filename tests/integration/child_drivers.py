"""Drivers for the driver child (``wcnav_core.sensors.driverproc``) that misbehave on purpose.

They run in a real child process and write into the real shared-memory ring: what they stand in for is
a native library gone wrong (a corrupt header, a wrong size, a stamp from another clock, a message that
is not one), so that the parent's checks are tested against what it would really receive.
"""

from __future__ import annotations

import struct
import time
from typing import Any

import numpy as np

from wcnav_core.sensors.driverproc import DriverOutput
from wcnav_core.sensors.ring import SLOT_HEADER

W, H = 64, 48
INTR = (60.0, 60.0, 31.5, 23.5)
# byte offsets in a slot header (ring.SLOT: begin, commit, stamp, height, width, dtype, nbytes, fx ...)
OFF_STAMP, OFF_DTYPE, OFF_NBYTES, OFF_FX = 16, 32, 40, 48


def _frame(i: int) -> np.ndarray:
    d = np.full((H, W), 2.0 + 0.01 * (i % 10), dtype=np.float32)
    d[: H // 3] = np.nan  # the sky: no return
    return d


def paced(args: dict[str, Any], out: DriverOutput) -> None:
    """Good frames at ``rate_hz``; after ``good`` of them, the fault named by ``kind``."""
    rate = float(args.get("rate_hz", 30.0))
    good = int(args.get("good", 10))
    kind = str(args.get("kind", "none"))
    total = int(args.get("frames", 1_000_000))
    out.ready(device="test pattern")
    if not out.wait_go():
        return
    nxt = time.monotonic()
    for i in range(total):
        if out.stopping.is_set():
            return
        nxt += 1.0 / rate
        time.sleep(max(0.0, nxt - time.monotonic()))
        if i < good or kind == "none":
            out.publish(_frame(i), time.monotonic(), INTR, 1.0, device_counter=1000 + i)
            continue
        if kind == "nan":  # frames arrive, none with a return
            out.publish(np.full((H, W), np.nan, np.float32), time.monotonic(), INTR, 1.0)
            continue
        if kind == "hang":  # alive, silent
            while not out.stopping.is_set():
                time.sleep(0.05)
            return
        if kind == "message":
            out.send({"what": "is this"})
            continue
        if kind == "not_json":
            with out._lock:
                import os

                os.write(out._fd, b"\x00\xffgarbage\n")
            continue
        if kind == "seq_back":
            out.announce(max(1, out.ring.seq - 1))
            continue
        seq = out.ring.publish(_frame(i), time.monotonic(), INTR, 1.0)
        off = out.ring.layout.slot_offset(seq)
        buf = out.ring.buf
        if kind == "dtype":
            struct.pack_into("8s", buf, off + OFF_DTYPE, b"<f8")
        elif kind == "size":
            struct.pack_into("<Q", buf, off + OFF_NBYTES, W * H * 4 + 4)
        elif kind == "intrinsics":
            struct.pack_into("<d", buf, off + OFF_FX, float("nan"))
        elif kind == "stamp":
            struct.pack_into("<d", buf, off + OFF_STAMP, time.time())  # the wall clock, not the monotonic one
        elif kind == "torn":  # announced, but the slot was never committed
            struct.pack_into("<Q", buf, off + 8, 0)
        elif kind == "crash":
            import ctypes

            ctypes.string_at(8, 1)  # a native read of address 8: SIGSEGV, as a driver bug would
        out.announce(seq)
    assert SLOT_HEADER >= 160


def big_frames(args: dict[str, Any], out: DriverOutput) -> None:
    """A frame larger than the ring's slots: the writer refuses it (an error message, not a crash)."""
    out.ready()
    out.wait_go()
    out.publish(np.zeros((2000, 2000), np.float32), time.monotonic(), INTR, 1.0)
