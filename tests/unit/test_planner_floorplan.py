"""Floor plans (issue 9): ROS map_server YAML + PGM, with one-line errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wcnav_core.planner import FREE, OCCUPIED, UNKNOWN, FloorPlanError, LocalMap, PlannerParams, load_floor_plan

BARN = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "barn"


def write_map(tmp: Path, pixels: np.ndarray, yaml_extra: str = "", *, header: bytes | None = None) -> Path:
    h, w = pixels.shape
    (tmp / "m.pgm").write_bytes((header or f"P5\n# a comment\n{w} {h}\n255\n".encode()) + pixels.astype(np.uint8).tobytes())
    text = yaml_extra or "image: m.pgm\nresolution: 0.5\norigin: [-1.0, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    (tmp / "m.yaml").write_text(text)
    return tmp / "m.yaml"


def test_pixels_map_to_cells_with_the_top_row_at_the_largest_y(tmp_path: Path) -> None:
    img = np.full((2, 3), 254, np.uint8)
    img[0, 0] = 0  # top-left: occupied
    img[1, 2] = 205  # bottom-right: unknown (p = 0.196..0.65)
    plan = load_floor_plan(write_map(tmp_path, img))
    assert plan.bounds == (-1.0, 2.0, 0.5, 3.0)
    assert plan.occupied[1, 0] and plan.occupied.sum() == 1
    assert not plan.free[0, 2] and not plan.occupied[0, 2]
    assert plan.free.sum() == 4
    m = LocalMap(PlannerParams(resolution_m=0.1), (-2.0, 1.0, 2.0, 4.0))
    plan.apply_to(m)
    assert m.state_at(-0.75, 2.75) == OCCUPIED
    assert m.state_at(0.25, 2.25) == UNKNOWN
    assert m.state_at(-0.25, 2.25) == FREE
    assert m.state_at(1.5, 3.5) == UNKNOWN  # outside the plan


def test_negate_and_ascii_pgm(tmp_path: Path) -> None:
    (tmp_path / "m.pgm").write_text("P2\n2 1\n255\n255 0\n")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 1\norigin: [0, 0, 0]\nnegate: 1\noccupied_thresh: 0.5\nfree_thresh: 0.5\n")
    plan = load_floor_plan(tmp_path / "m.yaml")
    assert plan.occupied.tolist() == [[True, False]] and plan.free.tolist() == [[False, True]]


@pytest.mark.parametrize(
    ("yaml", "message"),
    [
        ("image: m.pgm\nresolution: 0.5\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\n", "free_thresh: missing"),
        ("image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n", "resolution"),
        ("image: m.pgm\nresolution: 0.5\norigin: [0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n", "origin"),
        ("image: m.pgm\nresolution: 0.5\norigin: [0, 0, 1.5]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n", "rotated"),
        ("image: none.pgm\nresolution: 0.5\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n", "no such image"),
        ("image: m.pgm\nresolution: 0.5\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.1\nfree_thresh: 0.2\n", "free_thresh"),
        ("image: m.pgm\nresolution: 0.5\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.6\nfree_thresh: 0.2\ncolour: 3\n", "unknown key"),
        ("just some words\n", "expected 'key: value'"),
    ],
)
def test_bad_yaml_is_one_line(tmp_path: Path, yaml: str, message: str) -> None:
    path = write_map(tmp_path, np.zeros((2, 2)), yaml)
    with pytest.raises(FloorPlanError, match=message) as e:
        load_floor_plan(path)
    assert "\n" not in str(e.value) and str(path) in str(e.value)


def test_bad_images_are_one_line(tmp_path: Path) -> None:
    path = write_map(tmp_path, np.zeros((2, 2)), header=b"\x89PNG\r\n")
    with pytest.raises(FloorPlanError, match="not a PGM"):
        load_floor_plan(path)
    (tmp_path / "m.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes(5))
    with pytest.raises(FloorPlanError, match="truncated"):
        load_floor_plan(path)
    with pytest.raises(FloorPlanError, match="no such file"):
        load_floor_plan(tmp_path / "missing.yaml")


@pytest.mark.skipif(not (BARN / "map_files").is_dir(), reason="shared BARN data not present")
def test_reads_the_barn_maps() -> None:
    plan = load_floor_plan(BARN / "map_files" / "yaml_0.yaml")
    assert plan.occupied.shape == (66, 30) and plan.resolution == pytest.approx(0.15)
    assert plan.origin == (-4.5, 0.0)
    grid = np.load(BARN / "grid_files" / "grid_0.npy")
    assert plan.occupied.sum() >= grid.sum()  # every cylinder, plus the walls of the map
    assert not (plan.occupied & plan.free).any()
