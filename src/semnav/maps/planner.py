"""The planner: a route through the overhead map's segment graph, the paper's plan along
it, and (for the waypoint baseline) the metric reference path on the same map.

The route is the cheapest walk over adjacent segments (Dijkstra; a step costs the distance
between the two segments' label points) that a robot moving forward could make: two
direction-dependent pieces of one landmark (two arms of an intersection) are never
consecutive, since that would skip the core, and consecutive non-directional segments
must be a valid vocabulary transition.

The reference path passes through the route's gates (`semnav.maps.gates`), the middle of
each boundary shared by consecutive segments, so that it visits the segments in order;
each leg between gates is A* over the map's cost grid (`semnav.maps.costmap`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semnav.errors import ConfigError
from semnav.maps.costmap import CostmapConfig, reference_path
from semnav.maps.gates import gates
from semnav.maps.graph import dijkstra
from semnav.maps.overhead import OverheadMap
from semnav.maps.plan import Plan, PlanError
from semnav.vocabulary import TRANSITIONS

# Kinds whose label point can be a waypoint; the label point of a ring or a field is
# often on the far side of the building from the way through.
WAYPOINT_KINDS = frozenset({"road", "bridge_deck", "intersection_core", "building_side"})
DETOUR_MAX = 6.0  # m a segment's label point may add to the way between its gates and still be a waypoint


def _step_allowed(omap: OverheadMap, a: int, b: int) -> bool:
    sa, sb = omap.segments[a], omap.segments[b]
    if sa.directional and sb.directional:
        return sa.landmark != sb.landmark
    if sa.directional or sb.directional:
        return True  # resolved by direction once the whole route is known
    ba, bb = sa.behaviour(), sb.behaviour()
    return ba == bb or (ba, bb) in TRANSITIONS


def find_route(omap: OverheadMap, start: int, goal: int, avoid: frozenset[int] = frozenset()) -> list[int]:
    """Cheapest segment route from `start` to `goal`, never entering `avoid`; PlanError
    when there is none."""
    pts = [s.label_point for s in omap.segments]

    def edges(cur: int):
        for nb in omap.adjacency[cur]:
            if nb not in avoid and _step_allowed(omap, cur, nb):
                yield nb, float(np.linalg.norm(pts[nb] - pts[cur]))

    cost, prev = dijkstra(start, goal, edges)
    if cost == np.inf:
        raise PlanError(f"no route on map {omap.name} from segment {start} to segment {goal}")
    route = [goal]
    while route[-1] != start:
        route.append(prev[route[-1]])
    return route[::-1]


@dataclass
class PlannedRoute:
    """What the planner returns: the plan, the segment route under it, and the metric
    reference path (K, 2) through the route's gates on the same map."""

    plan: Plan
    route: list[int]
    waypoints: np.ndarray  # (W, 2) the gates and the goal, m
    path: np.ndarray  # (K, 2) m


def waypoints_for(omap: OverheadMap, route: list[int], start_xy: np.ndarray) -> np.ndarray:
    """The baseline's metric waypoints on `omap`: the route's gates, with the label point
    of each segment between two gates where it lies on the way (a road, deck, core or band
    along a facade, and it adds at most DETOUR_MAX metres), then the final segment's label point (where a commander
    clicks "stop here")."""
    g = gates(omap, route, start_xy)
    out = [g[0]]
    for k in range(1, len(g)):
        seg = omap.segments[route[k]]
        lp = seg.label_point
        a, b = g[k - 1], g[k]
        if seg.kind in WAYPOINT_KINDS and np.linalg.norm(lp - a) + np.linalg.norm(b - lp) <= np.linalg.norm(b - a) + DETOUR_MAX:
            out.append(lp)
        out.append(b)
    out.append(omap.segments[route[-1]].label_point)
    return np.asarray(out)


def metric_path(omap: OverheadMap, route: list[int], start_xy: np.ndarray,
                cfg: CostmapConfig = CostmapConfig()) -> tuple[np.ndarray, np.ndarray]:
    """(waypoints, path): A* legs from `start_xy` through each waypoint, on `omap`,
    preferring the route's segments. The path is empty when some leg has no way through."""
    wps = waypoints_for(omap, route, start_xy)
    return wps, reference_path(omap, route, np.vstack([np.asarray(start_xy, float)[None], wps]), cfg)


def segment_of_point(omap: OverheadMap, xy: np.ndarray, what: str) -> int:
    sid = int(omap.segment_at(np.asarray(xy, float))[0])
    if sid < 0:
        raise ConfigError(f"{what} ({xy[0]:g}, {xy[1]:g}) is outside every segment of map {omap.name}")
    return sid


def plan_route(omap: OverheadMap, start_xy: np.ndarray, goal_xy: np.ndarray,
               cfg: CostmapConfig = CostmapConfig(), with_path: bool = True) -> PlannedRoute:
    """Plan from a start point to a goal point on the map (both must lie in a segment)."""
    s = segment_of_point(omap, start_xy, "start")
    g = segment_of_point(omap, goal_xy, "goal")
    if s == g:
        raise PlanError(f"start and goal are both in segment {s}; nothing to plan")
    route = find_route(omap, s, g)
    plan = Plan.from_route(omap, route)
    if with_path:
        wps, path = metric_path(omap, route, start_xy, cfg)
    else:
        wps, path = waypoints_for(omap, route, start_xy), np.zeros((0, 2))
    return PlannedRoute(plan, route, wps, path)
