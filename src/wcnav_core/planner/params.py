"""Parameters of the route planner (issue 9): the local map, the cost grid and the replanning rules.

They live here rather than in ``config.Params`` for now (no ``[planner]`` profile section exists yet);
every field has its unit in its name or its doc, and a default explained where it is set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ..config import ConfigError

# ranges (lo, hi) checked at construction, so a bad value fails with one line naming the key
_RANGES: dict[str, tuple[float, float]] = {
    "resolution_m": (0.02, 1.0),
    "map_margin_m": (0.0, 50.0),
    "free_range_m": (0.0, 20.0),
    "l_hit": (0.01, 10.0),
    "l_miss": (-10.0, -0.01),
    "l_min": (-50.0, -0.01),
    "l_max": (0.01, 50.0),
    "l_occupied": (0.0, 50.0),
    "l_free": (-50.0, 0.0),
    "inflation_margin_m": (0.0, 1.0),
    "soft_radius_m": (0.0, 5.0),
    "soft_cost": (0.0, 100.0),
    "unknown_cost": (0.0, 100.0),
    "replan_period_s": (0.0, 60.0),
    "walker_horizon_s": (0.0, 30.0),
    "walker_cost": (0.0, 1000.0),
    "no_route_confirm_s": (0.0, 60.0),
    "goal_tolerance_m": (0.0, 5.0),
    "stuck_s": (0.5, 600.0),
    "recovery_turn_rate": (0.05, 2.0),
    "turn_back_deg": (45.0, 180.0),
    "backoff_m": (0.0, 2.0),
    "backoff_speed": (0.02, 0.5),
}


@dataclass(frozen=True)
class PlannerParams:
    """Local map and global planner settings. Units: m, s; log-odds are dimensionless."""

    # The grid: 0.1 m cells resolve a 0.9 m door (DVZ.md §5) with four free cells for the axle midpoint.
    resolution_m: float = 0.1  # [m] cell size of the local map
    map_margin_m: float = 3.0  # [m] room kept around start and target so the search can go around things
    # Free space is claimed only on the floor the camera sees, up to this horizontal distance from the
    # sensor (also capped by sensor.max_range): far floor returns are the noisiest (σ ≈ 2.5 cm at 4 m).
    free_range_m: float = 3.5  # [m]
    # Log-odds occupancy: one hit marks a cell occupied at once (safety first); about eight frames of
    # floor seen free (0.8 s at 10 Hz) clear a cell held at l_max, so a person who walked away is forgotten.
    l_hit: float = 0.85
    l_miss: float = -0.4
    l_min: float = -2.0
    l_max: float = 3.5
    l_occupied: float = 0.5  # a cell at or above this is occupied
    l_free: float = -0.2  # a seen cell at or below this is free; between the two it is unknown
    # Inflation: the axle midpoint must stay half the body width (plus this margin) from any occupied cell;
    # the cost then falls off to soft_radius_m (default: the body's circumscribed radius about the axle, the
    # distance at which turning on the spot cannot touch anything, plus 0.3 m).
    inflation_margin_m: float = 0.05  # [m]
    soft_radius_m: float | None = None  # [m]; None = circumscribed radius of the body about the axle
    soft_cost: float = 4.0  # extra cost per metre at the hard radius, falling linearly to 0 at soft_radius_m
    unknown_cost: float = 1.0  # extra cost per metre through unknown cells (1 = twice the cost of free floor)
    replan_period_s: float = 1.0  # [s] replan at most this often while the current route stays clear
    # The space a walker will cross in the next seconds is expensive (not lethal: it may turn): a route that
    # crosses a person's way goes behind them or waits, instead of meeting them head-on (issue 13)
    walker_horizon_s: float = 4.0  # [s] how far ahead a walker's way is predicted (constant velocity)
    walker_cost: float = 8.0  # extra cost per metre through a walker's predicted way
    no_route_confirm_s: float = 1.5  # [s] the search must fail for this long before the chair stops for good
    # Rotate-to-route recovery: standing still this long with the route's next point more than 45° off
    # the heading, the chair turns on the spot towards it (when the swept footprint check allows).
    stuck_s: float = 3.0  # [s]
    recovery_turn_rate: float = 0.4  # [rad/s]
    # With the route's next point this far behind the heading the chair turns towards it at once, moving or
    # not: the FLC would drive a wide forward arc towards it (a dead end's turn-back ran it into a corner too
    # tight to turn in), where a turn on the spot from the corridor's middle has the room.
    turn_back_deg: float = 100.0  # [deg]
    # Back-off recovery: standing still stuck_s facing the route with unknown floor just ahead (the blind
    # band between the front and the nearest floor in view, or floor poles hid), back straight off over
    # known floor this far, slowly, so the band comes into view: 0.45 m is the Jackal's blind band
    # (front 0.25 m, nearest seen floor 0.7 m ahead of the axle).
    backoff_m: float = 0.45  # [m]
    backoff_speed: float = 0.1  # [m/s]
    goal_tolerance_m: float = 0.15  # [m] the search may end in any cell this close to the target (DESIGN.md's default)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"planner.{f.name}: expected a finite number, got {value!r}")
            lo, hi = _RANGES[f.name]
            if not lo <= value <= hi:
                raise ConfigError(f"planner.{f.name}: must lie in [{lo}, {hi}], got {value}")
        if self.l_free >= self.l_occupied:
            raise ConfigError("planner.l_free: must be less than planner.l_occupied")
        if not self.l_min <= self.l_free or not self.l_occupied <= self.l_max:
            raise ConfigError("planner.l_min/l_max: must enclose l_free and l_occupied")
