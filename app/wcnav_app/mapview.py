"""The top-down map: room, obstacles, drop-offs (dark patches with a yellow edge), start, target, the previewed
path coloured by mode, the planned route (dashed teal), the chair.

A left click on the map sets the target (the model validates and broadcasts it). Obstacles that are
entirely above the chair body are drawn dashed: the chair may pass under them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, Qt, Signal
from PySide6.QtGui import QPolygonF
from PySide6.QtWidgets import QGraphicsPolygonItem, QWidget

from wcnav_core.config import Params

from .models import Preview, SessionModel, Telemetry
from .scene import (
    DROPOFF_EDGE,
    DROPOFF_FILL,
    MODE_COLORS,
    ROUTE_COLOR,
    body_corners,
    dropoff_outline,
    grid_extent,
    obstacle_footprint,
    obstacle_z_range,
    path_segments_by_mode,
    route_points,
)


def _pen(rgba: tuple[float, float, float, float], width: float = 2.0, style: Qt.PenStyle = Qt.PenStyle.SolidLine) -> Any:
    return pg.mkPen(tuple(int(255 * c) for c in rgba), width=width, style=style)


class QtMapView(pg.PlotWidget):
    """2D map of the world frame (x right, y up, metres)."""

    targetClicked = Signal(float, float)
    startPicked = Signal(float, float, float)  # x, y [m], heading [rad]: a press where, a drag for the heading

    def __init__(self, model: SessionModel, parent: QWidget | None = None, *, clickable: bool = True) -> None:
        super().__init__(parent, background="w")
        self.model = model
        self.clickable = clickable  # the operator screen's map only shows (its targets are the place tiles)
        self.start_mode = False  # the next press and drag on the map set the start pose (the caregiver's)
        self._start_press: tuple[float, float] | None = None
        self.setObjectName("map")
        pi = self.getPlotItem()
        pi.setAspectLocked(True)
        pi.showGrid(x=True, y=True, alpha=0.25)
        pi.setLabel("bottom", "x", units="m")
        pi.setLabel("left", "y", units="m")
        pi.setMenuEnabled(False)
        self.room_item = pg.PlotDataItem(pen=_pen((0.2, 0.2, 0.2, 1.0), 3))
        self.addItem(self.room_item)
        self.obstacle_items: list[QGraphicsPolygonItem] = []
        self.dropoff_items: list[QGraphicsPolygonItem] = []  # one per scenario [[dropoffs]] region
        self.path_items = {m: pg.PlotDataItem(pen=_pen(c, 3), connect="finite") for m, c in MODE_COLORS.items()}
        for item in self.path_items.values():
            self.addItem(item)
        # the last route the planner made (SimResult.route): dashed, so it reads as a plan, not as driven path
        self.route_item = pg.PlotDataItem(pen=_pen(ROUTE_COLOR, 2.5, Qt.PenStyle.DashLine))
        self.addItem(self.route_item)
        self.chair_item = pg.PlotDataItem(pen=_pen((0.1, 0.3, 0.8, 1.0), 2), fillLevel=None)
        self.addItem(self.chair_item)
        self.start_item = pg.ScatterPlotItem(symbol="s", size=10, brush=pg.mkBrush(40, 90, 220), pen=None)
        self.target_item = pg.ScatterPlotItem(symbol="+", size=18, pen=pg.mkPen(200, 0, 160, width=3), brush=None)
        self.tolerance_item = pg.PlotDataItem(pen=pg.mkPen(200, 0, 160, width=1, style=Qt.PenStyle.DashLine))
        for item in (self.start_item, self.target_item, self.tolerance_item):
            self.addItem(item)
        # the user's places: a marker and the name beside it
        self.places_item = pg.ScatterPlotItem(symbol="o", size=11, brush=pg.mkBrush(255, 170, 0), pen=pg.mkPen(90, 60, 0))
        self.addItem(self.places_item)
        self.place_labels: list[pg.TextItem] = []
        # the floor plan's occupied cells, under everything else
        self.plan_item = pg.ImageItem()
        self.plan_item.setZValue(-10)
        self.addItem(self.plan_item)
        self.scene().sigMouseClicked.connect(self._on_click)
        self.viewport().installEventFilter(self)
        model.scenarioChanged.connect(self._on_scenario)
        model.targetChanged.connect(self._on_target)
        model.previewChanged.connect(self._on_preview)
        model.previewStarted.connect(self.clear_route)
        model.paramsChanged.connect(lambda _p: self._redraw_obstacles())
        model.scrubChanged.connect(self._on_scrub)
        model.telemetryChanged.connect(self._on_telemetry)
        model.placesChanged.connect(self._on_places)
        model.floorPlanChanged.connect(self._on_floor_plan)
        self._on_scenario(model.scenario)
        self._on_places(model.places)

    # --- interaction ------------------------------------------------------------------------
    def view_to_widget(self, x: float, y: float) -> QPointF:
        """Widget pixel position of world point (x, y) [m] (for tests and the click handler's inverse)."""
        vb = self.getPlotItem().getViewBox()
        scene_pt = vb.mapViewToScene(QPointF(x, y))
        return self.mapFromScene(scene_pt).toPointF()

    def _world_at(self, pos: Any) -> tuple[float, float]:
        p = self.getPlotItem().getViewBox().mapSceneToView(self.mapToScene(pos.toPoint()))
        return float(p.x()), float(p.y())

    def eventFilter(self, obj: Any, event: Any) -> bool:
        """In start mode: press where the chair stands, drag the way it faces, release (no pan, no target)."""
        from PySide6.QtCore import QEvent

        if not self.start_mode or obj is not self.viewport():
            return False
        t = event.type()
        if t == QEvent.Type.MouseButtonPress and event.button() == Qt.MouseButton.LeftButton:
            self._start_press = self._world_at(event.position())
            return True
        if t == QEvent.Type.MouseMove and self._start_press is not None:
            x, y = self._start_press
            ex, ey = self._world_at(event.position())
            if np.hypot(ex - x, ey - y) > 0.05:
                self._draw_chair(x, y, float(np.arctan2(ey - y, ex - x)))
            return True
        if t == QEvent.Type.MouseButtonRelease and self._start_press is not None:
            x, y = self._start_press
            ex, ey = self._world_at(event.position())
            self._start_press = None
            self.start_mode = False
            # a plain click keeps the heading the start had; a drag gives the new one
            heading = float(np.arctan2(ey - y, ex - x)) if np.hypot(ex - x, ey - y) > 0.05 else \
                float(getattr(getattr(self.model.scenario, "start", None), "heading", 0.0))
            self.startPicked.emit(round(x, 2), round(y, 2), heading)
            return True
        return False

    def _on_click(self, ev: Any) -> None:
        if not self.clickable or self.start_mode or ev.button() != Qt.MouseButton.LeftButton:
            return
        vb = self.getPlotItem().getViewBox()
        pos = ev.scenePos()
        if not vb.sceneBoundingRect().contains(pos):
            return
        p = vb.mapSceneToView(pos)
        x, y = round(float(p.x()), 2), round(float(p.y()), 2)
        self.targetClicked.emit(x, y)
        self.model.set_target(x, y)

    # --- model handlers ---------------------------------------------------------------------
    def _on_scenario(self, scenario: Any) -> None:
        room = getattr(scenario, "room", None) if scenario is not None else None
        if room is not None:
            x0, y0, x1, y1 = (float(v) for v in room.bounds)
            self.room_item.setData([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0])
        else:
            self.room_item.setData([], [])
        if scenario is not None:
            self.start_item.setData([float(scenario.start.x)], [float(scenario.start.y)])
            self._draw_chair(float(scenario.start.x), float(scenario.start.y), float(scenario.start.heading))
        else:
            self.start_item.setData([], [])
            self.chair_item.setData([], [])
        self._redraw_obstacles()
        self._redraw_dropoffs()
        for item in self.path_items.values():
            item.setData([], [])
        self.clear_route()
        x0, y0, x1, y1 = grid_extent(scenario)
        self.getPlotItem().getViewBox().setRange(xRange=(x0, x1), yRange=(y0, y1), padding=0.02)
        self._on_target(*self.model.target)

    def _redraw_obstacles(self, t: float = 0.0) -> None:
        scenario = self.model.scenario
        obstacles = list(getattr(scenario, "obstacles", []) or [])
        body_top = self.model.params.wheelchair.height
        while len(self.obstacle_items) < len(obstacles):
            item = QGraphicsPolygonItem()
            self.addItem(item)
            self.obstacle_items.append(item)
        for item, ob in zip(self.obstacle_items, obstacles):
            fp = obstacle_footprint(ob, t)
            above = obstacle_z_range(ob)[0] >= body_top  # the chair may pass under it
            item.setPolygon(QPolygonF([QPointF(float(px), float(py)) for px, py in fp]))
            pen = pg.mkPen(90, 90, 90, width=2, style=Qt.PenStyle.DashLine if above else Qt.PenStyle.SolidLine)
            pen.setCosmetic(True)
            item.setPen(pen)
            item.setBrush(pg.mkBrush(120, 120, 120, 40 if above else 140))
            item.setVisible(True)
        for item in self.obstacle_items[len(obstacles):]:
            item.setVisible(False)

    def _redraw_dropoffs(self) -> None:
        regions = list(getattr(self.model.scenario, "dropoffs", ()) or ())
        while len(self.dropoff_items) < len(regions):
            item = QGraphicsPolygonItem()
            item.setZValue(-1)  # under the path and the chair, which may be drawn over its edge
            self.addItem(item)
            self.dropoff_items.append(item)
        for item, d in zip(self.dropoff_items, regions):
            item.setPolygon(QPolygonF([QPointF(float(px), float(py)) for px, py in dropoff_outline(d)]))
            pen = _pen(DROPOFF_EDGE, 2.5)
            pen.setCosmetic(True)
            item.setPen(pen)
            item.setBrush(pg.mkBrush(tuple(int(255 * c) for c in DROPOFF_FILL)))
            item.setToolTip(d.describe() if hasattr(d, "describe") else "drop-off")
            item.setVisible(True)
        for item in self.dropoff_items[len(regions):]:
            item.setVisible(False)

    def clear_route(self) -> None:
        """No route drawn (a new preview began, or the world or the target changed: the old one is stale)."""
        self.route_item.setData([], [])

    def _on_target(self, x: float, y: float) -> None:
        self.clear_route()  # targetChanged comes only for a new target
        self.target_item.setData([x], [y])
        tol = float(getattr(getattr(self.model.scenario, "target", None), "tolerance_m", 0.15) or 0.15)
        a = np.linspace(0, 2 * np.pi, 40)
        self.tolerance_item.setData(x + tol * np.cos(a), y + tol * np.sin(a))

    def _on_preview(self, preview: Preview | None) -> None:
        route = route_points(preview.result.route) if preview is not None else route_points([])
        self.route_item.setData(route[:, 0], route[:, 1])
        if preview is None or not preview.result.samples:
            for item in self.path_items.values():
                item.setData([], [])
            return
        s = preview.result.samples
        xs = np.array([p.x for p in s])
        ys = np.array([p.y for p in s])
        segs = path_segments_by_mode(xs, ys, [p.mode for p in s])
        for mode, item in self.path_items.items():
            item.setData(*segs[mode])
        last = s[-1]
        self._draw_chair(last.x, last.y, last.heading_rad)

    def _on_scrub(self, sample: Any) -> None:
        if sample is not None:
            self._draw_chair(sample.x, sample.y, sample.heading_rad)
            if any(getattr(ob, "velocity", None) or getattr(ob, "waypoints", None) for ob in self._obstacles()):
                self._redraw_obstacles(sample.t)

    def _on_floor_plan(self, plan: Any) -> None:
        if plan is None:
            self.plan_item.clear()
            return
        # RGBA, x along the first axis (ImageItem's order): occupied dark, free clear, unknown faint
        occ, free = plan.occupied.T, plan.free.T
        rgba = np.zeros((*occ.shape, 4), np.uint8)
        rgba[occ] = (60, 60, 60, 200)
        rgba[~occ & ~free] = (150, 150, 150, 50)
        self.plan_item.setImage(rgba, autoLevels=False)
        x0, y0, x1, y1 = plan.bounds
        self.plan_item.setRect(x0, y0, x1 - x0, y1 - y0)

    def _on_places(self, places: list[Any]) -> None:
        self.places_item.setData([p.x for p in places], [p.y for p in places])
        for item in self.place_labels:
            self.removeItem(item)
        self.place_labels = []
        for p in places:
            label = pg.TextItem(p.name, color=(120, 70, 0), anchor=(0, 1))
            label.setPos(p.x + 0.05, p.y + 0.05)
            self.addItem(label)
            self.place_labels.append(label)

    def _on_telemetry(self, tel: Telemetry) -> None:
        self._draw_chair(tel.x, tel.y, tel.heading)

    def _obstacles(self) -> list[Any]:
        return list(getattr(self.model.scenario, "obstacles", []) or [])

    def _draw_chair(self, x: float, y: float, heading: float, params: Params | None = None) -> None:
        c = body_corners(params or self.model.params, x, y, heading)
        c = np.vstack([c, c[:1]])
        self.chair_item.setData(c[:, 0], c[:, 1])
