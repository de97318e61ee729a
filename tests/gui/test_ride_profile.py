"""The ride profile (supervisor.profile) in the Target panel: the person's choice of how the chair speeds up."""

from __future__ import annotations

from conftest import choose

from wcnav_app.models import SessionModel
from wcnav_app.panels import QtTargetPanel
from wcnav_core.control.gate import RIDE_PROFILES


def test_the_ride_combo_offers_every_profile_and_sets_the_params(qtbot) -> None:
    model = SessionModel()
    panel = QtTargetPanel(model)
    qtbot.addWidget(panel)
    combo = panel.ride
    assert combo.accessibleName() == "Ride profile"
    assert sorted(combo.itemData(i) for i in range(combo.count())) == sorted(RIDE_PROFILES)
    assert [combo.itemText(i) for i in range(combo.count())] == ["Comfort (gentle)", "Normal", "Brisk"]
    assert combo.currentData() == model.params.supervisor.profile == "normal"
    with qtbot.waitSignal(model.paramsChanged):
        choose(combo, "comfort")
    assert model.params.supervisor.profile == "comfort"
    # braking is not the profile's: the chair's stopping figures are unchanged
    assert model.params.wheelchair == SessionModel().params.wheelchair
    # a profile set elsewhere (a loaded profile, the Supervisor tab) shows in the combo
    model.set_params(model.params.with_value("supervisor.profile", "brisk"))
    assert combo.currentData() == "brisk"
