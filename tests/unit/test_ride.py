"""Ride figures (sim/ride.py, issue 17): each on a synthetic signal with a known answer, and the Wd weighting
against ISO 2631-1's table."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wcnav_core.sim.ride import (
    ride_figures,
    ride_of_wheels,
    turn_reversals,
    wd_analog,
    wd_response,
    weighted_rms,
)

DT = 0.05  # [s] the control period at the default 20 Hz
FS = 1.0 / DT
TRACK = 0.55  # [m] the default wheelchair.wheelbase

# ISO 2631-1:1997 Table 3, the nominal Wd weighting factors (x 1000 in the standard) at one-third-octave centres
WD_TABLE = {0.5: 0.853, 1.0: 1.011, 2.0: 0.890, 4.0: 0.512, 8.0: 0.253}


@pytest.mark.parametrize(("f", "nominal"), sorted(WD_TABLE.items()))
def test_the_analog_wd_is_the_standards_table(f: float, nominal: float) -> None:
    # the table is rounded to three figures of the analog weighting's gain
    assert wd_analog(f)[()] == pytest.approx(nominal, rel=2e-3)


@pytest.mark.parametrize(("f", "nominal"), [(0.5, 0.853), (1.0, 1.011), (2.0, 0.890)])
def test_the_digital_wd_at_the_control_rate_matches_the_table_where_its_corners_are(f: float, nominal: float) -> None:
    # each section's corner (0.4 Hz, 2 Hz) is prewarped, so up to 2 Hz the bilinear transform at 20 Hz is
    # within 0.1 % of the table; 1 % allowed
    assert wd_response(f, FS)[0] == pytest.approx(nominal, rel=0.01)


def test_the_digital_wd_at_the_control_rate_reads_4_hz_low_by_the_bilinear_warp() -> None:
    # Above the prewarped corner the bilinear transform compresses frequency: at 20 Hz, 4 Hz digital is
    # 2 Hz * tan(pi 4/20) / tan(pi 2/20) = 4.47 Hz analog, where Wd is 0.458 instead of 0.512 (10.5 % low).
    # 8 Hz lies too near the 10 Hz Nyquist frequency of the control rate to be weighted faithfully at all.
    g = wd_response(4.0, FS)[0]
    warped = 2.0 * math.tan(math.pi * 4 / FS) / math.tan(math.pi * 2 / FS)
    assert g == pytest.approx(wd_analog(warped)[()], rel=0.01)
    assert 0.88 * WD_TABLE[4.0] < g < WD_TABLE[4.0]


@pytest.mark.parametrize(("f", "nominal"), sorted(WD_TABLE.items()))
def test_the_digital_wd_at_a_high_rate_matches_the_whole_table(f: float, nominal: float) -> None:
    assert wd_response(f, 200.0)[0] == pytest.approx(nominal, rel=0.01)


def test_the_weighted_rms_of_a_sine_is_its_rms_times_the_gain() -> None:
    t = np.arange(0, 60.0, DT)
    x = 0.4 * np.sin(2 * np.pi * 1.0 * t)
    # after the first 10 s (the high-pass settles), the weighted RMS is 0.4/sqrt(2) * |Wd(1 Hz)|
    expected = 0.4 / math.sqrt(2) * wd_response(1.0, FS)[0]
    from wcnav_core.sim.ride import wd_filter

    y = wd_filter(x, FS)[int(10 / DT):]
    assert float(np.sqrt(np.mean(y**2))) == pytest.approx(expected, rel=0.01)
    assert weighted_rms(np.zeros(100), FS) == 0.0
    # a constant acceleration is no vibration: the band-limiting high-pass takes it out
    y = wd_filter(np.full(int(60 / DT), 0.3), FS)
    assert float(np.sqrt(np.mean(y[int(20 / DT):] ** 2))) < 1e-3


def test_turn_reversals_count_the_sign_changes_of_a_sine() -> None:
    # w = 0.5 sin(2 pi 1 Hz t) over [0, 10) s: its step changes sign at each of its 20 extrema (0.25 + 0.5 k s,
    # the last at 9.75 s with steps after it); the steps next to an extremum are below 0.05 rad/s and are
    # skipped, neither making nor breaking the reversal between the large ones on either side
    t = np.arange(0, 10.0, DT)
    w = 0.5 * np.sin(2 * np.pi * 1.0 * t)
    assert turn_reversals(w) == 20
    n = len(t)
    fig = ride_figures(np.zeros(n), w, w, np.zeros(n), DT, TRACK)
    assert fig.turn_reversals_per_s == pytest.approx(2.0)  # 20 in 10 s: twice the frequency
    # the same wave of amplitude 0.05 rad/s has steps of at most 0.016 rad/s: no reversal counted
    assert turn_reversals(0.05 * np.sin(2 * np.pi * 1.0 * t)) == 0
    # a square wave between +-0.3 rad/s, an edge every 0.5 s: 19 edges of 0.6 rad/s alternating in sign,
    # 18 changes of sign between them
    sq = np.where((t // 0.5) % 2 == 0, 0.3, -0.3)
    assert turn_reversals(sq) == 18
    # a ramp up and steady, or a ramp of small steps: no reversal
    assert turn_reversals(np.minimum(t, 1.0)) == 0


def test_jerk_p95_of_a_constant_jerk_ramp_is_that_jerk() -> None:
    # v = j t^2 / 2 from rest: the jerk is j throughout (the tick means of a parabola have the same second
    # difference), so its 95th percentile is j
    j = 2.0  # [m/s^3]
    t = np.arange(0, 1.0, DT)
    v = 0.5 * j * t**2
    n = len(t)
    fig = ride_figures(v, np.zeros(n), np.zeros(n), v, DT, TRACK)
    assert fig.jerk_p95_ms3 == pytest.approx(j, rel=1e-6)
    # a bang-bang speed: 0 <-> 0.1 m/s each tick is 0.1 / dt^2 = 40 m/s^3 of jerk, twice per step
    saw = np.tile([0.0, 0.1], 50)
    assert ride_figures(saw, np.zeros(100), np.zeros(100), saw, DT, TRACK).jerk_p95_ms3 == pytest.approx(80.0)


def test_mean_speed_is_the_mean_of_the_speed_over_the_ticks() -> None:
    v = np.concatenate((np.full(40, 0.5), np.zeros(40), np.full(20, -0.25)))
    n = len(v)
    fig = ride_figures(v, np.zeros(n), np.zeros(n), v, DT, TRACK)
    assert fig.mean_speed_ms == pytest.approx((40 * 0.5 + 20 * 0.25) / 100)


def test_a_turn_on_the_spot_while_moving_forward_runs_a_wheel_backwards() -> None:
    # 2 s of v = 0.1 m/s with w = 1 rad/s: a wheel at 0.1 - 0.275 < 0 (a wheel backwards while going forward),
    # then 2 s of v = 0.3 m/s with w = 0.5: both wheels forward (0.3 - 0.1375 > 0),
    # then 1 s of turning on the spot (v = 0): a wheel backwards, but the chair does not move forward
    n1, n2, n3 = 40, 40, 20
    v = np.concatenate((np.full(n1, 0.1), np.full(n2, 0.3), np.zeros(n3)))
    w = np.concatenate((np.full(n1, 1.0), np.full(n2, 0.5), np.full(n3, 1.0)))
    fig = ride_figures(v, w, w, v, DT, TRACK)
    assert fig.wheel_reversed_s == pytest.approx(2.0)
    assert fig.wheel_commanded_back_s == pytest.approx(2.0)
    # the commands alone: a wheel commanded back while the chair still goes forward (the motors lag)
    w_cmd = np.concatenate((np.zeros(n1), np.full(n2, 2.0), np.zeros(n3)))
    fig = ride_figures(v, np.zeros(len(v)), w_cmd, v, DT, TRACK)
    assert fig.wheel_reversed_s == 0.0 and fig.wheel_commanded_back_s == pytest.approx(2.0)


def test_a_steady_drive_is_comfortable_and_a_weave_is_not() -> None:
    t = np.arange(0, 30.0, DT)
    n = len(t)
    # a gentle start to 0.8 m/s and a straight cruise: a_w well below 0.315 m/s^2
    v = np.minimum(0.3 * t, 0.8)
    calm = ride_figures(v, np.zeros(n), np.zeros(n), v, DT, TRACK)
    assert calm.a_w_ms2 < 0.1
    # weaving at 1 Hz after a 2 s start: v = 0.8 m/s, w = 0.8 sin(2 pi t) -> lateral v*w of amplitude
    # 0.64 m/s^2 at 1 Hz, a_wy ~ 0.64/sqrt(2) * 1.011 = 0.46 m/s^2 ("a little uncomfortable"); the start
    # lowers it by 2 %
    w = 0.8 * np.sin(2 * np.pi * t)
    v = np.minimum(0.4 * t, 0.8)
    weave = ride_figures(v, w, w, v, DT, TRACK)
    assert weave.a_w_ms2 == pytest.approx(0.64 / math.sqrt(2) * 1.011, rel=0.05)
    assert weave.a_w_ms2 > 0.315
    # the chair starts from rest: jumping to 0.8 m/s in one tick is a 16 m/s^2 jolt, and it counts
    jolt = ride_figures(np.full(n, 0.8), np.zeros(n), np.zeros(n), np.full(n, 0.8), DT, TRACK)
    assert jolt.a_w_ms2 > 0.315 and jolt.a_w_ms2 > 10 * calm.a_w_ms2


def test_ride_of_wheels_reads_left_and_right_wheels() -> None:
    # right wheel faster: w > 0 (left turn); left wheel backwards while v > 0
    applied = [(-0.05, 0.25)] * 20
    fig = ride_of_wheels(applied, [(float("nan"), 0.0)] * 20, DT, TRACK)
    assert fig.mean_speed_ms == pytest.approx(0.1)
    assert fig.wheel_reversed_s == pytest.approx(1.0)
    assert fig.wheel_commanded_back_s == 0.0  # a NaN command is a stop
    empty = ride_of_wheels([], [], DT, TRACK)
    assert empty.a_w_ms2 == 0.0 and empty.mean_speed_ms == 0.0
    with pytest.raises(ValueError, match="one sample per tick"):
        ride_figures([0.0], [0.0, 0.0], [0.0], [0.0], DT, TRACK)
