"""The places file: round trip, one-line errors, atomic save, lookup by name."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from wcnav_core.places import (
    MAX_NAME_CHARS,
    Place,
    PlacesError,
    dump_places,
    find_place,
    load_places,
    places_path_for,
    save_places,
)

PLACES = [Place("Kitchen", 3.2, -1.5, 90.0, "kitchen"), Place("Bed", -2.0, 4.0), Place('Desk "A" \\ ü', 0.5, 0.25)]


def test_save_and_load_give_the_same_places(tmp_path: Path) -> None:
    p = tmp_path / "u.places.toml"
    save_places(PLACES, p, frame="floor plan flat.yaml")
    places, frame = load_places(p)
    assert places == PLACES
    assert frame == "floor plan flat.yaml"
    assert p.read_text(encoding="utf-8").startswith("version = 1\n")


names = st.text(st.characters(min_codepoint=32, exclude_categories=("Cs", "Cc")), min_size=1, max_size=MAX_NAME_CHARS)
coords = st.floats(-1e4, 1e4, allow_nan=False)


@given(st.lists(st.tuples(names, coords, coords, st.none() | st.floats(-360, 360)), max_size=6))
def test_any_valid_places_round_trip(rows: list) -> None:
    import tomllib

    from wcnav_core.places import parse_places

    places, seen = [], set()
    for name, x, y, h in rows:
        if not name.strip() or name.strip().casefold() in seen:
            continue
        seen.add(name.strip().casefold())
        places.append(Place(name, x, y, h))
    back, _ = parse_places(tomllib.loads(dump_places(places)))
    assert back == places


@pytest.mark.parametrize("text, expected", [
    ("x = 1", "version: missing"),
    ("version = 2", "unsupported version 2"),
    ("version = 1\ncolour = 1", "colour: unknown key"),
    ("version = 1\n[[place]]\nname = 'A'\nx = 1", "place 1 (A): y: missing"),
    ("version = 1\n[[place]]\nname = 'A'\nx = 1\ny = 'two'", "place 1 (A): y: expected a finite number"),
    ("version = 1\n[[place]]\nname = 'A'\nx = 1\ny = nan", "y: expected a finite number"),
    ("version = 1\n[[place]]\nname = ' '\nx = 1\ny = 2", "a place needs a name"),
    ("version = 1\n[[place]]\nname = \"A\\u0007\"\nx = 1\ny = 2", "no control characters"),
    ("version = 1\n[[place]]\nname = 'A'\nx = 1\ny = 2\nsize = 3", "size: unknown key"),
    ("version = 1\n[[place]]\nname = 'A'\nx = 1\ny = 2\n[[place]]\nname = 'a'\nx = 0\ny = 0", "two places"),
    ("version = 1\nplace = 3", "expected [[place]] tables"),
    ("version = 1\n[[place]\n", "not valid TOML"),
])
def test_a_bad_file_is_one_line_naming_the_file(tmp_path: Path, text: str, expected: str) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(text, encoding="utf-8")
    with pytest.raises(PlacesError) as e:
        load_places(p)
    msg = str(e.value)
    assert expected in msg and str(p) in msg and "\n" not in msg


def test_a_missing_file_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(PlacesError, match="no such file"):
        load_places(tmp_path / "none.toml")


def test_a_failed_save_keeps_the_old_file(tmp_path: Path) -> None:
    p = tmp_path / "u.places.toml"
    save_places(PLACES[:1], p)
    before = p.read_bytes()
    (tmp_path / "u.places.toml.tmp").mkdir()  # the temporary file cannot be written
    with pytest.raises(PlacesError, match="cannot write"):
        save_places(PLACES, p)
    assert p.read_bytes() == before


def test_duplicate_names_are_not_saved(tmp_path: Path) -> None:
    with pytest.raises(PlacesError, match="two places"):
        save_places([Place("Bed", 0, 0), Place(" bed ", 1, 1)], tmp_path / "p.toml")
    assert not (tmp_path / "p.toml").exists()


def test_find_place_ignores_case_and_lists_the_known_names() -> None:
    assert find_place(PLACES, " kitchen ").x == 3.2
    with pytest.raises(PlacesError, match=r"no place called 'Garage' \(known places: Kitchen, Bed"):
        find_place(PLACES, "Garage")


def test_the_places_file_lives_beside_the_profile(tmp_path: Path) -> None:
    assert places_path_for(tmp_path / "alice.toml", tmp_path / "cfg") == tmp_path / "alice.places.toml"
    assert places_path_for(None, tmp_path / "cfg") == tmp_path / "cfg" / "places.toml"
