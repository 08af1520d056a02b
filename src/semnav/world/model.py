"""The world: obstacles, hazards, semantic regions and the drivable network of a 2D scene.

A world is what the simulator knows as truth. It is made of

- obstacles (what a LiDAR sees and a robot collides with): building footprints, bridge
  railings, the fences that line roads and fields, clutter; polygons or polylines;
- hazards (what a robot must not enter, invisible to a 2D LiDAR): water;
- semantic regions, one polygon per piece of a landmark, whose kind (see REGION_KINDS) and,
  for direction-dependent pieces, anchor point give the ground-truth behaviour;
- the walkable ground (roads, fields, bridge decks), used for spawning robots;
- routes: the centre lines of roads, and fields, used by scripted data collection.

Coordinates are metres in the world frame (x east, y north).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

# Issue 17: every coordinate a world, map, plan or command takes lies within +-10 km of the
# origin (world coordinates are metres: a file in degrees or millimetres is refused, not run).
MAX_EXTENT = 10_000.0  # m

OBSTACLE_KINDS = ("building", "railing", "fence", "clutter")
HAZARD_KINDS = ("water",)

# Region kind -> behaviour, or (behaviour when heading toward the anchor, when heading away).
# Listed in labelling priority: where regions overlap, the first one listed wins.
REGION_KINDS: dict[str, str | tuple[str, str]] = {
    "bridge_deck": "on_bridge",
    "bridge_end": ("approach_bridge", "exit_bridge"),
    "intersection_core": "in_intersection",
    "intersection_arm": ("enter_intersection", "exit_intersection"),
    "building_corner": "around_building",
    "building_side": "along_building",
    "building_ring": "past_building",
    "road": "road",
    "open_space": "open_space",
}
REGION_PRIORITY: dict[str, int] = {kind: i for i, kind in enumerate(REGION_KINDS)}


def is_directional(region_kind: str) -> bool:
    return isinstance(REGION_KINDS[region_kind], tuple)


@dataclass(frozen=True)
class Obstacle:
    """Something a LiDAR beam stops at and a robot must not touch."""

    kind: str
    geometry: Polygon | LineString


@dataclass(frozen=True)
class Hazard:
    """Ground a robot must not enter (water); a 2D LiDAR gets no return from it."""

    kind: str
    geometry: Polygon


@dataclass(frozen=True)
class Region:
    """One semantic piece of a landmark. `anchor` (x, y) decides direction-dependent
    behaviours: heading toward it is approach/enter, heading away is exit."""

    kind: str
    geometry: Polygon
    landmark: str
    anchor: tuple[float, float] | None = None


@dataclass(frozen=True)
class Field:
    """An open field at the end of a road, optionally with a building in it."""

    geometry: Polygon
    entrance: tuple[float, float]
    building: Polygon | None = None


@dataclass(frozen=True)
class Landmark:
    """A bridge, building or intersection: its id, kind and centre."""

    id: str
    kind: str
    center: tuple[float, float]


@dataclass
class World:
    """A 2D world. Build one with `semnav.world.towns.make_town` or a scenario generator,
    or load one from GeoJSON with `semnav.world.geojson.load_world`."""

    name: str
    obstacles: list[Obstacle]
    hazards: list[Hazard]
    regions: list[Region]
    walkable: Polygon | MultiPolygon
    routes: list[LineString] = field(default_factory=list)
    fields: list[Field] = field(default_factory=list)
    landmarks: list[Landmark] = field(default_factory=list)
    seed: int | None = None

    @cached_property
    def segments(self) -> np.ndarray:
        """All obstacle edges as an (M, 4) float64 array of (x0, y0, x1, y1)."""
        parts = [_edges(o.geometry) for o in self.obstacles]
        parts = [p for p in parts if len(p)]
        return np.concatenate(parts) if parts else np.zeros((0, 4))

    @cached_property
    def hazard_union(self) -> BaseGeometry:
        geom = shapely.union_all([h.geometry for h in self.hazards]) if self.hazards else Polygon()
        shapely.prepare(geom)
        return geom

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of everything in the world."""
        geoms = [o.geometry for o in self.obstacles] + [h.geometry for h in self.hazards]
        geoms += [r.geometry for r in self.regions] + [self.walkable]
        return tuple(shapely.total_bounds(np.array(geoms, dtype=object)).tolist())

    def in_hazard(self, xy: np.ndarray, radius: float = 0.0) -> np.ndarray:
        """True where a disk of `radius` at each (x, y) touches a hazard."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if not self.hazards:
            return np.zeros(len(xy), dtype=bool)
        if radius <= 0.0:
            return shapely.contains_xy(self.hazard_union, xy[:, 0], xy[:, 1])
        return _buffered_hazard(self, radius).contains_xy(xy)

    def clearance_ok(self, xy: np.ndarray, radius: float) -> np.ndarray:
        """True where a disk of `radius` lies inside walkable ground and off every obstacle
        and hazard: a valid place to spawn a robot."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        inner = _shrunk_walkable(self, radius)
        ok = shapely.contains_xy(inner, xy[:, 0], xy[:, 1])
        if ok.any():
            pts = shapely.points(xy[ok])
            obstacles = _obstacle_union(self)
            ok_idx = np.flatnonzero(ok)
            near = shapely.dwithin(obstacles, pts, radius) if not obstacles.is_empty else np.zeros(len(pts), bool)
            ok[ok_idx[near]] = False
        return ok & ~self.in_hazard(xy, radius)


def valid_polygons(geom: BaseGeometry, min_area: float = 1e-6) -> list[Polygon]:
    """The polygons of `geom` made valid: overlays and rotations of nearly parallel edges
    can leave sliver self-intersections that would break later set operations."""
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
    if geom.geom_type == "Polygon":
        parts = [geom]
    else:
        parts = [g for g in getattr(geom, "geoms", []) if g.geom_type == "Polygon"]
        parts += [p for g in getattr(geom, "geoms", []) if g.geom_type == "MultiPolygon" for p in g.geoms]
    return [p for p in parts if p.area > min_area and p.is_valid]


def _edges(geom: BaseGeometry) -> np.ndarray:
    rings = []
    if isinstance(geom, Polygon):
        rings = [np.asarray(geom.exterior.coords)] + [np.asarray(r.coords) for r in geom.interiors]
    elif isinstance(geom, LineString):
        rings = [np.asarray(geom.coords)]
    else:
        for part in getattr(geom, "geoms", []):
            rings.append(_edges(part))
        return np.concatenate(rings) if rings else np.zeros((0, 4))
    out = [np.hstack([r[:-1, :2], r[1:, :2]]) for r in rings if len(r) >= 2]
    return np.concatenate(out) if out else np.zeros((0, 4))


class _PreparedArea:
    def __init__(self, geom: BaseGeometry) -> None:
        self.geom = geom
        shapely.prepare(geom)

    def contains_xy(self, xy: np.ndarray) -> np.ndarray:
        return shapely.contains_xy(self.geom, xy[:, 0], xy[:, 1])


_CACHE_ATTR = "_semnav_cache"


def _cache(world: World) -> dict:
    cache = world.__dict__.get(_CACHE_ATTR)
    if cache is None:
        cache = {}
        world.__dict__[_CACHE_ATTR] = cache
    return cache


def _buffered_hazard(world: World, radius: float) -> _PreparedArea:
    key = ("hazard", round(radius, 6))
    cache = _cache(world)
    if key not in cache:
        cache[key] = _PreparedArea(world.hazard_union.buffer(radius))
    return cache[key]


def _shrunk_walkable(world: World, radius: float) -> BaseGeometry:
    key = ("walkable", round(radius, 6))
    cache = _cache(world)
    if key not in cache:
        geom = world.walkable.buffer(-radius)
        shapely.prepare(geom)
        cache[key] = geom
    return cache[key]


def _obstacle_union(world: World) -> BaseGeometry:
    cache = _cache(world)
    if "obstacles" not in cache:
        geom = shapely.union_all([o.geometry for o in world.obstacles]) if world.obstacles else Polygon()
        shapely.prepare(geom)
        cache["obstacles"] = geom
    return cache["obstacles"]
