"""`wcnav run` in a floor plan's frame (issue 18): the target by a place's name, the start pose given by the
caregiver, the planner starting from a plan generated from the simulated world itself."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_cli import ENV, wcnav

from wcnav_core.places import Place, save_places

RES = 0.05  # [m] plan resolution
# the simulated Kinect at the preview's 160 x 120 (its intrinsics scaled by 1/4): rendering 640 x 480 in real
# time on a loaded 2-core machine leaves the loop without a frame for longer than the sensor timeout
SMALL_SENSOR = [f"--set=sensor.{k}={v}" for k, v in (("width_px", 160), ("height_px", 120), ("fx", 148.5525),
                                                       ("fy", 147.76), ("cx", 84.875), ("cy", 60.675),
                                                       ("rate_hz", 15))]
ROOM = (-1.0, -2.0, 5.0, 2.0)  # [m] x0, y0, x1, y1
# a wall across the room at x = 2 with a door (gap) at y 0.6 .. 1.6: the straight line from the start is blocked
WALLS = [((2.0, -1.2, 0.5), (0.2, 1.6, 1.0)), ((2.0, 1.8, 0.5), (0.2, 0.4, 1.0))]


def _world(tmp: Path) -> Path:
    x0, y0, x1, y1 = ROOM
    lines = ["version = 1", 'name = "flat-with-a-door"', 'description = "a room split by a wall with a door"',
             "duration_s = 120", "[start]", "x = 0.0", "y = 0.0", "heading_deg = 0",
             "[target]", "x = 4.0", "y = -1.0", "tolerance_m = 0.2",
             "[room]", f"bounds = [{x0}, {y0}, {x1}, {y1}]", "height = 2.5"]
    for (c, size) in WALLS:
        lines += ["[[obstacles]]", 'kind = "box"', f"center = [{c[0]}, {c[1]}, {c[2]}]",
                  f"size = [{size[0]}, {size[1]}, {size[2]}]"]
    p = tmp / "flat.toml"
    p.write_text("\n".join(lines) + "\n")
    return p


def _plan(tmp: Path) -> Path:
    """The world's walls and boxes rasterised into a map_server plan (what a caregiver's floor plan holds)."""
    x0, y0, x1, y1 = ROOM
    nx, ny = round((x1 - x0) / RES), round((y1 - y0) / RES)
    occ = np.zeros((ny, nx), bool)  # row 0 at y0
    occ[:2, :] = occ[-2:, :] = True
    occ[:, :2] = occ[:, -2:] = True
    for (c, size) in WALLS:
        c0 = int((c[0] - size[0] / 2 - x0) / RES)
        c1 = math.ceil((c[0] + size[0] / 2 - x0) / RES)
        r0 = int((c[1] - size[1] / 2 - y0) / RES)
        r1 = math.ceil((c[1] + size[1] / 2 - y0) / RES)
        occ[r0:r1, c0:c1] = True
    img = np.where(np.flipud(occ), 0, 254).astype(np.uint8)  # image row 0 is the top (largest y)
    (tmp / "flat.pgm").write_bytes(f"P5\n{nx} {ny}\n255\n".encode() + img.tobytes())
    (tmp / "flat.yaml").write_text(f"image: flat.pgm\nresolution: {RES}\norigin: [{x0}, {y0}, 0.0]\n"
                                   "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return tmp / "flat.yaml"


@pytest.fixture
def flat(tmp_path: Path) -> dict[str, Path]:
    places = tmp_path / "alice.places.toml"
    save_places([Place("Kitchen", 3.8, -1.2), Place("Bed", 3.8, 1.4)], places, frame="floor plan flat.yaml")
    return {"world": _world(tmp_path), "plan": _plan(tmp_path), "places": places}


def test_run_reaches_a_place_by_its_name_from_the_given_start(flat, tmp_path: Path) -> None:
    from wcnav_core.record import iter_messages

    # the start differs from the world's own (0, 0, 0°): the chair stands where the caregiver says
    rec = tmp_path / "trip.mcap"
    out = wcnav("run", "--sensor", f"sim:{flat['world']}", "--drive", "sim", "--floor-plan", str(flat["plan"]),
                "--start=0.0,1.0,0", "--target", "kitchen", "--places", str(flat["places"]), "--duration", "100",
                "--record", str(rec), *SMALL_SENSOR)
    assert out.returncode == 0, out.stderr
    assert "reached" in out.stdout
    first = next(iter_messages(rec, {"/pose"})).data
    assert (first["pose"]["position"]["x"], first["pose"]["position"]["y"]) == pytest.approx((0.0, 1.0), abs=0.02)
    # the final pose is printed in the plan's frame: at the Kitchen (3.8, -1.2), beyond the wall
    x = float(out.stdout.split(" x ")[1].split(" m")[0])
    y = float(out.stdout.split(" y ")[1].split(" m")[0])
    assert math.hypot(x - 3.8, y + 1.2) < 0.3, out.stdout


@pytest.mark.parametrize(("start", "target", "message"), [
    ("0,1,0", "Garage", "no place called 'Garage' (known places: Kitchen, Bed)"),
    ("2.0,-1.0,0", "Kitchen", "inside a wall of the floor plan"),
    ("1.5,-1.0,0", "Kitchen", "the chair body overlaps a wall"),
    ("9,9,0", "Kitchen", "outside the floor plan"),
    ("1,2", "Kitchen", "expected X,Y,HEADING_DEG"),
])
def test_a_bad_place_or_start_is_one_line_and_exit_2(flat, start: str, target: str, message: str) -> None:
    out = wcnav("run", "--sensor", f"sim:{flat['world']}", "--drive", "sim", "--floor-plan", str(flat["plan"]),
                f"--start={start}", "--target", target, "--places", str(flat["places"]))
    assert out.returncode == 2, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and message in lines[0], out.stderr
    assert "Traceback" not in out.stderr and out.stdout == ""  # refused before anything moved


def test_a_place_name_without_a_places_file_is_one_line(flat, tmp_path: Path) -> None:
    import subprocess
    import sys



    out = subprocess.run([sys.executable, "-m", "wcnav_core.cli", "run", "--sensor", "sim", "--drive", "sim",
                          "--target", "Kitchen"], capture_output=True, text=True, timeout=120,
                         env={**ENV, "WCNAV_CONFIG_DIR": str(tmp_path / "empty")}, stdin=subprocess.DEVNULL)
    assert out.returncode == 2 and "no places file" in out.stderr and len(out.stderr.strip().splitlines()) == 1
