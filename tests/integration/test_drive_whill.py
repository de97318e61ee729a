"""WHILL Model CR serial protocol against our simulated chair on a real pseudo-terminal."""

from __future__ import annotations

import math
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from waiting import wait_until

from wcnav_core.config import Params
from wcnav_core.drive import open_drive
from wcnav_core.drive.boards import WhillBoard
from wcnav_core.drive.whill import (
    FrameParser,
    JoystickProfile,
    WhillLink,
    decode_dataset1,
    encode_dataset1,
    frame,
    joystick_payload,
    joystick_to_wheels,
    wheels_to_joystick,
)

PARAMS = Params()
SLACK_S = 0.15
PROFILE = JoystickProfile(forward_mps=1.0, reverse_mps=0.5, turn_mps=0.5)


@pytest.fixture
def chair():
    b = WhillBoard(profile=PROFILE)
    yield b
    b.close()


@pytest.fixture
def link(chair):
    d = WhillLink(chair.port, PARAMS, profile=PROFILE)
    yield d
    d.close()


def test_frame_layout_is_sign_length_payload_xor():
    # SetJoystick with the host in control, front 10, side -5
    f = frame(joystick_payload(10, -5))
    assert f[0] == 0xAF
    assert f[1] == 5  # 4 payload bytes + the checksum byte
    assert list(f[2:6]) == [0x03, 0x00, 10, 0xFB]
    assert f[6] == 0xAF ^ 5 ^ 0x03 ^ 0x00 ^ 10 ^ 0xFB
    x = 0
    for b in f:
        x ^= b
    assert x == 0


def test_parser_resynchronises_after_garbage_and_bad_checksums():
    good = frame(encode_dataset1(0.3, -0.2))
    bad = bytearray(good)
    bad[10] ^= 0x40
    p = FrameParser()
    out = p.feed(b"\x00\x01\xaf\x02" + bytes(bad) + good[:7]) + p.feed(good[7:])
    assert len(out) == 1
    ds = decode_dataset1(out[0])
    assert ds.left_mps == pytest.approx(0.3, abs=0.002) and ds.right_mps == pytest.approx(-0.2, abs=0.002)
    assert p.bad_checksum >= 1


wheel = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-2.0, 2.0))


@settings(max_examples=300)
@given(wheel, wheel)
def test_joystick_mapping_never_exceeds_the_wire_range(vl, vr):
    front, side = wheels_to_joystick(vl, vr, PROFILE)
    assert -100 <= front <= 100 and -100 <= side <= 100
    if not (math.isfinite(vl) and math.isfinite(vr)):
        assert (front, side) == (0, 0)


@given(st.floats(-0.5, 1.0), st.floats(-0.5, 0.5))
def test_joystick_mapping_inverts_within_the_profile(v, u):
    # inside the profile the chair's side of the mapping gives back the wheel speeds (1 % steps)
    vl, vr = v + u, v - u
    scale = max(1.0, (v / PROFILE.forward_mps if v >= 0 else -v / PROFILE.reverse_mps), abs(u) / PROFILE.turn_mps)
    front, side = wheels_to_joystick(vl, vr, PROFILE)
    gl, gr = joystick_to_wheels(front, side, PROFILE)
    tol = 0.011 * (PROFILE.forward_mps + PROFILE.turn_mps)
    assert gl == pytest.approx(vl / scale, abs=tol) and gr == pytest.approx(vr / scale, abs=tol)


def test_curvature_survives_saturation():
    front, side = wheels_to_joystick(3.0, 1.0, PROFILE)  # far beyond the profile
    assert max(abs(front), abs(side)) == 100
    gl, gr = joystick_to_wheels(front, side, PROFILE)
    # the ratio of the body speeds (V / u) is kept, so the path's curvature is
    assert (gl + gr) / (gl - gr) * PROFILE.turn_mps / PROFILE.forward_mps == pytest.approx(
        (3.0 + 1.0) / (3.0 - 1.0) * PROFILE.turn_mps / PROFILE.forward_mps, rel=0.05)


def test_round_trip_joystick_and_measured_odometry(chair, link):
    link.send(0.5, 0.5)
    assert wait_until(lambda: chair.joystick == (50, 0))
    assert chair.user_control == 0 and chair.interval_s == pytest.approx(0.05)
    assert wait_until(lambda: link.status().measured is not None and link.status().measured[0] > 0.4)
    assert link.status().measured[0] == pytest.approx(0.5, abs=0.003)
    assert wait_until(lambda: link.odometry().x > 0.05)
    link.send(0.2, 0.4)  # a left turn: the right wheel faster -> side < 0
    assert wait_until(lambda: chair.joystick[1] < 0)
    assert chair.joystick == wheels_to_joystick(0.2, 0.4, PROFILE)
    # the heartbeat re-sends at >= 10 Hz
    n = len(chair.joystick_log)
    time.sleep(0.3)
    assert len(chair.joystick_log) - n >= 3


def test_garbage_and_bad_checksums_are_dropped_and_counted(chair, link):
    link.send(0.3, 0.3)
    assert wait_until(lambda: link.status().counters["lines_in"] >= 2)
    chair.inject_garbage(300)
    chair.inject_bad_checksums(2)
    assert wait_until(lambda: link.status().counters["dropped_checksum"] >= 2)
    assert link.status().counters["skipped_bytes"] > 0
    n = link.status().counters["lines_in"]
    assert wait_until(lambda: link.status().counters["lines_in"] > n + 2)
    assert link.fault is None


def test_silent_chair_stops_and_faults_within_the_link_timeout(chair, link):
    link.send(0.6, 0.6)
    assert wait_until(lambda: chair.joystick == (60, 0))
    chair.go_silent()
    t0 = time.monotonic()
    assert wait_until(lambda: link.fault is not None)
    assert "silent" in link.fault
    assert link.fault_time - t0 <= PARAMS.supervisor.link_timeout_s + SLACK_S
    # the chair (which only stopped talking) received the zero joystick
    assert wait_until(lambda: chair.joystick == (0, 0))


def test_chair_error_code_faults(chair, link):
    link.send(0.3, 0.3)
    assert wait_until(lambda: chair.joystick == (30, 0))
    chair.set_error(7)
    assert wait_until(lambda: link.fault is not None)
    assert "error code 7" in link.fault
    assert wait_until(lambda: chair.joystick == (0, 0))


def test_chair_powered_off_faults(chair, link):
    link.send(0.3, 0.3)
    assert wait_until(lambda: chair.joystick == (30, 0))
    chair.power_on = False
    assert wait_until(lambda: link.fault is not None)
    assert "powered off" in link.fault


def test_vanish_and_reconnect(tmp_path):
    path = tmp_path / "ttyWHILL"
    chair = WhillBoard(link_path=path, profile=PROFILE)
    try:
        link = open_drive(f"whill:{path}", PARAMS)
        try:
            link.send(0.3, 0.3)
            assert wait_until(lambda: chair.joystick != (0, 0))
            chair.vanish()
            assert wait_until(lambda: link.fault is not None)
            assert "vanished" in link.fault
            chair.come_back()
            link.rearm()
            link.send(0.2, 0.2)
            assert wait_until(lambda: chair.joystick != (0, 0) and chair.interval_s is not None)
            assert wait_until(lambda: link.status().measured is not None)
            assert link.fault is None
        finally:
            link.close()
    finally:
        chair.close()


def test_close_zeroes_the_joystick_and_hands_it_back(chair):
    link = WhillLink(chair.port, PARAMS, profile=PROFILE)
    link.send(0.4, 0.4)
    assert wait_until(lambda: chair.joystick == (40, 0))
    link.close()
    assert wait_until(lambda: chair.user_control == 1)
    assert chair.joystick == (0, 0)
    assert chair.interval_s is None  # the data stream was stopped


def test_a_silent_host_is_the_chairs_own_watchdog_or_none():
    # documents the assumption: with no chair-side timeout the last joystick value holds; our
    # model with a timeout stops. The host never relies on either (it stops on every path).
    held = WhillBoard(profile=PROFILE)
    timed = WhillBoard(profile=PROFILE, hold_timeout_s=0.2)
    try:
        for b in (held, timed):
            link = WhillLink(b.port, PARAMS, profile=PROFILE)
            link.send(0.5, 0.5)
            assert wait_until(lambda b=b: b.joystick == (50, 0))
            link._closed.set()  # kill the heartbeat without the goodbye frames: a crashed host
            link._thread.join()
        time.sleep(0.4)
        assert held.joystick == (50, 0)
        assert timed.joystick == (0, 0) and timed.log.watchdog_stops == 1
    finally:
        held.close()
        timed.close()
