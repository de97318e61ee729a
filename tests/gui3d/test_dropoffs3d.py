"""Drop-offs (issue 15) in the 3D view: each region is a dark floor patch with a yellow edge, on screen."""

from __future__ import annotations

import numpy as np
from glview import pixels

from wcnav_app.scene import DROPOFF_FILL, dropoff_outline
from wcnav_app.view3d import QtView3D
from wcnav_core.scenario import loads_scenario

REGIONS = """
[[dropoffs]]
kind = "box"
center = [1.2, 0.9]
size = [1.2, 0.8]
depth = 1.5

[[dropoffs]]
kind = "cylinder"
center = [2.6, -1.0]
radius = 0.4
depth = 0.15
"""


def _dark(px: np.ndarray) -> int:
    return int((px.max(axis=-1) < 70).sum())


def _yellow(px: np.ndarray) -> int:
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    return int(((r > 180) & (g > 140) & (b < 90)).sum())


def test_each_region_is_a_dark_patch_with_its_edge(view: QtView3D, world_file) -> None:
    view.top_view()
    before = pixels(view.render_image())
    text = world_file.read_text(encoding="utf-8") + REGIONS
    s = loads_scenario(text, source=str(world_file))
    view.model.set_scenario(str(world_file) + "#drop", s, s.params())
    assert len(view.dropoff_items) == 2 * len(s.dropoffs)  # a patch and an edge per region
    patch, edge = view.dropoff_items[0], view.dropoff_items[1]
    assert tuple(patch.opts["color"]) == DROPOFF_FILL
    ring = dropoff_outline(s.dropoffs[0])
    np.testing.assert_allclose(edge.pos[0::2, :2], ring[:-1], atol=1e-5)
    view.top_view()
    after = pixels(view.render_image())
    assert _dark(after) > _dark(before) + 500  # the patches are on screen
    assert _yellow(after) > _yellow(before) + 50  # and their edges
    # a world without drop-offs again: the items are gone
    plain = loads_scenario(world_file.read_text(encoding="utf-8"), source=str(world_file))
    view.model.set_scenario(str(world_file), plain, plain.params())
    assert view.dropoff_items == []
