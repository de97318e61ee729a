"""The 3D view rendered by Mesa's software OpenGL under Xvfb."""

from __future__ import annotations

import numpy as np
import pytest
from glview import pixels

from wcnav_app.models import Telemetry
from wcnav_app.view3d import MAX_CLOUD_POINTS, QtView3D, gl_available


def test_opengl_is_available_under_xvfb(qapp) -> None:
    assert gl_available()


def test_the_scene_renders(view: QtView3D) -> None:
    px = pixels(view.render_image())
    assert px.shape[0] > 100 and px.shape[1] > 100
    colours = np.unique(px.reshape(-1, 3) // 8, axis=0)
    assert len(colours) > 20  # grid, obstacles, chair, zone: not a blank picture
    # the chair is drawn in blue: some pixels are clearly blue
    blue = (px[..., 2].astype(int) - px[..., 0].astype(int) > 60).sum()
    assert blue > 200


def test_obstacles_and_the_field_of_view_are_items(view: QtView3D) -> None:
    assert len(view.obstacle_items) == 2 + 1  # two solids and the room's walls
    fov = view.fov.pos
    assert fov is not None and len(fov) == 24  # 4 near edges, 4 far edges, 4 rays: 12 segments
    assert view.zone.visible()


def test_a_large_cloud_is_decimated_and_drawn(view: QtView3D) -> None:
    before = pixels(view.render_image())
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(-1, 3, 95_000), rng.uniform(-2, 2, 95_000), rng.uniform(0, 2, 95_000)])
    view.set_cloud(pts)
    assert 0 < view.cloud_points <= MAX_CLOUD_POINTS
    after = pixels(view.render_image())
    assert (np.abs(after.astype(int) - before.astype(int)).sum(axis=2) > 30).sum() > 1000
    view.set_cloud(None)
    assert view.cloud_points == 0


def test_top_view_and_follow_chair(view: QtView3D) -> None:
    view.top_view()
    assert view.view.opts["elevation"] == 90
    view.follow_box.setChecked(True)
    view.model.set_telemetry(Telemetry(t=1.0, x=1.0, y=0.5, heading=0.3, v_left=0.4, v_right=0.4))
    c = view.view.opts["center"]
    assert (c.x(), c.y()) == pytest.approx((1.0, 0.5))
    assert view.view.opts["azimuth"] == pytest.approx(np.degrees(0.3) + 180.0)
    assert "0.40 m/s" in view.info.text()  # the zone is drawn at the current speed
    assert "unseen: < 0.5 m" in view.info.text()  # and what the mount cannot see is spelled out


def test_the_zone_grows_with_speed(view: QtView3D) -> None:
    view.model.set_telemetry(Telemetry(x=0.0, y=0.0, heading=0.0, v_left=0.0, v_right=0.0))
    slow = np.ptp(view.zone.opts["meshdata"].vertexes()[:, 0])
    view.model.set_telemetry(Telemetry(x=0.0, y=0.0, heading=0.0, v_left=1.0, v_right=1.0))
    fast = np.ptp(view.zone.opts["meshdata"].vertexes()[:, 0])
    assert fast > slow
