"""The colours that mean the same thing everywhere: the GUI's map, 3D view and plots, and `simulate --plot`.

RGBA floats in 0..1 (Qt, OpenGL and matplotlib all take them). The core owns them so that the headless
figure and the application cannot drift apart; the GUI imports them from here.
"""

from __future__ import annotations

RGBA = tuple[float, float, float, float]

#: the path and its wheel speeds per control mode: FLC goal tracking, DVZ avoidance, STOP
MODE_COLORS: dict[str, RGBA] = {
    "FLC": (0.20, 0.75, 0.30, 1.0),
    "DVZ": (1.00, 0.55, 0.10, 1.0),
    "STOP": (0.90, 0.15, 0.15, 1.0),
}
#: the planned route (``SimResult.route``): teal, unlike the mode colours, the blue chair and the magenta target
ROUTE_COLOR: RGBA = (0.0, 0.6, 0.7, 1.0)
CHAIR_COLOR: RGBA = (0.1, 0.3, 0.8, 1.0)
TARGET_COLOR: RGBA = (200 / 255, 0.0, 160 / 255, 1.0)
#: the wheel speeds in the plots: V_R red, V_L blue; the intrusion purple
V_RIGHT_COLOR: RGBA = (200 / 255, 40 / 255, 40 / 255, 1.0)
V_LEFT_COLOR: RGBA = (40 / 255, 80 / 255, 200 / 255, 1.0)
INTRUSION_COLOR: RGBA = (120 / 255, 0.0, 160 / 255, 1.0)


def rgb255(c: RGBA) -> tuple[int, int, int]:
    """A colour as 0..255 integers (Qt pens)."""
    return (round(c[0] * 255), round(c[1] * 255), round(c[2] * 255))
