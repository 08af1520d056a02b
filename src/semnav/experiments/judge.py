"""The ground-truth judge of a mission: did the robot go where the plan said? (DESIGN.md section 3)

A plan names places, not labels: this bridge's deck, this facade, this junction's north
arm. A mission succeeds when the robot, without collision or water and within its time
limit,

1. visits the route's segments of the true map in order: the route is a subsequence of
   the segments it enters (a region revisited, or a later one entered early and left
   again, does not break it; a segment it passes within `visit_margin` of, cutting the
   point where three segments meet, counts as visited);
2. strays no deeper than `excursion_depth` into any segment off the route (cutting
   across the edge of a neighbouring corner or field is not a detour; driving down
   another arm is);
3. ends inside the route's final segment, the region instance the plan names, and
4. has stopped there (slower than `stopped_speed`).

The judge reads the robot's true positions on the true (clean) map; it never sees the
method or the map the method was given, so every method, 2D and 3D, is judged by the same
code. The older measure, "the plan's behaviour labels were passed in order and the last
one holds at the end", is kept as `label_success`: a secondary column that the wrong
facade of the right building passes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely

from semnav.maps.overhead import OverheadMap
from semnav.vocabulary import BEHAVIOUR_ID

# Failure reasons in the order they are tested: what ended the mission first, then where it ended.
REASONS = ("success", "collision", "hazard", "method_failed", "timeout", "wrong_region", "stopped_short",
           "skipped_region", "off_route", "not_stopped")


@dataclass(frozen=True)
class JudgeConfig:
    """Tolerances of the place judge (metres, metres per second)."""

    excursion_depth: float = 3.0  # m a robot may stray into a segment off the route: a corner's 4.5 m
    #                               reach cut on the way to a facade is not a detour; an arm is 10 m long
    visit_margin: float = 1.0  # m: a route segment passed this close to counts as visited
    stopped_speed: float = 0.2  # m/s; faster than this at the end, the robot had not stopped


@dataclass(frozen=True)
class Verdict:
    """A judged mission. `visited`: route segments reached in order (of `len(route)`);
    `final_segment`: the true-map segment it ended in (-1: none); `label_success` and
    `passed`: the behaviour-sequence measure and how many plan behaviours it passed."""

    success: bool
    reason: str
    detail: str
    visited: int
    final_segment: int
    label_success: bool
    passed: int


def describe(omap: OverheadMap, sid: int) -> str:
    """'segment 12 (building_side of building-3)', or 'no segment' for -1."""
    if sid < 0:
        return "no segment"
    s = omap.segments[sid]
    return f"segment {sid} ({s.kind} of {s.landmark})"


def segments_along(omap: OverheadMap, xy: np.ndarray) -> np.ndarray:
    """(T,) the true-map segment under each position (T, 2); a point in a gap between
    segments (a dropped sliver, a border) takes the last segment before it, or the first
    after it at the start."""
    seg = omap.segment_at(xy)
    known = np.flatnonzero(seg >= 0)
    if len(known) == 0:
        return seg
    last = np.maximum.accumulate(np.where(seg >= 0, np.arange(len(seg)), -1))
    return np.where(last >= 0, seg[np.maximum(last, 0)], seg[known[0]])


def behaviour_runs(behaviours: np.ndarray) -> list[int]:
    """The sequence of distinct consecutive ids."""
    b = np.asarray(behaviours)
    if len(b) == 0:
        return []
    keep = np.concatenate([[True], b[1:] != b[:-1]])
    return [int(x) for x in b[keep]]


def passed_in_order(required: Sequence[int], behaviours: np.ndarray) -> int:
    """How many of `required` the sequence `behaviours` visits in order (greedy: each
    required behaviour counts once the robot is in it after the previous one)."""
    k = 0
    for b in behaviour_runs(behaviours):
        if k < len(required) and b == required[k]:
            k += 1
    return k


def label_measure(plan_behaviours: Sequence[str], behaviours: np.ndarray) -> tuple[bool, int]:
    """The behaviour-sequence measure: (plan behaviours passed in order and the last one
    holds at the end, how many were passed)."""
    required = [BEHAVIOUR_ID[b] for b in plan_behaviours]
    passed = passed_in_order(required, behaviours)
    ok = passed == len(required) and len(behaviours) > 0 and int(behaviours[-1]) == required[-1]
    return ok, passed


@dataclass(frozen=True)
class _Route:
    visited: int  # route positions reached in order (1 = still in the first segment)
    deepest: float  # m, deepest excursion off the route
    deepest_segment: int  # where it was


def _follow_route(omap: OverheadMap, route: Sequence[int], xy: np.ndarray, seg: np.ndarray,
                  cfg: JudgeConfig) -> _Route:
    """How far along `route` the positions go in order (the route as a subsequence of the
    segments entered: an earlier region revisited, or a later one entered early and left
    again, does not count against it), and the deepest excursion off the route."""
    route = [int(r) for r in route]
    on_route = np.isin(seg, route)
    deepest, deepest_segment = 0.0, -1
    if (~on_route).any():
        union = shapely.union_all([omap.segments[r].geometry for r in route])
        depth = shapely.distance(union, shapely.points(xy[~on_route]))
        k = int(np.argmax(depth))
        deepest, deepest_segment = float(depth[k]), int(seg[~on_route][k])
    k, since = 0, 0  # route position reached, and the step it was reached at
    where = np.flatnonzero(on_route)
    for sid, first in zip(*_runs(seg[where])):
        at = int(where[first])
        if k + 1 < len(route) and sid == route[k + 1]:
            k, since = k + 1, at
        elif sid in route[k + 2:]:
            # a later region entered straight from this one: the ones between count as
            # visited if the way here passed within visit_margin of each (a cut corner)
            jump = route.index(sid, k + 2)
            way = shapely.points(xy[since:at + 1])
            if all(shapely.distance(omap.segments[route[j]].geometry, way).min() <= cfg.visit_margin
                   for j in range(k + 1, jump)):
                k, since = jump, at
    return _Route(k + 1, deepest, deepest_segment)


def _runs(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(value, first index) of each run of equal consecutive values."""
    if len(ids) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    first = np.flatnonzero(np.concatenate([[True], ids[1:] != ids[:-1]]))
    return ids[first], first


def judge(omap: OverheadMap, route: Sequence[int], plan_behaviours: Sequence[str], xy: np.ndarray,
          final_speed: float, behaviours: np.ndarray, collided: bool, hazard: bool, failed: bool,
          timed_out: bool, cfg: JudgeConfig = JudgeConfig()) -> Verdict:
    """Judge a finished mission from ground truth. `omap`: the true map the `route`
    (segment ids in travel order) is on; `xy` (T, 2) the robot's true positions, one per
    control step; `final_speed` (m/s) at the end; `behaviours` (T,) the true behaviour id
    per step (for the secondary label measure); whether it touched an obstacle or water,
    whether the method gave up and whether the time limit was hit."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(xy) == 0:
        raise ValueError("a mission needs at least one position to be judged")
    label_ok, passed = label_measure(plan_behaviours, behaviours)
    seg = segments_along(omap, xy)
    end = int(seg[-1])
    way = _follow_route(omap, route, xy, seg, cfg)
    n = len(route)

    def verdict(reason: str, detail: str = "") -> Verdict:
        ok = reason == "success"
        return Verdict(ok, reason, detail, way.visited, end, label_ok, passed)

    where = f"in {describe(omap, end)}"
    if collided:
        return verdict("collision", f"touched an obstacle {where}")
    if hazard:
        return verdict("hazard", f"entered water {where}")
    if failed:
        return verdict("method_failed", f"the method gave up {where}, after {way.visited}/{n} route regions")
    if timed_out:
        return verdict("timeout", f"time limit reached {where}, after {way.visited}/{n} route regions")
    goal = int(route[-1])
    if end != goal:
        if end in route:
            return verdict("stopped_short", f"stopped {where}, the plan ends in {describe(omap, goal)}")
        return verdict("wrong_region", f"ended {where}, the plan ends in {describe(omap, goal)}")
    if way.visited < n:
        return verdict("skipped_region", f"never entered {describe(omap, int(route[way.visited]))} in order "
                                         f"(region {way.visited + 1} of {n})")
    if way.deepest > cfg.excursion_depth:
        return verdict("off_route", f"went {way.deepest:.1f} m into {describe(omap, way.deepest_segment)}, "
                                    "off the plan's route")
    if final_speed > cfg.stopped_speed:
        return verdict("not_stopped", f"still moving at {final_speed:.2f} m/s at the end")
    return verdict("success")
