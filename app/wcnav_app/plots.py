"""Wheel speeds V_R, V_L [m/s] and the intrusion I against time, with the two switching thresholds.

The preview's curves are drawn once; during execution the live curves grow in ring buffers and are
redrawn with one ``setData`` per item per tick. A vertical line follows the scrub slider.

During execution the time axis moves in steps of ``LIVE_X_STEP_S``, not at every redraw: a new range makes
pyqtgraph regenerate both plots' axes, which was half the cost of a redraw (7.6 -> 4.2 ms a redraw).
"""

from __future__ import annotations

import math

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QVBoxLayout, QWidget

from wcnav_core.config import Params
from wcnav_core.palette import INTRUSION_COLOR, V_LEFT_COLOR, V_RIGHT_COLOR, rgb255

from .models import Preview, SessionModel, Telemetry

LIVE_X_STEP_S = 10.0  # [s] the live time axis spans whole steps: it changes every 10 s of a run


class RingBuffer:
    """A fixed-capacity series of rows (memory stays flat over long executions)."""

    def __init__(self, capacity: int, width: int) -> None:
        self.data = np.full((capacity, width), np.nan)
        self.n = 0
        self.capacity = capacity

    def append(self, row: tuple[float, ...]) -> None:
        if self.n < self.capacity:
            self.data[self.n] = row
            self.n += 1
        else:
            self.data[:-1] = self.data[1:]
            self.data[-1] = row

    def view(self) -> np.ndarray:
        return self.data[: self.n]

    def clear(self) -> None:
        self.n = 0


class QtPlots(QWidget):
    LIVE_CAPACITY = 20 * 60 * 2  # 2 min of control ticks at 20 Hz

    def __init__(self, model: SessionModel, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.model = model
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.glw = pg.GraphicsLayoutWidget()
        self.glw.setBackground("w")
        lay.addWidget(self.glw)
        self.speed_plot = self.glw.addPlot(row=0, col=0)
        self.speed_plot.setLabel("left", "wheel speed", units="m/s")
        self.speed_plot.addLegend(offset=(5, 5))
        self.speed_plot.showGrid(x=True, y=True, alpha=0.25)
        self.vr = self.speed_plot.plot(pen=pg.mkPen(*rgb255(V_RIGHT_COLOR), width=2), name="V_R")
        self.vl = self.speed_plot.plot(pen=pg.mkPen(*rgb255(V_LEFT_COLOR), width=2), name="V_L")
        self.int_plot = self.glw.addPlot(row=1, col=0)
        self.int_plot.setLabel("left", "intrusion I")
        self.int_plot.setLabel("bottom", "t", units="s")
        self.int_plot.showGrid(x=True, y=True, alpha=0.25)
        self.int_plot.setXLink(self.speed_plot)
        for plot in (self.speed_plot, self.int_plot):  # keep m/s and plain I: no mm/s or x0.001 rescaling
            for side in ("left", "bottom"):
                plot.getAxis(side).enableAutoSIPrefix(False)
        self.intrusion = self.int_plot.plot(pen=pg.mkPen(*rgb255(INTRUSION_COLOR), width=2))
        self.th_up = pg.InfiniteLine(angle=0, pen=pg.mkPen(230, 120, 0, width=1, style=Qt.PenStyle.DashLine),
                                     label="I_FLC→DVZ", labelOpts={"position": 0.92, "color": (200, 100, 0)})
        self.th_down = pg.InfiniteLine(angle=0, pen=pg.mkPen(0, 150, 60, width=1, style=Qt.PenStyle.DashLine),
                                       label="I_DVZ→FLC", labelOpts={"position": 0.75, "color": (0, 120, 50)})
        self.int_plot.addItem(self.th_up)
        self.int_plot.addItem(self.th_down)
        self.cursors = [pg.InfiniteLine(angle=90, pen=pg.mkPen(80, 80, 80, width=1)) for _ in range(2)]
        self.speed_plot.addItem(self.cursors[0])
        self.int_plot.addItem(self.cursors[1])
        self.live = RingBuffer(self.LIVE_CAPACITY, 4)
        self._live_x: tuple[float, float] | None = None
        model.paramsChanged.connect(self._on_params)
        model.previewChanged.connect(self._on_preview)
        model.scrubChanged.connect(self._on_scrub)
        self._on_params(model.params)

    def _on_params(self, params: Params) -> None:
        self.th_up.setValue(params.dvz.i_flc_to_dvz)
        self.th_down.setValue(params.dvz.i_dvz_to_flc)

    def _on_preview(self, preview: Preview | None) -> None:
        if preview is None or not preview.result.samples:
            for c in (self.vr, self.vl, self.intrusion):
                c.setData([], [])
            return
        self.speed_plot.enableAutoRange(x=True)  # after an execution: the whole preview again
        s = preview.result.samples
        t = np.array([p.t for p in s])
        self.vr.setData(t, np.array([p.v_right for p in s]))
        self.vl.setData(t, np.array([p.v_left for p in s]))
        self.intrusion.setData(t, np.array([p.intrusion for p in s]))

    def _on_scrub(self, sample: object) -> None:
        if sample is not None:
            for c in self.cursors:
                c.setValue(float(sample.t))  # type: ignore[attr-defined]

    def start_live(self) -> None:
        self.live.clear()
        self._live_x = None
        self.speed_plot.enableAutoRange(x=False)  # redraw_live sets it (the intrusion plot is x-linked)

    def add_live(self, tel: Telemetry) -> None:
        self.live.append((tel.t, tel.v_right, tel.v_left, tel.intrusion))

    def redraw_live(self) -> None:
        d = self.live.view()
        if d.shape[0] == 0:
            return
        x_range = (LIVE_X_STEP_S * math.floor(d[0, 0] / LIVE_X_STEP_S),
                   LIVE_X_STEP_S * (math.floor(d[-1, 0] / LIVE_X_STEP_S) + 1))
        if x_range != self._live_x:
            self._live_x = x_range
            self.speed_plot.setXRange(*x_range, padding=0)
        self.vr.setData(d[:, 0], d[:, 1])
        self.vl.setData(d[:, 0], d[:, 2])
        self.intrusion.setData(d[:, 0], d[:, 3])
        for c in self.cursors:
            c.setValue(float(d[-1, 0]))
