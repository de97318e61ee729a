"""The result of one simulated run: the JSON of DESIGN.md (`wcnav simulate --json`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .ride import RideFigures

# "fell": part of the body's footprint went over a drop-off (a kerb, a stair, a hole); a safety failure
# like "collision", and counted with the collisions wherever runs are tallied
OUTCOMES = ("reached", "collision", "fell", "timeout", "no_route", "blocked", "stopped")


@dataclass(frozen=True)
class Sample:
    """One control tick: the pose at ``t`` and the wheel speeds applied from ``t`` to the next sample."""

    t: float  # [s]
    x: float  # [m]
    y: float  # [m]
    heading_rad: float  # [rad]
    v_left: float  # [m/s]
    v_right: float  # [m/s]
    mode: str  # FLC | DVZ | STOP
    intrusion: float  # I, dimensionless

    def to_dict(self) -> dict[str, Any]:
        return {
            "t": round(self.t, 4),
            "x": self.x,
            "y": self.y,
            "heading_rad": self.heading_rad,
            "v_left": self.v_left,
            "v_right": self.v_right,
            "mode": self.mode,
            "intrusion": self.intrusion,
        }


@dataclass(frozen=True)
class Contact:
    """A contact of the body with a solid: when [s], with what, and of which kind - ``driven_into`` (the chair
    moved, |v| > 0.02 m/s or |w| > 0.05 rad/s, at some time in the second before) or
    ``struck_while_standing`` (something moved into a chair that stood still)."""

    t: float
    obstacle: str
    kind: str

    def to_dict(self) -> dict[str, Any]:
        return {"t": round(self.t, 4), "obstacle": self.obstacle, "kind": self.kind}


def is_mode_switch(before: str, after: str) -> bool:
    """What ``mode_switches`` counts, the plot marks and the GUI's verdict names: a change between goal
    tracking and avoidance (FLC <-> DVZ), the hysteresis switch of the paper. A STOP (the supervisor's, or
    the end of the run) is not a switch; the plot shades it separately."""
    return before != after and {before, after} == {"FLC", "DVZ"}


@dataclass
class SimResult:
    scenario: str
    outcome: str = "timeout"
    reason: str = ""
    time_s: float = 0.0
    path_length_m: float = 0.0
    min_clearance_m: float = float("inf")
    mode_switches: int = 0
    max_intrusion: float = 0.0
    collision_t: float | None = None  # [s] the first contact, or the moment the body went over a drop-off
    samples: list[Sample] = field(default_factory=list)
    route: list[tuple[float, float]] = field(default_factory=list)  # the first plan, from the start
    replans: int = 0  # how many different routes the planner produced during the run
    contacts: list[Contact] = field(default_factory=list)  # the first contact, if any
    # the gate's command (v_left, v_right) [m/s] of each control tick, beside the applied speeds of samples
    commands: list[tuple[float, float]] = field(default_factory=list)
    ride: RideFigures | None = None  # the ride figures (sim/ride.py), set when the run ends
    # the world's drop-offs (issue 15): the body footprint's least distance [m] to any over the run, and which
    # (``Dropoff.describe``); None / "" in a world without drop-offs
    dropoff_clearance_m: float | None = None
    nearest_dropoff: str = ""

    @property
    def reached(self) -> bool:
        return self.outcome == "reached"

    @property
    def collided(self) -> bool:
        """The run failed safety: the body touched a solid, or went over a drop-off (``fell``)."""
        return self.outcome in ("collision", "fell")

    @property
    def fell(self) -> bool:
        return self.outcome == "fell"

    def verdict(self) -> str:
        """One line for the user, with units."""
        clr = "n/a" if self.min_clearance_m == float("inf") else f"{self.min_clearance_m:.2f} m"
        head = {
            "reached": "reached the target",
            "collision": f"COLLISION at t = {self.collision_t:.2f} s" if self.collision_t is not None else "COLLISION",
            "timeout": "did not reach the target in time",
            "fell": f"FELL over a drop-off at t = {self.collision_t:.2f} s" if self.collision_t is not None else "FELL",
            "no_route": "no route to the target",
            "blocked": "blocked: no way on",
            "stopped": "stopped",
        }[self.outcome]
        extra = f" ({self.reason})" if self.reason and self.reason != head else ""
        # the drop-off the run came nearest, named (a fall names it in its reason already)
        drop = (f", nearest drop-off {self.dropoff_clearance_m:.2f} m away ({self.nearest_dropoff})"
                if self.dropoff_clearance_m is not None and self.outcome != "fell" else "")
        return (
            f"{self.scenario}: {head}{extra} — time {self.time_s:.1f} s, path {self.path_length_m:.2f} m, "
            f"min clearance {clr}{drop}, {self.mode_switches} mode switches (FLC/DVZ), max intrusion {self.max_intrusion:.3g}"
        )

    def to_json_dict(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "outcome": self.outcome,
            "reason": self.reason,
            "reached": self.reached,
            "collided": self.collided,
            "fell": self.fell,
            "time_s": self.time_s,
            "path_length_m": self.path_length_m,
            "min_clearance_m": None if self.min_clearance_m == float("inf") else self.min_clearance_m,
            "dropoff_clearance_m": self.dropoff_clearance_m,
            "nearest_dropoff": self.nearest_dropoff,
            "mode_switches": self.mode_switches,
            "max_intrusion": self.max_intrusion,
            "route": [list(p) for p in self.route],
            "replans": self.replans,
            "contacts": [c.to_dict() for c in self.contacts],
            "ride": self.ride.to_dict() if self.ride is not None else None,
            "trajectory": [s.to_dict() for s in self.samples],
        }
