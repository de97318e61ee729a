"""The shared machinery of serial drive links: exclusive open, the heartbeat/reader thread,
the "silent link" watchdog and the "port vanished" detection.

One thread per link does both jobs so that no lock is held across a blocking read: it reads
what the chair sent (parsed by the backend), re-sends the current command whenever nothing was
written for ``1 / heartbeat_hz`` (the command is the heartbeat), and declares a link fault when
the chair has been silent for ``link_timeout_s``. ``stop()`` writes from the caller's thread at
once, under the write lock, so a stop never waits for the heartbeat.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import serial

from ..config import Params
from .base import DriveError, DriveLink, DriveStatus, PortBusyError


def open_serial_port(url: str, label: str, **settings: Any) -> serial.SerialBase:
    """``serial.serial_for_url`` with an exclusive lock where the backend supports one.

    A port held by another program gives PortBusyError; a missing one DriveError, each one line.
    """
    try:
        try:
            return serial.serial_for_url(url, exclusive=True, **settings)
        except (TypeError, ValueError) as e:
            # loop:// and other URL handlers have no exclusive mode; they are not shared devices.
            if "exclusive" not in str(e):
                raise
            return serial.serial_for_url(url, **settings)
    except serial.SerialException as e:
        text = str(e)
        if "exclusively lock" in text or "Resource temporarily unavailable" in text:
            raise PortBusyError(f"{label}: the port {url} is in use by another program") from None
        if "No such file" in text or "could not open port" in text:
            raise DriveError(f"{label}: cannot open {url} (no such port)") from None
        raise DriveError(f"{label}: cannot open {url} ({text})") from None
    except OSError as e:
        raise DriveError(f"{label}: cannot open {url} ({e.strerror or e})") from None


class SerialDriveLink(DriveLink):
    """A drive link over a serial port; backends implement the framing hooks below."""

    kind = "serial"
    serial_settings: dict[str, Any] = {}

    def __init__(self, url: str, params: Params, *, heartbeat_hz: float = 20.0, start: bool = True) -> None:
        super().__init__(params, name=f"{self.kind}:{url}")
        if heartbeat_hz < 10.0:
            raise DriveError(f"{self.name}: the heartbeat must be at least 10 Hz, got {heartbeat_hz}")
        self.url = url
        self.heartbeat_s = 1.0 / heartbeat_hz
        self.link_timeout_s = params.supervisor.link_timeout_s
        self._write_lock = threading.Lock()
        self._port: serial.SerialBase | None = None
        self._closed = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_write = 0.0
        self._last_valid = 0.0
        self._board_status = 0
        self._measured: tuple[float, float] | None = None
        self.counters.update({"lines_in": 0, "dropped_long": 0, "dropped_checksum": 0, "dropped_malformed": 0,
                              "unexpected": 0, "reconnects": 0, "written": 0})
        self._open_port()
        if start:
            self._thread = threading.Thread(target=self._run, name=f"drive-{self.kind}", daemon=True)
            self._thread.start()

    # ----- framing hooks ------------------------------------------------------------------
    def _encode_command(self, v_left: float, v_right: float) -> bytes:
        raise NotImplementedError

    def _encode_stop(self) -> bytes:
        raise NotImplementedError

    def _on_open(self) -> None:
        """Called after each (re)open, before the thread writes; reset sequence numbers here."""

    def _feed(self, data: bytes, now: float) -> None:
        """Parse received bytes; call ``_valid_message(now, status, measured)`` per valid message."""
        raise NotImplementedError

    def _on_close(self) -> None:
        """Last words before the port closes (e.g. release the joystick); the motors are stopped."""

    # ----- DriveLink hooks ----------------------------------------------------------------
    def _write_command(self, v_left: float, v_right: float) -> None:
        self._write(self._encode_command(v_left, v_right))

    def _write_stop(self) -> None:
        self._write(self._encode_stop())

    def _rearm_locked(self) -> None:
        if self._port is None:
            self._open_port()
            self.counters["reconnects"] += 1
        self._last_valid = time.monotonic()
        self._board_status = 0

    def _close(self) -> None:
        self._closed.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        with self._lock:
            if self._port is not None:
                try:
                    self._on_close()
                except DriveError:
                    pass
            self._drop_port()

    def _status_locked(self) -> DriveStatus:
        return DriveStatus(
            fault=self._fault,
            board_status=self._board_status,
            last_ack_age_s=time.monotonic() - self._last_valid,
            commanded=self._commanded,
            measured=self._measured,
            counters=dict(self.counters),
        )

    # ----- internals ------------------------------------------------------------------------
    def _open_port(self) -> None:
        self._port = open_serial_port(self.url, self.name, timeout=0.005, write_timeout=0.2, **self.serial_settings)
        now = time.monotonic()
        # the chair gets link_timeout_s from the opening to answer for the first time
        self._last_valid = now
        self._measured = None  # until this connection reports speeds, odometry follows the commands
        self._last_write = 0.0
        self._on_open()

    def _drop_port(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except Exception:  # closing a vanished device can fail in many ways
                pass

    def _write(self, data: bytes) -> None:
        with self._write_lock:
            port = self._port
            if port is None:
                raise DriveError(f"{self.name}: the port is closed")
            try:
                port.write(data)
            except (serial.SerialException, OSError) as e:
                error: BaseException = e
            else:
                self._last_write = time.monotonic()
                self.counters["written"] += 1
                return
        # outside the write lock: declaring the fault writes a stop (which then finds no port)
        self._port_vanished(error)
        raise DriveError(f"{self.name}: the port vanished ({error})")

    def _port_vanished(self, error: BaseException) -> None:
        # Called with or without self._lock; drop the port first so nobody writes to it again.
        self._drop_port()
        self.last_port_error = str(error)
        self._declare_fault(f"{self.name}: the port vanished (device unplugged or closed)")

    def _valid_message(self, now: float, status: int | None = None,
                       measured: tuple[float, float] | None = None, alive: bool = True) -> None:
        """A valid message from the chair arrived; ``alive``: it proves the link alive (an ack)."""
        if alive:
            self._last_valid = now
        if measured is not None:
            self._measured = measured
            self._set_odometry_speeds(measured, now)
        if status is not None:
            self._board_status = status
            if status != 0:
                self._declare_fault(f"{self.name}: {status_text(status)} (board status {status})")

    def _run(self) -> None:
        while not self._closed.is_set():
            port = self._port
            if port is None:
                # vanished: wait for rearm() to reopen; nothing to watch meanwhile
                self._closed.wait(0.02)
                continue
            try:
                # the port's read timeout (5 ms) paces this loop: it waits on the fd, never spins
                data = port.read(max(1, port.in_waiting))
            except (serial.SerialException, OSError, TypeError, AttributeError) as e:
                # TypeError/AttributeError: pyserial's fd turned None under a concurrent close
                if self._closed.is_set():
                    return
                with self._lock:
                    if self._port is port:
                        self._port_vanished(e)
                continue
            now = time.monotonic()
            if data:
                with self._lock:
                    self._feed(data, now)
            with self._lock:
                if self._port is None:
                    continue
                if self._measured is None:
                    # no measured speeds: odometry follows the commanded ones
                    self._set_odometry_speeds(self._commanded, now)
                if self._fault is None and now - self._last_valid > self.link_timeout_s:
                    self._declare_fault(
                        f"{self.name}: the drive link is silent (no valid answer for "
                        f"{1000 * (now - self._last_valid):.0f} ms)"
                    )
                if now - self._last_write >= self.heartbeat_s:
                    try:
                        vl, vr = self._commanded if self._fault is None else (0.0, 0.0)
                        if vl == 0.0 and vr == 0.0:
                            self._write(self._encode_stop())
                        else:
                            self._write(self._encode_command(vl, vr))
                    except DriveError:
                        continue


def status_text(status: int) -> str:
    """Bridge/chair status codes of DESIGN.md in words."""
    return {1: "the chair's own e-stop is pressed", 2: "motor fault"}.get(status, f"chair error {status}")
