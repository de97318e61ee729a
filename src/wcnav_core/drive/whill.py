"""WHILL Model CR (and CR2) serial protocol: the host drives the chair's virtual joystick.

Framing, from WHILL's published SDK (pywhill) and ROS driver (read, not copied): 38400 baud,
8 data bits, no parity, 2 stop bits; every frame in both directions is::

    0xAF  LEN  PAYLOAD...  CS          LEN = len(PAYLOAD) + 1 (it counts the checksum byte)
                                       CS  = XOR of 0xAF, LEN and every PAYLOAD byte

Commands used here (host -> chair), first payload byte = command id:

- ``0x00 StartSendingData``: ``0x00, dataset, interval_ms (u16 big-endian), speed_mode`` - the
  chair then streams dataset 1 every ``interval_ms``.
- ``0x01 StopSendingData``: ``0x01``.
- ``0x03 SetJoystick``: ``0x03, user_control, front, side``; ``user_control`` 0 = the host
  drives (the chair's own joystick is ignored), 1 = give the joystick back to the user;
  ``front`` and ``side`` are int8 in -100..100 (side > 0 = to the right).

Dataset 1 (chair -> host, payload byte 0 = 0x01, 30 bytes): accelerometer and gyro (6 x int16),
joystick front/side (2 x int8), battery level and current, right and left motor angle
(int16, 0.001 rad) and speed (int16 big-endian, 0.004 km/h; the right motor's sign is reversed),
power status, speed mode, error code, angle-detect counter.

Mapping wheel speeds to the joystick (``JoystickProfile``): the chair's speed-mode profile maps
full forward deflection to ``forward_mps``, full reverse to ``reverse_mps`` and full side deflection
(turning on the spot) to a wheel speed of ``turn_mps``. With V = (v_l + v_r)/2 and the
wheel-speed difference u = (v_l - v_r)/2::

    front = 100 V / forward_mps   (V >= 0)     or 100 V / reverse_mps   (V < 0)
    side  = 100 u / turn_mps      (u > 0: the left wheel faster: a right turn)

and both are scaled by one factor when either exceeds 100 so the curvature survives, then
rounded. The chair applies its own profile's acceleration limits on top. The profile must match
the speed mode selected on the chair (``speed_mode``, default 4 = the first user-settable mode;
we do not rewrite the chair's profile from here). Assumption, to check on the chair: the
joystick response inside the profile is linear; measure it with the chair on blocks.

When the host falls silent: the published SDK documents no chair-side timeout for SetJoystick
(pywhill re-sends a held joystick every 100 ms and runs its velocity watchdog on the host), so
we assume the chair keeps the last joystick value. Therefore this link re-sends the command at
>= 10 Hz, sends ``front = side = 0`` on every stop path and hands the joystick back to the user
(``user_control = 1``, zero deflection) on close. A host that dies without closing the port is
covered only by the chair's own joystick and power button; the simulated board models this
worst case (it holds the last command) unless told to time out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import serial

from ..config import Params
from .base import DriveError, register_drive
from .serial_link import SerialDriveLink

SIGN = 0xAF
CMD_START = 0x00
CMD_STOP_DATA = 0x01
CMD_JOYSTICK = 0x03
DATASET1 = 0x01
DATASET1_LEN = 30  # payload bytes of dataset 1, its leading 0x01 included
KMH_PER_UNIT = 0.004  # dataset 1 motor speed unit [km/h]


class FrameError(ValueError):
    """A received WHILL frame must be dropped."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason  # "checksum" | "malformed"


def frame(payload: bytes) -> bytes:
    """Wrap a payload: 0xAF, LEN (payload + checksum), payload, XOR checksum."""
    if not 1 <= len(payload) <= 254:
        raise ValueError("payload of 1..254 bytes")
    head = bytes((SIGN, len(payload) + 1)) + payload
    cs = 0
    for b in head:
        cs ^= b
    return head + bytes((cs,))


def int8(v: int) -> int:
    """A signed value as its two's-complement byte."""
    return v & 0xFF


def s8(b: int) -> int:
    return b - 256 if b >= 128 else b


def s16(msb: int, lsb: int) -> int:
    v = (msb << 8) | lsb
    return v - 65536 if v >= 32768 else v


def u16(v: int) -> tuple[int, int]:
    v &= 0xFFFF
    return v >> 8, v & 0xFF


def joystick_payload(front: int, side: int, user_control: int = 0) -> bytes:
    """SetJoystick; values are clamped to -100..100 (the wire never carries more)."""
    front = max(-100, min(100, int(front)))
    side = max(-100, min(100, int(side)))
    return bytes((CMD_JOYSTICK, user_control, int8(front), int8(side)))


def start_data_payload(interval_ms: int, speed_mode: int, dataset: int = DATASET1) -> bytes:
    hi, lo = u16(interval_ms)
    return bytes((CMD_START, dataset, hi, lo, speed_mode))


class FrameParser:
    """Finds 0xAF frames in a byte stream; bytes before a sign are skipped and counted."""

    def __init__(self) -> None:
        self._buf = bytearray()
        self.skipped = 0
        self.bad_checksum = 0

    def feed(self, data: bytes) -> list[bytes]:
        self._buf += data
        out: list[bytes] = []
        while True:
            i = self._buf.find(bytes((SIGN,)))
            if i < 0:
                self.skipped += len(self._buf)
                self._buf.clear()
                return out
            if i:
                self.skipped += i
                del self._buf[:i]
            if len(self._buf) < 2:
                return out
            n = self._buf[1]
            if n < 2:
                # no payload: not a frame; resynchronise after this sign
                self.skipped += 1
                del self._buf[:1]
                continue
            if len(self._buf) < 2 + n:
                return out
            raw = bytes(self._buf[: 2 + n])
            cs = 0
            for b in raw:
                cs ^= b
            if cs != 0:
                # the checksum makes the XOR of the whole frame zero; a miss may be a false sign,
                # so skip just this byte and look for the next sign
                self.bad_checksum += 1
                del self._buf[:1]
                continue
            del self._buf[: 2 + n]
            out.append(raw[2:-1])


@dataclass(frozen=True)
class JoystickProfile:
    """What full joystick deflection means on the chair's selected speed mode [m/s]."""

    forward_mps: float = 1.0
    reverse_mps: float = 0.5
    turn_mps: float = 0.5
    speed_mode: int = 4

    def __post_init__(self) -> None:
        for name in ("forward_mps", "reverse_mps", "turn_mps"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise DriveError(f"whill profile {name}: must be a positive speed, got {v}")


def wheels_to_joystick(v_left: float, v_right: float, profile: JoystickProfile) -> tuple[int, int]:
    """Wheel speeds [m/s] -> (front, side) in -100..100 (see the module doc); NaN -> (0, 0)."""
    if not (math.isfinite(v_left) and math.isfinite(v_right)):
        return 0, 0
    # bound the inputs first so that huge values cannot overflow to inf/inf = NaN below
    v_left, v_right = max(-100.0, min(100.0, v_left)), max(-100.0, min(100.0, v_right))
    v = 0.5 * (v_left + v_right)
    u = 0.5 * (v_left - v_right)
    front = 100.0 * v / (profile.forward_mps if v >= 0 else profile.reverse_mps)
    side = 100.0 * u / profile.turn_mps
    k = max(1.0, abs(front) / 100.0, abs(side) / 100.0)
    return max(-100, min(100, round(front / k))), max(-100, min(100, round(side / k)))


def joystick_to_wheels(front: int, side: int, profile: JoystickProfile) -> tuple[float, float]:
    """The chair's side of the mapping: (front, side) -> wheel speeds [m/s] (the board model)."""
    v = front / 100.0 * (profile.forward_mps if front >= 0 else profile.reverse_mps)
    u = side / 100.0 * profile.turn_mps
    return v + u, v - u


def speed_to_wire(v_mps: float) -> int:
    """A motor speed [m/s] in dataset 1's unit (0.004 km/h)."""
    return max(-32768, min(32767, round(v_mps * 3.6 / KMH_PER_UNIT)))


def wire_to_speed(units: int) -> float:
    return units * KMH_PER_UNIT / 3.6


@dataclass(frozen=True)
class Dataset1:
    left_mps: float
    right_mps: float
    error_code: int
    power_on: bool
    speed_mode: int


def encode_dataset1(left_mps: float, right_mps: float, error_code: int = 0, speed_mode: int = 4,
                    power_on: bool = True) -> bytes:
    """Dataset 1 payload as the chair sends it (IMU and battery fields zero)."""
    p = bytearray(DATASET1_LEN)
    p[0] = DATASET1
    p[15] = 80  # battery level [%]
    rh, rl = u16(-speed_to_wire(right_mps))  # the right motor's sign is reversed on the wire
    lh, ll = u16(speed_to_wire(left_mps))
    p[22], p[23], p[24], p[25] = rh, rl, lh, ll
    p[26] = 1 if power_on else 0
    p[27] = speed_mode
    p[28] = error_code & 0xFF
    return bytes(p)


def decode_dataset1(payload: bytes) -> Dataset1:
    if len(payload) < DATASET1_LEN or payload[0] != DATASET1:
        raise FrameError("malformed")
    return Dataset1(
        left_mps=wire_to_speed(s16(payload[24], payload[25])),
        right_mps=-wire_to_speed(s16(payload[22], payload[23])),
        error_code=payload[28],
        power_on=bool(payload[26]),
        speed_mode=payload[27],
    )


class WhillLink(SerialDriveLink):
    """The host side of the WHILL Model CR protocol: SetJoystick at >= 10 Hz, dataset 1 as the ack."""

    kind = "whill"
    serial_settings = {"baudrate": 38400, "bytesize": serial.EIGHTBITS, "parity": serial.PARITY_NONE,
                       "stopbits": serial.STOPBITS_TWO}

    def __init__(self, url: str, params: Params, profile: JoystickProfile | None = None,
                 data_interval_ms: int = 50, **kw: object) -> None:
        self.profile = profile or JoystickProfile(
            forward_mps=params.wheelchair.max_wheel_speed,
            reverse_mps=min(0.5, params.wheelchair.max_wheel_speed),
            turn_mps=min(0.5, params.wheelchair.max_wheel_speed),
        )
        if not 10 <= data_interval_ms <= 0.5 * 1000 * params.supervisor.link_timeout_s:
            raise DriveError(f"whill: data interval {data_interval_ms} ms must be 10..{500 * params.supervisor.link_timeout_s:.0f} ms")
        self.data_interval_ms = data_interval_ms
        self.last_joystick: tuple[int, int] = (0, 0)
        super().__init__(url, params, **kw)  # type: ignore[arg-type]

    def _on_open(self) -> None:
        self._parser = FrameParser()
        self.counters.setdefault("skipped_bytes", 0)
        # ask for dataset 1: it carries the motor speeds (odometry) and the error code, and its
        # arrival is our proof that the chair is listening
        self._write(frame(start_data_payload(self.data_interval_ms, self.profile.speed_mode)))

    def _encode_command(self, v_left: float, v_right: float) -> bytes:
        self.last_joystick = wheels_to_joystick(v_left, v_right, self.profile)
        return frame(joystick_payload(*self.last_joystick))

    def _encode_stop(self) -> bytes:
        self.last_joystick = (0, 0)
        return frame(joystick_payload(0, 0))

    def _on_close(self) -> None:
        self._write(frame(joystick_payload(0, 0)))
        self._write(frame(bytes((CMD_STOP_DATA,))))
        self._write(frame(joystick_payload(0, 0, user_control=1)))  # the joystick back to the user

    def _feed(self, data: bytes, now: float) -> None:
        b0, s0 = self._parser.bad_checksum, self._parser.skipped
        payloads = self._parser.feed(data)
        self.counters["dropped_checksum"] += self._parser.bad_checksum - b0
        self.counters["skipped_bytes"] += self._parser.skipped - s0
        for p in payloads:
            if p[0] != DATASET1:
                self.counters["unexpected"] += 1
                continue
            try:
                ds = decode_dataset1(p)
            except FrameError:
                self.counters["dropped_malformed"] += 1
                continue
            self.counters["lines_in"] += 1
            self._valid_message(now, measured=(ds.left_mps, ds.right_mps))
            if not ds.power_on:
                self._board_status = 1
                self._declare_fault(f"{self.name}: the chair is powered off")
            elif ds.error_code != 0:
                self._board_status = 2
                self._declare_fault(f"{self.name}: the chair reports error code {ds.error_code} (motor fault)")


def _open_whill(port: str, params: Params) -> WhillLink:
    return WhillLink(port, params)


register_drive("whill", _open_whill, needs_port=True, doc="WHILL Model CR serial protocol")
