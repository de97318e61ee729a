"""The paper-style figure of a run (Figs. 16-21): the path from above, coloured by mode, with the
obstacles and drop-offs, and V_R, V_L against time with the mode switches marked. Rendered headless (Agg)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ..palette import MODE_COLORS, ROUTE_COLOR, TARGET_COLOR, V_LEFT_COLOR, V_RIGHT_COLOR
from .result import SimResult, is_mode_switch

# the GUI's palette (wcnav_core.palette): the figure's colours mean what they mean on screen
MODE_COLOURS = MODE_COLORS


def _obstacle_patches(scenario: Any, ax: Any, t: float) -> None:
    from matplotlib.patches import Circle, Polygon

    for ob in getattr(scenario, "obstacles", ()):
        cx, cy, cz = ob.center_at(t) if hasattr(ob, "center_at") else ob.center
        bottom = cz - (ob.size[2] / 2 if ob.kind == "box" else ob.height / 2 if ob.kind == "cylinder" else ob.radius)
        # suspended obstacles are hatched: the chair may pass under them if they are high enough
        hatch = "//" if bottom > 0.05 else None
        face = "#bbbbbb" if hatch is None else "none"
        if ob.kind == "box":
            sx, sy = ob.size[0] / 2, ob.size[1] / 2
            yaw = math.radians(getattr(ob, "yaw_deg", 0.0) or 0.0)
            c, s = math.cos(yaw), math.sin(yaw)
            pts = [(cx + c * px - s * py, cy + s * px + c * py) for px, py in ((sx, sy), (-sx, sy), (-sx, -sy), (sx, -sy))]
            ax.add_patch(Polygon(pts, closed=True, facecolor=face, edgecolor="k", hatch=hatch, lw=0.8))
        else:
            ax.add_patch(Circle((cx, cy), ob.radius, facecolor=face, edgecolor="k", hatch=hatch, lw=0.8))
        if hatch is not None:
            ax.annotate(f"{bottom:.2f} m", (cx, cy), fontsize=7, ha="center", va="center")


def _dropoff_patches(scenario: Any, ax: Any) -> None:
    """Drop-off regions: dark, with a yellow edge (the GUI's colours), and their depth."""
    from matplotlib.patches import Circle, Polygon

    for d in getattr(scenario, "dropoffs", ()):
        cx, cy = d.center
        style = {"facecolor": "#1a1a1f", "edgecolor": "#ffc700", "lw": 1.5, "alpha": 0.85}
        if d.kind == "box":
            sx, sy = d.size[0] / 2, d.size[1] / 2
            c, s = math.cos(math.radians(d.yaw_deg)), math.sin(math.radians(d.yaw_deg))
            pts = [(cx + c * px - s * py, cy + s * px + c * py) for px, py in ((sx, sy), (-sx, sy), (-sx, -sy), (sx, -sy))]
            ax.add_patch(Polygon(pts, closed=True, **style))
        else:
            ax.add_patch(Circle((cx, cy), d.radius, **style))
        ax.annotate(f"-{d.depth:.2f} m", (cx, cy), fontsize=7, ha="center", va="center", color="#ffc700")


def plot_result(result: SimResult, scenario: Any, path: str | Path) -> None:
    """Write the figure as a PNG (or any format matplotlib infers from the suffix)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 5), dpi=110)
    ax, axv = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    room = getattr(scenario, "room", None)
    if room is not None:
        x0, y0, x1, y1 = room.bounds
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="k", lw=2)
    t_end = result.samples[-1].t if result.samples else 0.0
    _dropoff_patches(scenario, ax)
    _obstacle_patches(scenario, ax, 0.0)
    moving = [ob for ob in getattr(scenario, "obstacles", ()) if getattr(ob, "is_moving", False)]
    for ob in moving:
        xs, ys = [], []
        for s in result.samples[:: max(1, len(result.samples) // 50)]:
            c = ob.center_at(s.t)
            xs.append(c[0])
            ys.append(c[1])
        ax.plot(xs, ys, ":", color="#9467bd", lw=1, label="moving obstacle")
    samples = result.samples
    for a, b in zip(samples, samples[1:]):
        ax.plot([a.x, b.x], [a.y, b.y], color=MODE_COLOURS.get(a.mode, "k"), lw=2)
    if result.route:
        rx, ry = zip(*result.route)
        ax.plot(rx, ry, "--", color=ROUTE_COLOR, lw=1, label="planned route")
    start, target = scenario.start, scenario.target
    ax.plot(start.x, start.y, "o", color="k", label="start")
    ax.plot(target.x, target.y, "+", color=TARGET_COLOR, ms=14, mew=3, label="target")
    for mode, colour in MODE_COLOURS.items():
        ax.plot([], [], color=colour, lw=2, label=mode)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(result.verdict().split(" — ")[0], fontsize=9)
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)

    ts = [s.t for s in samples]
    axv.plot(ts, [s.v_right for s in samples], label="V_R", color=V_RIGHT_COLOR)
    axv.plot(ts, [s.v_left for s in samples], label="V_L", color=V_LEFT_COLOR)
    switches = 0
    for a, b in zip(samples, samples[1:]):
        if is_mode_switch(a.mode, b.mode):  # what the verdict's "mode switches" counts
            switches += 1
            axv.axvline(b.t, color=MODE_COLOURS[b.mode], lw=0.8, ls="--")
        if a.mode == "STOP":  # a stop is not a switch: shaded for as long as it lasts
            axv.axvspan(a.t, b.t, color=MODE_COLOURS["STOP"], alpha=0.25, lw=0)
    axv.set_xlabel("time [s]")
    axv.set_ylabel("wheel speed [m/s]")
    axv.set_xlim(0, max(t_end, 1e-3))
    axv.set_title(f"wheel speeds; {switches} mode switches (dashed); STOP shaded",
                  fontsize=9)
    axv.legend(fontsize=8)
    axv.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(str(path))
