"""The planned route (issue 9) in the 3D view: drawn from the preview's ``SimResult.route``, cleared when stale."""

from __future__ import annotations

import numpy as np
from glview import pixels

from wcnav_app.models import Preview
from wcnav_app.view3d import ROUTE_Z_M, QtView3D
from wcnav_core.sim.result import SimResult

ROUTE = [(0.0, 0.0), (0.8, -0.9), (1.8, -0.9), (2.0, 0.0)]


def _teal(px: np.ndarray) -> int:
    """Pixels of the route's teal (green and blue well above red), which nothing else in the scene uses."""
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    return int(((g - r > 60) & (b - r > 60) & (np.abs(g - b) < 60)).sum())


def test_the_route_is_drawn_and_cleared(view: QtView3D, qtbot) -> None:
    view.top_view()
    m = view.model
    before = _teal(pixels(view.render_image()))
    m.set_preview(Preview(SimResult("w", outcome="reached", route=list(ROUTE)), m.fingerprint()))
    pos = view.route.pos
    assert pos is not None and pos.shape == (len(ROUTE), 3)
    np.testing.assert_allclose(pos[:, :2], np.asarray(ROUTE), atol=1e-6)
    assert np.all(pos[:, 2] == np.float32(ROUTE_Z_M))
    drawn = _teal(pixels(view.render_image()))
    assert drawn > before + 50  # it is on screen, not only in the item
    with qtbot.waitSignal(m.targetChanged):
        m.set_target(1.0, 1.0)
    assert len(view.route.pos) == 0
    m.set_preview(Preview(SimResult("w", outcome="reached", route=list(ROUTE)), m.fingerprint()))
    m.preview_started()
    assert len(view.route.pos) == 0
