"""Route planning (issue 9): a local occupancy map from the Kinect, floor plans, a weighted grid search and
the planning navigator that feeds its route to the reactive Navigator."""

from ..geometry import zone_top
from .floorplan import FloorPlan, FloorPlanError, load_floor_plan
from .local_map import FREE, OCCUPIED, UNKNOWN, LocalMap
from .params import PlannerParams
from .planning_navigator import NO_ROUTE_REASON, PlanningNavigator

__all__ = [
    "FREE",
    "NO_ROUTE_REASON",
    "OCCUPIED",
    "UNKNOWN",
    "FloorPlan",
    "FloorPlanError",
    "LocalMap",
    "PlannerParams",
    "PlanningNavigator",
    "load_floor_plan",
    "zone_top",
]
