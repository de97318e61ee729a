"""Bridge protocol v1 (DESIGN.md, "Hardware"): an Arduino-class board between the laptop and the
chair's motor controller (or its joystick input).

115200 baud 8N1, ASCII lines ending in ``\\r\\n``::

    host -> board   $V,<seq>,<left_mm_s>,<right_mm_s>*HH     wheel speeds
                    $S,<seq>*HH                              stop
    board -> host   $A,<seq>,<status>*HH                     ack of each valid line (status 0 ok,
                                                             1 chair e-stop pressed, 2 motor fault)
                    $O,<seq>,<left_mm_s>,<right_mm_s>*HH     measured wheel speeds (optional)

HH is the XOR of the bytes between ``$`` and ``*`` as two upper-case hex digits. The host's seq
starts at 1 when the port opens and grows by one per line, wrapping 65535 -> 0. Speeds are
integers in mm/s within ±2000. Lines over 80 bytes (without ``\\r\\n``) or with a bad checksum
are dropped and counted. The host sends at >= 10 Hz (the command is the heartbeat); the board
stops its motors after 300 ms without a valid command; the host declares a link fault after
``link_timeout_s`` (300 ms) without a valid ack.

The encode/decode functions are pure so that the board simulator and property tests share them.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import serial

from ..config import Params
from .base import register_drive
from .serial_link import SerialDriveLink

MAX_LINE = 80  # [bytes] without "\r\n"
MAX_MM_S = 2000  # [mm/s] wire limit of protocol v1
SEQ_MOD = 65536
KINDS = {"V": 2, "S": 0, "A": 1, "O": 2}  # message kind -> number of values after seq


class LineError(ValueError):
    """A received line is not a valid protocol v1 message; ``reason`` says which counter it goes to."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason  # "long" | "checksum" | "malformed"


@dataclass(frozen=True)
class Message:
    kind: str  # V, S, A or O
    seq: int
    values: tuple[int, ...] = ()


def checksum(body: bytes) -> int:
    """XOR of the bytes between '$' and '*'."""
    c = 0
    for b in body:
        c ^= b
    return c


def encode(msg: Message) -> bytes:
    """The wire line of a message, with its checksum and ``\\r\\n``."""
    if msg.kind not in KINDS or len(msg.values) != KINDS[msg.kind]:
        raise ValueError(f"bad message {msg!r}")
    if not 0 <= msg.seq < SEQ_MOD:
        raise ValueError(f"seq out of range: {msg.seq}")
    body = ",".join([msg.kind, str(msg.seq), *(str(int(v)) for v in msg.values)]).encode("ascii")
    return b"$" + body + b"*" + f"{checksum(body):02X}".encode("ascii") + b"\r\n"


def decode(line: bytes) -> Message:
    """Parse one line (with or without its ``\\r\\n``); raise LineError when it must be dropped."""
    line = line.rstrip(b"\r\n")
    if len(line) > MAX_LINE:
        raise LineError("long", f"{len(line)} bytes")
    if len(line) < 4 or line[:1] != b"$" or line[-3:-2] != b"*":
        raise LineError("malformed", repr(line[:20]))
    body, hh = line[1:-3], line[-2:]
    try:
        text_hh = hh.decode("ascii")
        if text_hh != text_hh.upper():
            raise ValueError
        got = int(text_hh, 16)
    except (UnicodeDecodeError, ValueError):
        raise LineError("malformed", f"checksum field {hh!r}") from None
    if got != checksum(body):
        raise LineError("checksum", f"{got:02X} != {checksum(body):02X}")
    try:
        parts = body.decode("ascii").split(",")
    except UnicodeDecodeError:
        raise LineError("malformed", "not ASCII") from None
    kind = parts[0]
    if kind not in KINDS or len(parts) != 2 + KINDS[kind]:
        raise LineError("malformed", f"kind {kind!r} with {len(parts) - 1} fields")
    try:
        nums = [int(p) for p in parts[1:]]
    except ValueError:
        raise LineError("malformed", "non-integer field") from None
    if any(p.strip() != p or p.startswith("+") for p in parts[1:]):
        raise LineError("malformed", "padded field")
    seq, values = nums[0], tuple(nums[1:])
    if not 0 <= seq < SEQ_MOD:
        raise LineError("malformed", f"seq {seq}")
    if kind in ("V", "O") and any(abs(v) > MAX_MM_S for v in values):
        raise LineError("malformed", f"speed beyond ±{MAX_MM_S} mm/s")
    if kind == "A" and values[0] < 0:
        raise LineError("malformed", f"status {values[0]}")
    return Message(kind, seq, values)


def next_seq(seq: int) -> int:
    """Sequence numbers wrap from 65535 to 0."""
    return (seq + 1) % SEQ_MOD


def to_mm_s(v: float, max_speed: float) -> int:
    """Wheel speed [m/s] -> wire integer [mm/s], clamped to the chair's limit and ±2000; NaN -> 0."""
    if not math.isfinite(v):
        return 0
    cap = min(MAX_MM_S, math.floor(1000.0 * max_speed))
    return max(-cap, min(cap, round(1000.0 * v)))


class LineSplitter:
    """Cuts a byte stream into lines, dropping (and counting) those that run over MAX_LINE."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self._overflow = False
        self.dropped_long = 0

    def feed(self, data: bytes) -> list[bytes]:
        out: list[bytes] = []
        *complete, tail = data.split(b"\n")
        for part in complete:
            if not self._overflow:
                self._buf += part
            line = bytes(self._buf)
            line = line[:-1] if line.endswith(b"\r") else line
            if self._overflow or len(line) > MAX_LINE:
                self.dropped_long += 1
            else:
                out.append(line)
            self._buf.clear()
            self._overflow = False
        self._append(tail)
        return out

    def _append(self, data: bytes) -> None:
        if self._overflow:
            return
        self._buf += data
        if len(self._buf) > MAX_LINE + 1:  # +1: the "\r" before the "\n" may still come
            self._overflow = True
            self._buf.clear()


class BridgeLink(SerialDriveLink):
    """The host side of bridge protocol v1."""

    kind = "bridge"
    serial_settings = {"baudrate": 115200, "bytesize": serial.EIGHTBITS, "parity": serial.PARITY_NONE,
                       "stopbits": serial.STOPBITS_ONE}

    def _on_open(self) -> None:
        self._seq = 0  # the first line carries seq 1
        self._sent: deque[int] = deque(maxlen=64)  # seqs that an ack may echo
        self._splitter = LineSplitter()

    def _take_seq(self) -> int:
        self._seq = next_seq(self._seq)
        self._sent.append(self._seq)
        return self._seq

    def _encode_command(self, v_left: float, v_right: float) -> bytes:
        seq = self._take_seq()
        return encode(Message("V", seq, (to_mm_s(v_left, self.max_speed), to_mm_s(v_right, self.max_speed))))

    def _encode_stop(self) -> bytes:
        return encode(Message("S", self._take_seq()))

    def _feed(self, data: bytes, now: float) -> None:
        before = self._splitter.dropped_long
        lines = self._splitter.feed(data)
        self.counters["dropped_long"] += self._splitter.dropped_long - before
        for line in lines:
            if not line.strip():
                continue
            try:
                msg = decode(line)
            except LineError as e:
                self.counters[f"dropped_{e.reason}"] += 1
                continue
            self.counters["lines_in"] += 1
            if msg.kind == "A":
                if msg.seq not in self._sent:
                    # an ack of nothing we sent recently proves nothing about the link
                    self.counters["unexpected"] += 1
                    continue
                self._valid_message(now, status=msg.values[0])
            elif msg.kind == "O":
                self._valid_message(now, measured=(msg.values[0] / 1000.0, msg.values[1] / 1000.0), alive=False)
            else:
                self.counters["unexpected"] += 1


def _open_bridge(port: str, params: Params) -> BridgeLink:
    return BridgeLink(port, params)


register_drive("bridge", _open_bridge, needs_port=True, doc="Arduino-class board, bridge protocol v1")
