"""The plan of the paper (section II): P = ((C_s1, C_g1), ..., (C_sm, C_gm)) with
C_g of step p equal to C_s of step p + 1, each step carrying the bearing from the start
segment's centroid G_s to the goal segment's G_g (world frame, rad, ENU, counter-clockwise
from east).

A plan is what the semantic method receives; it holds no metric position beyond those
bearings. The segment ids it may carry tie each step to the map it was drawn on (the
waypoint baseline needs them to plan metric paths on that map); a plan a person writes
may leave them out.

File format (JSON or YAML, by suffix):

    map: suburban            # optional, the map the plan was drawn on
    map_hash: 3f9c0d2e81a4b7c5   # optional, that map's fingerprint: running it on another map is refused
    steps:
      - {start: approach_bridge, goal: on_bridge, bearing_deg: 88.0, start_segment: 2, goal_segment: 0}
      - {start: on_bridge, goal: exit_bridge, bearing_deg: 91.5}
      - {start: exit_bridge, goal: road, bearing: 1.58}     # bearing in rad, or bearing_deg

"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from shapely.geometry import Point
from shapely.geometry.base import BaseGeometry

from semnav.artifacts import atomic_path
from semnav.errors import SemnavError
from semnav.maps.gates import gates
from semnav.maps.overhead import OverheadMap
from semnav.world.geojson import read_text
from semnav.vocabulary import BEHAVIOURS, TRANSITIONS


class PlanError(SemnavError, ValueError):
    """A plan that does not chain or holds an impossible transition; names the step."""


@dataclass(frozen=True)
class PlanStep:
    """One subgoal (C_s, C_g): go from behaviour `start` to behaviour `goal`, heading
    roughly along `bearing` (rad, world frame, counter-clockwise from east)."""

    start: str
    goal: str
    bearing: float
    start_segment: int | None = None
    goal_segment: int | None = None

    def to_dict(self) -> dict:
        d = {"start": self.start, "goal": self.goal, "bearing_deg": round(float(np.rad2deg(self.bearing)), 3)}
        if self.start_segment is not None:
            d["start_segment"] = int(self.start_segment)
        if self.goal_segment is not None:
            d["goal_segment"] = int(self.goal_segment)
        return d


@dataclass
class Plan:
    """A validated sequence of PlanSteps. `behaviours` is the chain C_s1, C_g1, ..., C_gm."""

    steps: list[PlanStep]
    map_name: str | None = None
    landmarks: list[str] = field(default_factory=list)
    route: list[int] | None = None  # every segment passed, in order (finer than the steps); for the baseline
    map_hash: str | None = None  # the fingerprint of the map it was drawn on (OverheadMap.fingerprint)

    def __post_init__(self) -> None:
        validate_steps(self.steps)

    @property
    def behaviours(self) -> list[str]:
        return [self.steps[0].start] + [s.goal for s in self.steps]

    @property
    def segments(self) -> list[int | None]:
        return [self.steps[0].start_segment] + [s.goal_segment for s in self.steps]

    def __len__(self) -> int:
        return len(self.steps)

    @classmethod
    def from_route(cls, omap: OverheadMap, route: list[int], behaviours: list[str] | None = None) -> "Plan":
        """The plan along `route` (segment ids in travel order) on `omap`: consecutive
        segments of the same behaviour merge into one, bearings come from the map's
        centroids. `behaviours` overrides the behaviours resolved from the route (used
        to keep a distorted map's plan speaking the true route's behaviours)."""
        if len(route) < 2:
            raise PlanError("a plan needs a route through at least two segments")
        names = behaviours if behaviours is not None else omap.resolve_behaviours(route)
        # Runs of equal behaviour: (behaviour, first segment, last segment).
        runs: list[list] = []
        for sid, b in zip(route, names):
            if runs and runs[-1][0] == b:
                runs[-1][2] = sid
            else:
                runs.append([b, sid, sid])
        if len(runs) < 2:
            raise PlanError(f"the route stays in {runs[0][0]}; a plan needs at least one transition")
        gate_of = {(a, b): g for a, b, g in zip(route[:-1], route[1:], gates(omap, list(route)))}
        steps = []
        for (b0, _, s_last), (b1, g_first, _) in zip(runs[:-1], runs[1:]):
            bearing = transition_bearing(omap.segments[s_last].geometry, omap.segments[g_first].geometry,
                                         gate_of[s_last, g_first])
            steps.append(PlanStep(b0, b1, bearing, int(s_last), int(g_first)))
        lms = []
        for sid in route:
            lm = omap.segments[sid].landmark
            if lm in omap.landmarks and lm not in lms:
                lms.append(lm)
        return cls(steps, omap.name, lms, [int(r) for r in route], omap.fingerprint)

    def to_dict(self) -> dict:
        d: dict = {"steps": [s.to_dict() for s in self.steps]}
        if self.map_name:
            d["map"] = self.map_name
        if self.map_hash:
            d["map_hash"] = self.map_hash
        if self.landmarks:
            d["landmarks"] = list(self.landmarks)
        if self.route is not None:
            d["route"] = list(self.route)
        return d


BEARING_RADIUS = 20.0  # m: G_s and G_g are centroids of the segments' parts this close to their gate


def transition_bearing(start: BaseGeometry, goal: BaseGeometry, gate: np.ndarray,
                       radius: float = BEARING_RADIUS) -> float:
    """The bearing (rad, world frame) from G_s to G_g, where G is the area centroid of a
    segment's part within `radius` metres of the gate between them.

    The paper takes whole-segment centroids. A road, a field or the ring around a building
    is large or wraps around its neighbour, so its whole centroid can lie anywhere (a
    field's is inside its building): the bearing between them says nothing. Cutting both
    to the neighbourhood of the gate keeps the bearing a coarse map-derived hint that
    points the way across the transition, and equals the whole-centroid bearing for small
    convex segments (decks, arms, cores). The transition policies are trained with the
    same definition (semnav.policy.tasks)."""
    disk = Point(float(gate[0]), float(gate[1])).buffer(radius)
    cs, cg = start.intersection(disk), goal.intersection(disk)
    a = np.asarray((cs if cs.area > 0 else start).centroid.coords[0])
    b = np.asarray((cg if cg.area > 0 else goal).centroid.coords[0])
    return float(np.arctan2(b[1] - a[1], b[0] - a[0]))


def validate_steps(steps: list[PlanStep]) -> None:
    """Raise PlanError naming the first step that uses an unknown behaviour, does not
    chain from the previous one, or is not a valid forward transition."""
    if not steps:
        raise PlanError("the plan has no steps")
    for p, s in enumerate(steps, start=1):
        for role, name in (("start", s.start), ("goal", s.goal)):
            if name not in BEHAVIOURS:
                raise PlanError(f"step {p}: unknown {role} behaviour {name!r}")
        if not np.isfinite(s.bearing):
            raise PlanError(f"step {p}: bearing is not a finite number")
        if p > 1 and steps[p - 2].goal != s.start:
            raise PlanError(f"step {p}: starts in {s.start} but step {p - 1} ends in {steps[p - 2].goal}; "
                            "consecutive steps must chain")
        if (s.start, s.goal) not in TRANSITIONS:
            raise PlanError(f"step {p}: {s.start} -> {s.goal} is not a valid transition")


def plan_from_dict(data: dict) -> Plan:
    if not isinstance(data, dict) or not isinstance(data.get("steps"), list):
        raise PlanError("a plan file needs a 'steps' list")
    steps = []
    for p, raw in enumerate(data["steps"], start=1):
        if not isinstance(raw, dict) or "start" not in raw or "goal" not in raw:
            raise PlanError(f"step {p}: needs 'start' and 'goal' behaviours")
        if "bearing" in raw:
            bearing = raw["bearing"]
        elif "bearing_deg" in raw:
            bearing = None if raw["bearing_deg"] is None else np.deg2rad(float(raw["bearing_deg"]))
        else:
            raise PlanError(f"step {p}: needs 'bearing' (rad) or 'bearing_deg'")
        try:
            bearing = float(bearing)
            segs = [None if raw.get(k) is None else int(raw[k]) for k in ("start_segment", "goal_segment")]
        except (TypeError, ValueError):
            raise PlanError(f"step {p}: bearing and segment ids must be numbers") from None
        steps.append(PlanStep(str(raw["start"]), str(raw["goal"]), bearing, *segs))
    route = data.get("route")
    if route is not None:
        if not isinstance(route, list) or not all(isinstance(r, int) for r in route):
            raise PlanError("'route' must be a list of segment ids")
        route = [int(r) for r in route]
    map_hash = data.get("map_hash")
    if map_hash is not None and not isinstance(map_hash, str):
        raise PlanError("'map_hash' must be the map's fingerprint, a string")
    return Plan(steps, data.get("map"), list(data.get("landmarks", [])), route, map_hash)


def check_plan_on_map(plan: Plan, omap: OverheadMap) -> None:
    """Raise PlanError when the plan records another map's fingerprint, or a step's
    segment ids are not on `omap` or not adjacent."""
    if plan.map_hash is not None and plan.map_hash != omap.fingerprint:
        drawn = f"map {plan.map_name} ({plan.map_hash})" if plan.map_name else f"a map with fingerprint {plan.map_hash}"
        raise PlanError(f"the plan was drawn on {drawn}, not on map {omap.name} ({omap.fingerprint}); "
                        "draw it again with `semnav plan` on this map")
    for i in plan.route or []:
        if not 0 <= i < len(omap.segments):
            raise PlanError(f"route segment {i} is not on map {omap.name} ({len(omap.segments)} segments)")
    for p, s in enumerate(plan.steps, start=1):
        ids = [i for i in (s.start_segment, s.goal_segment) if i is not None]
        for i in ids:
            if not 0 <= i < len(omap.segments):
                raise PlanError(f"step {p}: segment {i} is not on map {omap.name} ({len(omap.segments)} segments)")
        if len(ids) == 2 and ids[1] not in omap.adjacency[ids[0]] and ids[0] != ids[1]:
            raise PlanError(f"step {p}: segments {ids[0]} and {ids[1]} do not touch on map {omap.name}")


def save_plan(plan: Plan, path: str | Path) -> None:
    path = Path(path)
    data = plan.to_dict()
    with atomic_path(path) as tmp:
        if path.suffix.lower() in (".yaml", ".yml"):
            Path(tmp).write_text(yaml.safe_dump(data, sort_keys=False))
        else:
            Path(tmp).write_text(json.dumps(data, indent=1))


def load_plan(path: str | Path) -> Plan:
    path = Path(path)
    text = read_text(path, "plan file", PlanError)
    try:
        data = yaml.safe_load(text) if path.suffix.lower() in (".yaml", ".yml") else json.loads(text)
    except (yaml.YAMLError, json.JSONDecodeError, RecursionError) as e:
        raise PlanError(f"plan file {path} cannot be parsed: {str(e).splitlines()[0]}") from None
    return plan_from_dict(data)
