"""The Execute rule and the Stop latch of DESIGN.md's "Safety rules", on the session model."""

from __future__ import annotations

from wcnav_app.models import IDLE, LATCHED, RUNNING, Preview, SessionModel
from wcnav_core.config import Params
from wcnav_core.scenario import load_scenario
from wcnav_core.sim.result import Sample, SimResult


def _result(outcome: str, collision_t: float | None = None) -> SimResult:
    r = SimResult("w", outcome=outcome, collision_t=collision_t, time_s=1.0)
    r.samples = [Sample(0.0, 0.0, 0.0, 0.0, 0.1, 0.1, "FLC", 0.0), Sample(1.0, 0.1, 0.0, 0.0, 0.0, 0.0, "STOP", 0.0)]
    return r


def _model(world_file) -> SessionModel:
    m = SessionModel()
    scenario = load_scenario(world_file)
    m.set_scenario(str(world_file), scenario, scenario.params(Params()))
    return m


def test_execute_needs_a_preview(world_file) -> None:
    m = _model(world_file)
    ok, why = m.execute_allowed()
    assert not ok and "preview" in why


def test_a_safe_preview_for_the_same_inputs_allows_execute(world_file) -> None:
    m = _model(world_file)
    m.set_preview(Preview(_result("reached"), m.fingerprint()))
    assert m.execute_allowed() == (True, "")


def test_unsafe_previews_do_not_allow_execute(world_file) -> None:
    m = _model(world_file)
    for r in (_result("collision", 0.5), _result("timeout"), _result("no_route"), _result("stopped")):
        m.set_preview(Preview(r, m.fingerprint()))
        assert not m.execute_allowed()[0], r.outcome


def test_any_change_greys_execute_out(world_file, qtbot) -> None:
    m = _model(world_file)
    safe = Preview(_result("reached"), m.fingerprint())
    changes = [
        lambda: m.set_target(m.target[0] + 0.1, m.target[1]),
        lambda: m.set_params(m.params.with_value("wheelchair.width", 0.7)),
        lambda: m.set_scenario(str(world_file), load_scenario(world_file)),  # a reload is another world
        lambda: m.set_sources("freenect", "sim"),
    ]
    for change in changes:
        m.set_preview(Preview(safe.result, m.fingerprint()))
        assert m.execute_allowed()[0]
        with qtbot.waitSignal(m.gateChanged) as sig:
            change()
        assert sig.args[0] is False
        assert "preview again" in m.execute_allowed()[1]


def test_stop_latches_until_rearm(world_file) -> None:
    m = _model(world_file)
    m.set_preview(Preview(_result("reached"), m.fingerprint()))
    m.set_running()
    assert m.state == RUNNING and not m.execute_allowed()[0]
    m.latch("Stop pressed")
    assert m.state == LATCHED
    ok, why = m.execute_allowed()
    assert not ok and "Re-arm" in why
    assert m.rearm()
    assert m.state == IDLE and m.execute_allowed()[0]
    assert not m.rearm()  # nothing to re-arm


def test_non_finite_target_is_refused(world_file) -> None:
    m = _model(world_file)
    before = m.target
    m.set_target(float("nan"), 1.0)
    assert m.target == before
