"""Named places (the kitchen, the bed, the front door): the targets an operator chooses from.

A places file is TOML, ``version = 1``, kept next to the user's profile (``alice.toml`` ->
``alice.places.toml``)::

    version = 1
    frame = "floor plan flat.yaml"      # optional: what the coordinates are measured in

    [[place]]
    name = "Kitchen"
    x = 3.2                             # [m]
    y = -1.5                            # [m]
    heading_deg = 90                    # optional: the way the chair should face there
    icon = "kitchen"                    # optional: a name the screen may show as a picture

Coordinates are in the frame of the floor plan when the user has one, else of the scenario. A file that
cannot be used is one ``PlacesError`` line naming the file, the place and the problem; saving is atomic, so a
failed save never leaves half a file (and never loses the last good one).
"""

from __future__ import annotations

import json
import math
import unicodedata
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .config import ConfigError, read_toml

PLACES_VERSION = 1
MAX_NAME_CHARS = 40  # a tile shows the name in large type: longer names do not fit
_PLACE_KEYS = ("name", "x", "y", "heading_deg", "icon")
_TOP_KEYS = ("version", "frame", "place")


class PlacesError(ConfigError):
    """A places file or a place is not acceptable; the message is one line."""


@dataclass(frozen=True)
class Place:
    """One named target [m, world frame of the floor plan or scenario]."""

    name: str
    x: float  # [m]
    y: float  # [m]
    heading_deg: float | None = None  # [deg] from +x, counter-clockwise; None: any heading
    icon: str = ""

    def __post_init__(self) -> None:
        name = self.name.strip() if isinstance(self.name, str) else self.name
        if not isinstance(name, str) or not name:
            raise PlacesError("name: a place needs a name")
        if len(name) > MAX_NAME_CHARS:
            raise PlacesError(f"name: {name[:20]!r}...: at most {MAX_NAME_CHARS} characters")
        if any(unicodedata.category(ch) == "Cc" for ch in name):
            raise PlacesError(f"name: {name!r}: no control characters")
        object.__setattr__(self, "name", name)
        for key in ("x", "y", "heading_deg"):
            v = getattr(self, key)
            if v is None and key == "heading_deg":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise PlacesError(f"{key}: expected a finite number, got {v!r}")
            object.__setattr__(self, key, float(v))
        if not isinstance(self.icon, str):
            raise PlacesError(f"icon: expected a name, got {self.icon!r}")


def places_path_for(profile: str | Path | None, default_dir: Path) -> Path:
    """Where the places of a profile live: beside it (``NAME.places.toml``), or ``default_dir/places.toml``
    for a user without a profile file."""
    if profile:
        p = Path(profile)
        return p.with_name(f"{p.stem}.places.toml")
    return default_dir / "places.toml"


def find_place(places: Iterable[Place], name: str) -> Place:
    """The place called ``name`` (case and surrounding spaces ignored); one line listing the known names if none."""
    items = list(places)
    key = name.strip().casefold()
    for p in items:
        if p.name.casefold() == key:
            return p
    known = ", ".join(p.name for p in items) or "none defined"
    raise PlacesError(f"no place called {name.strip()!r} (known places: {known})")


def check_unique(places: Iterable[Place]) -> None:
    seen: set[str] = set()
    for p in places:
        k = p.name.casefold()
        if k in seen:
            raise PlacesError(f"{p.name}: two places with this name")
        seen.add(k)


def parse_places(data: dict[str, Any], source: str = "places") -> tuple[list[Place], str]:
    """(places, frame) from a parsed TOML document."""
    if "version" not in data:
        raise PlacesError(f"{source}: version: missing (a places file starts with 'version = {PLACES_VERSION}')")
    v = data["version"]
    if isinstance(v, bool) or v != PLACES_VERSION:
        raise PlacesError(f"{source}: version: unsupported version {v!r} (this wcnav reads version {PLACES_VERSION})")
    for k in data:
        if k not in _TOP_KEYS:
            raise PlacesError(f"{source}: {k}: unknown key (expected {', '.join(_TOP_KEYS)})")
    frame = data.get("frame", "")
    if not isinstance(frame, str):
        raise PlacesError(f"{source}: frame: expected text, got {frame!r}")
    raw = data.get("place", [])
    if not isinstance(raw, list):
        raise PlacesError(f"{source}: place: expected [[place]] tables")
    out: list[Place] = []
    for i, entry in enumerate(raw, 1):
        if not isinstance(entry, dict):
            raise PlacesError(f"{source}: place {i}: expected a table")
        label = f"place {i}" + (f" ({entry['name']})" if isinstance(entry.get("name"), str) else "")
        for k in entry:
            if k not in _PLACE_KEYS:
                raise PlacesError(f"{source}: {label}: {k}: unknown key (expected {', '.join(_PLACE_KEYS)})")
        for k in ("name", "x", "y"):
            if k not in entry:
                raise PlacesError(f"{source}: {label}: {k}: missing")
        try:
            out.append(Place(entry["name"], entry["x"], entry["y"], entry.get("heading_deg"), entry.get("icon", "")))
        except PlacesError as e:
            raise PlacesError(f"{source}: {label}: {e}") from None
    try:
        check_unique(out)
    except PlacesError as e:
        raise PlacesError(f"{source}: {e}") from None
    return out, frame


def load_places(path: str | Path) -> tuple[list[Place], str]:
    """(places, frame) from a places file; every problem is one PlacesError line naming the file."""
    try:
        data = read_toml(path)
    except ConfigError as e:
        raise PlacesError(str(e)) from None
    return parse_places(data, str(path))


def _toml_str(s: str) -> str:
    # a JSON string is a valid TOML basic string for everything json.dumps writes (\uXXXX, \", \\, \n...)
    return json.dumps(s, ensure_ascii=False)


def dump_places(places: Iterable[Place], frame: str = "") -> str:
    items = list(places)
    check_unique(items)
    lines = [f"version = {PLACES_VERSION}"]
    if frame:
        lines.append(f"frame = {_toml_str(frame)}")
    for p in items:
        lines += ["", "[[place]]", f"name = {_toml_str(p.name)}", f"x = {p.x!r}  # [m]", f"y = {p.y!r}  # [m]"]
        if p.heading_deg is not None:
            lines.append(f"heading_deg = {p.heading_deg!r}")
        if p.icon:
            lines.append(f"icon = {_toml_str(p.icon)}")
    return "\n".join(lines) + "\n"


def save_places(places: Iterable[Place], path: str | Path, frame: str = "") -> None:
    """Write the places atomically (a temporary file, then a rename): a failure leaves the old file whole."""
    p = Path(path)
    text = dump_places(places, frame)
    tmp = p.with_name(p.name + ".tmp")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(p)
    except OSError as e:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise PlacesError(f"{p}: cannot write ({e.strerror})") from None
