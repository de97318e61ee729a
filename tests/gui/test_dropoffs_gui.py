"""Drop-offs (issue 15) in the GUI: the shapes the views draw, the map's patches, and a preview that fell
names the drop-off and keeps Execute disabled."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wcnav_app.main import verdict_text
from wcnav_app.models import Preview
from wcnav_app.scene import dropoff_edge_lines, dropoff_outline, dropoff_patch, grid_extent
from wcnav_core.scenario import Dropoff, loads_scenario
from wcnav_core.sim.result import SimResult

WORLD = """
version = 1
name = "gui-dropoffs"
duration_s = 30
[start]
x = 0.0
y = 0.0
heading_deg = 0
[target]
x = 2.5
y = 0.0
[room]
bounds = [-1.5, -2.0, 3.5, 2.0]
[[dropoffs]]
kind = "box"
center = [1.5, 1.2]
size = [1.0, 1.6]
yaw_deg = 30
depth = 1.2
[[dropoffs]]
kind = "cylinder"
center = [1.2, -1.3]
radius = 0.3
depth = 0.15
"""


def test_the_outline_patch_and_edge_of_a_turned_box() -> None:
    d = Dropoff("box", (1.0, 2.0), 0.2, size=(2.0, 1.0), yaw_deg=90.0)
    ring = dropoff_outline(d)
    assert np.allclose(ring[0], ring[-1])
    # turned a quarter: 1 m along x, 2 m along y
    assert np.ptp(ring[:, 0]) == pytest.approx(1.0) and np.ptp(ring[:, 1]) == pytest.approx(2.0)
    v, f = dropoff_patch(d)
    assert v.shape == (5, 3) and f.shape == (4, 3) and np.all(v[:, 2] > 0.0)
    # the fan covers the region: its triangles' areas sum to the box's 2 m²
    a, b, c = v[f[:, 0], :2], v[f[:, 1], :2], v[f[:, 2], :2]
    area = 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    assert area.sum() == pytest.approx(2.0)
    seg = dropoff_edge_lines(d)
    assert seg.shape == (8, 3) and np.all(seg[:, 2] > v[0, 2])  # the edge above the patch


def test_a_round_region_and_the_drawn_extent() -> None:
    d = Dropoff("cylinder", (5.0, -4.0), 1.0, radius=0.5)
    ring = dropoff_outline(d, segments=64)
    assert np.allclose(np.hypot(ring[:, 0] - 5.0, ring[:, 1] + 4.0), 0.5)
    s = loads_scenario(
        '[start]\nx = 0.0\ny = 0.0\n[target]\nx = 1.0\ny = 0.0\n'
        '[[dropoffs]]\nkind = "cylinder"\ncenter = [5.0, -4.0]\nradius = 0.5\ndepth = 1.0\n'
    )
    _x0, y0, x1, _y1 = grid_extent(s)
    assert x1 >= 5.5 and y0 <= -4.5  # the region is in the picture, even with no room


def test_the_map_draws_each_region(window, tmp_path: Path) -> None:
    p = tmp_path / "drop.toml"
    p.write_text(WORLD, encoding="utf-8")
    assert window.load_scenario(str(p))
    items = [i for i in window.map.dropoff_items if i.isVisible()]
    assert len(items) == 2
    box = items[0].polygon().boundingRect()
    ring = dropoff_outline(window.model.scenario.dropoffs[0])
    assert box.left() == pytest.approx(ring[:, 0].min()) and box.top() == pytest.approx(ring[:, 1].min())
    assert items[0].brush().color().lightness() < 60  # a dark patch
    assert "1.2 m drop-off" in items[0].toolTip()
    # back to a world without drop-offs: none drawn
    p2 = tmp_path / "plain.toml"
    p2.write_text(WORLD[: WORLD.index("[[dropoffs]]")], encoding="utf-8")
    assert window.load_scenario(str(p2))
    assert not any(i.isVisible() for i in window.map.dropoff_items)


def test_a_preview_that_fell_names_the_drop_off_and_is_not_safe(window) -> None:
    s = loads_scenario(WORLD)
    reason = f"the body went over dropoffs[0], {s.dropoffs[0].describe()}, at t = 3.10 s"
    r = SimResult("gui-dropoffs", outcome="fell", reason=reason, time_s=3.1, collision_t=3.1)
    assert r.collided and r.fell and "fell" in r.to_json_dict()["outcome"]
    text = verdict_text(r)
    assert text.startswith("FELL over a drop-off") and "dropoffs[0]" in text and "1.2 m drop-off" in text
    m = window.model
    m.set_preview(Preview(r, m.fingerprint()))
    assert not m.preview.safe
    assert "FELL over a drop-off" in window.verdict.text() and "dropoffs[0]" in window.verdict.text()
    assert not window.execute_btn.isEnabled()
    assert math.isclose(r.collision_t, 3.1)


NO_WAY = """
version = 1
name = "gui-no-way"
duration_s = 30
[start]
x = 0.0
y = 0.0
heading_deg = 0
[target]
x = 5.0
y = 0.0
[room]
bounds = [-0.8, -1.5, 6.5, 1.5]
[[dropoffs]]
kind = "box"
center = [3.0, 0.0]
size = [1.0, 3.4]
depth = 1.0
"""


def test_a_preview_whose_only_way_crosses_a_drop_off_names_it_and_is_not_safe(qtbot, window, tmp_path: Path) -> None:
    # a real preview (the simulator, the product's controller): a 1 m drop from wall to wall between the chair
    # and the target; the chair stops short of it, and the verdict names the drop-off that cut the way
    p = tmp_path / "no-way.toml"
    p.write_text(NO_WAY, encoding="utf-8")
    assert window.load_scenario(str(p))
    window.start_preview()
    qtbot.waitUntil(lambda: window.model.preview is not None and window.preview_worker is None, timeout=120_000)
    r = window.model.preview.result
    assert r.outcome in ("no_route", "blocked") and not r.collided
    assert not window.model.preview.safe and not window.execute_btn.isEnabled()
    text = window.verdict.text()
    assert "drop-off" in text and "dropoffs[0]" in text and "a 1 m drop-off" in text, text
    assert 0.0 < r.dropoff_clearance_m < 1.0  # it came up to the edge and stopped short of it
