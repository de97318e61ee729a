"""Drive links: the one interface between the loop and a chair (simulated, bridge board, WHILL).

A drive link takes wheel speeds [m/s] and keeps the chair moving at them until told otherwise,
reports odometry (measured wheel speeds when the chair reports them, else the commanded ones),
and detects its own faults (a silent or garbled link, a port that vanished, the chair's own
e-stop). Safety rules of DESIGN.md that hold in every backend:

- NaN or infinite speeds never reach the wire: they become a stop.
- Speeds are clamped to ``wheelchair.max_wheel_speed`` here, whatever the caller sends.
- ``stop()`` writes a zero command at once, from the caller's thread, never rate-limited.
- A fault latches: the link sends only zero until ``rearm()``.

Backends register by name (python-can style) and are opened with
``open_drive("bridge:/dev/ttyACM0", params)``.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from ..config import Params
from ..kinematics import dead_reckon
from ..types import Pose


class DriveError(RuntimeError):
    """A drive link cannot be opened or used; the message is one line for the user."""


class PortBusyError(DriveError):
    """The serial port is opened (exclusively) by another program."""


@dataclass
class DriveStatus:
    """A snapshot of a link's health, for the loop's watchdog, the GUI and the soak test."""

    fault: str | None
    board_status: int  # last status the chair reported (0 = ok)
    last_ack_age_s: float  # time since the last valid message from the chair [s]
    commanded: tuple[float, float]  # wheel speeds last put on the wire [m/s]
    measured: tuple[float, float] | None  # wheel speeds the chair reported [m/s], if it reports them
    counters: dict[str, int] = field(default_factory=dict)


def finite_clamped(v_left: float, v_right: float, max_speed: float) -> tuple[float, float]:
    """Wheel speeds safe for the wire: a non-finite speed turns the command into a stop [m/s].

    Both wheels are scaled by one factor so that the curvature survives the clamp.
    """
    if not (math.isfinite(v_left) and math.isfinite(v_right)):
        return 0.0, 0.0
    peak = max(abs(v_left), abs(v_right))
    if peak > max_speed > 0.0:
        k = max_speed / peak
        v_left, v_right = v_left * k, v_right * k
    return max(-max_speed, min(max_speed, v_left)), max(-max_speed, min(max_speed, v_right))


class DriveLink:
    """Base class: the shared safety work. Backends override the ``_write_*`` hooks.

    Thread safety: ``send``, ``stop``, ``status`` and ``odometry`` may be called from any thread.
    """

    kind = "base"

    def __init__(self, params: Params, name: str = "") -> None:
        self.params = params
        self.name = name or self.kind
        self.max_speed = params.wheelchair.max_wheel_speed
        self.wheelbase = params.wheelchair.wheelbase
        self._lock = threading.RLock()
        self._fault: str | None = None
        self._fault_time: float | None = None
        self._commanded: tuple[float, float] = (0.0, 0.0)
        self._pose = Pose(0.0, 0.0, 0.0)
        self._odom_t: float | None = None
        self._odom_speeds: tuple[float, float] = (0.0, 0.0)
        self._fault_listeners: list[Callable[[str], None]] = []
        self.counters: dict[str, int] = {"commands": 0, "stops": 0, "faults": 0}

    # ----- public interface -------------------------------------------------------------
    def send(self, v_left: float, v_right: float) -> None:
        """Command wheel speeds [m/s]; clamped, NaN-safe, and only zero while a fault is latched."""
        vl, vr = finite_clamped(float(v_left), float(v_right), self.max_speed)
        with self._lock:
            if self._fault is not None:
                vl, vr = 0.0, 0.0
            if vl == 0.0 and vr == 0.0:
                self._stop_locked()
                return
            self.counters["commands"] += 1
            try:
                self._write_command(vl, vr)  # backends see the previous command in self._commanded
            except DriveError as e:
                if self._fault is None:
                    self._declare_fault(str(e))
                return
            self._commanded = (vl, vr)

    def stop(self, reason: str = "") -> None:
        """Zero speed at once (never rate-limited, never raises). ``reason`` is only for the log."""
        with self._lock:
            self._stop_locked()

    @property
    def fault(self) -> str | None:
        """The latched fault (one line), or None when the link is healthy and armed."""
        with self._lock:
            return self._fault

    @property
    def fault_time(self) -> float | None:
        """``time.monotonic()`` when the latched fault was declared."""
        with self._lock:
            return self._fault_time

    def add_fault_listener(self, fn: Callable[[str], None]) -> None:
        """Call ``fn(reason)`` (from the link's thread) when a fault latches."""
        self._fault_listeners.append(fn)

    def rearm(self) -> None:
        """Clear a latched fault (the operator's Re-arm); raises DriveError when the link cannot work."""
        with self._lock:
            self._rearm_locked()
            self._fault = None
            self._fault_time = None

    def odometry(self) -> Pose:
        """The chair's pose in the odometry frame (origin: where the link opened), Eq. 2."""
        with self._lock:
            self._advance_odometry(time.monotonic())
            return self._pose

    def wheel_speeds(self) -> tuple[float, float]:
        """Best-known actual wheel speeds [m/s]: measured when reported, else commanded."""
        with self._lock:
            return self._odom_speeds

    def status(self) -> DriveStatus:
        with self._lock:
            return self._status_locked()

    def close(self) -> None:
        """Stop and release the link (idempotent)."""
        with self._lock:
            self._stop_locked()
        self._close()

    def __enter__(self) -> DriveLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----- helpers for backends ---------------------------------------------------------
    def _stop_locked(self) -> None:
        # never raises: a stop that cannot be written means the port is gone, which the
        # backend has already latched as a fault (and reports through ``fault``)
        self.counters["stops"] += 1
        self._commanded = (0.0, 0.0)
        try:
            self._write_stop()
        except DriveError as e:
            if self._fault is None:
                self._declare_fault(str(e))

    def _declare_fault(self, reason: str) -> None:
        """Latch a fault and stop. The first reason wins until re-armed."""
        with self._lock:
            if self._fault is not None:
                return
            self._fault = reason
            self._fault_time = time.monotonic()
            self.counters["faults"] += 1
            self._stop_locked()
        for fn in list(self._fault_listeners):
            fn(reason)

    def _set_odometry_speeds(self, speeds: tuple[float, float], now: float) -> None:
        """Integrate the previous speeds up to ``now``, then switch to ``speeds`` [m/s]."""
        with self._lock:
            self._advance_odometry(now)
            self._odom_speeds = speeds

    def _advance_odometry(self, now: float) -> None:
        if self._odom_t is None:
            self._odom_t = now
            return
        dt = now - self._odom_t
        if dt <= 0.0:
            return
        # Eq. 2 over short steps (the link thread updates every few ms)
        self._pose = dead_reckon(self._pose, self._odom_speeds[0], self._odom_speeds[1], self.wheelbase, dt)
        self._odom_t = now

    def _status_locked(self) -> DriveStatus:
        return DriveStatus(self._fault, 0, 0.0, self._commanded, None, dict(self.counters))

    # ----- backend hooks ----------------------------------------------------------------
    def _write_command(self, v_left: float, v_right: float) -> None:
        raise NotImplementedError

    def _write_stop(self) -> None:
        raise NotImplementedError

    def _rearm_locked(self) -> None:
        """Make the link usable again after a fault (reopen a port...)."""

    def _close(self) -> None:
        """Release resources."""


DriveFactory = Callable[[str, Params], DriveLink]
_DRIVES: dict[str, tuple[DriveFactory, bool, str]] = {}


def register_drive(name: str, factory: DriveFactory, *, needs_port: bool, doc: str = "") -> None:
    """Register a backend: ``factory(port, params)`` (port '' when ``needs_port`` is False)."""
    _DRIVES[name] = (factory, needs_port, doc)


def drive_names() -> list[str]:
    """Registered backend names (for the GUI's chooser)."""
    _ensure_builtin()
    return sorted(_DRIVES)


def drive_needs_port(name: str) -> bool:
    _ensure_builtin()
    return _DRIVES[name][1]


def serial_ports() -> list[str]:
    """Serial ports present now (``serial.tools.list_ports``), for the GUI's port chooser."""
    from serial.tools import list_ports

    return sorted(p.device for p in list_ports.comports())


def is_real_drive(spec: str) -> bool:
    """True for a drive that moves a physical chair (everything but ``sim``)."""
    return spec.partition(":")[0] != "sim"


def open_drive(spec: str, params: Params) -> DriveLink:
    """Open a drive link by name: ``sim``, ``bridge:PORT`` or ``whill:PORT``.

    PORT is anything ``serial.serial_for_url`` accepts (``/dev/ttyACM0``, ``loop://``...).
    Raises DriveError with one line for an unknown name, a missing port or a port that fails.
    """
    _ensure_builtin()
    name, sep, port = spec.partition(":")
    if name not in _DRIVES:
        raise DriveError(f"--drive {spec}: unknown drive (expected one of {', '.join(f'{n}' for n in drive_names())})")
    factory, needs_port, _ = _DRIVES[name]
    if needs_port and not port:
        raise DriveError(f"--drive {spec}: expected {name}:PORT, e.g. {name}:/dev/ttyUSB0")
    if not needs_port and sep:
        raise DriveError(f"--drive {spec}: the {name} drive takes no port")
    return factory(port, params)


def _ensure_builtin() -> None:
    # Imported lazily so that importing the base never opens pyserial's platform code.
    if "sim" in _DRIVES and "bridge" in _DRIVES and "whill" in _DRIVES:
        return
    from . import bridge, sim, whill  # noqa: F401 - registration side effect
