"""Seeded mission sampling: a start pose, a plan and a goal in a world (paper IV-C).

Short missions cover one landmark, as the paper's tasks do:

- bridge: approach -> on -> exit -> the road or field beyond ("cross the bridge");
- intersection: enter -> in -> exit -> the road beyond, out by a different arm;
- building: from the road into its field, past the building to the side facing the
  way in, around one of its corners and along the next side.

Long missions chain two or three landmarks, each joined to the next by the planner's
cheapest route that passes no other landmark (the next one is drawn among the three with
the shortest such link). The start is a point of the route's first segment with room
around it, facing the first gate and, where that gate is a mouth (a deck's end, a
junction's arm), with a clear straight drive to it, where the ground-truth labeller gives
the plan's first behaviour; the goal is the final segment's label point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semnav.errors import ConfigError
from semnav.maps.gates import gates, is_mouth
from semnav.maps.overhead import OverheadMap
from semnav.maps.plan import Plan, PlanError
from semnav.maps.planner import find_route
from semnav.sim.labeller import GroundTruthLabeller
from semnav.vocabulary import BEHAVIOUR_ID
from semnav.world.model import World

MISSION_KINDS = ("short", "long")
TASKS = ("bridge", "building", "intersection")


@dataclass(frozen=True)
class MissionConfig:
    """How missions are drawn and how long they may take."""

    start_clearance: float = 1.0  # m of free ground around the start point
    drive_clearance: float = 0.5  # m of free ground either side of the straight drive from the start
    #                                to a first gate that is a mouth: the robot's 0.3 m radius and the
    #                                policies' 0.2 m safety margin (the edge of their safe set)
    path_step: float = 0.25  # m between the checked points of that drive
    min_start_gap: float = 3.0  # m from the start to the first gate
    nominal_speed: float = 0.7  # m/s; time limit = slack + route length / nominal_speed
    time_slack: float = 30.0  # s
    landmark_choices: int = 3  # a long mission's next landmark is one of this many with the shortest link


@dataclass(frozen=True)
class Mission:
    """One mission in a world: start pose (x, y, yaw) in the world, the segment route and
    the plan on the true map, the goal point, and the time limit (s)."""

    kind: str
    task: str
    start: tuple[float, float, float]
    route: tuple[int, ...]
    plan: Plan
    goal: tuple[float, float]
    time_limit: float
    seed: int

    @property
    def landmarks(self) -> list[str]:
        return list(self.plan.landmarks)


def _task_route(omap: OverheadMap, landmark: str, rng: np.random.Generator) -> list[int]:
    kind = omap.landmarks[landmark]
    segs = omap.segments
    own = set(omap.landmark_segments(landmark))

    def outside(sid: int, exclude: set[int]) -> list[int]:
        return sorted(n for n in omap.adjacency[sid] if n not in own and n not in exclude)

    def prefer_plain(ids: list[int]) -> int:
        """The largest neighbour that is plain road or ground (else any): "the road beyond"."""
        plain = [i for i in ids if not segs[i].directional]
        return max(plain or ids, key=lambda i: segs[i].geometry.area)

    if kind == "bridge":
        ends = [i for i in own if segs[i].kind == "bridge_end"]
        a = int(rng.choice(sorted(ends)))
        deck = omap.central_segment(segs[a])
        b = next(i for i in ends if i != a and deck in omap.adjacency[i])
        return [a, deck, b, prefer_plain(outside(b, set()))]
    if kind == "intersection":
        core = next(i for i in own if segs[i].kind == "intersection_core")
        arms = sorted(i for i in omap.adjacency[core] if i in own and segs[i].kind == "intersection_arm")
        a, b = (int(x) for x in rng.choice(arms, size=2, replace=False))
        return [a, core, b, prefer_plain(outside(b, set()))]
    # building: road -> field -> ring -> side -> corner -> side
    ring = next(i for i in own if segs[i].kind == "building_ring")
    field = next(n for n in omap.adjacency[ring] if segs[n].kind == "open_space")
    road = prefer_plain([n for n in omap.adjacency[field] if segs[n].kind == "road"] or outside(field, {ring}))
    # The side first reached from the field, then round one of its corners to the next.
    sides = sorted(i for i in omap.adjacency[ring] if segs[i].kind == "building_side")
    entry = gates(omap, [road, field, ring])[-1]
    side_a = min(sides, key=lambda i: float(np.linalg.norm(segs[i].label_point - entry)))
    corner = int(rng.choice(sorted(n for n in omap.adjacency[side_a] if segs[n].kind == "building_corner")))
    side_b = int(rng.choice(sorted(n for n in omap.adjacency[corner] if segs[n].kind == "building_side" and n != side_a)))
    return [road, field, ring, side_a, corner, side_b]


def _long_route(omap: OverheadMap, rng: np.random.Generator, cfg: MissionConfig) -> list[int]:
    """Two or three landmark tasks, each joined to the next by a route that passes no
    other landmark, so that the plan covers exactly those landmarks."""
    landmarks = sorted(omap.landmarks)
    count = int(rng.integers(2, 4))
    first = str(rng.choice(landmarks))
    route = _task_route(omap, first, rng)
    used = [first]
    all_landmark_segments = {s.id for s in omap.segments if s.landmark in omap.landmarks}
    for _ in range(count - 1):
        options = []
        for lm in rng.permutation([lm for lm in landmarks if lm not in used]):
            task = _task_route(omap, str(lm), rng)
            avoid = frozenset(all_landmark_segments - {task[0], route[-1]})
            try:
                link = find_route(omap, route[-1], task[0], avoid)
            except PlanError:
                continue
            options.append((len(link), task, link))
        if not options:
            raise PlanError("no neighbouring landmark to chain")
        options.sort(key=lambda o: o[0])
        _, task, link = options[int(rng.integers(min(cfg.landmark_choices, len(options))))]
        route = route + link[1:] + task[1:]
        used.append(omap.segments[task[1]].landmark)
    return route


def _sample_start(world: World, omap: OverheadMap, route: list[int], behaviour: str,
                  rng: np.random.Generator, labeller: GroundTruthLabeller, cfg: MissionConfig) -> np.ndarray | None:
    geom = omap.segments[route[0]].geometry
    gate = gates(omap, route[:2])[0]
    x0, y0, x1, y1 = geom.bounds
    pts = np.column_stack([rng.uniform(x0, x1, 64), rng.uniform(y0, y1, 64)])
    pts = pts[omap.segment_at(pts) == route[0]]
    pts = pts[np.linalg.norm(pts - gate, axis=1) >= cfg.min_start_gap]
    if len(pts) == 0:
        return None
    pts = pts[world.clearance_ok(pts, cfg.start_clearance)]
    if is_mouth(omap, route[0], route[1]):
        pts = pts[drives_clear(world, pts, gate, cfg)]
    if len(pts) == 0:
        return None
    yaw = np.arctan2(gate[1] - pts[:, 1], gate[0] - pts[:, 0])
    ok = labeller(pts, yaw) == BEHAVIOUR_ID[behaviour]
    if not ok.any():
        return None
    k = int(np.flatnonzero(ok)[0])
    return np.array([pts[k, 0], pts[k, 1], yaw[k]])


def drives_clear(world: World, starts: np.ndarray, gate: np.ndarray, cfg: MissionConfig) -> np.ndarray:
    """(N,) whether a robot can drive straight from each of `starts` (N, 2) to `gate`, up to
    `start_clearance` short of it, with `drive_clearance` on either side. A start beside a
    railing's end, whose straight way onto the deck brushes the railing with the water
    behind it, is not one a mission sets off from. One clearance query for all the drives:
    each is sampled at the same number of points, `path_step` apart or closer."""
    starts = np.asarray(starts, dtype=float).reshape(-1, 2)
    offset = gate - starts
    distance = np.linalg.norm(offset, axis=1)
    length = np.maximum(distance - cfg.start_clearance, 0.0)
    n = max(2, int(np.ceil(length.max(initial=0.0) / cfg.path_step)) + 1)
    along = np.linspace(0.0, 1.0, n)[None, :, None] * (length / np.maximum(distance, 1e-9))[:, None, None]
    points = starts[:, None, :] + along * offset[:, None, :]
    return world.clearance_ok(points.reshape(-1, 2), cfg.drive_clearance).reshape(len(starts), n).all(axis=1)


def route_length(omap: OverheadMap, route: list[int], start_xy: np.ndarray) -> float:
    """Length (m) of the polyline start -> gates -> goal label point."""
    pts = np.vstack([np.asarray(start_xy, float)[None], gates(omap, route, start_xy),
                     omap.segments[route[-1]].label_point[None]])
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def sample_missions(world: World, kind: str = "short", n: int = 50, seed: int = 0,
                    cfg: MissionConfig = MissionConfig(), omap: OverheadMap | None = None,
                    task: str | None = None) -> list[Mission]:
    """`n` missions of `kind` ("short": one landmark, cycling bridge, building,
    intersection over the world's landmarks of each kind; "long": two or three
    landmarks), the same for the same (world, kind, n, seed)."""
    if kind not in MISSION_KINDS:
        raise ConfigError(f"unknown mission kind {kind!r}; expected one of {', '.join(MISSION_KINDS)}")
    if n <= 0:
        raise ConfigError(f"number of missions must be positive, got {n}")
    omap = omap or OverheadMap.from_world(world)
    by_task = {t: sorted(lm for lm, k in omap.landmarks.items() if k == t) for t in TASKS}
    tasks = [task] if task else [t for t in TASKS if by_task[t]]
    if not tasks or (task and not by_task.get(task)):
        raise ConfigError(f"world {world.name} has no landmark for {task or 'any task'}")
    labeller = GroundTruthLabeller(world)
    missions: list[Mission] = []
    for i in range(n):
        rng = np.random.default_rng([seed, i, MISSION_KINDS.index(kind)])
        for _attempt in range(50):
            try:
                if kind == "short":
                    t = tasks[i % len(tasks)]
                    route = _task_route(omap, str(rng.choice(by_task[t])), rng)
                else:
                    t = "long"
                    route = _long_route(omap, rng, cfg)
                plan = Plan.from_route(omap, route)
            except (PlanError, StopIteration, ValueError):
                continue  # an odd corner of the map: draw again
            start = _sample_start(world, omap, route, plan.behaviours[0], rng, labeller, cfg)
            if start is None:
                continue
            limit = cfg.time_slack + route_length(omap, route, start[:2]) / cfg.nominal_speed
            goal = omap.segments[route[-1]].label_point
            missions.append(Mission(kind, t, tuple(float(v) for v in start), tuple(route), plan,
                                    (float(goal[0]), float(goal[1])), float(limit), seed))
            break
        else:
            raise ConfigError(f"could not draw mission {i} ({kind}) in world {world.name}")
    return missions
