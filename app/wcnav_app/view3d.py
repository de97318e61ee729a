"""The 3D view (pyqtgraph.opengl): floor grid, obstacles, drop-offs (dark floor patches with a yellow edge), the chair, the DVZ zone, the path, the planned route,
the live cloud, and what the sensor mount sees and cannot see.

Shapes come from :mod:`wcnav_app.scene` (pure numpy); this module only owns GL items and updates each with
one ``setData``/``setMeshData`` call per tick. Orbit (left drag), pan (middle drag or shift+left) and zoom
(wheel) are pyqtgraph's; "Top view" and "Follow chair" set the camera.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pyqtgraph.opengl as gl
import shiboken6
from OpenGL import GL
from pyqtgraph.opengl.GLViewWidget import GLViewMixin
from PySide6.QtCore import Qt
from PySide6.QtGui import QImage, QMatrix4x4, QOffscreenSurface, QOpenGLContext, QPainter, QVector3D
from PySide6.QtOpenGL import QOpenGLWindow
from PySide6.QtWidgets import QCheckBox, QHBoxLayout, QLabel, QPushButton, QVBoxLayout, QWidget

from wcnav_core.config import Params

from .models import Preview, SessionModel, Telemetry
from .panels import fix_label_size
from .scene import (
    CLOUD_MAX_POINTS,
    DROPOFF_EDGE,
    DROPOFF_FILL,
    MODE_COLORS,
    ROUTE_COLOR,
    blind_floor_polygon,
    chair_mesh,
    cloud_for_view,
    dropoff_edge_lines,
    dropoff_patch,
    dvz_zone,
    ellipsoid_mesh,
    frustum_lines,
    grid_extent,
    mount_coverage,
    obstacle_mesh,
    obstacle_z_range,
    route_points,
    segment_colors,
)

MAX_CLOUD_POINTS = CLOUD_MAX_POINTS
ZONE_SPEED_STEP = 0.01  # [m/s] the drawn zone is rebuilt when the speed changes by this much (1 cm of c_x at most)
ROUTE_Z_M = 0.05  # the route floats just above the driven path (0.02 m) so the two never z-fight


class GLViewWindow(GLViewMixin, QOpenGLWindow):
    """pyqtgraph's 3D view as a native OpenGL window, embedded with ``QWidget.createWindowContainer``.

    Why not ``GLViewWidget`` (a QOpenGLWidget): one QOpenGLWidget makes Qt compose the *whole* main window
    through OpenGL at every frame; with Mesa's software rasteriser that costs far more than the 3D scene
    itself. A native child window swaps only its own pixels and leaves the other widgets alone.
    """

    def devicePixelRatioF(self) -> float:  # the mixin asks a QWidget's question
        return float(self.devicePixelRatio())


def gl_available() -> bool:
    """True when this platform can show OpenGL widgets: not Qt's offscreen or minimal platforms (they may make
    a context, but QOpenGLWidget does not render there), and only where a context can be made current."""
    from PySide6.QtGui import QGuiApplication

    if QGuiApplication.platformName() in ("offscreen", "minimal", "vnc", "linuxfb"):
        return False

    ctx = QOpenGLContext()
    surf = QOffscreenSurface()
    try:
        if not ctx.create():
            return False
        surf.create()
        ok = bool(ctx.makeCurrent(surf))
        if ok:
            ctx.doneCurrent()
        return ok
    except Exception:
        return False
    finally:
        # delete now: left to the garbage collector they outlive the application and crash its teardown
        surf.destroy()
        shiboken6.delete(ctx)
        shiboken6.delete(surf)


class QtView3D(QWidget):
    """3D scene view with camera presets; takes the session model and subscribes to it."""

    def __init__(self, model: SessionModel, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.model = model
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        bar = QHBoxLayout()
        self.top_btn = QPushButton("Top view")
        self.top_btn.clicked.connect(self.top_view)
        self.follow_box = QCheckBox("Follow chair")
        self.fov_box = QCheckBox("Sensor view")
        self.fov_box.setChecked(True)
        self.fov_box.setToolTip("Show the field of view, the 0.5 m blind zone and the floor the mount cannot see")
        self.fov_box.toggled.connect(self._on_fov_toggled)
        for w in (self.top_btn, self.follow_box, self.fov_box):
            bar.addWidget(w)
        bar.addStretch(1)
        self.info = QLabel()
        self.info.setStyleSheet("color: gray;")
        bar.addWidget(self.info)
        lay.addLayout(bar)
        self.view = GLViewWindow()
        self.view.setObjectName("view3d")
        self.view.setBackgroundColor((245, 245, 248))
        self.container = QWidget.createWindowContainer(self.view, self)
        self.container.setObjectName("view3d_container")
        self.container.setMinimumSize(200, 150)
        self.container.setFocusPolicy(Qt.FocusPolicy.ClickFocus)
        lay.addWidget(self.container, 1)

        self.grid = gl.GLGridItem(color=(120, 120, 120, 120))
        self.view.addItem(self.grid)
        self.obstacle_items: list[gl.GLMeshItem] = []
        self.dropoff_items: list[Any] = []  # per region: its dark patch, then its edge lines
        # flat colours with dark edges: software GL has no nice lighting, and flat reads better at a glance
        self.chair = gl.GLMeshItem(color=(0.25, 0.45, 0.9, 1.0), smooth=False, shader=None, drawEdges=True,
                                   edgeColor=(0.05, 0.1, 0.35, 1.0), glOptions="opaque")
        # one translucent layer: cull the far side of the zone so the chair inside keeps its colour
        zone_gl = {GL.GL_DEPTH_TEST: True, GL.GL_BLEND: True, GL.GL_CULL_FACE: True,
                   "glBlendFunc": (GL.GL_SRC_ALPHA, GL.GL_ONE_MINUS_SRC_ALPHA), "glDepthMask": (GL.GL_FALSE,)}
        self.zone = gl.GLMeshItem(color=(1.0, 0.6, 0.1, 0.22), smooth=False, shader=None, glOptions=zone_gl)
        # lines blend "translucent": pyqtgraph's default "additive" turns them white on a light background
        self.path = gl.GLLinePlotItem(width=3, antialias=True, mode="line_strip", glOptions="translucent")
        # the planner's last route (SimResult.route): one colour of its own (GL lines have no dash pattern)
        self.route = gl.GLLinePlotItem(width=2.5, antialias=True, mode="line_strip", color=ROUTE_COLOR,
                                       glOptions="translucent")
        self.cloud = gl.GLScatterPlotItem(size=3.0, pxMode=True, glOptions="opaque")  # additive blending washes out on a light background
        self.fov = gl.GLLinePlotItem(width=1.5, mode="lines", color=(0.45, 0.1, 0.6, 0.9), glOptions="translucent")
        self.blind = gl.GLMeshItem(color=(0.9, 0.1, 0.1, 0.25), glOptions="translucent", shader=None)
        for item in (self.chair, self.zone, self.path, self.route, self.cloud, self.fov, self.blind):
            self.view.addItem(item)
        self.pose = (0.0, 0.0, 0.0)
        self.speed = 0.0
        self.cloud_points = 0
        # The chair, its zone, the field of view and the blind floor patch are built once in the chair's
        # frame and moved with the item's transform: a new pose re-uploads no vertices, only a matrix.
        self._shapes_params: Params | None = None
        self._zone_key: float | None = None
        self._coverage = ""

        self._disposed = False
        self._links = [(model.scenarioChanged, self._on_scenario), (model.paramsChanged, self._on_params),
                       (model.previewChanged, self._on_preview), (model.previewStarted, self.clear_route),
                       (model.targetChanged, self._on_target), (model.scrubChanged, self._on_scrub),
                       (model.telemetryChanged, self._on_telemetry)]
        for signal, slot in self._links:
            signal.connect(slot)
        self._on_scenario(model.scenario)

    def dispose(self) -> None:
        """Delete the native 3D window now and stop listening to the model.

        Qt crashes at exit when a window container is deleted later together with its top-level window
        (``deleteLater``), so the owner calls this when it closes."""
        if self._disposed:
            return
        self._disposed = True
        for signal, slot in self._links:
            try:
                signal.disconnect(slot)
            except (RuntimeError, TypeError):
                pass
        shiboken6.delete(self.container)

    def closeEvent(self, event: Any) -> None:
        if self.isWindow():  # standalone (tests, benchmarks); inside the main window, MainWindow disposes it
            self.dispose()
        super().closeEvent(event)

    # --- camera -----------------------------------------------------------------------------
    def top_view(self) -> None:
        x0, y0, x1, y1 = grid_extent(self.model.scenario)
        self.follow_box.setChecked(False)
        self.view.setCameraPosition(pos=QVector3D((x0 + x1) / 2, (y0 + y1) / 2, 0.0),
                                    distance=1.3 * max(x1 - x0, y1 - y0), elevation=90, azimuth=-90)

    def perspective_view(self) -> None:
        x0, y0, x1, y1 = grid_extent(self.model.scenario)
        self.view.setCameraPosition(pos=QVector3D((x0 + x1) / 2, (y0 + y1) / 2, 0.0),
                                    distance=1.3 * max(x1 - x0, y1 - y0), elevation=40, azimuth=-110)

    def _follow(self) -> None:
        if self.follow_box.isChecked():
            x, y, h = self.pose
            self.view.setCameraPosition(pos=QVector3D(x, y, 0.6), distance=6.0, elevation=30,
                                        azimuth=math.degrees(h) + 180.0)

    # --- scene ------------------------------------------------------------------------------
    def _on_scenario(self, scenario: Any) -> None:
        x0, y0, x1, y1 = grid_extent(scenario)
        self.grid.setSize(x=x1 - x0, y=y1 - y0)
        self.grid.resetTransform()
        self.grid.translate((x0 + x1) / 2, (y0 + y1) / 2, 0.0)
        self.grid.setSpacing(0.5, 0.5)
        for item in self.obstacle_items:
            self.view.removeItem(item)
        self.obstacle_items = []
        body_top = self.model.params.wheelchair.height
        for ob in list(getattr(scenario, "obstacles", []) or []):
            v, f = obstacle_mesh(ob, 0.0)
            above = obstacle_z_range(ob)[0] >= body_top
            color = (0.62, 0.62, 0.66, 0.5) if above else (0.55, 0.55, 0.6, 1.0)
            item = gl.GLMeshItem(vertexes=v, faces=f, color=color, shader=None, smooth=False, drawEdges=True,
                                 edgeColor=(0.2, 0.2, 0.25, 1.0), glOptions="translucent" if above else "opaque")
            self.view.addItem(item)
            self.obstacle_items.append(item)
        for item in self.dropoff_items:
            self.view.removeItem(item)
        self.dropoff_items = []
        for d in list(getattr(scenario, "dropoffs", ()) or ()):
            v, f = dropoff_patch(d)
            patch = gl.GLMeshItem(vertexes=v, faces=f, color=DROPOFF_FILL, shader=None, smooth=False,
                                  glOptions="translucent")
            edge = gl.GLLinePlotItem(pos=dropoff_edge_lines(d), mode="lines", width=3, color=DROPOFF_EDGE,
                                     glOptions="translucent")
            for item in (patch, edge):
                self.view.addItem(item)
                self.dropoff_items.append(item)
        room = getattr(scenario, "room", None) if scenario is not None else None
        if room is not None:  # walls as outlines: solid walls would hide the room from most viewpoints
            item = gl.GLLinePlotItem(pos=_walls_outline(room), mode="lines", width=2, color=(0.3, 0.3, 0.35, 1.0),
                                     glOptions="translucent")
            self.view.addItem(item)
            self.obstacle_items.append(item)
        if scenario is not None:
            self.pose = (float(scenario.start.x), float(scenario.start.y), float(scenario.start.heading))
        self.path.setData(pos=np.zeros((0, 3)))
        self.clear_route()
        self.set_cloud(None)
        self.perspective_view()
        self._draw_chair()

    def _on_params(self, _params: Params) -> None:
        self._draw_chair()

    def _on_fov_toggled(self, on: bool) -> None:
        self.fov.setVisible(on)
        self.blind.setVisible(on)

    def clear_route(self) -> None:
        """No route drawn (a new preview began, or the world or the target changed: the old one is stale)."""
        if not self._disposed:
            self.route.setData(pos=np.zeros((0, 3), dtype=np.float32))

    def _on_target(self, _x: float, _y: float) -> None:
        self.clear_route()

    def _on_preview(self, preview: Preview | None) -> None:
        self.route.setData(pos=route_points(preview.result.route if preview is not None else [], ROUTE_Z_M))
        if preview is None or not preview.result.samples:
            self.path.setData(pos=np.zeros((0, 3)))
            return
        s = preview.result.samples
        pos = np.array([[p.x, p.y, 0.02] for p in s], dtype=np.float32)
        self.path.setData(pos=pos, color=segment_colors([p.mode for p in s]))

    def _on_scrub(self, sample: Any) -> None:
        if sample is None:
            return
        self.pose = (sample.x, sample.y, sample.heading_rad)
        self.speed = 0.5 * (sample.v_left + sample.v_right)
        self._move_obstacles(sample.t)
        self._draw_chair()

    def _on_telemetry(self, tel: Telemetry) -> None:
        self.pose = (tel.x, tel.y, tel.heading)
        self.speed = 0.5 * (tel.v_left + tel.v_right)
        self._move_obstacles(tel.t)
        self._draw_chair()

    def _move_obstacles(self, t: float) -> None:
        obstacles = list(getattr(self.model.scenario, "obstacles", []) or [])
        for item, ob in zip(self.obstacle_items, obstacles):
            if getattr(ob, "velocity", None) or getattr(ob, "waypoints", None):
                v, f = obstacle_mesh(ob, t)
                item.setMeshData(vertexes=v, faces=f)

    def _draw_chair(self) -> None:
        params = self.model.params
        if params is not self._shapes_params:
            self._build_chair_shapes(params)
        zone_key = round(abs(self.speed) / ZONE_SPEED_STEP) * ZONE_SPEED_STEP
        if zone_key != self._zone_key:
            self._zone_key = zone_key
            try:
                e, top = dvz_zone(params, 0.0, 0.0, 0.0, zone_key)
                ev, ef = ellipsoid_mesh(e, z_clip=(0.0, top))
                self.zone.setMeshData(vertexes=ev, faces=ef)
                self.zone.setVisible(True)
            except Exception:  # the zone cannot be resolved for these parameters: draw none (the controller says why)
                self.zone.setVisible(False)
        x, y, h = self.pose
        c, s = math.cos(h), math.sin(h)
        at_pose = QMatrix4x4(c, -s, 0.0, x, s, c, 0.0, y, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
        for item in (self.chair, self.zone, self.fov, self.blind):
            item.setTransform(at_pose)
        text = self._info_text(self.speed)
        if text != self.info.text():
            self.info.setText(text)
        self._follow()

    def _build_chair_shapes(self, params: Params) -> None:
        """The chair-frame shapes for these parameters (a new profile or a parameter edit rebuilds them)."""
        self._shapes_params = params
        self._zone_key = None
        v, f = chair_mesh(params, 0.0, 0.0, 0.0)
        self.chair.setMeshData(vertexes=v, faces=f)
        self.fov.setData(pos=frustum_lines(params, 0.0, 0.0, 0.0))
        bv = blind_floor_polygon(params, 0.0, 0.0, 0.0)
        self.blind.setMeshData(vertexes=bv, faces=np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32))
        self._coverage = self._coverage_text(params)
        # the speed in the text changes at every frame: a label of fixed size then changes no layout
        fix_label_size(self.info, self._info_text(-8.88))

    def _info_text(self, speed: float) -> str:
        return f"V = {speed:.2f} m/s   {self._coverage}"

    @staticmethod
    def _coverage_text(params: Params) -> str:
        """What the mount cannot see, in words (the red floor patch and the frustum show it in 3D)."""
        cov = mount_coverage(params)
        return (f"unseen: < {cov.blind_range:.1f} m from the sensor, floor < {cov.floor_near:.2f} m ahead, "
                f"above {cov.height_at_max:.2f} m at {params.sensor.max_range:.0f} m")

    def set_cloud(self, points: np.ndarray | None, colors: np.ndarray | None = None) -> None:
        """Show a live cloud (N, 3) in the world frame, coloured by height, at most 30,000 points.

        ``colors`` (N, 4) float32, when given, are the points' colours already made (the execution child
        decimates and colours its clouds, ``runner.CloudFrame``): then this only uploads."""
        if self._disposed:
            return
        if points is None or len(points) == 0:
            self.cloud.setData(pos=np.zeros((0, 3), dtype=np.float32))
            self.cloud_points = 0
            return
        if colors is None or len(colors) != len(points) or len(points) > MAX_CLOUD_POINTS:
            points, colors = cloud_for_view(points, MAX_CLOUD_POINTS)
        self.cloud.setData(pos=points, color=colors)
        self.cloud_points = int(points.shape[0])

    def mode_legend(self) -> str:
        return "  ".join(f"{m}" for m in MODE_COLORS)

    def render_image(self) -> QImage:
        """The 3D scene as an opaque image (the native window is not part of ``QWidget.grab``; translucent
        items leave alpha < 1 in the framebuffer, which the screen ignores and an image must too)."""
        if self._disposed or not self.view.isExposed() or not self.view.isValid():
            return QImage()
        # draw the current scene into the back buffer and read it back (what the next swap would show)
        self.view.makeCurrent()
        self.view.paintGL()
        img = self.view.grabFramebuffer()
        self.view.doneCurrent()
        return img.convertToFormat(QImage.Format.Format_RGB32)


def grab_with_3d(window: QWidget, views: list[QtView3D]) -> QImage:
    """``window.grab()`` with the native 3D windows painted in where their containers are."""
    img = window.grab().toImage()
    painter = QPainter(img)
    try:
        for v in views:
            if not v.container.isVisible():
                continue
            top_left = v.container.mapTo(window, v.container.rect().topLeft())
            frame = v.render_image()
            dpr = img.devicePixelRatio() or 1.0
            painter.drawImage(top_left, frame.scaled(int(v.container.width() * dpr), int(v.container.height() * dpr)))
    finally:
        painter.end()
    return img


def _walls_outline(room: Any) -> np.ndarray:
    """Line segments (2K, 3) of the room's walls: floor and top rectangles and the four corners."""
    x0, y0, x1, y1 = (float(v) for v in room.bounds)
    h = float(getattr(room, "height", 2.5) or 2.5)
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    segs: list[tuple[float, float, float]] = []
    for k in range(4):
        (ax, ay), (bx, by) = corners[k], corners[(k + 1) % 4]
        segs += [(ax, ay, 0.0), (bx, by, 0.0), (ax, ay, h), (bx, by, h), (ax, ay, 0.0), (ax, ay, h)]
    return np.asarray(segs, dtype=np.float32)


def placeholder(text: str = "The 3D view needs OpenGL (run under a display or Xvfb).") -> QWidget:
    w = QLabel(text)
    w.setAlignment(Qt.AlignmentFlag.AlignCenter)
    w.setStyleSheet("color: gray;")
    return w
