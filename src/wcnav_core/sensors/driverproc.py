"""Native camera drivers in a child process: a crash, a hang or garbage in the driver is a sensor
fault of the parent, never the end of the controller.

A driver is a function ``run(args: dict, out: DriverOutput) -> None`` named as ``"module:function"``
(``freenect:run_driver`` for the Kinect). ``DriverProcessSource`` (a ``FrameSource``) starts
``python -m wcnav_core.sensors.driverproc`` with it; the child opens the device, says ``ready`` (or
why not: no device), waits for the parent's first ``read`` (a replay then starts where the loop
starts reading, and no frame is lost before), and hands every frame over through a shared-memory
ring (``ring``) of a few slots, each announced on a pipe.

- The parent creates the segment and unlinks it as soon as the child has mapped it: nothing is
  left in /dev/shm whatever happens to either process afterwards (the parent's resource tracker
  covers the moment before). The child maps it by path, without ``SharedMemory``: Python 3.11's
  resource tracker would unlink, at the child's exit, a segment the child did not create
  (CPython gh-82300).
- The child's death (EOF on its pipe, then its exit status) is a ``SensorError`` from ``read``:
  "the Kinect driver crashed (signal 11, SIGSEGV)". A header that does not describe a well-formed
  frame, a malformed message or a sequence that goes back is one too ("sent a bad frame"). A child
  that hangs sends nothing: the loop's sensor watchdog stops the chair after
  ``supervisor.sensor_timeout_s``, and ``close`` kills it.
- The child's stdout and stderr (libfreenect prints "Invalid index [0]" and fakenect "No more
  lines" there, faulthandler its crash report) go to a log file, not to the user's terminal:
  an unnamed temporary file, written out under a name (given in the error) only when the driver
  failed. ``WCNAV_DRIVER_LOG=PATH`` appends it to PATH instead, ``WCNAV_DRIVER_LOG=-`` shows it.
- The child's stdin is its lifeline: JSON commands (``go``, driver commands such as the Kinect's
  tilt) and EOF when the parent closes or dies, after which the child exits.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import mmap
import os
import queue
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing import shared_memory
from pathlib import Path
from typing import IO, Any

import numpy as np

from ..types import DepthFrame
from .base import NoDeviceError, SensorError, ThreadedSource
from .ring import RingError, RingLayout, RingWriter, SlotFrame, read_slot

CHILD_MODULE = "wcnav_core.sensors.driverproc"
FROZEN_FLAG = "--wcnav-driver-child"  # how a frozen bundle (packaging/launch.py) is told to be the child
MAX_MESSAGE = 2048  # [bytes] one message line; below PIPE_BUF, so each write is atomic


@dataclass(frozen=True)
class DriverSpec:
    """What the child runs: ``entry`` ("module:function"), its JSON-able ``args``, the name the
    user reads in messages ("Kinect driver"), and the largest frame it sends [bytes]."""

    entry: str
    label: str
    max_frame_bytes: int
    args: dict[str, Any] = field(default_factory=dict)
    slots: int = 4
    start_timeout_s: float = 15.0  # [s] a loaded machine may take seconds to start an interpreter


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def child_command(argv: list[str]) -> list[str]:
    """The command line that starts the child with ``argv``: this interpreter, or a frozen bundle
    started with FROZEN_FLAG."""
    if getattr(sys, "frozen", False):
        return [sys.executable, FROZEN_FLAG, *argv]
    return [sys.executable, "-m", CHILD_MODULE, *argv]


class _Lines:
    """Newline-delimited JSON messages from a pipe, read with a timeout."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self._buf = b""
        self.eof = False

    def next(self, timeout_s: float | None) -> dict[str, Any] | None:
        """The next message; None at EOF or when none came within ``timeout_s`` (``eof`` tells which).
        A line that is not a JSON object raises RingError."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while b"\n" not in self._buf:
            if self.eof:
                return None
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([self.fd], [], [], left)
            if not ready:
                return None
            chunk = os.read(self.fd, 65536)
            if not chunk:
                self.eof = True
                if self._buf:
                    raise RingError(f"a cut-off message: {self._buf[:80]!r}")
                return None
            self._buf += chunk
            if len(self._buf) > 16 * MAX_MESSAGE and b"\n" not in self._buf:
                raise RingError("a message line without end")
        line, _, self._buf = self._buf.partition(b"\n")
        try:
            msg = json.loads(line)
        except ValueError:
            raise RingError(f"a message that is not JSON: {line[:80]!r}") from None
        if not isinstance(msg, dict):
            raise RingError(f"a message that is not an object: {line[:80]!r}")
        return msg


class DriverProcessSource(ThreadedSource):
    """A frame source whose driver runs in a child process (see the module doc).

    ``start`` raises NoDeviceError when the child reports no device, SensorError when it cannot
    start; ``read`` raises SensorError when the child dies or misbehaves. ``pid`` is the child's.
    """

    name = "driver"

    def __init__(self, spec: DriverSpec) -> None:
        # the ring's depth as the reader's backlog: a loop that fell a few frames behind still records each
        super().__init__(backlog=spec.slots)
        self.spec = spec
        self.info: dict[str, Any] = {}  # what the child said when ready (device name, serial ...)
        self.last_aux: tuple[float, ...] = ()
        self.device_counters: list[int] = []  # the device's own frame counters, newest last (bounded)
        self.shm_name = ""
        self.log_path: Path | None = None
        self.pid: int | None = None
        self.failed = False  # the driver failed (crash, garbage, error): its log was given a name
        self._proc: subprocess.Popen[bytes] | None = None
        self._shm: shared_memory.SharedMemory | None = None
        self._shm_lock = threading.Lock()
        self._layout = RingLayout.for_frames(spec.max_frame_bytes, spec.slots)
        self._lines: _Lines | None = None
        self._read_fd = -1
        self._stdin_lock = threading.Lock()
        self._go_sent = False
        self._last_seq = 0
        self._ended_said = False
        self._log_fd = -1  # the parent's handle on the unnamed log file
        self._log_lock = threading.Lock()
        self._started = False
        self._shut = False

    # ----- parent side: start ---------------------------------------------------------------
    def start(self) -> None:
        if self._started:
            return
        self._started = True
        try:
            self._spawn()
            self._await_ready()
        except BaseException:
            self._shutdown()
            raise
        super().start()

    def _spawn(self) -> None:
        token = os.urandom(4).hex()
        name = f"wcnav-{self.name}-{os.getpid()}-{token}"
        try:
            self._shm = shared_memory.SharedMemory(name=name, create=True, size=self._layout.size)
        except OSError as e:  # /dev/shm full, or not mounted
            raise SensorError(f"the {self.spec.label} cannot be started: no shared memory for its frames "
                              f"({e.strerror or e})") from None
        self.shm_name = name
        self._layout.write_header(self._shm.buf)
        log_env = os.environ.get("WCNAV_DRIVER_LOG", "")
        out: IO[bytes] | None
        if log_env == "-":
            out = None
        elif log_env:
            self.log_path = Path(log_env)
            try:
                out = open(self.log_path, "ab")
            except OSError as e:
                raise SensorError(f"WCNAV_DRIVER_LOG={log_env}: cannot write ({e.strerror})") from None
        else:
            # a file without a name: it only gets one (``_log_note``) when the driver failed, so a driver
            # that ends well - or a process that never closes its source - leaves nothing behind
            try:
                out = tempfile.TemporaryFile(prefix=f"wcnav-{self.name}-driver-")
            except OSError as e:
                raise SensorError(f"the {self.spec.label} cannot be started: no temporary file for its log "
                                  f"({e.strerror or e})") from None
            self._log_fd = os.dup(out.fileno())
        r, w = os.pipe()
        self._read_fd = r
        self._lines = _Lines(r)
        env = dict(os.environ)
        # the child imports the same code as this process (a checkout, an installed package, a test's folder)
        paths = [p for p in sys.path if p and os.path.isabs(p) and os.path.isdir(p)]
        env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(paths))
        argv = ["--shm", self.shm_name, "--fd", str(w), "--entry", self.spec.entry,
                "--args", json.dumps(self.spec.args)]
        try:
            self._proc = subprocess.Popen(child_command(argv), stdin=subprocess.PIPE, stdout=out, stderr=out,
                                          pass_fds=(w,), env=env, close_fds=True)
        except OSError as e:
            raise SensorError(f"the {self.spec.label} cannot be started ({e.strerror})") from None
        finally:
            os.close(w)
            if out is not None:
                out.close()
        self.pid = self._proc.pid

    def _await_ready(self) -> None:
        assert self._lines is not None
        deadline = time.monotonic() + self.spec.start_timeout_s
        while True:
            left = deadline - time.monotonic()
            try:
                msg = self._lines.next(max(0.0, left))
            except RingError as e:
                self.failed = True
                raise SensorError(f"the {self.spec.label} sent garbage while starting ({e}){self._log_note()}") from None
            if msg is None:
                if self._lines.eof:
                    raise self._death_error(starting=True)
                self.failed = True
                raise SensorError(f"the {self.spec.label} did not start within {self.spec.start_timeout_s:g} s"
                                  f"{self._log_note()}")
            if "attached" in msg:
                self._unlink()  # both sides have it mapped: the name is no longer needed
            elif "ready" in msg:
                info = msg["ready"]
                self.info = info if isinstance(info, dict) else {}
                return
            elif "error" in msg:
                raise self._error_from(msg)
            else:
                self.failed = True
                raise SensorError(f"the {self.spec.label} sent an unknown message while starting{self._log_note()}")

    # ----- parent side: frames --------------------------------------------------------------
    def read(self, timeout_s: float) -> DepthFrame | None:
        if not self._go_sent and self._started and not self._shut:
            self._go_sent = True
            self._send({"go": True})
        return super().read(timeout_s)

    def _produce(self) -> DepthFrame | None:
        assert self._lines is not None
        while True:
            try:
                msg = self._lines.next(None)
            except RingError as e:
                raise self._garbage(str(e)) from None
            except OSError:  # the pipe closed under us by close()
                return None
            if msg is None:
                if self._closed.is_set() or self._ended_said:
                    return None
                raise self._death_error(starting=False)
            if "frame" in msg:
                got = self._take(msg["frame"])
                if got is None:
                    self.frames_dropped += 1
                    continue
                self.last_aux = got.aux
                self.device_counters.append(got.device_counter)
                del self.device_counters[:-64]
                self._on_frame(got)
                return got.frame
            if "ended" in msg:
                self._ended_said = True
                continue
            if "error" in msg:
                raise self._error_from(msg)
            raise self._garbage(f"an unknown message {sorted(msg)[:3]}")

    def _take(self, seq: Any) -> SlotFrame | None:
        if not isinstance(seq, int) or isinstance(seq, bool) or seq <= self._last_seq:
            raise self._garbage(f"frame number {seq!r} after {self._last_seq}")
        self._last_seq = seq
        with self._shm_lock:
            if self._shm is None:
                return None
            try:
                return read_slot(self._shm.buf, self._layout, seq, time.monotonic())
            except RingError as e:
                raise self._garbage(str(e)) from None

    def _on_frame(self, got: SlotFrame) -> None:
        """A hook for a driver's own per-frame bookkeeping (called in the worker thread)."""

    # ----- errors --------------------------------------------------------------------------
    def _log_note(self) -> str:
        """"; its output is in PATH" for an error message: the unnamed log written out under a name."""
        with self._log_lock:
            if self.log_path is None and self._log_fd >= 0:
                self._write_log_out()
        return f"; its output is in {self.log_path}" if self.log_path is not None else ""

    def _write_log_out(self) -> None:
        fd, name = tempfile.mkstemp(prefix=f"wcnav-{self.name}-driver-", suffix=".log")
        with os.fdopen(fd, "wb") as f:
            pos = 0
            while chunk := os.pread(self._log_fd, 1 << 16, pos):
                f.write(chunk)
                pos += len(chunk)
        self.log_path = Path(name)

    def _garbage(self, why: str) -> SensorError:
        self.failed = True
        self._kill()  # a driver that writes garbage is not trusted with the camera either
        return SensorError(f"the {self.spec.label} sent a bad frame ({why}){self._log_note()}")

    def _error_from(self, msg: dict[str, Any]) -> SensorError:
        text = str(msg.get("error", ""))[:MAX_MESSAGE] or "unknown error"
        if msg.get("no_device"):
            return NoDeviceError(text)
        self.failed = True
        return SensorError(f"{text}{self._log_note()}")

    def _death_error(self, starting: bool) -> SensorError:
        proc = self._proc
        rc = None
        if proc is not None:
            try:
                rc = proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:  # it closed its pipe but lives on: make sure it is gone
                self._kill()
                rc = proc.returncode
        self.failed = True
        when = " while starting" if starting else ""
        if rc is not None and rc < 0:
            return SensorError(f"the {self.spec.label} crashed{when} (signal {-rc}, {_signal_name(-rc)})"
                               f"{self._log_note()}")
        return SensorError(f"the {self.spec.label} exited unexpectedly{when} (status {rc}){self._log_note()}")

    # ----- commands and shutdown -------------------------------------------------------------
    def _send(self, msg: dict[str, Any]) -> bool:
        proc = self._proc
        if proc is None or proc.stdin is None:
            return False
        with self._stdin_lock:
            try:
                proc.stdin.write(json.dumps(msg).encode() + b"\n")
                proc.stdin.flush()
                return True
            except (OSError, ValueError):  # gone, or closed by close()
                return False

    def command(self, msg: dict[str, Any]) -> bool:
        """Send a driver-specific command (the child applies it between frames); False when it is gone."""
        return self._send({"cmd": msg})

    def _kill(self) -> None:
        proc = self._proc
        if proc is not None and proc.poll() is None:
            with contextlib.suppress(OSError):
                proc.kill()  # SIGKILL also ends a stopped (SIGSTOP) child

    def _unlink(self) -> None:
        with self._shm_lock:
            if self._shm is not None and self.shm_name:
                with contextlib.suppress(FileNotFoundError):
                    self._shm.unlink()
                self.shm_name = ""

    def _shutdown(self) -> None:
        if self._shut:
            return
        self._shut = True
        proc = self._proc
        if proc is not None:
            with self._stdin_lock:
                with contextlib.suppress(OSError, ValueError):
                    if proc.stdin is not None:
                        proc.stdin.close()  # EOF on its lifeline: the child stops its driver and exits
            try:
                proc.wait(timeout=0.5)  # a driver loop looks at its lifeline at least every frame
            except subprocess.TimeoutExpired:
                self._kill()
                with contextlib.suppress(subprocess.TimeoutExpired):
                    proc.wait(timeout=2.0)
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)  # the worker sees EOF and ends
        self._unlink()
        with self._shm_lock:
            if self._shm is not None:
                with contextlib.suppress(BufferError):
                    self._shm.close()
                self._shm = None
        if self._read_fd >= 0 and (self._thread is None or not self._thread.is_alive()):
            with contextlib.suppress(OSError):
                os.close(self._read_fd)
            self._read_fd = -1
        with self._log_lock:
            if self._log_fd >= 0:
                os.close(self._log_fd)
                self._log_fd = -1

    def close(self) -> None:
        super().close()
        if self._started:
            self._shutdown()


# ----- child side --------------------------------------------------------------------------------
class DriverOutput:
    """What a driver function gets: ``ready``, ``wait_go``, ``publish`` frames, ``commands``, and
    ``stopping`` (set when the parent closes or dies: return soon)."""

    def __init__(self, ring: RingWriter, fd: int) -> None:
        self.ring = ring
        self._fd = fd
        self._lock = threading.Lock()
        self.stopping = threading.Event()
        self._go = threading.Event()
        self._commands: queue.Queue[dict[str, Any]] = queue.Queue()

    def send(self, msg: dict[str, Any]) -> None:
        line = json.dumps(msg).encode() + b"\n"
        if len(line) > MAX_MESSAGE:
            raise ValueError("driver message too long")
        with self._lock:
            os.write(self._fd, line)

    def ready(self, **info: Any) -> None:
        """The device is open; frames follow after ``wait_go``."""
        self.send({"ready": info})

    def wait_go(self) -> bool:
        """Wait for the parent's first read (False: stopping instead)."""
        while not self._go.wait(0.1):
            if self.stopping.is_set():
                return False
        return not self.stopping.is_set()

    def publish(self, image: np.ndarray, stamp: float, intrinsics: tuple[float, float, float, float],
                depth_units: float, device_counter: int = 0, aux: tuple[float, ...] = ()) -> int:
        """Copy a frame into the ring and announce it (see ``ring.RingWriter.publish``)."""
        seq = self.ring.publish(image, stamp, intrinsics, depth_units, device_counter, aux)
        self.announce(seq)
        return seq

    def announce(self, seq: int) -> None:
        """Tell the parent that frame ``seq`` is in the ring (``publish`` does it)."""
        self.send({"frame": seq})

    def commands(self) -> list[dict[str, Any]]:
        """The driver commands received since the last call."""
        out = []
        while True:
            try:
                out.append(self._commands.get_nowait())
            except queue.Empty:
                return out

    def _lifeline(self, stream: IO[bytes]) -> None:
        for line in stream:
            try:
                msg = json.loads(line)
            except ValueError:
                continue
            if not isinstance(msg, dict):
                continue
            if msg.get("go"):
                self._go.set()
            if isinstance(msg.get("cmd"), dict):
                self._commands.put(msg["cmd"])
        self.stopping.set()


def _resolve(entry: str) -> Callable[[dict[str, Any], DriverOutput], None]:
    module, _, func = entry.partition(":")
    if module.startswith("."):
        module = "wcnav_core.sensors" + module
    return getattr(importlib.import_module(module), func)


def _map_segment(name: str) -> memoryview:
    # by path, not SharedMemory: its resource tracker would unlink the parent's segment when we exit
    fd = os.open(f"/dev/shm/{name}", os.O_RDWR)
    try:
        size = os.fstat(fd).st_size
        return memoryview(mmap.mmap(fd, size))
    finally:
        os.close(fd)


def child_main(argv: list[str]) -> int:
    """The child: map the ring, run the driver in a thread, exit when it ends or the parent goes."""
    import argparse
    import faulthandler

    faulthandler.enable()  # a native crash leaves its stack in the driver's log
    # Ctrl-C at the terminal reaches the whole process group: the parent stops the chair and then
    # closes us; dying first would turn the operator's stop into a "driver exited" sensor fault
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    p = argparse.ArgumentParser(prog="wcnav driver child")
    p.add_argument("--shm", required=True)
    p.add_argument("--fd", type=int, required=True)
    p.add_argument("--entry", required=True)
    p.add_argument("--args", default="{}")
    ns = p.parse_args(argv)
    fd = ns.fd
    buf = _map_segment(ns.shm)
    out = DriverOutput(RingWriter(buf), fd)
    out.send({"attached": True})
    done = threading.Event()

    def work() -> None:
        try:
            _resolve(ns.entry)(json.loads(ns.args), out)
            out.send({"ended": True})
        except NoDeviceError as e:
            out.send({"error": str(e)[:1000], "no_device": True})
        except SensorError as e:
            out.send({"error": str(e)[:1000]})
        except BaseException as e:
            traceback.print_exc()
            with contextlib.suppress(OSError):
                out.send({"error": f"{type(e).__name__}: {e}"[:1000]})
        finally:
            done.set()

    threading.Thread(target=out._lifeline, args=(sys.stdin.buffer,), name="lifeline", daemon=True).start()
    threading.Thread(target=work, name="driver", daemon=True).start()
    while not done.wait(0.1):
        if out.stopping.is_set() and not done.wait(1.0):
            break  # a driver stuck in a native call: the process goes anyway
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # not the interpreter's shutdown: a native thread may still be inside the library


if __name__ == "__main__":
    sys.exit(child_main(sys.argv[1:]))
