"""Single-landmark scenarios (bridge, building, intersection) randomised in size, shape and
orientation, with roads leading in and out and open fields at the ends: the worlds that
landmark policies train in. Every scenario comes from a seed.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely import affinity

from semnav.errors import ConfigError
from semnav.world.builder import BridgeSpec, BuildingSpec, FieldSpec, RoadGraph, RoadSpec, build_world
from semnav.world.model import Field, Hazard, Landmark, Obstacle, Region, World, valid_polygons
from semnav.world.validate import check_seed, repair_world

SCENARIOS = ("bridge", "building", "intersection")
MAX_DRAWS = 5  # draws of a scenario before giving up (none has needed a second one)


def make_scenario(kind: str, seed: int) -> World:
    """A randomised one-landmark world: `bridge`, `building` or `intersection`."""
    if kind not in SCENARIOS:
        raise ConfigError(f"unknown scenario {kind!r}; expected one of {', '.join(SCENARIOS)}")
    check_seed(seed)
    # Issue 17: repaired (snapped to a millimetre grid) where the overlay fails, redrawn from
    # the next stream of the seed should that not help; a valid scenario is returned as drawn.
    for attempt in range(MAX_DRAWS):
        rng = np.random.default_rng([seed, attempt] if attempt else seed)
        graph = {"bridge": _bridge, "building": _building, "intersection": _intersection}[kind](rng)
        world = build_world(graph, name=f"{kind}-{seed}", seed=seed, rng=rng)
        try:
            return repair_world(rotate_world(world, rng.uniform(0, 2 * np.pi)))[0]
        except ValueError:
            continue
    raise RuntimeError(f"scenario {kind} seed {seed}: {MAX_DRAWS} draws gave no valid geometry")  # a bug, not input


def _open_field(rng: np.random.Generator, node: int) -> FieldSpec:
    return FieldSpec(node, size=float(rng.uniform(40, 60)))


def _bridge(rng: np.random.Generator) -> RoadGraph:
    deck = float(rng.uniform(20, 60))
    half = deck / 2 + 10 + rng.uniform(25, 40)
    graph = RoadGraph(nodes=[(-half, 0.0), (half, 0.0)])
    angle = float(rng.uniform(np.deg2rad(60), np.deg2rad(120)))
    graph.roads.append(RoadSpec(0, 1, float(rng.uniform(7, 10)),
                                bridge=BridgeSpec(deck, float(rng.uniform(4, 6.5)), river_angle=angle)))
    graph.fields = [_open_field(rng, 0), _open_field(rng, 1)]
    return graph


def _building(rng: np.random.Generator) -> RoadGraph:
    bw, bd = rng.uniform(12, 30, size=2)
    size = float(np.hypot(bw, bd) + 2 * 10 + rng.uniform(16, 30))
    length = float(rng.uniform(35, 55))
    graph = RoadGraph(nodes=[(0.0, 0.0), (length, 0.0)])
    graph.roads.append(RoadSpec(0, 1, float(rng.uniform(7, 10))))
    graph.fields = [_open_field(rng, 0),
                    FieldSpec(1, size, BuildingSpec(float(bw), float(bd), float(rng.uniform(0, np.pi))))]
    return graph


def _intersection(rng: np.random.Generator) -> RoadGraph:
    arms = 4 if rng.random() < 0.5 else 3
    base = [0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi][:arms] if arms == 4 else [0.0, 0.5 * np.pi, np.pi]
    graph = RoadGraph(nodes=[(0.0, 0.0)])
    for k, angle in enumerate(base):
        a = angle + rng.uniform(-np.deg2rad(15), np.deg2rad(15))
        length = rng.uniform(40, 55)
        graph.nodes.append((float(length * np.cos(a)), float(length * np.sin(a))))
        graph.roads.append(RoadSpec(0, k + 1, float(rng.uniform(7, 10))))
        graph.fields.append(_open_field(rng, k + 1))
    return graph


def rotate_world(world: World, angle: float) -> World:
    """The same world rotated by `angle` (rad) about the origin."""
    def rot(g):
        return affinity.rotate(g, angle, origin=(0, 0), use_radians=True)

    def rot_xy(xy):
        c, s = np.cos(angle), np.sin(angle)
        return (c * xy[0] - s * xy[1], s * xy[0] + c * xy[1])

    return World(
        name=world.name,
        obstacles=[Obstacle(o.kind, rot(o.geometry)) for o in world.obstacles],
        hazards=[Hazard(h.kind, rot(h.geometry)) for h in world.hazards],
        regions=[Region(r.kind, poly, r.landmark, None if r.anchor is None else rot_xy(r.anchor))
                 for r in world.regions for poly in valid_polygons(rot(r.geometry))],
        walkable=shapely.make_valid(rot(world.walkable)),
        routes=[rot(r) for r in world.routes],
        fields=[Field(rot(f.geometry), rot_xy(f.entrance), None if f.building is None else rot(f.building))
                for f in world.fields],
        landmarks=[Landmark(m.id, m.kind, rot_xy(m.center)) for m in world.landmarks],
        seed=world.seed,
    )
