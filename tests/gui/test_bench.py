"""The GUI bench's dispatch meter (wcnav_app.bench): what it names and counts. Figures are never asserted."""

from __future__ import annotations

from PySide6.QtCore import QEvent, QObject

from wcnav_app.bench import DispatchMeter, machine_hiccups


def _handler() -> None:
    pass


def _app_filter() -> None:
    _handler()  # a filter's own calls are not the handler


def test_a_dispatch_is_named_after_the_first_python_function_outside_the_filters(qapp) -> None:
    meter = DispatchMeter()
    meter.pass_through(_app_filter, filters=True)
    meter.active = True
    receiver = QObject()
    receiver.setObjectName("frame_timer")

    def notify(_obj: QObject, _ev: QEvent) -> bool:  # stands for QApplication.notify (C++ in the bench)
        _app_filter()
        _handler()
        return True

    meter.pass_through(notify)
    assert meter.dispatch(notify, receiver, QEvent(QEvent.Type.Timer))
    meter.active = False
    (kind,) = meter.by_kind()
    assert kind["event"] == "Timer" and kind["receiver"] == "QObject:frame_timer" and kind["n"] == 1
    assert kind["slot"].startswith("_handler (test_bench.py:")
    assert len(meter.durations) == len(meter.cpu) == 1
    meter.close()


def test_nested_and_inactive_dispatches_are_not_counted_apart(qapp) -> None:
    meter = DispatchMeter()
    obj = QObject()
    ev = QEvent(QEvent.Type.User)
    meter.dispatch(lambda o, e: True, obj, ev)  # not active: not counted
    meter.active = True
    meter.dispatch(lambda o, e: meter.dispatch(lambda o2, e2: True, o, e), obj, ev)  # one outer, one nested
    assert len(meter.durations) == 1
    meter.close()


def test_the_machine_floor_reports_its_chunks() -> None:
    r = machine_hiccups(0.05)
    assert r["machine_chunks"] >= 1
    assert r["machine_chunk_ms_max"] >= r["machine_chunk_ms_median"] > 0


def test_a_busy_stretch_is_dispatches_back_to_back_until_the_meter_s_timer_is_served() -> None:
    meter = DispatchMeter()
    meter.close()
    # three dispatches back to back from t = 0 to 30 ms, then one alone at 100 ms
    meter.starts, meter.durations = [0.0, 0.010, 0.020, 0.100], [0.010, 0.010, 0.010, 0.005]
    assert meter.longest_stretch()["ms"] == 30.0
    assert meter.longest_stretch()["dispatches"] == 3
    # the meter's timer served at 15 ms (inside the second one): the stretches are 0-20 and 20-30 ms
    assert meter.longest_stretch([0.015])["ms"] == 20.0
