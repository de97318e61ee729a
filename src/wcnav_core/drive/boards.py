"""Simulated boards on the far end of a real pseudo-terminal, for tests and bench runs.

Each board opens ``os.openpty()``, serves the slave side's path to the host (optionally through
a stable symlink, like udev's ``/dev/serial/by-id/...``, so that a board that "comes back" on a
new pty is found at the same path), and answers in a thread as the real device would. Faults
can be injected at any time: garbage bytes, bad checksums, over-long lines, silence, a non-zero
status (the chair's e-stop, a motor fault) and the port vanishing (the master closed) and
coming back.
"""

from __future__ import annotations

import os
import random
import select
import threading
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path

from .bridge import LineError, LineSplitter, Message, decode, encode
from .whill import (
    CMD_JOYSTICK,
    CMD_START,
    CMD_STOP_DATA,
    FrameParser,
    JoystickProfile,
    encode_dataset1,
    frame,
    joystick_to_wheels,
    s8,
)


class MotorModel:
    """The chair's wheels behind a board: a dead time, then a ramp at a finite acceleration or braking rate.

    What the real chair does and the boards' plain models (the motors obey at once) do not: commissioning
    (``wcnav commission``) measures ``latency_s`` and ``decel`` from the odometry the board reports, so the
    simulated board must have them for that measurement to mean anything. Speeds in m/s, per wheel.
    """

    def __init__(self, latency_s: float = 0.15, accel: float = 0.7, decel: float = 1.1) -> None:
        if not (latency_s >= 0.0 and accel > 0.0 and decel > 0.0):
            raise ValueError("MotorModel: latency_s >= 0, accel > 0 and decel > 0")
        self.latency_s = latency_s
        self.accel = accel
        self.decel = decel
        self._lock = threading.Lock()  # commands arrive on the board's thread, speeds are read on any
        self._pending: list[tuple[float, tuple[float, float]]] = []  # (when it takes effect, target)
        self._target: tuple[float, float] = (0.0, 0.0)
        self._speeds: tuple[float, float] = (0.0, 0.0)
        self._t: float | None = None

    def command(self, now: float, target: tuple[float, float]) -> None:
        """A new wheel-speed target, received at ``now``: the wheels start answering ``latency_s`` later."""
        with self._lock:
            self._pending.append((now + self.latency_s, target))

    def speeds(self, now: float) -> tuple[float, float]:
        """The wheels' speeds at ``now`` [m/s]."""
        with self._lock:
            if self._t is None:
                self._t = now
            while self._pending and self._pending[0][0] <= now:
                when, target = self._pending.pop(0)
                self._advance(max(when, self._t))
                self._target = target
            self._advance(now)
            return self._speeds

    def _advance(self, now: float) -> None:
        assert self._t is not None
        dt = now - self._t
        if dt <= 0.0:
            return
        out = []
        for v, goal in zip(self._speeds, self._target):
            # braking while the speed's magnitude falls or its sign changes, accelerating otherwise
            rate = self.decel if (abs(goal) < abs(v) or goal * v < 0.0) else self.accel
            step = rate * dt
            out.append(goal if abs(goal - v) <= step else v + step * (1.0 if goal > v else -1.0))
        self._speeds = (out[0], out[1])
        self._t = now


@dataclass
class BoardLog:
    """What a board received, for the tests' assertions."""

    commands: list[tuple[float, int, int, int]] = field(default_factory=list)  # (t, seq, left, right) [mm/s]
    stops: list[tuple[float, int]] = field(default_factory=list)  # (t, seq)
    bad_lines: int = 0
    watchdog_stops: int = 0  # the board's own 300 ms heartbeat watchdog fired
    watchdog_times: list[float] = field(default_factory=list)  # when it fired
    resets: list[float] = field(default_factory=list)  # the board (re)started on a new pty: motors off
    # every change of what the motors were told, in arrival order: (t, left, right, cause) [mm/s],
    # cause "V", "S", "watchdog" or "reset"
    motor_events: list[tuple[float, int, int, str]] = field(default_factory=list)


class _PtyBoard:
    """The pty plumbing and the thread; subclasses handle the bytes."""

    def __init__(self, link_path: str | Path | None = None, rng_seed: int = 0) -> None:
        self.link_path = Path(link_path) if link_path else None
        self.rng = random.Random(rng_seed)
        self.log = BoardLog()
        self._lock = threading.Lock()  # the pty's fds: writes from other threads, and their closing
        # The pty goes away and comes back only on the board's own thread (vanish() and come_back() ask
        # it and wait): bytes read from a pty are then always handled before its reset, and a closed fd's
        # number, which the next openpty() reuses, is never read by mistake.
        self._requests: list[tuple[str, threading.Event]] = []
        self._silent = False
        self._stop = threading.Event()
        self._master: int | None = None
        self._slave: int | None = None
        self.slave_name = ""
        self._open_pty()
        self._thread = threading.Thread(target=self._run, name=type(self).__name__, daemon=True)
        self._thread.start()

    @property
    def port(self) -> str:
        """The path the host opens."""
        return str(self.link_path) if self.link_path else self.slave_name

    # ----- fault injection --------------------------------------------------------------
    def go_silent(self, silent: bool = True) -> None:
        """Stop answering (the board still listens; its motors obey its own watchdog)."""
        self._silent = silent

    def inject(self, data: bytes) -> None:
        """Write raw bytes to the host."""
        self._write(data)

    def inject_garbage(self, n: int = 64) -> None:
        """Random bytes (no newline-free line longer than a real one is guaranteed)."""
        self._write(bytes(self.rng.randrange(256) for _ in range(n)))

    def vanish(self) -> None:
        """The device goes away: both ends of the pty closed (the host reads EIO or hangs up)."""
        self._lifecycle("vanish")

    def come_back(self) -> None:
        """The device returns on a new pty, reachable at the same ``link_path``."""
        self._lifecycle("come_back")

    def _lifecycle(self, what: str) -> None:
        if self._stop.is_set():  # closed: a board that is gone does not come back
            return
        done = threading.Event()
        with self._lock:
            self._requests.append((what, done))
        if not done.wait(5.0) and not self._stop.is_set():
            raise RuntimeError(f"{type(self).__name__}: its thread did not {what}")

    def _do(self, what: str) -> None:
        self._close_pty()
        if what == "come_back":
            self._open_pty()

    def _close_pty(self) -> None:
        with self._lock:
            for fd in (self._master, self._slave):
                if fd is not None:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
            self._master = self._slave = None
            if self.link_path is not None:
                try:
                    self.link_path.unlink()
                except FileNotFoundError:
                    pass

    @property
    def present(self) -> bool:
        return self._master is not None

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        with self._lock:
            requests, self._requests = self._requests, []
        for _, done in requests:  # asked for as it closed: nothing to do, nobody left waiting
            done.set()
        self._close_pty()

    def __enter__(self) -> _PtyBoard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----- internals --------------------------------------------------------------------
    def _open_pty(self) -> None:
        master, slave = os.openpty()
        # raw from the start: no echo, no line discipline, before the host configures it
        tty.setraw(slave)
        # a UART drops what nobody reads; a blocking write here would hang the injecting thread
        os.set_blocking(master, False)
        with self._lock:
            self._master, self._slave = master, slave
            self.slave_name = os.ttyname(slave)
            if self.link_path is not None:
                tmp = self.link_path.with_name(self.link_path.name + ".new")
                try:
                    tmp.unlink()
                except FileNotFoundError:
                    pass
                tmp.symlink_to(self.slave_name)
                tmp.replace(self.link_path)
        self._on_pty()

    def _write(self, data: bytes) -> None:
        with self._lock:
            if self._master is None:
                return
            try:
                os.write(self._master, data)
            except OSError:  # the host is gone or its buffer is full: the bytes are lost
                pass

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                requests, self._requests = self._requests, []
            for what, done in requests:
                self._do(what)
                done.set()
            fd = self._master  # only this thread changes it
            if fd is None:
                time.sleep(0.005)
                self._tick(time.monotonic())
                continue
            try:
                ready, _, _ = select.select([fd], [], [], 0.005)
                data = os.read(fd, 4096) if ready else b""
            except (OSError, ValueError):
                # EIO while no host holds the slave open, or the fd closed under us
                data = b""
                time.sleep(0.005)
            now = time.monotonic()
            if data:
                self._on_bytes(data, now)
            self._tick(now)

    def _on_pty(self) -> None:
        """A new pty is open (a fresh connection: reset the parser)."""

    def _on_bytes(self, data: bytes, now: float) -> None:
        raise NotImplementedError

    def _tick(self, now: float) -> None:
        """Periodic work (the board's watchdog, streaming)."""


class BridgeBoard(_PtyBoard):
    """Our Arduino-class board speaking bridge protocol v1 (see ``drive/bridge.py``)."""

    WATCHDOG_S = 0.3  # [s] motors stop after this long without a valid command

    def __init__(self, link_path: str | Path | None = None, *, report_speeds: bool = True,
                 rng_seed: int = 0, motor_model: MotorModel | None = None) -> None:
        self.report_speeds = report_speeds
        self.motor_model = motor_model  # None: the wheels turn at the commanded speed at once
        self.status = 0
        self.motors: tuple[int, int] = (0, 0)  # [mm/s] what the motor controller is told
        self.last_valid = time.monotonic()
        self._odo_seq = 0
        self._bad_checksum_pending = 0
        super().__init__(link_path, rng_seed)

    def set_status(self, status: int) -> None:
        """0 ok, 1 the chair's e-stop pressed, 2 motor fault."""
        self.status = status

    def inject_bad_checksums(self, n: int = 1) -> None:
        """The next ``n`` acks go out with a wrong checksum (and a good one is never sent for them)."""
        self._bad_checksum_pending += n

    def inject_long_line(self) -> None:
        body = "A," + "9" * 90
        self.inject(f"${body}*00\r\n".encode())

    def _on_pty(self) -> None:
        # a device that comes back has been re-enumerated, i.e. reset: its motors start stopped
        self._splitter = LineSplitter()
        self.motors = (0, 0)
        self.last_valid = time.monotonic()
        if getattr(self, "motor_model", None) is not None:
            self._command_motors(self.last_valid)
        self.log.resets.append(self.last_valid)
        self.log.motor_events.append((self.last_valid, 0, 0, "reset"))

    def _on_bytes(self, data: bytes, now: float) -> None:
        for line in self._splitter.feed(data):
            try:
                msg = decode(line)
            except LineError:
                self.log.bad_lines += 1
                continue
            if msg.kind == "V":
                self.motors = (msg.values[0], msg.values[1])
                self.log.commands.append((now, msg.seq, msg.values[0], msg.values[1]))
                self.log.motor_events.append((now, msg.values[0], msg.values[1], "V"))
            elif msg.kind == "S":
                self.motors = (0, 0)
                self.log.stops.append((now, msg.seq))
                self.log.motor_events.append((now, 0, 0, "S"))
            else:
                self.log.bad_lines += 1
                continue
            self.last_valid = now
            if self.status != 0:
                self.motors = (0, 0)  # the chair's own e-stop wins
            self._command_motors(now)
            if self._silent:
                continue
            ack = encode(Message("A", msg.seq, (self.status,)))
            if self._bad_checksum_pending > 0:
                self._bad_checksum_pending -= 1
                ack = _corrupt_checksum(ack)
            out = ack
            if self.report_speeds:
                self._odo_seq = (self._odo_seq + 1) % 65536
                out += encode(Message("O", self._odo_seq, self.wheel_mm_s(now)))
            self._write(out)

    def _command_motors(self, now: float) -> None:
        if self.motor_model is not None:
            self.motor_model.command(now, (self.motors[0] / 1000.0, self.motors[1] / 1000.0))

    def wheel_mm_s(self, now: float | None = None) -> tuple[int, int]:
        """The wheels' actual speeds [mm/s], as the board reports them on ``O`` lines."""
        if self.motor_model is None:
            return self.motors
        vl, vr = self.motor_model.speeds(time.monotonic() if now is None else now)
        return (round(vl * 1000.0), round(vr * 1000.0))

    def _tick(self, now: float) -> None:
        if self.motors != (0, 0) and now - self.last_valid > self.WATCHDOG_S:
            self.motors = (0, 0)
            self._command_motors(now)
            self.log.watchdog_stops += 1
            self.log.watchdog_times.append(now)
            self.log.motor_events.append((now, 0, 0, "watchdog"))


def _corrupt_checksum(line: bytes) -> bytes:
    star = line.rindex(b"*")
    good = int(line[star + 1 : star + 3], 16)
    return line[: star + 1] + f"{good ^ 0x5A:02X}".encode() + b"\r\n"


class WhillBoard(_PtyBoard):
    """A WHILL Model CR: joystick commands in, dataset 1 out every requested interval.

    ``hold_timeout_s`` None models the documented-worst case: the chair holds the last joystick
    value when the host goes silent.
    """

    def __init__(self, link_path: str | Path | None = None, *, profile: JoystickProfile | None = None,
                 hold_timeout_s: float | None = None, rng_seed: int = 0,
                 motor_model: MotorModel | None = None) -> None:
        self.profile = profile or JoystickProfile()
        self.motor_model = motor_model  # None: the wheels turn at the joystick's speed at once
        self.hold_timeout_s = hold_timeout_s
        self.error_code = 0
        self.power_on = True
        self.joystick: tuple[int, int] = (0, 0)
        self.user_control = 1
        self.interval_s: float | None = None
        self.speed_mode = 4
        self.last_cmd = time.monotonic()
        self._next_data = 0.0
        self._bad_checksum_pending = 0
        self.joystick_log: list[tuple[float, int, int, int]] = []  # (t, user_control, front, side)
        super().__init__(link_path, rng_seed)

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """The chair's motor speeds [m/s]: the joystick's at once, or through ``motor_model``."""
        if self.motor_model is not None:
            return self.motor_model.speeds(time.monotonic())
        return joystick_to_wheels(self.joystick[0], self.joystick[1], self.profile)

    def _set_joystick(self, joystick: tuple[int, int], now: float) -> None:
        self.joystick = joystick
        if self.motor_model is not None:
            self.motor_model.command(now, joystick_to_wheels(joystick[0], joystick[1], self.profile))

    def set_error(self, code: int) -> None:
        self.error_code = code

    def inject_bad_checksums(self, n: int = 1) -> None:
        self._bad_checksum_pending += n

    def _on_pty(self) -> None:
        self._parser = FrameParser()
        self.interval_s = None

    def _on_bytes(self, data: bytes, now: float) -> None:
        for p in self._parser.feed(data):
            cmd = p[0]
            if cmd == CMD_JOYSTICK and len(p) == 4:
                self.user_control = p[1]
                self._set_joystick((s8(p[2]), s8(p[3])) if p[1] == 0 else (0, 0), now)
                self.joystick_log.append((now, p[1], s8(p[2]), s8(p[3])))
                self.last_cmd = now
            elif cmd == CMD_START and len(p) == 5:
                self.interval_s = ((p[2] << 8) | p[3]) / 1000.0
                self.speed_mode = p[4]
                self._next_data = now
            elif cmd == CMD_STOP_DATA:
                self.interval_s = None
            else:
                self.log.bad_lines += 1
        self.log.bad_lines += self._parser.bad_checksum
        self._parser.bad_checksum = 0

    def _tick(self, now: float) -> None:
        if self.hold_timeout_s is not None and now - self.last_cmd > self.hold_timeout_s:
            if self.joystick != (0, 0):
                self.log.watchdog_stops += 1
                self._set_joystick((0, 0), now)
        if self.interval_s is None or self._silent or now < self._next_data:
            return
        self._next_data = now + self.interval_s
        vl, vr = self.wheel_speeds
        out = frame(encode_dataset1(vl, vr, self.error_code, self.speed_mode, self.power_on))
        if self._bad_checksum_pending > 0:
            self._bad_checksum_pending -= 1
            out = out[:-1] + bytes((out[-1] ^ 0x5A,))
        self._write(out)
