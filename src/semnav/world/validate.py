"""Geometry checks and repair for generated worlds (issue 17, point 5).

A generator may place two regions' edges a few micrometres apart at a shallow angle. Each
polygon is valid on its own, yet the priority overlay that every consumer computes (each
region minus the regions listed before it in REGION_KINDS, within the walkable ground: the
labeller's truth, the overhead map's segments) then fails in GEOS ("TopologyException: side
location conflict") or returns an invalid polygon. `geometry_problems` runs that overlay
exactly as `OverheadMap.from_world` does, and `repair_world` snaps the regions and the
walkable ground to a millimetre grid (then a centimetre one) until it runs clean. A world
without problems is returned as it is, so every world that was valid before stays
byte-identical.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from semnav.errors import ConfigError
from semnav.world.model import REGION_PRIORITY, Region, World, valid_polygons

# m: grids the repair snaps to, finest first. 1 mm is far below anything a robot, a LiDAR
# beam (15 m range, 10 deg apart) or a map segment (>= 1 m^2) can resolve.
REPAIR_GRIDS = (1e-3, 1e-2)


def check_seed(seed) -> None:
    """A generator seed: an integer in [0, 2^63) (numpy seeds are unsigned; manifests keep int64)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2 ** 63:
        raise ConfigError(f"a generator seed must be an integer in [0, 2^63), got {seed!r}")


def geometry_problems(world: World) -> list[str]:
    """What is wrong with the world's geometry (empty when nothing is): invalid or
    non-finite polygons, and a region overlay that GEOS cannot compute."""
    problems = []
    named = [("walkable ground", world.walkable)]
    named += [(f"region {i} ({r.kind})", r.geometry) for i, r in enumerate(world.regions)]
    named += [(f"obstacle {i} ({o.kind})", o.geometry) for i, o in enumerate(world.obstacles)]
    named += [(f"hazard {i} ({h.kind})", h.geometry) for i, h in enumerate(world.hazards)]
    named += [(f"field {i}", f.geometry) for i, f in enumerate(world.fields)]
    for name, geom in named:
        if not shapely.get_coordinates(geom).size or not all(map(math.isfinite, geom.bounds)):
            problems.append(f"{name} is empty or has non-finite coordinates")
        elif not geom.is_valid:
            problems.append(f"{name} is invalid ({shapely.is_valid_reason(geom)})")
    if not problems:
        problems += _overlay_problems(world.regions, world.walkable)
    return problems


def _overlay_problems(regions: list[Region], walkable: BaseGeometry) -> list[str]:
    """The overlay of `OverheadMap.from_world`, step by step, reporting the first failure."""
    claimed: BaseGeometry = Polygon()
    for r in sorted(regions, key=lambda r: REGION_PRIORITY[r.kind]):
        try:
            own = r.geometry.difference(claimed)
            if not own.is_valid:
                return [f"region {r.kind} of {r.landmark} minus the regions before it is invalid "
                        f"({shapely.is_valid_reason(own)})"]
            own = own.intersection(walkable)
            if not own.is_valid:
                return [f"region {r.kind} of {r.landmark} within the walkable ground is invalid"]
            claimed = claimed.union(r.geometry)
        except shapely.errors.GEOSException as e:
            return [f"region {r.kind} of {r.landmark}: {e}"]
    return []


def repair_world(world: World) -> tuple[World, list[str]]:
    """(`world` itself, []) when its geometry has no problems; otherwise a repaired copy and
    the problems it had. Raises ValueError if no repair grid helps (the caller redraws)."""
    problems = geometry_problems(world)
    if not problems:
        return world, []
    for grid in REPAIR_GRIDS:
        fixed = _snapped(world, grid)
        if not geometry_problems(fixed):
            return fixed, problems
    raise ValueError(f"world {world.name} (seed {world.seed}) cannot be repaired: {problems[0]}")


def _snapped(world: World, grid: float) -> World:
    """Regions, walkable ground, obstacles, hazards and fields made valid and snapped to `grid` m."""

    def snap(geom: BaseGeometry) -> BaseGeometry:
        return shapely.make_valid(shapely.set_precision(shapely.make_valid(geom), grid))

    regions = [Region(r.kind, p, r.landmark, r.anchor) for r in world.regions
               for p in valid_polygons(snap(r.geometry))]
    hazards = [replace(h, geometry=shapely.union_all(valid_polygons(snap(h.geometry)))) for h in world.hazards]
    obstacles = [o if o.geometry.is_valid else replace(o, geometry=snap(o.geometry)) for o in world.obstacles]
    fields = [f if f.geometry.is_valid else replace(f, geometry=max(valid_polygons(snap(f.geometry)),
                                                                    key=lambda p: p.area))
              for f in world.fields]
    return replace(world, regions=regions, walkable=snap(world.walkable), hazards=hazards, obstacles=obstacles,
                   fields=fields)
