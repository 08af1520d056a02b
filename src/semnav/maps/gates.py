"""Gates: the point where a route crosses from one overhead-map segment into the next.

Both the plan (`Plan.from_route` takes each transition's bearing near its gate) and the
planner (the baseline's waypoints and reference path pass through the gates) use them, so
they live below both (issue 19: this broke the plan <-> planner import cycle).
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Point
from shapely.ops import nearest_points

from semnav.maps.overhead import ADJACENCY_TOLERANCE, OverheadMap

GATE_CLEARANCE = 3.0  # m from walls that a gate point need not exceed


def _shared_boundary(omap: OverheadMap, a: int, b: int):
    """The boundary segments `a` and `b` share (their gap's shortest line where they do
    not touch), and its pieces of non-zero length."""
    ga, gb = omap.segments[a].geometry, omap.segments[b].geometry
    shared = ga.boundary.intersection(gb.buffer(ADJACENCY_TOLERANCE))
    if shared.is_empty:
        shared = shapely.shortest_line(ga, gb)
    return shared, [g for g in getattr(shared, "geoms", [shared]) if g.length > 0]


def _is_mouth_boundary(parts: list) -> bool:
    return len(parts) == 1 and _is_straightish(parts[0])


def is_mouth(omap: OverheadMap, a: int, b: int) -> bool:
    """Whether segments `a` and `b` meet along one straight-ish piece (a road's mouth, the
    end of a deck), which a robot drives through, rather than all round or along a
    fenced edge."""
    return _is_mouth_boundary(_shared_boundary(omap, a, b)[1])


def gates(omap: OverheadMap, route: list[int], start_xy: np.ndarray | None = None) -> np.ndarray:
    """(len(route) - 1, 2): for each consecutive pair of route segments, a point on their
    shared boundary. Where the boundary is one straight-ish piece (a road's mouth, the
    end of a deck, the line from a facade out to a corner), it is the point of its middle
    80% farthest from the map's obstacles up to GATE_CLEARANCE (the middlemost of those
    that clear it), so a path through it keeps clear of walls;
    elsewhere (a ring touches its field all round) it is the boundary point nearest the
    previous gate."""
    out = []
    here = None if start_xy is None else np.asarray(start_xy, float)
    blocked = omap.obstacle_union
    for a, b in zip(route[:-1], route[1:]):
        shared, parts = _shared_boundary(omap, a, b)
        if _is_mouth_boundary(parts):
            f = np.linspace(0.1, 0.9, 17)
            cand = shapely.line_interpolate_point(parts[0], f, normalized=True)
            clearance = shapely.distance(blocked, cand) if not blocked.is_empty else np.zeros(len(cand))
            # Enough clearance is enough: among points with GATE_CLEARANCE, the middlemost.
            score = np.minimum(clearance, GATE_CLEARANCE) - 1e-3 * np.abs(f - 0.5)
            p = shapely.get_coordinates(cand)[int(np.argmax(score))]
        else:
            ref = Point(here if here is not None else omap.segments[a].label_point)
            p = np.asarray(nearest_points(shared, ref)[0].coords[0])
        out.append(p)
        here = p
    return np.asarray(out).reshape(-1, 2)


def _is_straightish(line) -> bool:
    """A boundary piece whose ends are nearly as far apart as its length (not a ring)."""
    c = np.asarray(line.coords)
    return np.linalg.norm(c[-1] - c[0]) > 0.8 * line.length
