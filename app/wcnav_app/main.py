"""The main window and ``gui_main`` (the ``wcnav gui`` command).

The window receives its session model (``MainWindow(model, ...)``); it builds the panels, the map, the 3D
view and the plots around it, and owns the two workers. Safety (DESIGN.md, "Safety rules"): Execute only
through ``SessionModel.execute_allowed``; Stop (button, Space, Esc) is always enabled and reaches the
execution loop before its next tick; closing the window stops the chair first; Stop and faults latch until
Re-arm.
"""

from __future__ import annotations

import gc
import html
import logging
import math
import sys
from pathlib import Path
from typing import Any

from PySide6.QtCore import QCoreApplication, QEvent, QObject, QSize, Qt, QTimer
from PySide6.QtGui import QAction, QCloseEvent, QIcon, QKeyEvent, QKeySequence
from PySide6.QtWidgets import (
    QAbstractSpinBox,
    QApplication,
    QComboBox,
    QDockWidget,
    QFileDialog,
    QHBoxLayout,
    QInputDialog,
    QLabel,
    QLineEdit,
    QMainWindow,
    QProgressBar,
    QPushButton,
    QScrollArea,
    QSizePolicy,
    QSlider,
    QSplitter,
    QStackedWidget,
    QVBoxLayout,
    QWidget,
)

from wcnav_core.config import ConfigError, Params, load_profile, save_profile
from wcnav_core.places import PlacesError, load_places, places_path_for, save_places
from wcnav_core.sensors.base import is_live_source

from .access import AccessSettings, hash_pin, pin_matches
from .mapview import QtMapView
from .models import IDLE, LATCHED, RUNNING, Preview, SessionModel, Telemetry, places_frame_for
from .operator import OperatorInputFilter, QtOperatorScreen
from .panels import (
    QtAccessPanel,
    QtParamsPanel,
    QtPlacesPanel,
    QtSourcesPanel,
    QtStartPanel,
    QtTargetPanel,
    fix_label_size,
    name_unnamed_controls,
)
from .plots import QtPlots
from .settings import AppSettings, config_dir
from .workers import ExecutionWorker, PreviewWorker, warm_up

log = logging.getLogger(__name__)
DEFAULT_SCENARIO = "paper-static"
RESOURCES = Path(__file__).resolve().parent / "resources"
GUI_HZ = 15.0  # how often the views take the latest execution frame (the 3D view's target rate)
PLOT_EVERY = 3  # the plots redraw every 3rd GUI frame (5 Hz): they get every tick, but need no video rate


def prepare_application() -> None:
    """What must be set before the QApplication exists: pyqtgraph's GL items cache their shader programs,
    so every 3D view must share one OpenGL context group (else a second view's draw fails)."""
    QCoreApplication.setAttribute(Qt.ApplicationAttribute.AA_ShareOpenGLContexts)


def app_icon() -> QIcon:
    icon = QIcon()
    for name in ("wcnav.svg", "wcnav.png"):
        p = RESOURCES / name
        if p.exists():
            icon.addFile(str(p))
    return icon


def builtin_scenarios() -> dict[str, str]:
    try:
        from wcnav_core.scenario import builtin_scenarios as _builtin

        return dict(_builtin())
    except Exception as e:  # the GUI still starts without the scenario library (no world then)
        log.warning("no built-in scenarios: %s", e)
        return {}


def load_world(source: str) -> Any:
    """A scenario by built-in name or path; raises ConfigError-like errors with one line."""
    from wcnav_core.scenario import load_scenario

    return load_scenario(source)


def verdict_text(result: Any) -> str:
    """The verdict line of a preview. A preview with no route says so first, in plain words: the chair
    would not move, and Execute stays disabled (``Preview.safe`` needs "reached"); a preview that fell names
    the drop-off it went over, any other one the drop-off it came nearest (the way it cut, when no route)."""
    if result.outcome == "no_route":
        # in a world with drop-offs, the one the chair stopped short of is named: the way it cut
        drop = (f" It came within {result.dropoff_clearance_m:.2f} m of a drop-off ({result.nearest_dropoff})."
                if result.dropoff_clearance_m is not None else "")
        return (f"No route to the target: the planner finds no way there ({result.scenario}, "
                f"stopped after {result.time_s:.1f} s).{drop} Move the target or change the world, then preview again.")
    if result.outcome == "fell":
        return f"FELL over a drop-off: {result.reason} ({result.scenario}). Execute stays disabled."
    return str(result.verdict())


def blind_drive_reason(sensor: str, drive: str) -> str:
    """Why this sensor/drive pair may only run with the chair on blocks ('' when it may run): a real drive
    with a sensor that does not see the real room (DESIGN.md, ``wcnav run --bench-test``)."""
    real_drive = drive.partition(":")[0] in ("bridge", "whill")
    live_sensor = is_live_source(sensor)  # a live Kinect or RealSense (not a camera's recording)
    if real_drive and not live_sensor:
        return (f"the real drive ({drive}) with a sensor that does not see the room ({sensor}) "
                "needs the chair on blocks: tick 'bench test'")
    return ""


class StopKeyFilter(QObject):
    """Space and Esc stop the chair from anywhere in the application.

    While executing, both keys are swallowed so a focused widget cannot eat them; otherwise Space still
    types into text fields (and only Esc stops), so editing a parameter never latches the chair.
    """

    def __init__(self, window: MainWindow) -> None:
        super().__init__(window)
        self.window = window

    def eventFilter(self, obj: QObject, event: QEvent) -> bool:
        # Key events reach a QWindow first and then the focused widget: act on the widget delivery only,
        # where we know whether the user is typing into a field.
        if event.type() == QEvent.Type.KeyPress and isinstance(event, QKeyEvent) and self._is_target(obj):
            if self.window.operator_mode:  # the operator screen's own filter: every key stops while moving
                return False
            key = event.key()
            if key in (Qt.Key.Key_Space, Qt.Key.Key_Escape):
                running = self.window.model.state == RUNNING
                if running or key == Qt.Key.Key_Escape or not _is_text_entry(obj):
                    if not event.isAutoRepeat():
                        self.window.stop("Stop pressed (key)")
                    return True
        return False


    @staticmethod
    def _is_target(obj: QObject) -> bool:
        if isinstance(obj, QWidget):
            return True
        # the 3D view is a native window of its own (not a widget): its keys come to it directly
        from .view3d import GLViewWindow

        return isinstance(obj, GLViewWindow)


def _is_text_entry(w: QObject | None) -> bool:
    while w is not None:
        if isinstance(w, (QLineEdit, QAbstractSpinBox)) or (isinstance(w, QComboBox) and w.isEditable()):
            return True
        w = w.parent()
    return False


class MainWindow(QMainWindow):
    def __init__(self, model: SessionModel, *, settings_dir: Path | None = None, with_3d: bool | None = None,
                 scenarios: dict[str, str] | None = None, realtime: float = 1.0, seed: int = 0,
                 access: AccessSettings | None = None) -> None:
        super().__init__()
        self.model = model
        self.settings_dir = settings_dir
        self.realtime = realtime
        self.seed = seed
        self.base_params = model.params  # the profile (or defaults) under the scenario's overrides
        self.preview_worker: PreviewWorker | None = None
        self.exec_worker: ExecutionWorker | None = None
        self.persist = True  # save the settings on close (not for --screenshot runs)
        self._frames = 0
        self.operator_mode = False
        self.lock_pin = ""  # salt$sha256 of the caregiver's PIN ('' none)
        self._pending_preview = False  # the operator chose another place while a preview ran
        self.setWindowTitle("wcnav — wheelchair navigation")
        self.setWindowIcon(app_icon())
        self.resize(QSize(1500, 950))

        # --- centre: map | 3D view, plots below, run controls at the bottom ---
        self.map = QtMapView(model)
        self.view3d: Any = None
        if with_3d is None:
            from .view3d import gl_available

            with_3d = gl_available()
        if with_3d:
            from .view3d import QtView3D

            self.view3d = QtView3D(model)
            right: QWidget = self.view3d
        else:
            from .view3d import placeholder

            right = placeholder()
        self.plots = QtPlots(model)
        top = QSplitter(Qt.Orientation.Horizontal)
        top.addWidget(self.map)
        top.addWidget(right)
        top.setSizes([600, 800])
        centre = QSplitter(Qt.Orientation.Vertical)
        centre.addWidget(top)
        centre.addWidget(self.plots)
        centre.setSizes([620, 280])
        holder = QWidget()
        v = QVBoxLayout(holder)
        v.setContentsMargins(4, 4, 4, 4)
        v.addWidget(centre, 1)
        v.addLayout(self._build_controls())
        # the operator's screen: another view over the same model, in the same window (the caregiver's lock
        # switches to it); its own map or 3D view, since a widget has one parent
        self.operator_view: Any = None
        if with_3d:
            from .view3d import QtView3D

            self.operator_view = QtView3D(model)
            self.operator_view.follow_box.setChecked(True)
            for w in (self.operator_view.top_btn, self.operator_view.follow_box, self.operator_view.fov_box,
                      self.operator_view.info):
                w.hide()  # small controls have no place on the operator's screen
            # a view only: it never takes the focus, so the switch's keys always reach the screen
            self.operator_view.container.setFocusPolicy(Qt.FocusPolicy.NoFocus)
            self.operator_view.container.setAccessibleName("3D view of the way")
            op_view: QWidget = self.operator_view
        else:
            op_view = QtMapView(model, clickable=False)
            op_view.setObjectName("operator_map")
            op_view.setAccessibleName("Map of the way")
            op_view.setFocusPolicy(Qt.FocusPolicy.NoFocus)
            op_view.viewport().setFocusPolicy(Qt.FocusPolicy.NoFocus)  # shows only: nothing to focus
        self.operator = QtOperatorScreen(model, access, view=op_view)
        self.operator.placeChosen.connect(self.operator_choose)
        self.operator.goRequested.connect(self.execute)
        self.operator.stopRequested.connect(self.stop)
        self.operator.resumeRequested.connect(self.operator_resume)
        self.operator.unlockRequested.connect(self.unlock)
        # its large tiles must not make the caregiver's window larger (it has the whole screen when shown)
        self.operator.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Ignored)
        self.stack = QStackedWidget()
        self.stack.addWidget(holder)
        self.stack.addWidget(self.operator)
        self.setCentralWidget(self.stack)

        # --- left dock: world, target, parameters ---
        self.sources = QtSourcesPanel(model, scenarios if scenarios is not None else builtin_scenarios())
        self.sources.scenarioRequested.connect(self.load_scenario)
        self.sources.openScenarioRequested.connect(self._open_scenario_dialog)
        self.target_panel = QtTargetPanel(model)
        self.start_panel = QtStartPanel(model)
        self.start_panel.pickRequested.connect(lambda on: setattr(self.map, "start_mode", on))
        self.map.startPicked.connect(self.start_panel.picked)
        self.places_panel = QtPlacesPanel(model)
        self.params_panel = QtParamsPanel(model)
        side = QWidget()
        sv = QVBoxLayout(side)
        sv.addWidget(self.sources)
        sv.addWidget(self.target_panel)
        sv.addWidget(self.start_panel)
        sv.addWidget(self.places_panel)
        self.access_panel = QtAccessPanel(self.operator.access)
        self.access_panel.changed.connect(self.operator.apply_access)
        self.access_panel.lockRequested.connect(lambda: self.set_operator_mode(True))
        sv.addWidget(self.access_panel)
        sv.addWidget(self.params_panel, 1)
        sv.addWidget(self.params_panel.error_label)
        dock = self.setup_dock = QDockWidget("Setup")
        dock.setObjectName("setup_dock")
        # scrolled: the panels' heights add up to more than a small laptop screen, and the window must
        # still fit on one
        scroll = QScrollArea()
        scroll.setWidgetResizable(True)
        scroll.setFrameShape(QScrollArea.Shape.NoFrame)
        scroll.setWidget(side)
        scroll.setMinimumWidth(side.sizeHint().width() + 16)
        scroll.setAccessibleName("Setup")
        dock.setWidget(scroll)
        dock.setFeatures(QDockWidget.DockWidgetFeature.DockWidgetMovable | QDockWidget.DockWidgetFeature.DockWidgetFloatable)
        self.addDockWidget(Qt.DockWidgetArea.LeftDockWidgetArea, dock)
        self._build_menu()
        self._build_status_bar()

        # --- wiring ---
        model.gateChanged.connect(self._on_gate)
        model.executionChanged.connect(self._on_execution)
        model.previewChanged.connect(self._on_preview)
        model.message.connect(lambda text: self.statusBar().showMessage(text, 10_000))
        model.telemetryChanged.connect(self._on_telemetry)
        model.sourcesChanged.connect(self._on_sources)
        model.placesChanged.connect(self._save_places)
        self._loading_places = False
        self._unreadable_places: Path | None = None
        self.key_filter = StopKeyFilter(self)
        QApplication.instance().installEventFilter(self.key_filter)  # type: ignore[union-attr]
        self.operator_filter = OperatorInputFilter(self.operator)
        QApplication.instance().installEventFilter(self.operator_filter)  # type: ignore[union-attr]
        self.frame_timer = QTimer(self)
        self.frame_timer.setInterval(int(1000 / GUI_HZ))
        self.frame_timer.timeout.connect(self._pull_frame)
        self._on_gate(*model.execute_allowed())
        self._on_execution(model.state, "")
        self._name_controls()
        # What exists now (modules, Qt wrappers, the window) lives as long as the window: keep it out of the
        # cyclic collector's full passes. Each full pass otherwise walks ~100,000 objects on the GUI thread
        # at a random moment of a run: 37 ms measured, over 100 ms on a loaded machine. Garbage that
        # exists already is collected first, or freezing would keep it for good.
        gc.collect()
        gc.freeze()
        warm_up()  # the child processes' fork server, in the background (once per process)

    # --- construction helpers -----------------------------------------------------------------
    def _name_controls(self) -> None:
        """Accessible names and descriptions (what a screen reader says) for the caregiver's controls; the
        generated ones (parameter fields) are named where they are made, the rest from their form labels."""
        for w, name, desc in (
            (self.preview_btn, "Preview", "Simulate the run to the target; Execute needs a good preview"),
            (self.cancel_btn, "Cancel preview", "Stop the preview being computed"),
            (self.progress, "Preview progress", "How far the preview has come, in percent"),
            (self.slider, "Scrub the preview", "Moves the chair through the previewed run, in time"),
            (self.execute_btn, "Execute", "Run the previewed path; enabled only by a good preview of this target"),
            (self.stop_btn, "Stop", "Stop the chair now (Space, Esc)"),
            (self.rearm_btn, "Re-arm", "Allow motion again after a Stop or a fault"),
            (self.map, "Map", "The world from above; a click sets the target"),
            (self.map.viewport(), "Map", "The world from above; a click sets the target"),
            (self.plots, "Plots", "Wheel speeds and the zone's intrusion over time"),
            (self.sources.scenario, "World", "The scenario to preview and execute in"),
            (self.sources.sensor, "Sensor", "Where the depth frames come from"),
            (self.sources.sensor_model, "Camera model",
             "The depth camera the preview simulates: its field of view, range and depth noise"),
            (self.sources.drive, "Drive", "What the wheel commands go to"),
            (self.sources.replay_path, "Recording path", "The recording a replay reads"),
            (self.sources.port, "Serial port", "The drive link's serial port"),
        ):
            w.setAccessibleName(name)
            w.setAccessibleDescription(desc)
        if self.view3d is not None:
            self.view3d.container.setAccessibleName("3D view")
            self.view3d.container.setAccessibleDescription("The world, the previewed path and the live cloud in 3D")
        for w in self.plots.findChildren(QWidget):
            if w.focusPolicy() != Qt.FocusPolicy.NoFocus and not w.accessibleName():
                w.setAccessibleName("Plots")
        for w in self.operator.findChildren(QWidget):  # the operator's own map (a view, no input)
            if isinstance(w.parentWidget(), QtMapView) and not w.accessibleName():
                w.setAccessibleName("Map of the way")
        name_unnamed_controls(self)


    def _build_controls(self) -> QHBoxLayout:
        row = QHBoxLayout()
        self.preview_btn = QPushButton("Preview")
        self.preview_btn.setToolTip("Simulate the run to the target off the GUI thread")
        self.preview_btn.clicked.connect(self.start_preview)
        self.cancel_btn = QPushButton("Cancel")
        self.cancel_btn.setEnabled(False)
        self.cancel_btn.clicked.connect(self.cancel_preview)
        self.progress = QProgressBar()
        self.progress.setRange(0, 100)
        self.progress.setMaximumWidth(160)
        self.verdict = QLabel("No preview yet")
        self.verdict.setObjectName("verdict")
        self.verdict.setWordWrap(True)
        # room for two lines from the start: a verdict (two lines in a normal window) replacing
        # "Previewing…" then changes no height, so the map, the 3D view and the plots are not resized and
        # repainted at the end of every preview (the bench showed a 60 ms burst there)
        self.verdict.setMinimumHeight(2 * self.verdict.fontMetrics().lineSpacing() + 2)
        self.slider = QSlider(Qt.Orientation.Horizontal)
        self.slider.setObjectName("scrub")
        self.slider.setEnabled(False)
        self.slider.setToolTip("Scrub through the previewed run")
        self.slider.valueChanged.connect(self._on_scrub)
        self.scrub_label = QLabel("t = — s")
        fix_label_size(self.scrub_label, "t = 888.8 s")  # scrubbing repaints the label, relays out nothing
        self.execute_btn = QPushButton("Execute")
        self.execute_btn.setStyleSheet("QPushButton:enabled { background: #2a8a3a; color: white; font-weight: bold; }")
        self.execute_btn.clicked.connect(self.execute)
        self.stop_btn = QPushButton("STOP")
        self.stop_btn.setToolTip("Stop the chair now (Space, Esc)")
        self.stop_btn.setStyleSheet("QPushButton { background: #c62828; color: white; font-weight: bold; padding: 6px 18px; }")
        self.stop_btn.clicked.connect(lambda: self.stop("Stop pressed"))
        self.rearm_btn = QPushButton("Re-arm")
        self.rearm_btn.setToolTip("Allow motion again after a Stop or a fault")
        self.rearm_btn.clicked.connect(self.rearm)
        for w in (self.preview_btn, self.cancel_btn, self.progress):
            row.addWidget(w)
        col = QVBoxLayout()
        col.addWidget(self.verdict)
        srow = QHBoxLayout()
        srow.addWidget(self.slider, 1)
        srow.addWidget(self.scrub_label)
        col.addLayout(srow)
        row.addLayout(col, 1)
        for w in (self.execute_btn, self.stop_btn, self.rearm_btn):
            row.addWidget(w)
        return row

    def _build_menu(self) -> None:
        m = self.menuBar().addMenu("&File")
        a = QAction("&Load profile…", self)
        a.setShortcut(QKeySequence.StandardKey.Open)
        a.triggered.connect(self._load_profile_dialog)
        m.addAction(a)
        a = QAction("&Save profile…", self)
        a.setShortcut(QKeySequence.StandardKey.Save)
        a.triggered.connect(self._save_profile_dialog)
        m.addAction(a)
        a = QAction("Open &scenario…", self)
        a.triggered.connect(self._open_scenario_dialog)
        m.addAction(a)
        a = QAction("Load &floor plan…", self)
        a.setToolTip("A ROS map_server map (YAML + PGM) in the world's frame: the route planner starts from it")
        a.triggered.connect(self._load_floor_plan_dialog)
        m.addAction(a)
        a = QAction("&Clear floor plan", self)
        a.triggered.connect(lambda: self.model.set_floor_plan(None))
        m.addAction(a)
        m.addSeparator()
        a = QAction("&Quit", self)
        self._quit_action = a
        a.setShortcut(QKeySequence.StandardKey.Quit)
        a.triggered.connect(self.close)
        m.addAction(a)
        m = self.menuBar().addMenu("&Operator")
        a = self.lock_action = QAction("&Lock: operator screen", self)
        a.setShortcut(QKeySequence("Ctrl+L"))
        a.setToolTip("Switch to the operator's screen and hide the settings (Ctrl+Alt+U unlocks)")
        a.triggered.connect(lambda: self.set_operator_mode(True))
        m.addAction(a)
        a = QAction("Set lock &PIN…", self)
        a.triggered.connect(self._set_pin_dialog)
        m.addAction(a)

    def _build_status_bar(self) -> None:
        sb = self.statusBar()
        self.mode_label = QLabel("Mode: —")
        self.rate_label = QLabel("Sensor: — Hz")
        self.link_label = QLabel("Drive: —")
        self.latency_label = QLabel("Loop: — ms")
        self.state_label = QLabel("idle")
        for w in (self.state_label, self.mode_label, self.rate_label, self.link_label, self.latency_label):
            w.setContentsMargins(6, 0, 6, 0)
            sb.addPermanentWidget(w)
        # the two that change at every frame of an execution keep one size, so a new number repaints the
        # label only, instead of relaying out the status bar 15 times a second
        fix_label_size(self.rate_label, "Sensor: 88.8 Hz")
        fix_label_size(self.latency_label, "Loop: 888.8 ms")

    # --- the two modes ---------------------------------------------------------------------------
    def set_operator_mode(self, on: bool, *, fullscreen: bool = True) -> None:
        """The operator's screen (the caregiver's lock: the editing panels, menus and status bar hidden), or
        the caregiver's window. The lock guards the settings, never the way back to moving."""
        self.operator_mode = on
        self.stack.setCurrentWidget(self.operator if on else self.stack.widget(0))
        self.setup_dock.setVisible(not on)
        self.menuBar().setVisible(not on)
        for menu in self.menuBar().actions():  # no shortcut opens a dialog on the operator's screen
            menu.setEnabled(not on)
            if menu.menu() is not None:
                for a in menu.menu().actions():
                    a.setEnabled(not on)
        self.statusBar().setVisible(not on)
        if on and fullscreen:
            self.showFullScreen()
        elif not on and self.isFullScreen():
            self.showNormal()
        if on:
            self.operator.setFocus()

    def unlock(self, pin: str | None = None) -> bool:
        """Back to the caregiver's window: asks for the PIN when one is set (never while the chair moves)."""
        if not self.operator_mode or self.model.state == RUNNING:
            return False
        if self.lock_pin:
            if pin is None:
                pin, ok = QInputDialog.getText(self, "Caregiver", "PIN:", QLineEdit.EchoMode.Password)
                if not ok:
                    return False
            if not pin_matches(pin, self.lock_pin):
                self.model.message.emit("Wrong PIN: still locked")
                return False
        self.set_operator_mode(False)
        return True

    def set_pin(self, pin: str) -> None:
        self.lock_pin = hash_pin(pin) if pin else ""
        self.model.message.emit("Lock PIN set" if pin else "Lock PIN removed: Ctrl+Alt+U unlocks without a PIN")

    def _set_pin_dialog(self) -> None:
        pin, ok = QInputDialog.getText(self, "Lock PIN", "PIN for leaving the operator screen (empty: none):",
                                       QLineEdit.EchoMode.Password)
        if ok:
            self.set_pin(pin.strip())

    def operator_choose(self, place: Any) -> None:
        """A place tile: it becomes the target and its preview starts at once (after the running one stops)."""
        if self.model.state != IDLE:
            return
        self.model.choose_place(place)
        if self.preview_worker is not None:
            self._pending_preview = True
            self.cancel_preview()
        else:
            self.start_preview()

    def operator_resume(self) -> None:
        """The operator's deliberate re-arm (the held Resume): allowed again, after a new preview."""
        if self.exec_worker is not None:
            self.model.message.emit("The chair is still stopping; hold Resume again in a moment")
            return
        if self.model.rearm():
            self.model.set_preview(None)  # Go needs a preview made now, from here
            self.start_preview()

    # --- world and profiles ---------------------------------------------------------------------
    def load_scenario(self, source: str) -> bool:
        if self.model.state == RUNNING:
            self.model.message.emit("Stop the chair before changing the world")
            return False
        try:
            scenario = load_world(source)
            params = scenario.params(self.base_params)
        except Exception as e:
            self._error(f"Cannot load scenario: {e}")
            return False
        self.model.set_preview(None)
        self.model.set_scenario(source, scenario, params)
        self.setWindowTitle(f"wcnav — {getattr(scenario, 'name', source)}")
        return True

    def load_profile(self, path: str) -> bool:
        try:
            base = load_profile(path)
            params = self.model.scenario.params(base) if self.model.scenario is not None else base
        except ConfigError as e:
            self._error(str(e))
            return False
        self.base_params = base
        self.model.profile_path = path
        self.model.set_params(params)
        self.model.message.emit(f"Profile loaded: {path}")
        self.load_places()  # the user's places live beside the profile
        return True

    def save_profile(self, path: str) -> bool:
        try:
            save_profile(self.model.params, path)
        except ConfigError as e:
            self._error(str(e))
            return False
        self.model.profile_path = path
        self.model.message.emit(f"Profile saved: {path}")
        self._save_places()  # the places go with the profile
        return True

    # --- places -------------------------------------------------------------------------------
    def places_path(self) -> Path:
        return places_path_for(self.model.profile_path or None, self.settings_dir or config_dir())

    def load_places(self) -> bool:
        """The places of the current profile (none when it has no places file yet). A bad file is a warning
        and no places; it is kept, and moved aside to ``.bad`` only when the caregiver saves new places."""
        path = self.places_path()
        self._unreadable_places = None
        try:
            places, frame = load_places(path) if path.exists() else ([], "")
            err = ""
        except PlacesError as e:
            places, frame, err = [], "", f"Places not loaded: {e}"
            self._unreadable_places = path
        self._loading_places = True
        try:
            self.model.set_places(places, frame)
        finally:
            self._loading_places = False
        if err:
            self._error(err)
            return False
        return True

    def _save_places(self, _places: object = None) -> None:
        if self._loading_places or not self.persist:
            return
        path = self.places_path()
        try:
            if self._unreadable_places == path and path.exists():
                path.replace(path.with_name(path.name + ".bad"))
                self.model.message.emit(f"The unreadable places file was kept as {path.name}.bad")
            self._unreadable_places = None
            save_places(self.model.places, path, self.model.places_frame)
        except OSError as e:
            self._error(f"Places not saved: {path}: {e.strerror}")
        except PlacesError as e:
            self._error(f"Places not saved: {e}")

    def _load_profile_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Load profile", "", "Profiles (*.toml)")
        if path:
            self.load_profile(path)

    def _save_profile_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save profile", self.model.profile_path or "profile.toml",
                                              "Profiles (*.toml)")
        if path:
            self.save_profile(path)

    def _open_scenario_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open scenario", "", "Scenarios (*.toml)")
        if path:
            self.load_scenario(path)

    # --- preview --------------------------------------------------------------------------------
    def start_preview(self) -> PreviewWorker | None:
        if self.preview_worker is not None or self.model.state == RUNNING:
            return None
        if self.model.scenario is None:
            self._error("Choose a world (scenario) first")
            return None
        spec = self.model.sensor_spec
        if spec.partition(":")[0] == "replay" and not spec.partition(":")[2]:
            self._error("Replay: give the recording's path")
            return None
        w = PreviewWorker(self.model.scenario, self.model.params, self.model.fingerprint(), seed=self.seed,
                          floor_plan=self._plan_for_run())
        w.world.connect(self.model.show_world)
        w.progressed.connect(lambda f: self.progress.setValue(int(100 * f)))
        if not spec.startswith("sim"):
            self.verdict.setText(f"Looking at what {spec} sees…")
        w.done.connect(self._on_preview_done)
        w.failed.connect(lambda msg: self._error(f"Preview failed: {msg}"))
        w.cancelled.connect(self._on_preview_cancelled)
        w.finished.connect(self._on_preview_finished)
        self.preview_worker = w
        self.preview_btn.setEnabled(False)
        self.cancel_btn.setEnabled(True)
        self.progress.setValue(0)
        self.verdict.setText("Previewing…")
        self.model.preview_started()
        w.start()
        return w

    def _plan_for_run(self) -> Any:
        """The floor plan for a simulated world; a live sensor's odometry frame is not the plan's (the live
        start pose in the plan's frame is ``wcnav run --start``'s, not the GUI's yet)."""
        return self.model.floor_plan if self.model.sensor_spec.startswith("sim") else None

    def load_floor_plan(self, path: str) -> bool:
        from wcnav_core.planner import FloorPlanError, load_floor_plan

        try:
            plan = load_floor_plan(path)
        except FloorPlanError as e:
            self._error(f"Floor plan not loaded: {e}")
            return False
        self.model.set_floor_plan(plan)
        self.model.message.emit(f"Floor plan loaded: {path}")
        frame = places_frame_for(self.model)
        if self.model.places and self.model.places_frame and self.model.places_frame != frame:
            self.model.message.emit(f"The places were set in the {self.model.places_frame}'s frame, the floor plan "
                                    f"is the {frame}: check that they are where they should be")
        return True

    def _load_floor_plan_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Load floor plan", "", "map_server maps (*.yaml *.yml)")
        if path:
            self.load_floor_plan(path)

    def cancel_preview(self) -> None:
        if self.preview_worker is not None:
            self.preview_worker.cancel()

    def _on_preview_cancelled(self) -> None:
        self.model.message.emit("Preview cancelled")
        if self.model.preview is not None:  # the last preview still holds: show it again (its verdict, its route)
            self.model.set_preview(self.model.preview)

    def _on_preview_done(self, preview: Preview) -> None:
        self.model.set_preview(preview)

    def _on_preview_finished(self) -> None:
        w = self.preview_worker
        self.preview_worker = None
        if w is not None:
            w.deleteLater()
        if self._pending_preview:  # the operator chose another place meanwhile: preview that one now
            self._pending_preview = False
            if self.start_preview() is not None:
                return
        self.preview_btn.setEnabled(self.model.state != RUNNING)
        self.cancel_btn.setEnabled(False)
        if self.model.preview is None:
            self.verdict.setText("No preview")

    def _on_preview(self, preview: Preview | None) -> None:
        if preview is None:
            self.verdict.setText("No preview yet")
            self.slider.setEnabled(False)
            return
        r = preview.result
        color = "#1b7a2b" if preview.safe else "#c62828"
        self.verdict.setText(f"<span style='color:{color}'><b>{html.escape(verdict_text(r), quote=False)}</b></span>")
        self.progress.setValue(100)
        n = len(r.samples)
        self.slider.blockSignals(True)
        self.slider.setRange(0, max(n - 1, 0))
        self.slider.setValue(max(n - 1, 0))
        self.slider.blockSignals(False)
        self.slider.setEnabled(n > 0)
        if n:
            self._on_scrub(n - 1)

    def _on_scrub(self, index: int) -> None:
        p = self.model.preview
        if p is None or not p.result.samples:
            return
        s = p.result.samples[min(max(index, 0), len(p.result.samples) - 1)]
        self.scrub_label.setText(f"t = {s.t:5.1f} s")
        self.model.scrubChanged.emit(s)

    # --- execution ------------------------------------------------------------------------------
    def execute(self) -> ExecutionWorker | None:
        ok, why = self.model.execute_allowed()
        if not ok or self.exec_worker is not None:
            self.model.message.emit(f"Execute refused: {why or 'already executing'}")
            return None
        blind = blind_drive_reason(self.model.sensor_spec, self.model.drive_spec)
        if blind and not self.sources.bench_test.isChecked():
            self._error(f"Execute refused: {blind}")
            return None
        from wcnav_core.commission import commissioning_refusal  # the same rule as `wcnav run`

        if refusal := commissioning_refusal(self.model.drive_spec, self.model.params,
                                            self.sources.bench_test.isChecked()):
            self._error(f"Execute refused: {refusal}")
            return None
        w = ExecutionWorker(self.model.scenario, self.model.params, self.model.target,
                            sensor=self.model.sensor_spec, drive=self.model.drive_spec, seed=self.seed,
                            realtime=self.realtime, floor_plan=self._plan_for_run())
        w.ended.connect(self._on_exec_ended)
        w.finished.connect(self._on_exec_finished)
        self.exec_worker = w
        self.plots.start_live()
        self.model.set_running()
        w.start()
        self.frame_timer.start()
        return w

    def stop(self, reason: str = "Stop pressed") -> None:
        """Always possible: tell the loop to stop before its next tick and latch."""
        if self.exec_worker is not None:
            self.exec_worker.request_stop(reason)
        self.cancel_preview()
        if self.model.state != LATCHED:
            self.model.latch(reason)

    def rearm(self) -> None:
        if self.exec_worker is not None:
            self.model.message.emit("The loop is still stopping; Re-arm in a moment")
            return
        self.model.rearm()

    def _pull_frame(self) -> None:
        """One GUI tick of an execution: the newest state to the views, every tick to the plots."""
        w = self.exec_worker
        if w is None:
            return
        rows = w.drain_history()
        for tel in rows:
            self.plots.add_live(tel)
        self._frames += 1
        if rows and (self._frames % PLOT_EVERY == 0 or not w.isRunning()):
            self.plots.redraw_live()
        tel = w.mailbox.take()
        if tel is not None:
            self.model.set_telemetry(tel)
        cloud = w.clouds.take()  # a CloudFrame: decimated and coloured by the child
        if cloud is not None:
            for view in self._views3d():
                view.set_cloud(cloud.points, cloud.colors)

    def _views3d(self) -> list[Any]:
        """The shown 3D view (uploading a cloud to the hidden one would only cost time)."""
        view = self.operator_view if self.operator_mode else self.view3d
        return [view] if view is not None else []

    def _on_exec_ended(self, outcome: str, reason: str, fault: bool) -> None:
        self._pull_frame()
        if fault:
            if self.model.state != LATCHED:
                self.model.latch(reason or outcome)
        elif self.model.state == RUNNING:
            self.model.finish("Target reached" if outcome == "reached" else (reason or outcome))

    def _on_exec_finished(self) -> None:
        w = self.exec_worker
        self.exec_worker = None
        self.frame_timer.stop()
        if w is not None:
            w.deleteLater()
        if self.model.state == RUNNING:  # the thread ended without saying why: treat as a fault
            self.model.latch("the execution loop ended unexpectedly")
        self._on_execution(self.model.state, self.model.reason)

    # --- model handlers -------------------------------------------------------------------------
    def _on_gate(self, allowed: bool, why: str) -> None:
        self.execute_btn.setEnabled(allowed)
        self.execute_btn.setToolTip("Run the previewed path" if allowed else f"Execute is disabled: {why}")

    def _on_execution(self, state: str, reason: str) -> None:
        self.stop_btn.setEnabled(True)  # always
        self.rearm_btn.setEnabled(state == LATCHED and self.exec_worker is None)
        self.preview_btn.setEnabled(state != RUNNING and self.preview_worker is None)
        text = {IDLE: "idle", RUNNING: "EXECUTING", LATCHED: "STOPPED (Re-arm)"}.get(state, state)
        self.state_label.setText(text)
        self.state_label.setStyleSheet("color: #c62828; font-weight: bold;" if state == LATCHED else "")

    def _on_sources(self, sensor: str, _drive: str) -> None:
        # back to the simulated Kinect after a live snapshot: show the chosen world again
        if sensor.startswith("sim") and self.model.live_world and self.model.world_source:
            self.load_scenario(self.model.world_source)

    def _on_telemetry(self, tel: Telemetry) -> None:
        self.mode_label.setText(f"Mode: {tel.mode}")
        self.rate_label.setText(f"Sensor: {tel.sensor_hz:.1f} Hz")
        self.link_label.setText(f"Drive: {tel.link}")
        lat = "—" if math.isnan(tel.latency_ms) else f"{tel.latency_ms:.1f}"
        self.latency_label.setText(f"Loop: {lat} ms")

    def _error(self, text: str) -> None:
        self.statusBar().showMessage(text, 15_000)
        self.operator.show_note(text)
        self.verdict.setText(f"<span style='color:#c62828'>{text}</span>")
        log.warning(text)

    # --- settings and closing -------------------------------------------------------------------
    def apply_settings(self, s: AppSettings) -> None:
        if not s.geometry.isEmpty():
            self.restoreGeometry(s.geometry)
        if not s.window_state.isEmpty():
            self.restoreState(s.window_state)
        self.sources.set_specs(s.sensor, s.drive)
        self.lock_pin = s.lock_pin
        self.operator.apply_access(s.access)
        self.access_panel.show_access(s.access)
        self.access_panel.access = s.access
        if s.locked:
            self.set_operator_mode(True)
        if s.warning:
            self.model.message.emit(s.warning)

    def current_settings(self) -> AppSettings:
        return AppSettings(geometry=self.saveGeometry(), window_state=self.saveState(),
                           last_profile=self.model.profile_path, last_scenario=self.model.world_source,
                           sensor=self.model.sensor_spec.partition(":")[0] if self.model.sensor_spec.startswith("sim")
                           else self.model.sensor_spec, drive=self.model.drive_spec,
                           access=self.operator.access, locked=self.operator_mode, lock_pin=self.lock_pin)

    def shutdown(self, timeout_ms: int = 3000) -> None:
        """Stop the chair and the workers (closing the window, or the end of ``--screenshot``)."""
        if self.exec_worker is not None:
            self.exec_worker.request_stop("window closed")
            if not self.exec_worker.wait(timeout_ms):
                log.error("the execution loop did not stop in %d ms", timeout_ms)
        if self.preview_worker is not None:
            self.preview_worker.cancel()
            self.preview_worker.wait(timeout_ms)
        self.frame_timer.stop()

    def closeEvent(self, event: QCloseEvent) -> None:
        self.shutdown()
        if self.persist:
            err = self.current_settings().save(self.settings_dir)
            if err:
                log.warning(err)
        app = QApplication.instance()
        if app is not None:
            app.removeEventFilter(self.key_filter)
            app.removeEventFilter(self.operator_filter)
        for view in (self.view3d, self.operator_view):
            if view is not None:
                view.dispose()
        gc.unfreeze()  # what this window held may now be collected
        event.accept()


def _wait_for(app: QApplication, predicate: Any, timeout_s: float) -> bool:
    """Run the event loop until ``predicate()`` holds (used by --screenshot; tests use qtbot)."""
    from PySide6.QtCore import QDeadlineTimer, QEventLoop

    deadline = QDeadlineTimer(int(timeout_s * 1000))
    while not predicate():
        if deadline.hasExpired():
            return False
        app.processEvents(QEventLoop.ProcessEventsFlag.AllEvents, 50)
    return True


def gui_main(scenario: str | None, preview: bool, screenshot: str | None, params: Params, *,
             profile: str | None = None, execute_s: float | None = None, settings_dir: Path | None = None,
             operator: bool = False) -> int:
    """Run the GUI (``wcnav gui``). With ``screenshot``, render the window (after the preview when
    ``preview``; after ``execute_s`` simulated-execution seconds when given) to that PNG and exit.
    ``operator``: start on the operator's screen (full screen; a screenshot renders it at 1280x800).
    Returns the exit status (0 ok, 2 bad input)."""
    if screenshot and not screenshot.lower().endswith(".png"):
        print(f"wcnav gui: --screenshot {screenshot}: expected a .png file name", file=sys.stderr)
        return 2
    if scenario:
        # the world the user named, checked before any window exists: its error printed once, as one line
        # (the window's own loader also logs what it shows in the status bar)
        try:
            load_world(scenario)
        except Exception as e:  # any unreadable world is the same one-line refusal
            print(f"wcnav gui: {e}", file=sys.stderr)
            return 2
    if QApplication.instance() is None:
        prepare_application()
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("wcnav")
    app.setOrganizationName("wcnav")
    app.setWindowIcon(app_icon())
    settings = AppSettings.load(settings_dir)
    model = SessionModel(params)
    window = MainWindow(model, settings_dir=settings_dir, realtime=8.0 if screenshot else 1.0,
                        access=settings.access)
    window.persist = screenshot is None
    if screenshot is None:
        window.apply_settings(settings)
    if profile and not window.load_profile(profile):
        print(f"wcnav gui: {window.statusBar().currentMessage()}", file=sys.stderr)
        return 2
    if not profile and screenshot is None and params == Params() and settings.last_profile:
        # the last session's profile, unless this run was given parameters; a profile that has gone or
        # broken since is a warning, never a reason not to start
        if Path(settings.last_profile).is_file():
            window.load_profile(settings.last_profile)
        else:
            window.model.message.emit(f"last profile {settings.last_profile} is gone; using the defaults")
    if not window.model.profile_path:
        window.load_places()
    source = scenario or settings.last_scenario or DEFAULT_SCENARIO
    if not window.load_scenario(source):
        if scenario:  # the user named it: a clear error
            print(f"wcnav gui: {window.statusBar().currentMessage()}", file=sys.stderr)
            return 2
        window.load_scenario(DEFAULT_SCENARIO)
    if operator:
        window.set_operator_mode(True, fullscreen=screenshot is None)
        if screenshot:
            window.resize(1280, 800)
            if preview and window.model.places:  # the documentation's screen: the first place chosen
                window.model.choose_place(window.model.places[0])
    window.show()
    if preview or execute_s:
        w = window.start_preview()
        if w is not None:
            _wait_for(app, lambda: window.preview_worker is None, 300.0)
    if execute_s and (worker := window.execute()) is not None:
        if window.view3d is not None and not window.operator_mode:
            window.view3d.follow_box.setChecked(True)
        _wait_for(app, lambda: window.model.telemetry.t >= execute_s or window.exec_worker is None, 300.0)
        worker.hold_simulation()
        _wait_for(app, lambda: False, 0.1)
        window._pull_frame()
    if screenshot:
        _wait_for(app, lambda: False, 0.3)  # let layouts and GL settle
        views = window._views3d()
        if views:
            from .view3d import grab_with_3d

            ok = grab_with_3d(window, views).save(screenshot)
        else:
            ok = window.grab().save(screenshot)
        window.close()
        _dispose(app, window)
        if not ok:
            print(f"wcnav gui: cannot write {screenshot}", file=sys.stderr)
            return 2
        return 0
    status = app.exec()
    _dispose(app, window)
    return status


def _dispose(app: QApplication, window: MainWindow) -> None:
    """Delete the window's widgets now, while Python's modules still exist. Signal connections to its
    methods keep it alive otherwise, until the interpreter's shutdown, when pyqtgraph's Python overrides
    run on half-torn-down modules during the scene's destruction (a segmentation fault, now and then)."""
    window.deleteLater()
    app.sendPostedEvents(None, QEvent.Type.DeferredDelete)
