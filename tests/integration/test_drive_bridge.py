"""Bridge protocol v1 against our simulated board on a real pseudo-terminal, and its pure codec."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from waiting import wait_until

from wcnav_core.config import Params
from wcnav_core.drive import DriveError, PortBusyError, open_drive
from wcnav_core.drive.boards import BridgeBoard
from wcnav_core.drive.bridge import (
    MAX_LINE,
    BridgeLink,
    LineError,
    LineSplitter,
    Message,
    checksum,
    decode,
    encode,
    next_seq,
)

PARAMS = Params()
# Scheduling slack on a loaded 2-core machine on top of a timeout the protocol fixes.
SLACK_S = 0.15


@pytest.fixture
def link(board):
    d = open_drive(f"bridge:{board.port}", PARAMS)
    yield d
    d.close()


# ----- the codec ---------------------------------------------------------------------------
def test_encode_matches_the_documented_line():
    body = b"V,1,250,-300"
    cs = 0
    for ch in body:
        cs ^= ch
    assert encode(Message("V", 1, (250, -300))) == b"$V,1,250,-300*" + f"{cs:02X}".encode() + b"\r\n"
    assert encode(Message("S", 7)) == b"$S,7*" + f"{checksum(b'S,7'):02X}".encode() + b"\r\n"


def test_sequence_wraps_from_65535_to_0():
    assert next_seq(65535) == 0
    assert next_seq(0) == 1


def test_decode_drops_bad_lines_with_their_reason():
    good = encode(Message("A", 3, (0,)))
    assert decode(good) == Message("A", 3, (0,))
    bad_cs = good.replace(good[-4:-2], b"00" if good[-4:-2] != b"00" else b"11")
    with pytest.raises(LineError) as e:
        decode(bad_cs)
    assert e.value.reason == "checksum"
    with pytest.raises(LineError) as e:
        decode(b"$A," + b"1" * MAX_LINE + b"*00")
    assert e.value.reason == "long"
    for junk in (b"hello", b"$A,1,0", b"$Q,1*" + f"{checksum(b'Q,1'):02X}".encode(), b"$A,x,0*00"):
        with pytest.raises(LineError):
            decode(junk)
    lower = b"$S,10*" + f"{checksum(b'S,10'):02x}".encode()
    if lower.upper() != lower:  # lower-case hex is not the protocol's
        with pytest.raises(LineError):
            decode(lower)


def test_line_splitter_drops_overlong_lines_across_chunks():
    sp = LineSplitter()
    good = encode(Message("A", 1, (0,)))
    out = sp.feed(b"$A," + b"9" * 50)
    out += sp.feed(b"9" * 50 + b"*00\r\n" + good[:5])
    out += sp.feed(good[5:])
    assert out == [good.rstrip(b"\r\n")]
    assert sp.dropped_long == 1


messages = st.one_of(
    st.builds(lambda s, a, b: Message("V", s, (a, b)), st.integers(0, 65535), st.integers(-2000, 2000),
              st.integers(-2000, 2000)),
    st.builds(lambda s: Message("S", s), st.integers(0, 65535)),
    st.builds(lambda s, c: Message("A", s, (c,)), st.integers(0, 65535), st.integers(0, 9)),
    st.builds(lambda s, a, b: Message("O", s, (a, b)), st.integers(0, 65535), st.integers(-2000, 2000),
              st.integers(-2000, 2000)),
)


@given(messages)
def test_encode_decode_round_trip(msg):
    line = encode(msg)
    assert len(line.rstrip(b"\r\n")) <= MAX_LINE
    assert decode(line) == msg


@given(messages, st.integers(1, 30), st.integers(1, 255))
def test_a_corrupted_byte_is_never_accepted_as_a_different_message(msg, pos, flip):
    line = bytearray(encode(msg).rstrip(b"\r\n"))
    i = pos % len(line)
    line[i] ^= flip
    try:
        got = decode(bytes(line))
    except LineError:
        return
    # a single corrupted byte cannot pass the XOR checksum unless it only changed the field
    # formatting into the same message (never happens for these encodings)
    assert got == msg


speeds = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-3.0, 3.0))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(speeds, speeds)
def test_no_command_over_the_limits_and_no_nan_on_the_wire(v_left, v_right):
    # loop:// gives back exactly the bytes the link wrote: what a board would receive
    link = BridgeLink("loop://", PARAMS, start=False)
    try:
        link.send(v_left, v_right)
        wire = link._port.read(4096)
    finally:
        link.close()
    lines = [ln for ln in wire.split(b"\r\n") if ln]
    assert lines
    cap = round(1000 * PARAMS.wheelchair.max_wheel_speed)
    for ln in lines:
        msg = decode(ln)
        assert msg.kind in ("V", "S")
        for v in msg.values:
            assert abs(v) <= cap
        if msg.kind == "V":
            # only a finite request becomes a speed command; anything else is a stop
            assert math.isfinite(v_left) and math.isfinite(v_right)


# ----- against the board on a pty ------------------------------------------------------------
def test_commands_round_trip_with_sequence_from_one_and_measured_odometry(board, link):
    link.send(0.3, 0.4)
    assert wait_until(lambda: len(board.log.commands) >= 5)
    seqs = [c[1] for c in board.log.commands]
    first_seq = min(s for _, s in board.log.stops) if board.log.stops else seqs[0]
    assert min(first_seq, seqs[0]) == 1  # the first line after opening carries seq 1
    assert all(b == a + 1 for a, b in itertools.pairwise(seqs))  # one per line, no gaps (no stop between)
    assert board.motors == (300, 400)
    st_ = link.status()
    assert st_.fault is None and st_.measured == (0.3, 0.4)
    # odometry integrates the measured speeds: the chair moves forward and turns left
    assert wait_until(lambda: link.odometry().x > 0.02)
    assert link.odometry().heading > 0


def test_heartbeat_is_at_least_10_hz(board, link):
    link.send(0.2, 0.2)
    assert wait_until(lambda: len(board.log.commands) >= 12)
    times = [c[0] for c in board.log.commands[-10:]]
    gaps = [b - a for a, b in itertools.pairwise(times)]
    # the board's own 300 ms watchdog never fired while the host was alive
    assert board.log.watchdog_stops == 0
    assert sorted(gaps)[len(gaps) // 2] <= 0.1 + SLACK_S / 3


def test_sequence_wraps_on_the_wire(board, link):
    link.send(0.1, 0.1)
    assert wait_until(lambda: len(board.log.commands) >= 1)
    with link._lock:
        link._seq = 65533
    assert wait_until(lambda: any(c[1] == 2 for c in board.log.commands[-6:]), 2.0)
    seqs = [c[1] for c in board.log.commands]
    i = seqs.index(65534)
    assert seqs[i : i + 4] == [65534, 65535, 0, 1]
    assert link.fault is None  # acks of seq 0 and 1 were accepted


def test_garbage_bad_checksums_and_long_lines_are_dropped_and_counted(board, link):
    link.send(0.2, 0.2)
    assert wait_until(lambda: len(board.log.commands) >= 2)
    board.inject_garbage(500)
    board.inject(b"\r\n")
    board.inject_bad_checksums(3)
    board.inject_long_line()
    board.inject(b"$A,1,0*ZZ\r\n")
    assert wait_until(lambda: link.status().counters["dropped_checksum"] >= 3
                      and link.status().counters["dropped_long"] >= 1)
    c = link.status().counters
    assert c["dropped_malformed"] >= 1
    n = len(board.log.commands)
    assert wait_until(lambda: len(board.log.commands) > n + 3)
    assert link.fault is None  # three lost acks among a 20 Hz stream are no fault
    assert board.motors == (200, 200)


def test_silent_board_stops_and_faults_within_the_link_timeout(board, link):
    link.send(0.5, 0.5)
    assert wait_until(lambda: len(board.log.commands) >= 3)
    board.go_silent()
    t_silent = time.monotonic()
    assert wait_until(lambda: link.fault is not None, 2.0)
    assert "silent" in link.fault
    latency = link.fault_time - t_silent
    assert latency <= PARAMS.supervisor.link_timeout_s + SLACK_S
    # the stop reached the board (it still listens), and the link keeps sending only stops
    assert wait_until(lambda: any(t >= link.fault_time - 0.001 for t, _ in board.log.stops))
    assert board.motors == (0, 0)
    n = len(board.log.commands)
    link.send(0.5, 0.5)  # latched: ignored
    time.sleep(0.15)
    assert len(board.log.commands) == n
    # re-arm after the board answers again
    board.go_silent(False)
    link.rearm()
    link.send(0.3, 0.3)
    assert wait_until(lambda: board.motors == (300, 300))
    assert link.fault is None


@pytest.mark.parametrize(("status", "words"), [(1, "e-stop"), (2, "motor fault")])
def test_non_zero_board_status_stops_and_latches(board, link, status, words):
    link.send(0.4, 0.4)
    assert wait_until(lambda: board.motors == (400, 400))
    board.set_status(status)
    assert wait_until(lambda: link.fault is not None)
    assert words in link.fault and f"status {status}" in link.fault
    assert link.status().board_status == status
    board.set_status(0)
    time.sleep(0.1)
    assert link.fault is not None  # latched until re-armed
    link.rearm()
    link.send(0.1, 0.1)
    assert wait_until(lambda: board.motors == (100, 100))


def test_vanishing_port_faults_with_a_clear_message_and_reconnects(tmp_path):
    path = tmp_path / "ttyBRIDGE"
    board = BridgeBoard(link_path=path)
    try:
        link = open_drive(f"bridge:{path}", PARAMS)
        try:
            link.send(0.3, 0.3)
            assert wait_until(lambda: board.motors == (300, 300))
            board.vanish()
            t_gone = time.monotonic()
            assert wait_until(lambda: link.fault is not None)
            assert "vanished" in link.fault
            assert link.fault_time - t_gone <= PARAMS.supervisor.link_timeout_s + SLACK_S
            link.send(0.3, 0.3)  # no exception, nothing sent: the port is gone
            with pytest.raises(DriveError, match=r"no such port|cannot open"):
                link.rearm()  # still gone
            assert link.fault is not None
            board.come_back()
            link.rearm()
            assert link.status().counters["reconnects"] == 1
            link.send(0.2, 0.25)
            assert wait_until(lambda: board.motors == (200, 250))
            # a fresh connection starts its sequence at 1 again
            assert min(c[1] for c in board.log.commands if c[0] > t_gone) <= 2
            assert link.fault is None
        finally:
            link.close()
    finally:
        board.close()


def test_port_is_opened_exclusively(board, link):
    with pytest.raises(PortBusyError, match="in use by another program"):
        open_drive(f"bridge:{board.port}", PARAMS)
    # and from another process, the clear one-line error
    code = (
        "import sys\n"
        "from wcnav_core.config import Params\n"
        "from wcnav_core.drive import open_drive, DriveError\n"
        "try:\n"
        f"    open_drive('bridge:{board.port}', Params())\n"
        "except DriveError as e:\n"
        "    print(e); sys.exit(3)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30)
    assert out.returncode == 3
    assert "in use by another program" in out.stdout


def test_bad_specs_are_one_line_errors():
    with pytest.raises(DriveError, match="unknown drive"):
        open_drive("serialbus:/dev/x", PARAMS)
    with pytest.raises(DriveError, match="expected bridge:PORT"):
        open_drive("bridge", PARAMS)
    with pytest.raises(DriveError, match="no such port"):
        open_drive("bridge:/dev/does-not-exist-wcnav", PARAMS)
    with pytest.raises(DriveError, match="takes no port"):
        open_drive("sim:/dev/x", PARAMS)


def test_close_sends_a_stop(board):
    link = open_drive(f"bridge:{board.port}", PARAMS)
    link.send(0.4, 0.4)
    assert wait_until(lambda: board.motors == (400, 400))
    link.close()
    assert wait_until(lambda: board.motors == (0, 0))
    assert board.log.watchdog_stops == 0  # stopped by the host's command, not the board's watchdog
