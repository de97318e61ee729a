"""Validated, versioned parameter models (profile format ``version = 1``).

Every number is SI (m, s, rad, m/s, m/s²) unless its key ends in ``_deg`` or ``_px``.
Each field carries its unit, a one-line doc and its valid range in its metadata, so the
CLI, the profile loader and the GUI's fields all validate the same way.

A value of ``None`` on an optional field means "derive it": the zone geometry follows the
body size (see :func:`wcnav_core.dvz.zone_geometry`), so a smaller robot gets a smaller zone.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

PROFILE_VERSION = 1

# Hard caps of DESIGN.md: no profile, scenario or --set may pass them.
HARD_MAX_WHEEL_SPEED = 1.8  # [m/s]
HARD_MAX_SENSOR_TIMEOUT = 0.5  # [s]
HARD_MAX_LINK_TIMEOUT = 0.5  # [s]
HARD_MIN_MEMORY = 1.0  # [s]


class ConfigError(ValueError):
    """A parameter value, key or file is not acceptable; the message is one line for the user."""


def param(
    default: Any,
    unit: str,
    doc: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    choices: tuple[str, ...] | None = None,
    optional: bool = False,
) -> Any:
    """A dataclass field with its unit, documentation and valid range attached."""
    meta = {
        "unit": unit,
        "doc": doc,
        "lo": lo,
        "hi": hi,
        "lo_open": lo_open,
        "choices": choices,
        "optional": optional,
    }
    if isinstance(default, (list, tuple)):
        value = tuple(default)
        return field(default_factory=lambda: value, metadata=meta)
    return field(default=default, metadata=meta)


def _type_name(tp: Any) -> str:
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(tp, str(tp))


def _field_type(section_cls: type, f: dataclasses.Field) -> Any:
    hints = section_cls.__annotations__  # strings under `from __future__ import annotations`
    ann = hints[f.name]
    base = ann.replace(" | None", "").strip()
    return {"float": float, "int": int, "bool": bool, "str": str}.get(base, base)


def _coerce(section: str, section_cls: type, f: dataclasses.Field, value: Any) -> Any:
    """Type-check and range-check one value; return it in its canonical type."""
    key = f"{section}.{f.name}"
    meta = f.metadata
    tp = _field_type(section_cls, f)
    if value is None:
        if meta.get("optional"):
            return None
        raise ConfigError(f"{key}: a value is required")
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        choices = meta.get("choices")
        if choices and value not in choices:
            raise ConfigError(f"{key}: must be one of {', '.join(choices)}, got {value!r}")
        return value
    if tp in (float, int):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected {_type_name(tp)}, got {value!r}")
        if tp is int:
            if isinstance(value, float):
                if not value.is_integer():
                    raise ConfigError(f"{key}: expected an integer, got {value!r}")
                value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ConfigError(f"{key}: must be a finite number, got {value!r}")
        lo, hi = meta.get("lo"), meta.get("hi")
        unit = meta.get("unit", "")
        if lo is not None:
            if meta.get("lo_open") and value <= lo:
                raise ConfigError(f"{key}: must be greater than {lo} {unit}, got {value}".replace("  ", " "))
            if not meta.get("lo_open") and value < lo:
                raise ConfigError(f"{key}: must be at least {lo} {unit}, got {value}".replace("  ", " "))
        if hi is not None and value > hi:
            raise ConfigError(f"{key}: must be at most {hi} {unit}, got {value}".replace("  ", " "))
        return value
    if tp.startswith("tuple"):
        if not isinstance(value, (list, tuple)) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
        ):
            raise ConfigError(f"{key}: expected a list of numbers, got {value!r}")
        out = tuple(float(v) for v in value)
        if not all(math.isfinite(v) for v in out):
            raise ConfigError(f"{key}: every element must be a finite number")
        default = f.default_factory() if f.default_factory is not dataclasses.MISSING else None
        if default is not None and len(out) != len(default):
            raise ConfigError(f"{key}: expected {len(default)} numbers, got {len(out)}")
        if any(b < a for a, b in itertools.pairwise(out)):
            raise ConfigError(f"{key}: the numbers must be in increasing order")
        return out
    raise ConfigError(f"{key}: unsupported type {tp}")  # pragma: no cover - programming error


class _Section:
    """Common validation for every parameter section."""

    SECTION = ""

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]
            object.__setattr__(self, f.name, _coerce(self.SECTION, type(self), f, getattr(self, f.name)))
        self._check()

    def _check(self) -> None:
        """Cross-field rules; sections override."""

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], base: Any = None) -> Any:
        names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
        for key in data:
            if key not in names:
                raise ConfigError(f"{cls.SECTION}.{key}: unknown key")
        base = base if base is not None else cls()
        return replace(base, **dict(data))

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}  # type: ignore[arg-type]


@dataclass(frozen=True)
class WheelchairParams(_Section):
    """The chair's body box and drive limits. The body box is in the wheelchair frame."""

    SECTION = "wheelchair"
    length: float = param(1.10, "m", "Body length, front to rear", lo=0.1, hi=3.0)
    width: float = param(0.65, "m", "Body width", lo=0.1, hi=2.0)
    height: float = param(1.40, "m", "Occupied height: the top of the seated user's head", lo=0.1, hi=2.5)
    axle_from_rear: float = param(0.35, "m", "Drive axle's distance from the rear of the body", lo=0.0, hi=3.0)
    wheelbase: float = param(0.55, "m", "Distance between the drive wheels (L)", lo=0.0, hi=2.0, lo_open=True)
    max_wheel_speed: float = param(
        1.0, "m/s", "Largest wheel speed ever commanded", lo=0.0, hi=HARD_MAX_WHEEL_SPEED, lo_open=True
    )
    max_accel: float = param(0.8, "m/s²", "Largest wheel acceleration", lo=0.0, hi=5.0, lo_open=True)
    max_decel: float = param(1.2, "m/s²", "Largest commanded wheel deceleration (the limiter's braking rate)", lo=0.0, hi=8.0, lo_open=True)
    # The safety gate's model of the real chair (measured by `wcnav commission`): every command is rolled
    # forward held for the latency, then braked at stop_decel to a standstill. Defaults are conservative:
    # a chair that brakes harder or answers sooner than this is safe under them; one that does worse is not.
    latency_s: float = param(0.1, "s", "Delay from a command sent to the wheels answering it (drive link and motor controller)", lo=0.0, hi=1.0)
    stop_decel: float = param(0.8, "m/s²", "Measured stopping deceleration of the chair from cruise to standstill", lo=0.05, hi=8.0)
    # The simulated chair's own response (not the gate's model): a first-order lag on each wheel, braking at
    # max_decel. The gate is tested against this chair, which it does not define.
    motor_lag_s: float = param(0.05, "s", "Time constant of the simulated chair's wheel-speed response", lo=0.0, hi=1.0)
    commissioned: bool = param(False, "", "Whether latency_s and stop_decel were measured on this chair (wcnav commission)")
    commissioned_on: str = param("", "", "Date of the commissioning run (YYYY-MM-DD), written by wcnav commission")

    def _check(self) -> None:
        if self.axle_from_rear > self.length:
            raise ConfigError("wheelchair.axle_from_rear: must not exceed wheelchair.length")

    @property
    def front(self) -> float:
        """Distance from the axle to the front of the body [m]."""
        return self.length - self.axle_from_rear


@dataclass(frozen=True)
class SensorModel:
    """One depth camera's nominal figures: what ``sensor.model`` sets (a camera's own stream, live or
    recorded, reports its exact intrinsics with every frame, and perception uses those)."""

    width_px: int
    height_px: int
    fx: float  # [px]
    fy: float  # [px]
    cx: float  # [px]
    cy: float  # [px]
    min_range: float  # [m]
    max_range: float  # [m]
    noise_sigma0: float  # [m] sigma(z) = noise_sigma0 + noise_k (z - noise_z0)^2
    noise_k: float  # [1/m]
    noise_z0: float  # [m]


#: The cameras ``sensor.model`` names.
#:
#: - ``kinect_v1``: libfreenect's example calibration at 640x480 (shared/data/README.md), range 0.5-4 m,
#:   random depth error sigma(z) = 1.2 mm + 1.9 mm/m² (z - 0.4 m)² (Nguyen, Izadi, Lovell, "Modeling
#:   Kinect sensor noise for improved 3D reconstruction and tracking", 3DIMPVT 2012).
#: - ``realsense_d435`` / ``realsense_d455``: Intel RealSense D400 Series Product Family Datasheet
#:   (document 337029): depth field of view 87° x 58° (±3°) for both; stereo baseline 50 mm (D435) and
#:   95 mm (D455); minimum depth (Min-Z) at the largest resolution about 0.28 m (D435) and 0.52 m (D455),
#:   which scales with the focal length: about 0.2 m and 0.35 m at 848x480; ideal range 0.3-3 m (D435)
#:   and 0.6-6 m (D455). Here at 848x480 with fx = fy = 430 px (square pixels: 89° x 58°, the nominal
#:   field of view within its tolerance). Depth RMS error grows with the square of distance,
#:   RMS(z) = z² subpixel / (fx baseline) with subpixel = 0.08 px (Grunnet-Jepsen, Sweetser, Woodfill,
#:   "Best-Known-Methods for Tuning Intel RealSense D400 Depth Cameras for Best Performance", Intel white
#:   paper, 2018): noise_k = 0.08 / (430 px x 0.050 m) = 3.7 mm/m² (D435), 0.08 / (430 x 0.095) = 2.0 mm/m²
#:   (D455): 15 mm and 8 mm at 2 m, within the datasheets' "<2 % at 2 m" (D435) and "<2 % at 4 m" (D455).
SENSOR_MODELS: Mapping[str, SensorModel] = MappingProxyType(dict(
    kinect_v1=SensorModel(640, 480, 594.21, 591.04, 339.5, 242.7, 0.5, 4.0, 0.0012, 0.0019, 0.4),
    realsense_d435=SensorModel(848, 480, 430.0, 430.0, 423.5, 239.5, 0.2, 3.0, 0.0, 0.08 / (430.0 * 0.050), 0.0),
    realsense_d455=SensorModel(848, 480, 430.0, 430.0, 423.5, 239.5, 0.35, 6.0, 0.0, 0.08 / (430.0 * 0.095), 0.0),
))


@dataclass(frozen=True)
class SensorParams(_Section):
    """The depth camera's model and its mount in the wheelchair frame.

    ``model`` names a camera of ``SENSOR_MODELS``; setting it (``--set sensor.model=realsense_d435``, a
    profile's ``[sensor] model = ...``) sets the resolution, intrinsics, range and noise fields to that
    camera's, and the other keys given with it (or after it) then override those.
    """

    SECTION = "sensor"
    model: str = param("kinect_v1", "", "The depth camera (sets resolution, intrinsics, range and noise)",
                       choices=tuple(SENSOR_MODELS))
    mount_x: float = param(0.25, "m", "Sensor position ahead of the axle", lo=-3.0, hi=3.0)
    mount_y: float = param(0.0, "m", "Sensor position left of the centre line", lo=-2.0, hi=2.0)
    mount_z: float = param(0.9, "m", "Sensor height above the floor", lo=0.05, hi=3.0)
    pitch_deg: float = param(15.0, "deg", "Downward pitch of the optical axis", lo=-60.0, hi=89.0)
    yaw_deg: float = param(0.0, "deg", "Yaw of the optical axis, counter-clockwise", lo=-180.0, hi=180.0)
    width_px: int = param(640, "px", "Image width", lo=8, hi=4096)
    height_px: int = param(480, "px", "Image height", lo=6, hi=4096)
    fx: float = param(594.21, "px", "Focal length along x (at width_px)", lo=1.0, hi=1e5)
    fy: float = param(591.04, "px", "Focal length along y (at height_px)", lo=1.0, hi=1e5)
    cx: float = param(339.5, "px", "Principal point x", lo=0.0, hi=4096.0)
    cy: float = param(242.7, "px", "Principal point y", lo=0.0, hi=4096.0)
    min_range: float = param(0.5, "m", "Nearest valid depth", lo=0.0, hi=20.0)
    max_range: float = param(4.0, "m", "Farthest valid depth", lo=0.0, hi=20.0, lo_open=True)
    rate_hz: float = param(30.0, "Hz", "Frame rate", lo=0.0, hi=120.0, lo_open=True)
    noise: bool = param(True, "", "Simulate the Kinect's depth noise and edge dropouts")
    min_valid_fraction: float = param(
        0.2, "", "A frame with fewer valid pixels than this fraction counts as no frame", lo=0.0, hi=1.0
    )
    disparity_a: float = param(-0.0030711, "1/m", "Raw 11-bit disparity to depth: 1/z = a*raw + b (a)", lo=-1.0, hi=1.0)
    disparity_b: float = param(3.3309495, "1/m", "Raw 11-bit disparity to depth: 1/z = a*raw + b (b)", lo=-100.0, hi=100.0)
    # The RealSense's own filters (sensors/realsense.py), all off: hole filling and temporal filtering paint over
    # the no-return pixels that mark a drop-off or a glass door, and smear a walker
    rs_decimation: int = param(1, "", "RealSense decimation filter's block size (1 = off; 2..8)", lo=1, hi=8)
    rs_spatial: bool = param(False, "", "RealSense spatial (edge-preserving smoothing) filter")
    rs_temporal: bool = param(False, "", "RealSense temporal filter (off: it smears moving people)")
    rs_hole_filling: bool = param(False, "", "RealSense hole filling (off: it hides drop-offs and glass)")
    noise_sigma0: float = param(0.0012, "m", "Depth error at noise_z0: sigma(z) = noise_sigma0 + noise_k (z - noise_z0)²",
                                lo=0.0, hi=1.0)
    noise_k: float = param(0.0019, "1/m", "Growth of the depth error with distance (see noise_sigma0)", lo=0.0, hi=1.0)
    noise_z0: float = param(0.4, "m", "Distance of the smallest depth error (see noise_sigma0)", lo=0.0, hi=20.0)

    def _check(self) -> None:
        if self.min_range >= self.max_range:
            raise ConfigError("sensor.min_range: must be less than sensor.max_range")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], base: Any = None) -> Any:
        base = base if base is not None else cls()
        if "model" in data:
            name = data["model"]
            if name not in SENSOR_MODELS:
                raise ConfigError(f"sensor.model: must be one of {', '.join(SENSOR_MODELS)}, got {name!r}")
            base = replace(base, model=name, **dataclasses.asdict(SENSOR_MODELS[name]))
        return super().from_mapping({k: v for k, v in data.items() if k != "model"}, base)

    def depth_sigma(self, z: Any) -> Any:
        """The random depth error's standard deviation [m] at depth z [m] (a number or an array)."""
        d = z - self.noise_z0
        return self.noise_sigma0 + self.noise_k * d * d


@dataclass(frozen=True)
class FlcParams(_Section):
    """The fuzzy goal tracker (paper §3.1): membership peaks and output singletons.

    The paper's Figs. 6-8 are not legible; these shapes were chosen so that the chair
    turns on the spot when the target is behind it and slows to a stop on the target.
    """

    SECTION = "flc"
    d_max: float = param(10.0, "m", "Largest distance of the navigation area (the VL shoulder)", lo=0.1, hi=1000.0)
    # Defaults chosen by driving the tracker with the kinematics alone from 200 random starts
    # (tests/unit/test_flc.py): an S peak at 0.4 m and S = 0.1 m/s make the last approach take ~3 s
    # instead of ~10 s with (0.6 m, 0.1 m/s), while VS x PL (S, B) still turns tightly enough that no
    # start needs a full loop; VB = 0.7 m/s keeps 30 % headroom under the 1.0 m/s wheel limit.
    distance_peaks: tuple[float, ...] = param(
        (0.0, 0.4, 1.2, 2.5, 4.0), "m", "Peaks of the sets VS S M L VL (triangles between neighbours; VL a shoulder to d_max)"
    )
    angle_peaks_deg: tuple[float, ...] = param(
        (-120.0, -60.0, -20.0, 0.0, 20.0, 60.0, 120.0), "deg", "Peaks of the sets NL NM NS Z PS PM PL (outer sets are shoulders)"
    )
    z: float = param(0.0, "m/s", "Output singleton Z (zero)", lo=-1.8, hi=1.8)
    s: float = param(0.1, "m/s", "Output singleton S (small)", lo=-1.8, hi=1.8)
    m: float = param(0.3, "m/s", "Output singleton M (medium)", lo=-1.8, hi=1.8)
    b: float = param(0.5, "m/s", "Output singleton B (big)", lo=-1.8, hi=1.8)
    vb: float = param(0.7, "m/s", "Output singleton VB (very big)", lo=-1.8, hi=1.8)

    def _check(self) -> None:
        if len(self.distance_peaks) != 5:
            raise ConfigError("flc.distance_peaks: expected 5 numbers")
        if len(self.angle_peaks_deg) != 7:
            raise ConfigError("flc.angle_peaks_deg: expected 7 numbers")
        if self.distance_peaks[-1] > self.d_max:
            raise ConfigError("flc.distance_peaks: the last peak must not exceed flc.d_max")
        if self.distance_peaks[0] < 0:
            raise ConfigError("flc.distance_peaks: distances must not be negative")
        if not -180.0 <= self.angle_peaks_deg[0] and self.angle_peaks_deg[-1] <= 180.0:
            raise ConfigError("flc.angle_peaks_deg: angles must lie in [-180, 180]")


@dataclass(frozen=True)
class DvzParams(_Section):
    """The 3D Deformable Virtual Zone (DVZ.md). ``None`` means derived from the body size."""

    SECTION = "dvz"
    law: str = param("robust", "", "Avoidance law: 'robust' (DVZ.md §4) or the paper's", choices=("robust", "paper"))
    c_xmin: float | None = param(None, "m", "Zone size parameter at standstill (derived from the body when unset)", lo=0.05, hi=5.0, optional=True)
    lambda_cx: float | None = param(None, "s²/m", "Growth of the zone with speed squared (derived from max_decel when unset)", lo=0.0, hi=5.0, lo_open=True, optional=True)
    zone_height: float | None = param(None, "m", "Top of the security zone (default: body height + 0.05)", lo=0.05, hi=3.0, optional=True)
    origin_height: float | None = param(None, "m", "Height z0 of the zone origin O (default: half the zone height)", lo=0.0, hi=3.0, optional=True)
    origin_back: float | None = param(None, "m", "Distance of the zone origin O behind the axle (derived when unset)", lo=-2.0, hi=3.0, optional=True)
    # I = sum (d_h/d - 1) dth dph does not depend on the bin size; a 0.15 m pole 0.45 m ahead of
    # the bumper at 0.7 m/s gives I ~ 0.014, so 0.02 let the FLC drive on until the swept-footprint
    # check had to stop the chair. 0.002 hands over at first real contact.
    i_flc_to_dvz: float = param(0.002, "", "Intrusion above which the DVZ takes over", lo=0.0, hi=1e6, lo_open=True)
    i_dvz_to_flc: float = param(0.0005, "", "Intrusion below which the FLC returns", lo=0.0, hi=1e6)
    k_v: float = param(1.0, "", "Speed gain K_V of the avoidance law", lo=0.0, hi=1e6)
    k_r: float = param(1.0, "", "Steering gain K_r of the paper's law", lo=0.0, hi=1e9)
    w_s: float = param(0.8, "rad/s", "Avoidance turn rate W_s of the robust law", lo=0.0, hi=5.0)
    kappa_a: float = param(0.1, "", "Steering saturation scale kappa_a of the robust law", lo=0.0, hi=10.0, lo_open=True)
    v_eps: float = param(0.05, "m/s", "Speed floor V_eps in the robust law's brake", lo=0.0, hi=1.0, lo_open=True)
    w_max: float = param(1.0, "rad/s", "Largest turn rate", lo=0.0, hi=10.0, lo_open=True)
    dw_max: float = param(3.0, "rad/s²", "Largest turn acceleration", lo=0.0, hi=50.0, lo_open=True)
    grid_deg: float = param(2.0, "deg", "Bin size of the (theta, phi) range grid", lo=0.25, hi=10.0)
    # +-66 deg: with O at mid-height (0.725 m for the 1.45 m zone) a floor-level obstacle 0.33 m
    # beside O (the body's side) is at -65 deg; the poles, where dth dph degenerates, stay out.
    grid_elevation_deg: float = param(66.0, "deg", "Half-range of the grid's elevation: |phi| <= this", lo=5.0, hi=85.0)
    ratio_y: float = param(math.sqrt(5.0) / 3.0, "", "Zone half-width ratio c_y / c_x (paper: sqrt5/3, O at the rear focus)", lo=0.05, hi=5.0, lo_open=True)
    ratio_z: float | None = param(None, "", "Zone half-height ratio c_z / c_x (derived: tall enough to reach the floor and the zone top)", lo=0.05, hi=20.0, lo_open=True, optional=True)
    memory_s: float = param(4.0, "s", "How long unseen obstacle points are remembered", lo=HARD_MIN_MEMORY, hi=600.0)
    memory_voxel: float = param(0.05, "m", "Voxel size of the obstacle memory", lo=0.005, hi=0.5)
    memory_radius: float = param(4.5, "m", "Radius around the chair beyond which memory is dropped", lo=0.5, hi=50.0)
    # 0.3 m kept: 0.5-1.0 m (against a slab that expired beside the lingering chair, random world
    # 20) made paper-real-static wander off and time out; memory_s = 10 s fixes world 20 but fails
    # paper-real-static the same way. Left for the next step (see the report).
    memory_keep_near: float = param(
        0.3, "m", "Remembered points this close to the body never expire by age (a stopped chair keeps its door posts)", lo=0.0, hi=2.0
    )

    def _check(self) -> None:
        if self.i_dvz_to_flc >= self.i_flc_to_dvz:
            raise ConfigError("dvz.i_dvz_to_flc: must be less than dvz.i_flc_to_dvz (hysteresis)")


@dataclass(frozen=True)
class SupervisorParams(_Section):
    """The loop's rates, watchdogs and stop rules."""

    SECTION = "supervisor"
    control_hz: float = param(20.0, "Hz", "Control loop rate", lo=1.0, hi=200.0)
    sensor_timeout_s: float = param(0.2, "s", "No valid frame for this long stops the chair", lo=0.0, hi=HARD_MAX_SENSOR_TIMEOUT, lo_open=True)
    link_timeout_s: float = param(0.3, "s", "A silent drive link for this long stops the chair", lo=0.0, hi=HARD_MAX_LINK_TIMEOUT, lo_open=True)
    blocked_timeout_s: float = param(15.0, "s", "Stopped by obstacles for this long ends the run as blocked", lo=0.5, hi=3600.0)
    safety_margin: float = param(0.05, "m", "Clearance the swept-footprint check keeps around the body", lo=0.0, hi=1.0)
    check_horizon_s: float = param(0.5, "s", "How far ahead the swept-footprint check looks (at least; the gate's roll-out to a standstill may be longer)", lo=0.05, hi=5.0)
    # a walker's speed and heading change: the gate grows a track's predicted footprint by this much per second
    track_uncertainty: float = param(0.2, "m/s", "Growth of a moving track's predicted footprint with the time ahead", lo=0.0, hi=2.0)
    # the Kinect sees 57°: a person passing beside the chair leaves the view while still beside it
    track_standing_s: float = param(1.5, "s", "A motion may not leave the chair standing, within this time after it stops, where a walker will be (nearer than standing still now)", lo=0.0, hi=10.0)
    track_coast_s: float = param(6.0, "s", "How long a walker that left the view is still predicted, walking on at its last velocity (unless the view takes in its predicted place without it)", lo=0.0, hi=30.0)
    # The heading selection (navigator.free_heading): the reactive FLC + DVZ alone drove head-on into
    # the paper's table/ball scene and wedged in a corner (stop "blocked" after 0.7 m), since the
    # FLC aims at the target through the obstacle and the DVZ only pushes away. The FLC now aims at
    # the free heading nearest the target: a straight run the body's width plus gap_margin wide that
    # is free for gap_lookahead (or up to the target). 0.12 m a side passes the paper's 1.2 m gaps.
    gap_margin: float = param(0.12, "m", "Clearance a side the heading selection keeps around the body's width", lo=0.0, hi=1.0)
    gap_margin_wide: float = param(0.15, "m", "Clearance a side the heading selection prefers when the way is that wide (else gap_margin)", lo=0.0, hi=2.0)
    gap_lookahead: float = param(2.0, "m", "How far ahead a heading must be free for the FLC to aim along it", lo=0.3, hi=10.0)
    subgoal_distance: float = param(1.2, "m", "Distance of the point along a free heading the FLC aims at (at most the target's)", lo=0.2, hi=10.0)
    gap_hysteresis: float = param(0.5, "", "Weight of staying near the last chosen heading against aiming at the target", lo=0.0, hi=10.0)
    # When the avoidance law or the swept-footprint check leave no motion, the chair used to stop
    # until "blocked" (15 s): it now tries creeping towards the free heading, then turning in place
    # towards it, each only when the swept footprint is clear.
    # The ride profile (issue 17) shapes how the chair speeds up, never how it stops: the gate's stop_decel and
    # the DVZ's lambda are the same in every setting (control.gate.RIDE_PROFILES has the figures)
    profile: str = param("normal", "", "Ride profile: comfort (gentle, jerk-limited starts), normal (the chair's limits alone) or brisk (full acceleration, jerk-limited)", choices=("comfort", "normal", "brisk"))
    creep_speed: float = param(0.15, "m/s", "Speed of the creep towards the free heading when the law leaves no motion", lo=0.0, hi=1.0)
    turn_rate: float = param(0.6, "rad/s", "Turn rate of the turn in place towards the free heading", lo=0.0, hi=3.0)
    # The FLC's rules slow it in proportion to the distance over the last metre (its VS set outputs Z): the
    # last 0.5 m took 4-8 s at 0.05-0.2 m/s, and runs timed out creeping 0.2 m short. The final approach is
    # regulated like a stop at the target instead: never slower than braking there at arrive_decel allows.
    arrive_decel: float = param(0.25, "m/s2", "Final approach, straight at the target: not slower than a stop at the target at this deceleration (0: the FLC alone)", lo=0.0, hi=2.0)
    arrive_speed: float = param(0.3, "m/s", "Final approach: the most that arrive_decel raises the FLC's speed to", lo=0.0, hi=1.0)


SECTIONS: dict[str, type[_Section]] = {
    "wheelchair": WheelchairParams,
    "sensor": SensorParams,
    "flc": FlcParams,
    "dvz": DvzParams,
    "supervisor": SupervisorParams,
}


@dataclass(frozen=True)
class Params:
    """All parameter sections; immutable, so a copy can travel to a worker thread safely."""

    wheelchair: WheelchairParams = field(default_factory=WheelchairParams)
    sensor: SensorParams = field(default_factory=SensorParams)
    flc: FlcParams = field(default_factory=FlcParams)
    dvz: DvzParams = field(default_factory=DvzParams)
    supervisor: SupervisorParams = field(default_factory=SupervisorParams)

    def with_sections(self, data: Mapping[str, Any]) -> Params:
        """Apply a mapping ``{section: {key: value}}`` (a profile or a scenario's overrides)."""
        out = self
        for name, values in data.items():
            if name not in SECTIONS:
                raise ConfigError(f"{name}: unknown section (expected one of {', '.join(SECTIONS)})")
            if not isinstance(values, Mapping):
                raise ConfigError(f"{name}: expected a table of keys")
            section = SECTIONS[name].from_mapping(values, getattr(out, name))
            out = replace(out, **{name: section})
        return out

    def with_value(self, dotted: str, value: Any) -> Params:
        """Set one ``section.key`` (the CLI's ``--set``)."""
        section, _, key = dotted.partition(".")
        if not key:
            raise ConfigError(f"{dotted}: expected section.key")
        return self.with_sections({section: {key: value}})

    def to_dict(self) -> dict[str, Any]:
        return {name: getattr(self, name).to_dict() for name in SECTIONS}


def parse_set(expr: str) -> tuple[str, Any]:
    """Parse ``section.key=VALUE`` with VALUE a TOML literal; a bare word is a string."""
    key, sep, raw = expr.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"--set {expr}: expected section.key=VALUE")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def apply_sets(params: Params, exprs: list[str] | tuple[str, ...]) -> Params:
    for expr in exprs:
        key, value = parse_set(expr)
        params = params.with_value(key, value)
    return params


def read_user_text(path: str | Path, expected: str, error: type[ConfigError] = ConfigError) -> str:
    """Read a user's UTF-8 text file; every failure is one ``error`` line naming the file."""
    p = Path(path)
    try:
        return p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise error(f"{p}: no such file") from None
    except IsADirectoryError:
        raise error(f"{p}: is a directory, expected {expected}") from None
    except UnicodeDecodeError:
        raise error(f"{p}: not a text file (expected {expected})") from None
    except OSError as e:
        raise error(f"{p}: cannot read ({e.strerror})") from None


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, turning every failure into one ConfigError line naming the file."""
    p = Path(path)
    text = read_user_text(p, "a TOML file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: not valid TOML ({e})") from None


def check_version(path: str | Path, data: Mapping[str, Any], required: bool) -> None:
    if "version" not in data:
        if required:
            raise ConfigError(f"{path}: version: missing (a profile starts with 'version = {PROFILE_VERSION}')")
        return
    v = data["version"]
    if isinstance(v, bool) or v != PROFILE_VERSION:
        raise ConfigError(f"{path}: version: unsupported version {v!r} (this wcnav reads version {PROFILE_VERSION})")


def load_profile(path: str | Path, base: Params | None = None) -> Params:
    """Load a parameter profile (TOML, ``version = 1``) on top of ``base`` (defaults)."""
    data = read_toml(path)
    check_version(path, data, required=True)
    body = {k: v for k, v in data.items() if k != "version"}
    try:
        return (base or Params()).with_sections(body)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def dump_profile(params: Params) -> str:
    """The profile as TOML text; derived (unset) values are written as comments."""
    lines = [f"version = {PROFILE_VERSION}", ""]
    for name in SECTIONS:
        section = getattr(params, name)
        lines.append(f"[{name}]")
        for f in fields(section):
            value = getattr(section, f.name)
            unit = f.metadata.get("unit", "")
            comment = f"  # [{unit}] {f.metadata.get('doc', '')}" if unit else f"  # {f.metadata.get('doc', '')}"
            if value is None:
                lines.append(f"# {f.name} = (derived){comment}")
            else:
                lines.append(f"{f.name} = {_toml_value(value)}{comment}")
        lines.append("")
    return "\n".join(lines)


def save_profile(params: Params, path: str | Path) -> None:
    """Write the profile atomically, so a failure never leaves half a file behind."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    try:
        tmp.write_text(dump_profile(params), encoding="utf-8")
        tmp.replace(p)
    except OSError as e:
        raise ConfigError(f"{p}: cannot write ({e.strerror})") from None


def field_info(section: str, key: str) -> dict[str, Any]:
    """Unit, doc and range of one key (for the GUI's fields and tooltips)."""
    cls = SECTIONS[section]
    for f in fields(cls):  # type: ignore[arg-type]
        if f.name == key:
            return dict(f.metadata)
    raise KeyError(f"{section}.{key}")
