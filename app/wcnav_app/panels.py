"""Parameter panels generated from the core's field metadata, and the target / world / sources panels.

Every field of every ``wcnav_core.config`` section gets a labelled editor with its unit; the tooltip is the
field's doc and valid range. A value is committed through ``Params.with_value`` — the same validation as
profiles and ``--set`` — so a bad value (out of range, wrong type, breaking a cross-field rule) is refused:
the field turns red, says why, and the model keeps its previous parameters.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import fields
from typing import Any

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QDoubleValidator
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QScrollArea,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from wcnav_core.config import SECTIONS, SENSOR_MODELS, ConfigError, Params, field_info
from wcnav_core.places import Place, PlacesError

from .access import MODES, AccessSettings
from .models import SessionModel

SECTION_TITLES = {
    "wheelchair": "Wheelchair",
    "sensor": "Sensor mount",
    "flc": "FLC",
    "dvz": "DVZ",
    "supervisor": "Supervisor",
}
ERROR_STYLE = "QLineEdit { border: 2px solid #d33; background: #fff0f0; }"


def range_text(info: dict[str, Any]) -> str:
    """'0.1 – 3.0 m' style text for a field's valid range ('' when unbounded)."""
    lo, hi, unit = info.get("lo"), info.get("hi"), info.get("unit") or ""
    if info.get("choices"):
        return "one of " + ", ".join(info["choices"])
    if lo is None and hi is None:
        return ""
    lo_s = "" if lo is None else (f"> {lo:g}" if info.get("lo_open") else f"≥ {lo:g}")
    hi_s = "" if hi is None else f"≤ {hi:g}"
    return (" and ".join(s for s in (lo_s, hi_s) if s) + (f" {unit}" if unit else "")).strip()


def tooltip_for(section: str, key: str) -> str:
    info = field_info(section, key)
    rng = range_text(info)
    tip = f"{section}.{key}: {info.get('doc', '')}"
    if info.get("unit"):
        tip += f" [{info['unit']}]"
    if rng:
        tip += f"\nValid: {rng}"
    if info.get("optional"):
        tip += "\nLeave empty to derive it from the other parameters."
    return tip


def format_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, tuple):
        return ", ".join(f"{v:.6g}" for v in value)
    return str(value)


def parse_text(kind: str, text: str) -> Any:
    """Text typed in a field -> a Python value for ``Params.with_value``; the config does the range checks."""
    text = text.strip()
    if kind == "tuple":
        parts = [p for p in text.replace(";", ",").split(",") if p.strip()]
        try:
            return [float(p) for p in parts]
        except ValueError:
            raise ConfigError(f"expected numbers separated by commas, got {text!r}") from None
    if text == "":
        return None
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        raise ConfigError(f"expected a number, got {text!r}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"expected a finite number, got {text!r}")
    return value


class QtParamField(QWidget):
    """One parameter's editor; emits ``committed(section, key, value)`` after a value was edited."""

    committed = Signal(str, str, object)

    def __init__(self, section: str, key: str, annotation: str, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.section, self.key = section, key
        self.info = field_info(section, key)
        base = annotation.replace(" | None", "").strip()
        self.kind = "tuple" if base.startswith("tuple") else base
        lay = QHBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.editor: QWidget
        if self.kind == "bool":
            self.editor = QCheckBox()
            self.editor.toggled.connect(lambda on: self.committed.emit(section, key, bool(on)))
        elif self.info.get("choices"):
            self.editor = QComboBox()
            self.editor.addItems(list(self.info["choices"]))
            self.editor.currentTextChanged.connect(lambda txt: self.committed.emit(section, key, txt))
        else:
            self.editor = QLineEdit()
            self.editor.setAlignment(Qt.AlignmentFlag.AlignRight)
            if self.kind in ("float", "int"):
                v = QDoubleValidator()  # refuses letters while typing; the range is checked on commit
                v.setNotation(QDoubleValidator.Notation.ScientificNotation)
                v.setLocale(v.locale().c())
                self.editor.setValidator(v)
            if self.info.get("optional"):
                self.editor.setPlaceholderText("derived")
            self.editor.editingFinished.connect(self._on_edited)
        self.editor.setObjectName(f"{section}.{key}")
        self.editor.setToolTip(tooltip_for(section, key))
        unit = self.info.get("unit") or ""
        self.editor.setAccessibleName(f"{SECTION_TITLES.get(section, section)} {key}" + (f" in {unit}" if unit else ""))
        self.editor.setAccessibleDescription(tooltip_for(section, key))
        lay.addWidget(self.editor, 1)
        unit = self.info.get("unit") or ""
        self.unit_label = QLabel(unit)
        self.unit_label.setMinimumWidth(34)
        lay.addWidget(self.unit_label)
        self.error = ""

    def _on_edited(self) -> None:
        assert isinstance(self.editor, QLineEdit)
        try:
            value = parse_text(self.kind, self.editor.text())
        except ConfigError as e:
            self.show_error(f"{self.section}.{self.key}: {e}")
            return
        self.committed.emit(self.section, self.key, value)

    def show_value(self, value: Any) -> None:
        self.clear_error()
        self.editor.blockSignals(True)
        try:
            if isinstance(self.editor, QCheckBox):
                self.editor.setChecked(bool(value))
            elif isinstance(self.editor, QComboBox):
                self.editor.setCurrentText(str(value))
            elif isinstance(self.editor, QLineEdit):
                self.editor.setText(format_value(value))
        finally:
            self.editor.blockSignals(False)

    def show_error(self, msg: str) -> None:
        self.error = msg
        self.editor.setStyleSheet(ERROR_STYLE)
        self.editor.setToolTip(msg + "\n\n" + tooltip_for(self.section, self.key))

    def clear_error(self) -> None:
        if self.error:
            self.error = ""
            self.editor.setStyleSheet("")
            self.editor.setToolTip(tooltip_for(self.section, self.key))


class QtParamsPanel(QTabWidget):
    """One tab per parameter section, generated from the dataclass fields and their metadata."""

    def __init__(self, model: SessionModel, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.model = model
        self.fields: dict[str, QtParamField] = {}
        self.setAccessibleName("Parameters")
        self.setAccessibleDescription("Every parameter of the chair, the sensor and the navigation, by section")
        self.error_label = QLabel()
        self.error_label.setStyleSheet("color: #c22;")
        self.error_label.setWordWrap(True)
        for name, cls in SECTIONS.items():
            page = QWidget()
            form = QFormLayout(page)
            form.setFieldGrowthPolicy(QFormLayout.FieldGrowthPolicy.AllNonFixedFieldsGrow)
            for f in fields(cls):  # type: ignore[arg-type]
                widget = QtParamField(name, f.name, str(cls.__annotations__[f.name]))
                widget.committed.connect(self._on_committed)
                label = QLabel(f.name)
                label.setToolTip(tooltip_for(name, f.name))
                form.addRow(label, widget)
                self.fields[f"{name}.{f.name}"] = widget
            scroll = QScrollArea()
            scroll.setWidgetResizable(True)
            scroll.setWidget(page)
            scroll.setAccessibleName(f"{SECTION_TITLES.get(name, name)} parameters")
            self.addTab(scroll, SECTION_TITLES.get(name, name))
        model.paramsChanged.connect(self._on_params_changed)
        self._on_params_changed(model.params)

    def _on_committed(self, section: str, key: str, value: Any) -> None:
        widget = self.fields[f"{section}.{key}"]
        try:
            params = self.model.params.with_value(f"{section}.{key}", value)
        except ConfigError as e:
            widget.show_error(str(e))
            self.error_label.setText(f"Refused: {e}")
            self.model.message.emit(f"Refused: {e}")
            return
        widget.clear_error()
        self.error_label.setText("")
        self.model.set_params(params)

    def _on_params_changed(self, params: Params) -> None:
        for dotted, widget in self.fields.items():
            section, key = dotted.split(".")
            widget.show_value(getattr(getattr(params, section), key))


class QtTargetPanel(QGroupBox):
    """The target as typed x, y [m] (clicking the map sets it too), and the ride profile to get there."""

    RIDES = (("comfort", "Comfort (gentle)"), ("normal", "Normal"), ("brisk", "Brisk"))

    def __init__(self, model: SessionModel, parent: QWidget | None = None) -> None:
        super().__init__("Target", parent)
        self.model = model
        lay = QFormLayout(self)
        self.x = self._spin("x")
        self.y = self._spin("y")
        lay.addRow("x", self.x)
        lay.addRow("y", self.y)
        hint = QLabel("or click the map")
        hint.setStyleSheet("color: gray;")
        lay.addRow(hint)
        # the person's ride profile (supervisor.profile): how gently the chair speeds up, never how it stops
        self.ride = QComboBox()
        self.ride.setObjectName("ride_profile")
        for name, title in self.RIDES:
            self.ride.addItem(title, name)
        self.ride.setToolTip("How the chair speeds up and eases off: comfort is the gentlest. Braking and every "
                             "safety check are the same in each (supervisor.profile)")
        self.ride.setAccessibleName("Ride profile")
        self.ride.setAccessibleDescription(self.ride.toolTip())
        self.ride.activated.connect(self._on_ride_chosen)
        lay.addRow("Ride", self.ride)
        model.targetChanged.connect(self._on_target)
        model.paramsChanged.connect(self._on_params)
        self._on_target(*model.target)
        self._on_params(model.params)

    def _spin(self, axis: str) -> QDoubleSpinBox:
        s = QDoubleSpinBox()
        s.setObjectName(f"target.{axis}")
        s.setRange(-100.0, 100.0)
        s.setDecimals(2)
        s.setSingleStep(0.1)
        s.setSuffix(" m")
        s.setKeyboardTracking(False)
        s.setToolTip(f"Target {axis} in the world frame [m] (odometry frame for live sensors: x forward, y left)")
        s.setAccessibleName(f"Target {axis} in metres")
        s.setAccessibleDescription(s.toolTip())
        s.valueChanged.connect(lambda _v: self.model.set_target(self.x.value(), self.y.value()))
        return s

    def _on_target(self, x: float, y: float) -> None:
        for spin, v in ((self.x, x), (self.y, y)):
            spin.blockSignals(True)
            spin.setValue(v)
            spin.blockSignals(False)

    def _on_ride_chosen(self, index: int) -> None:
        name = str(self.ride.itemData(index))
        if name != self.model.params.supervisor.profile:
            self.model.set_params(self.model.params.with_value("supervisor.profile", name))

    def _on_params(self, params: Params) -> None:
        show_choice(self.ride, params.supervisor.profile)


class QtStartPanel(QGroupBox):
    """The chair's start pose: typed (x, y [m], heading [deg]) or set on the map (press where the chair
    stands, drag the way it faces). ``pickRequested`` asks the map for the press and drag."""

    pickRequested = Signal(bool)

    def __init__(self, model: SessionModel, parent: QWidget | None = None) -> None:
        super().__init__("Start pose", parent)
        self.model = model
        lay = QFormLayout(self)
        self.x = self._spin("start.x", "x", -100.0, 100.0, " m")
        self.y = self._spin("start.y", "y", -100.0, 100.0, " m")
        self.heading = self._spin("start.heading_deg", "heading", -180.0, 180.0, "°")
        self.heading.setDecimals(0)
        self.heading.setSingleStep(5.0)
        self.heading.setWrapping(True)
        for label, w in (("x", self.x), ("y", self.y), ("heading", self.heading)):
            lay.addRow(label, w)
        self.pick = QPushButton("Set on the map")
        self.pick.setObjectName("pick_start")
        self.pick.setCheckable(True)
        self.pick.setToolTip("Then press on the map where the chair stands and drag the way it faces")
        self.pick.setAccessibleName("Set the start pose on the map")
        self.pick.setAccessibleDescription(self.pick.toolTip())
        self.pick.toggled.connect(self.pickRequested.emit)
        lay.addRow(self.pick)
        model.scenarioChanged.connect(self._on_scenario)
        self._on_scenario(model.scenario)

    def _spin(self, name: str, what: str, lo: float, hi: float, suffix: str) -> QDoubleSpinBox:
        s = QDoubleSpinBox()
        s.setObjectName(name)
        s.setRange(lo, hi)
        s.setDecimals(2)
        s.setSingleStep(0.1)
        s.setSuffix(suffix)
        s.setKeyboardTracking(False)
        s.setToolTip(f"The chair's start {what} in the world frame (the floor plan's, if any)")
        s.setAccessibleName(f"Start {what} in {'degrees' if suffix == '°' else 'metres'}")
        s.valueChanged.connect(lambda _v: self._commit())
        return s

    def _commit(self) -> None:
        if not self.model.set_start(self.x.value(), self.y.value(), math.radians(self.heading.value())):
            self._on_scenario(self.model.scenario)  # refused: show the pose that holds

    def picked(self, x: float, y: float, heading: float) -> None:
        self.pick.setChecked(False)
        self.model.set_start(x, y, heading)

    def _on_scenario(self, scenario: Any) -> None:
        start = getattr(scenario, "start", None)
        self.setEnabled(start is not None and not self.model.live_world)
        if start is None:
            return
        for spin, v in ((self.x, start.x), (self.y, start.y), (self.heading, math.degrees(start.heading))):
            spin.blockSignals(True)
            spin.setValue(float(v))
            spin.blockSignals(False)


class QtPlacesPanel(QGroupBox):
    """The user's places: pick one to make it the target; add the current target (click the map first) or
    the chair's pose ("here") under a name; remove one. The model keeps them; the window saves them."""

    def __init__(self, model: SessionModel, parent: QWidget | None = None) -> None:
        super().__init__("Places", parent)
        self.model = model
        lay = QVBoxLayout(self)
        self.list = QListWidget()
        self.list.setObjectName("places")
        self.list.setAccessibleName("Places")
        self.list.setAccessibleDescription("The operator's destinations; choosing one makes it the target")
        self.list.setMaximumHeight(130)
        self.list.itemActivated.connect(self._on_activated)
        self.list.itemClicked.connect(self._on_activated)
        lay.addWidget(self.list)
        self.name = QLineEdit()
        self.name.setObjectName("place_name")
        self.name.setPlaceholderText("name of the new place (e.g. Kitchen)")
        self.name.setAccessibleName("Place name")
        self.name.setAccessibleDescription("The name the operator will see on the place's tile")
        self.name.returnPressed.connect(self.add_at_target)
        lay.addWidget(self.name)
        row = QHBoxLayout()
        self.add_btn = QPushButton("Add at target")
        self.add_btn.setObjectName("add_place")
        self.add_btn.setToolTip("A place at the current target: click the map where it is, name it, then add")
        self.here_btn = QPushButton("Add here")
        self.here_btn.setObjectName("add_place_here")
        self.here_btn.setToolTip("A place where the chair stands now, facing the way it faces")
        self.remove_btn = QPushButton("Remove")
        self.remove_btn.setObjectName("remove_place")
        self.remove_btn.setToolTip("Remove the selected place")
        for b, desc in ((self.add_btn, "Adds a place with this name at the current target"),
                        (self.here_btn, "Adds a place with this name at the chair's pose"),
                        (self.remove_btn, "Removes the selected place")):
            b.setAccessibleName(b.text())
            b.setAccessibleDescription(desc)
            row.addWidget(b)
        lay.addLayout(row)
        self.frame_label = QLabel()
        self.frame_label.setStyleSheet("color: gray;")
        self.frame_label.setWordWrap(True)
        lay.addWidget(self.frame_label)
        self.add_btn.clicked.connect(self.add_at_target)
        self.here_btn.clicked.connect(self.add_here)
        self.remove_btn.clicked.connect(self.remove_selected)
        model.placesChanged.connect(self._on_places)
        self._on_places(model.places)

    def _new(self, x: float, y: float, heading_deg: float | None) -> bool:
        name = self.name.text().strip()
        if not name:
            self.model.message.emit("Give the place a name first")
            self.name.setFocus()
            return False
        try:
            place = Place(name, round(x, 2), round(y, 2), heading_deg)
        except PlacesError as e:
            self.model.message.emit(f"Place refused: {e}")
            return False
        if self.model.add_place(place):
            self.name.clear()
            self.model.message.emit(f"Place added: {place.name} at x {place.x:.2f} m, y {place.y:.2f} m")
            return True
        return False

    def add_at_target(self) -> bool:
        return self._new(*self.model.target, None)

    def add_here(self) -> bool:
        x, y, heading = self.model.chair_pose()
        return self._new(x, y, round(math.degrees(heading), 1))

    def remove_selected(self) -> None:
        item = self.list.currentItem()
        if item is not None:
            self.model.remove_place(item.data(Qt.ItemDataRole.UserRole))

    def _on_activated(self, item: QListWidgetItem) -> None:
        name = item.data(Qt.ItemDataRole.UserRole)
        for p in self.model.places:
            if p.name == name:
                self.model.choose_place(p)

    def _on_places(self, places: list[Place]) -> None:
        self.list.clear()
        for p in places:
            heading = "" if p.heading_deg is None else f", {p.heading_deg:.0f}°"
            item = QListWidgetItem(f"{p.name}   ({p.x:.2f}, {p.y:.2f}) m{heading}")
            item.setData(Qt.ItemDataRole.UserRole, p.name)
            self.list.addItem(item)
        self.remove_btn.setEnabled(bool(places))
        frame = self.model.places_frame
        self.frame_label.setText(f"Coordinates: {frame}" if frame else "Coordinates: the world's frame")


class QtAccessPanel(QGroupBox):
    """How the operator reaches the operator screen: the switch mode, the scan interval, the keys, the dwell
    click, the Resume hold, the spoken confirmations. A refused value turns its field red and says why; the
    last valid settings stay in force."""

    changed = Signal(object)  # AccessSettings
    lockRequested = Signal()

    def __init__(self, access: AccessSettings, parent: QWidget | None = None) -> None:
        super().__init__("Operator access", parent)
        self.access = access
        form = QFormLayout(self)
        self.mode = QComboBox()
        self.mode.setObjectName("access.mode")
        self.mode.addItems(list(MODES))
        self.interval = self._seconds("access.scan_interval_s", 0.3, 10.0)
        self.dwell = self._seconds("access.dwell_s", 0.0, 5.0)
        self.dwell.setSpecialValueText("off")
        self.hold = self._seconds("access.resume_hold_s", 1.0, 5.0)
        self.select_keys = QLineEdit()
        self.select_keys.setObjectName("access.select_keys")
        self.next_keys = QLineEdit()
        self.next_keys.setObjectName("access.next_keys")
        self.speak = QCheckBox("Spoken confirmations")
        self.speak.setObjectName("access.speak")
        self.error = QLabel()
        self.error.setStyleSheet("color: #c22;")
        self.error.setWordWrap(True)
        self.lock_btn = QPushButton("Lock: operator screen")
        self.lock_btn.setObjectName("lock")
        self.lock_btn.setToolTip("Switch to the operator's screen and hide these settings (Ctrl+Alt+U unlocks)")
        rows = ((self.mode, "Switch mode", "single-switch: automatic scanning; two-switch: next and select; "
                 "keyboard: arrows, Tab and Enter; mouse: click, or rest the pointer (dwell)"),
                (self.interval, "Scan interval", "How long the highlight rests on each tile [s]"),
                (self.select_keys, "Select keys", "The keys a switch press sends, comma-separated (Space, Return, F1)"),
                (self.next_keys, "Next keys", "Two switches or keyboard: the keys that move the highlight"),
                (self.dwell, "Dwell click", "A pointer resting this long on a tile clicks it [s]; off: no dwell"),
                (self.hold, "Resume hold", "How long the switch is held on Resume after a stop [s]"))
        for w, label, tip in rows:
            w.setToolTip(tip)
            w.setAccessibleName(label)
            w.setAccessibleDescription(tip)
            form.addRow(label, w)
        self.speak.setAccessibleName("Spoken confirmations")
        self.speak.setAccessibleDescription("Say 'Preview ready', 'Going' and 'Stopped' where a speech engine exists")
        self.lock_btn.setAccessibleName("Lock: operator screen")
        self.lock_btn.setAccessibleDescription(self.lock_btn.toolTip())
        form.addRow("", self.speak)
        form.addRow(self.error)
        form.addRow(self.lock_btn)
        self.show_access(access)
        self.mode.currentTextChanged.connect(lambda _t: self._commit())
        for spin in (self.interval, self.dwell, self.hold):
            spin.valueChanged.connect(lambda _v: self._commit())
        for edit in (self.select_keys, self.next_keys):
            edit.editingFinished.connect(self._commit)
        self.speak.toggled.connect(lambda _on: self._commit())
        self.lock_btn.clicked.connect(self.lockRequested.emit)

    @staticmethod
    def _seconds(name: str, lo: float, hi: float) -> QDoubleSpinBox:
        s = QDoubleSpinBox()
        s.setObjectName(name)
        s.setRange(lo, hi)
        s.setDecimals(1)
        s.setSingleStep(0.1)
        s.setSuffix(" s")
        s.setKeyboardTracking(False)
        return s

    def show_access(self, access: AccessSettings) -> None:
        widgets = (self.mode, self.interval, self.dwell, self.hold, self.select_keys, self.next_keys, self.speak)
        for w in widgets:
            w.blockSignals(True)
        try:
            self.mode.setCurrentText(access.mode)
            self.interval.setValue(access.scan_interval_s)
            self.dwell.setValue(access.dwell_s)
            self.hold.setValue(access.resume_hold_s)
            self.select_keys.setText(access.select_keys)
            self.next_keys.setText(access.next_keys)
            self.speak.setChecked(access.speak)
        finally:
            for w in widgets:
                w.blockSignals(False)

    def _commit(self) -> None:
        dwell = self.dwell.value()
        try:
            access = AccessSettings(mode=self.mode.currentText(), scan_interval_s=self.interval.value(),
                                    select_keys=self.select_keys.text(), next_keys=self.next_keys.text(),
                                    dwell_s=0.0 if dwell < 0.5 else dwell, resume_hold_s=self.hold.value(),
                                    speak=self.speak.isChecked())
        except ValueError as e:
            self.error.setText(f"Refused: {e}")
            return
        self.error.setText("")
        if access != self.access:
            self.access = access
            self.changed.emit(access)


class QtSourcesPanel(QGroupBox):
    """World (scenario), sensor source and drive link (with the serial port list)."""

    scenarioRequested = Signal(str)  # a built-in name or a file path
    openScenarioRequested = Signal()

    SENSORS = (("Simulated camera", "sim"), ("Kinect (libfreenect)", "freenect"),
               ("RealSense D400 (pyrealsense2)", "realsense"), ("Replay recording…", "replay"))
    # the cameras of ``sensor.model``, by name; their view and range come from SENSOR_MODELS (model_label)
    MODEL_NAMES = {"kinect_v1": "Kinect v1", "realsense_d435": "RealSense D435", "realsense_d455": "RealSense D455"}
    DRIVES = (("Simulated chair", "sim"), ("Serial bridge", "bridge"), ("WHILL Model C/CR", "whill"))

    def __init__(self, model: SessionModel, scenarios: dict[str, str], parent: QWidget | None = None) -> None:
        super().__init__("World and hardware", parent)
        self.model = model
        lay = QVBoxLayout(self)
        form = QFormLayout()
        lay.addLayout(form)
        row = QHBoxLayout()
        self.scenario = QComboBox()
        self.scenario.setObjectName("scenario")
        for name, desc in scenarios.items():
            self.scenario.addItem(name, name)
            self.scenario.setItemData(self.scenario.count() - 1, desc, Qt.ItemDataRole.ToolTipRole)
        self.scenario.activated.connect(lambda i: self.scenarioRequested.emit(self.scenario.itemData(i)))
        row.addWidget(self.scenario, 1)
        open_btn = QPushButton("Open…")
        open_btn.setToolTip("Load a scenario file (TOML)")
        open_btn.setAccessibleName("Open scenario file")
        open_btn.clicked.connect(self.openScenarioRequested.emit)
        row.addWidget(open_btn)
        form.addRow("World", row)
        self.sensor = QComboBox()
        self.sensor.setObjectName("sensor")
        for label, spec in self.SENSORS:
            self.sensor.addItem(label, spec)
        self.replay_path = QLineEdit()
        self.replay_path.setPlaceholderText("recording path (replay)")
        form.addRow("Sensor", self.sensor)
        form.addRow("", self.replay_path)
        # the camera model (sensor.model): the simulated camera's view in the preview, and the nominal
        # figures a live or recorded camera's own intrinsics then replace
        self.sensor_model = QComboBox()
        self.sensor_model.setObjectName("sensor_model")
        for name in SENSOR_MODELS:
            self.sensor_model.addItem(model_label(name, self.MODEL_NAMES.get(name, name)), name)
        self.sensor_model.setToolTip("The depth camera the preview simulates (its field of view, minimum and "
                                     "maximum range, depth noise): sensor.model")
        self.sensor_model.activated.connect(self._on_model_chosen)
        form.addRow("Camera model", self.sensor_model)
        self.drive = QComboBox()
        self.drive.setObjectName("drive")
        for label, spec in self.DRIVES:
            self.drive.addItem(label, spec)
        form.addRow("Drive", self.drive)
        prow = QHBoxLayout()
        self.port = QComboBox()
        self.port.setObjectName("port")
        self.port.setEditable(True)
        self.port.setToolTip("Serial port of the drive link")
        prow.addWidget(self.port, 1)
        refresh = QPushButton("↻")
        refresh.setToolTip("Refresh the list of serial ports")
        refresh.setAccessibleName("Refresh serial ports")
        refresh.clicked.connect(self.refresh_ports)
        prow.addWidget(refresh)
        form.addRow("Port", prow)
        self.bench_test = QCheckBox("Chair on blocks (bench test)")
        self.bench_test.setObjectName("bench_test")
        self.bench_test.setToolTip("A real drive with a sensor that does not see the room (simulated or replayed) "
                                   "moves the wheels blind: allowed only with the chair on blocks")
        form.addRow("", self.bench_test)
        for w in (self.sensor, self.drive):
            w.currentIndexChanged.connect(self._emit_sources)
        self.replay_path.editingFinished.connect(self._emit_sources)
        self.port.currentTextChanged.connect(self._emit_sources)
        model.scenarioChanged.connect(self._on_scenario)
        model.paramsChanged.connect(self._on_params)
        self._on_params(model.params)
        self.refresh_ports()
        self._update_enabled()

    def refresh_ports(self) -> None:
        try:
            from serial.tools import list_ports

            ports = [p.device for p in list_ports.comports()]
        except Exception:  # no serial support on this system: the list stays empty
            ports = []
        current = self.port.currentText()
        self.port.blockSignals(True)
        self.port.clear()
        self.port.addItems(ports)
        if current:
            self.port.setCurrentText(current)
        self.port.blockSignals(False)

    def sensor_spec(self) -> str:
        spec = self.sensor.currentData()
        if spec == "replay":
            return f"replay:{self.replay_path.text().strip()}"
        if spec == "sim" and self.model.world_source:
            return f"sim:{self.model.world_source}"
        return str(spec)

    def drive_spec(self) -> str:
        spec = str(self.drive.currentData())
        if spec in ("bridge", "whill"):
            return f"{spec}:{self.port.currentText().strip()}"
        return spec

    def set_specs(self, sensor: str, drive: str) -> None:
        kind, _, arg = sensor.partition(":")
        i = self.sensor.findData(kind)
        if i >= 0:
            self.sensor.setCurrentIndex(i)
        if kind == "replay":
            self.replay_path.setText(arg)
        dkind, _, port = drive.partition(":")
        i = self.drive.findData(dkind)
        if i >= 0:
            self.drive.setCurrentIndex(i)
        if port:
            self.port.setCurrentText(port)
        self._emit_sources()

    def _update_enabled(self) -> None:
        self.replay_path.setEnabled(self.sensor.currentData() == "replay")
        self.port.setEnabled(self.drive.currentData() in ("bridge", "whill"))

    def _emit_sources(self) -> None:
        self._update_enabled()
        self.model.set_sources(self.sensor_spec(), self.drive_spec())

    def _on_model_chosen(self, index: int) -> None:
        name = str(self.sensor_model.itemData(index))
        if name != self.model.params.sensor.model:
            # sets the camera's resolution, intrinsics, range and noise (SensorParams.from_mapping)
            self.model.set_params(self.model.params.with_value("sensor.model", name))

    def _on_params(self, params: Params) -> None:
        show_choice(self.sensor_model, params.sensor.model)

    def _on_scenario(self, _scenario: Any) -> None:
        i = self.scenario.findData(self.model.world_source)
        if i < 0 and self.model.world_source:
            self.scenario.addItem(self.model.world_source, self.model.world_source)
            i = self.scenario.count() - 1
        if i >= 0:
            self.scenario.blockSignals(True)
            self.scenario.setCurrentIndex(i)
            self.scenario.blockSignals(False)
        self._emit_sources()


def show_choice(combo: QComboBox, data: str) -> None:
    """Show the entry whose data is ``data`` (a value set elsewhere: a profile, a parameter tab) without
    emitting the combo's own signals back into the model."""
    i = combo.findData(data)
    if i >= 0 and i != combo.currentIndex():
        combo.blockSignals(True)
        combo.setCurrentIndex(i)
        combo.blockSignals(False)


def model_label(name: str, title: str) -> str:
    """A camera model's entry: its name, its field of view and its range, from SENSOR_MODELS."""
    m = SENSOR_MODELS[name]
    h = 2 * math.degrees(math.atan2(0.5 * m.width_px, m.fx))
    v = 2 * math.degrees(math.atan2(0.5 * m.height_px, m.fy))
    return f"{title} ({h:.0f}° x {v:.0f}°, {m.min_range:g}-{m.max_range:g} m)"


def fix_label_size(label: QLabel, widest: str) -> None:
    """Give ``label`` the size of its widest expected text: its later texts then change no layout (a
    label of fixed size tells its layout nothing when its text changes)."""
    text = label.text()
    label.setText(widest)
    label.setFixedSize(label.sizeHint())
    label.setText(text)


def name_unnamed_controls(root: QWidget) -> list[QWidget]:
    """Give every control under ``root`` that has no accessible name one: its button text, the label of its
    form row, its tooltip's first line, or its object name, in that order. Returns the controls still without
    one (none, unless a control has none of these)."""
    from PySide6.QtWidgets import QAbstractButton, QTabBar

    labels: dict[QWidget, str] = {}
    for form in root.findChildren(QFormLayout):
        for row in range(form.rowCount()):
            label = form.itemAt(row, QFormLayout.ItemRole.LabelRole)
            field = form.itemAt(row, QFormLayout.ItemRole.FieldRole)
            text = label.widget().text() if label is not None and isinstance(label.widget(), QLabel) else ""
            if not text or field is None:
                continue
            if field.widget() is not None:
                labels[field.widget()] = text
            elif field.layout() is not None:
                for i in range(field.layout().count()):
                    w = field.layout().itemAt(i).widget()
                    if w is not None:
                        labels.setdefault(w, text)
    unnamed = []
    for w in [root, *root.findChildren(QWidget)]:
        if w.focusPolicy() == Qt.FocusPolicy.NoFocus or w.accessibleName().strip():
            continue
        name = ""
        if isinstance(w, QAbstractButton):
            name = w.text().replace("&", "").strip()
        if not name:
            name = labels.get(w, "")
            if not name:  # a form row's field is often a widget holding the editor
                p = w.parentWidget()
                while p is not None and p is not root and not name:
                    name = labels.get(p, "")
                    p = p.parentWidget()
        if not name and isinstance(w, QTabBar):
            name = "Sections: " + ", ".join(w.tabText(i) for i in range(w.count()))
        if not name:
            name = w.toolTip().splitlines()[0] if w.toolTip() else ""
        if not name:
            name = w.objectName().replace("_", " ")
        if name:
            w.setAccessibleName(name)
            if not w.accessibleDescription() and w.toolTip():
                w.setAccessibleDescription(w.toolTip())
        else:
            unnamed.append(w)
    return unnamed
