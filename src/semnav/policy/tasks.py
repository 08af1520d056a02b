"""Transition tasks: which (C_s, C_g) pairs each landmark policy learns, and where in a world
a robot can start each of them.

A landmark policy is trained jointly over every transition into, through and out of its
landmark (paper III-D.1): the pairs of `semnav.vocabulary.TRANSITIONS` that touch one of the
landmark's behaviours, with road and open space as the connectors. A pair is posed in a
world wherever a piece of ground labelled C_s touches a piece labelled C_g. The bearing is
the one the planner gives (`semnav.maps.plan.transition_bearing`): from the centroid of the
C_s piece to the centroid of the C_g piece, both cut to `local_radius` around a gate on their
shared border; the robot spawns in that part of C_s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import MultiPolygon
from shapely.geometry.base import BaseGeometry

from semnav.errors import ConfigError
from semnav.maps.plan import BEARING_RADIUS, transition_bearing
from semnav.sim.labeller import GroundTruthLabeller
from semnav.vocabulary import BEHAVIOUR_ID, BEHAVIOURS, CONNECTORS, LANDMARK_OF, TRANSITIONS
from semnav.world.model import REGION_KINDS, REGION_PRIORITY, World

LANDMARKS = ("bridge", "building", "intersection")
CONNECTOR_POLICY = "building"  # the landmark policy that also learns road <-> open space


def landmark_transitions(landmark: str) -> list[tuple[int, int]]:
    """The (C_s, C_g) id pairs a landmark policy is trained on, in vocabulary order."""
    if landmark not in LANDMARKS:
        raise ConfigError(f"unknown landmark {landmark!r}; expected one of {', '.join(LANDMARKS)}")
    own = {b for b, lm in LANDMARK_OF.items() if lm == landmark}
    pairs = [(a, b) for a, b in TRANSITIONS
             if (a in own or b in own) and {a, b} <= own | set(CONNECTORS)]
    if landmark == CONNECTOR_POLICY:
        # Road <-> open space belongs to no landmark; the building policy learns it, since
        # its fields are where roads open into open ground (and the navigator uses it there).
        pairs += [("road", "open_space"), ("open_space", "road")]
    return sorted((BEHAVIOUR_ID[a], BEHAVIOUR_ID[b]) for a, b in pairs)


@dataclass
class Task:
    """One posed transition in one world: spawn points inside C_s and the true bearing."""

    start: int  # behaviour id C_s
    goal: int  # behaviour id C_g
    bearing: float  # rad, world frame, centroid of the C_s piece -> centroid of the C_g piece
    spawns: np.ndarray  # (M, 2) m, clear points labelled C_s when heading along the bearing
    goal_area: BaseGeometry  # the C_g piece the bearing points to (one arm of a junction)


@dataclass(frozen=True)
class TaskConfig:
    """How transitions are posed in a world."""

    local_radius: float = BEARING_RADIUS  # m, pieces are cut to this distance from a gate on their border
    touch: float = 0.5  # m, two pieces closer than this are adjacent ...
    min_contact: float = 2.0  # m^2, ... if their touch-buffers overlap this much (not at a corner only)
    spawn_clearance: float = 0.8  # m, free radius around a spawn point (robot 0.3 m + margin)
    spawn_candidates: int = 400  # points sampled per piece
    spawn_keep: int = 48  # spawn points kept per task
    min_spawns: int = 4  # fewer valid points than this and the task is dropped


# m; overlays snap to this grid, which keeps GEOS robust where generated polygons meet in slivers
_GRID = 0.01


def _polygonal(geom: BaseGeometry) -> MultiPolygon:
    """The polygonal parts of a (possibly invalid or mixed) geometry as one MultiPolygon."""
    geom = shapely.make_valid(geom)
    parts = [g for g in getattr(geom, "geoms", [geom]) if not g.is_empty]
    polys = []
    for g in parts:
        if g.geom_type == "Polygon":
            polys.append(g)
        elif g.geom_type in ("MultiPolygon", "GeometryCollection"):
            polys += list(_polygonal(g).geoms)
    return MultiPolygon(polys)


def _pieces(world: World) -> list[tuple[BaseGeometry, tuple[int, int]]]:
    """Ground pieces with their (toward, away) behaviour ids, each region minus the regions
    that outrank it in labelling, split into connected polygons; plus the unlabelled
    walkable ground, which the labeller calls open space."""
    regions = sorted(world.regions, key=lambda r: REGION_PRIORITY[r.kind])
    out, covered = [], MultiPolygon()
    walkable = _polygonal(world.walkable)
    for r in regions:
        region = _polygonal(r.geometry)
        own = _polygonal(shapely.difference(region, covered, grid_size=_GRID))
        geom = _polygonal(shapely.intersection(own, walkable, grid_size=_GRID))
        covered = _polygonal(shapely.union(covered, region, grid_size=_GRID))
        beh = REGION_KINDS[r.kind]
        ids = (BEHAVIOUR_ID[beh[0]], BEHAVIOUR_ID[beh[1]]) if isinstance(beh, tuple) else (BEHAVIOUR_ID[beh],) * 2
        out += [(g, ids) for g in geom.geoms if g.area > 1.0]
    rest = _polygonal(shapely.difference(walkable, covered, grid_size=_GRID))
    open_id = BEHAVIOUR_ID["open_space"]
    out += [(g, (open_id, open_id)) for g in rest.geoms if g.area > 1.0]
    return out


def pose_tasks(world: World, landmark: str, rng: np.random.Generator, cfg: TaskConfig = TaskConfig(),
               labeller: GroundTruthLabeller | None = None,
               transitions: list[tuple[int, int]] | None = None) -> list[Task]:
    """Every transition of `landmark` (or of `transitions`, which may include connector pairs
    such as road -> open_space) that this world poses, with spawn points."""
    labeller = labeller or GroundTruthLabeller(world)
    wanted = set(transitions if transitions is not None else landmark_transitions(landmark))
    pieces = _pieces(world)
    tasks = []
    for i, (gs, ids_s) in enumerate(pieces):
        for j, (gg, ids_g) in enumerate(pieces):
            if i == j or gs.distance(gg) > cfg.touch:
                continue
            if gs.buffer(cfg.touch).intersection(gg.buffer(cfg.touch)).area < cfg.min_contact:
                continue
            for s in set(ids_s):
                for g in set(ids_g):
                    if (s, g) not in wanted:
                        continue
                    task = _pose(world, gs, gg, s, g, rng, cfg, labeller)
                    if task is not None:
                        tasks.append(task)
    return tasks


def _pose(world: World, gs: BaseGeometry, gg: BaseGeometry, s: int, g: int, rng: np.random.Generator,
          cfg: TaskConfig, labeller: GroundTruthLabeller) -> Task | None:
    # The planner's bearing (semnav.maps.plan.transition_bearing): centroids of both pieces
    # cut to a disk around a gate on their shared border. A ring touches its field all
    # round, so the gate is drawn anywhere on the border, as a route may arrive anywhere.
    border = gs.boundary.intersection(gg.buffer(cfg.touch))
    if border.is_empty or border.length == 0:
        return None
    gate = np.asarray(border.interpolate(rng.uniform(0.0, border.length)).coords[0])
    bearing = transition_bearing(gs, gg, gate, cfg.local_radius)
    disk = shapely.Point(*gate).buffer(cfg.local_radius)
    local_s = gs.intersection(disk)
    if local_s.is_empty:
        return None
    x0, y0, x1, y1 = local_s.bounds
    pts = rng.uniform([x0, y0], [x1, y1], size=(cfg.spawn_candidates, 2))
    pts = pts[shapely.contains_xy(local_s, pts[:, 0], pts[:, 1])]
    if len(pts):
        pts = pts[world.clearance_ok(pts, cfg.spawn_clearance)]
    if len(pts):
        # The label depends on heading where the region is directional (bridge ends,
        # intersection arms): the robot starts facing along the bearing.
        pts = pts[labeller(pts, np.full(len(pts), bearing)) == s]
    if len(pts) < cfg.min_spawns:
        return None
    # Arriving in C_g along the bearing must read as C_g: a road sliver beside a deck mouth
    # touches the bridge end from the deck's side, and its bearing leads *away* from the
    # deck, into exit_bridge, never approach_bridge; such a pair is not a transition.
    near_g = gg.intersection(shapely.Point(*gate).buffer(3.0))
    if near_g.is_empty:
        return None
    probe = np.asarray(near_g.representative_point().coords[0])[None]
    if labeller(probe, np.array([bearing]))[0] != g:
        return None
    shapely.prepare(gg)
    return Task(s, g, bearing, pts[: cfg.spawn_keep], gg)


def describe(pair: tuple[int, int]) -> str:
    return f"{BEHAVIOURS[pair[0]]}->{BEHAVIOURS[pair[1]]}"
