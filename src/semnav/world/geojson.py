"""World files as GeoJSON: a FeatureCollection whose features carry a `layer` property.

| layer      | geometry            | properties                                         |
|------------|---------------------|----------------------------------------------------|
| obstacle   | Polygon, LineString | kind: building, railing, fence, clutter            |
| hazard     | Polygon             | kind: water                                        |
| region     | Polygon             | kind: a REGION_KINDS key; landmark; anchor [x, y]  |
|            |                     | (anchor required for bridge_end, intersection_arm) |
| walkable   | Polygon             | (ground a robot may stand on; one or more)         |
| route      | LineString          | (road centre lines)                                |
| field      | Polygon             | entrance [x, y]; building_index (obstacle index)   |
| landmark   | Point               | id; kind: bridge, building, intersection           |

Coordinates are metres in the world frame (x east, y north), not longitude/latitude, finite and
within +-10 km of the origin (`world.model.MAX_EXTENT`); a world file is also refused when its regions
cannot be overlaid (`world.validate.geometry_problems`).
A person can draw a world in any GeoJSON editor; a broken file is reported in one line
naming the feature at fault.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon, mapping, shape

from semnav.artifacts import atomic_path
from semnav.errors import WorldFileError
from semnav.world.model import (HAZARD_KINDS, MAX_EXTENT, OBSTACLE_KINDS, REGION_KINDS, Field, Hazard, Landmark,
                                Obstacle, Region, World, is_directional)
from semnav.world.validate import geometry_problems

FORMAT = "semnav-world/1"
LAYERS = ("obstacle", "hazard", "region", "walkable", "route", "field", "landmark")
MAX_FEATURES = 100_000  # a generated town has ~500; past this the overlay would take hours


def world_to_geojson(world: World) -> dict:
    features = []

    def add(geom, **props):
        features.append({"type": "Feature", "geometry": mapping(geom), "properties": props})

    building_index = {}
    for i, o in enumerate(world.obstacles):
        add(o.geometry, layer="obstacle", kind=o.kind)
        if o.kind == "building":
            building_index[o.geometry.wkb] = i
    for h in world.hazards:
        for part in getattr(h.geometry, "geoms", [h.geometry]):
            add(part, layer="hazard", kind=h.kind)
    for r in world.regions:
        props = {"layer": "region", "kind": r.kind, "landmark": r.landmark}
        if r.anchor is not None:
            props["anchor"] = [float(r.anchor[0]), float(r.anchor[1])]
        add(r.geometry, **props)
    for part in getattr(world.walkable, "geoms", [world.walkable]):
        add(part, layer="walkable")
    for line in world.routes:
        add(line, layer="route")
    for f in world.fields:
        props = {"layer": "field", "entrance": [float(v) for v in f.entrance]}
        if f.building is not None:
            props["building_index"] = building_index[f.building.wkb]
        add(f.geometry, **props)
    for m in world.landmarks:
        add(Point(m.center), layer="landmark", id=m.id, kind=m.kind)
    return {"type": "FeatureCollection", "properties": {"format": FORMAT, "name": world.name, "seed": world.seed},
            "features": features}


def save_world(world: World, path: str | Path) -> None:
    """Write `world` to `path` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(world_to_geojson(world)))


def read_text(path: str | Path, what: str, error=WorldFileError) -> str:
    """The UTF-8 text in `path`; every way reading it can fail is one `error` naming the
    file (issue 17): missing, a folder, unreadable, not UTF-8."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except IsADirectoryError:
        raise error(f"{path} is a folder, not a {what}") from None
    except OSError as e:
        raise error(f"{path}: cannot read ({e.strerror or e})") from None
    except UnicodeDecodeError:
        raise error(f"{path}: not a {what} (not UTF-8 text)") from None


def read_json(path: str | Path, what: str, error=WorldFileError):
    """The JSON document in `path`, read as `read_text` does; not JSON, or nested too deep,
    is one `error` too."""
    text = read_text(path, what, error)
    try:
        return json.loads(text)
    except (json.JSONDecodeError, RecursionError) as e:
        raise error(f"{path}: not valid JSON ({' '.join(str(e).split())})") from None


def load_world(path: str | Path) -> World:
    """Read a world file; raises WorldFileError naming the feature at fault."""
    data = read_json(path, "world GeoJSON file")
    try:
        world = world_from_geojson(data, source=str(path))
    except WorldFileError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, RecursionError,
            shapely.errors.ShapelyError) as e:
        raise WorldFileError(f"{path}: not a semnav world ({type(e).__name__}: {' '.join(str(e).split())})") from None
    problems = geometry_problems(world)
    if problems:
        raise WorldFileError(f"{path}: {problems[0]}")
    return world


def check_coordinates(where: str, geom) -> None:
    """Coordinates finite and within +-MAX_EXTENT m of the origin (issue 17)."""
    xy = shapely.get_coordinates(geom)
    if not np.isfinite(xy).all():
        raise WorldFileError(f"{where}: coordinates must be finite numbers (found NaN or infinity)")
    if xy.size and np.abs(xy).max() > MAX_EXTENT:
        raise WorldFileError(f"{where}: coordinates must lie within +-{MAX_EXTENT:g} m of the origin; found "
                             f"{np.abs(xy).max():.3g} m (world coordinates are metres, not degrees or millimetres)")


def world_from_geojson(data: dict, source: str = "<geojson>") -> World:
    meta = _geojson_object(data, "FeatureCollection", source, "the collection's ")
    features = data.get("features")
    if not isinstance(features, list):
        raise WorldFileError(f"{source}: 'features' must be a list")
    if len(features) > MAX_FEATURES:
        raise WorldFileError(f"{source}: {len(features)} features; a world holds at most {MAX_FEATURES:,}")
    obstacles, hazards, regions, walkable, routes, fields, landmarks = [], [], [], [], [], [], []
    field_building = []
    for i, feat in enumerate(features):
        where = f"{source}: feature {i}"
        props = _geojson_object(feat, "Feature", where)
        layer = props.get("layer")
        if layer not in LAYERS:
            raise WorldFileError(f"{where}: unknown layer {layer!r}; expected one of {', '.join(LAYERS)}")
        where += f" (layer {layer!r})"
        try:
            with np.errstate(invalid="ignore"):  # NaN coordinates are refused just below
                geom = shape(feat["geometry"])
        except (KeyError, TypeError, ValueError, AttributeError, IndexError, shapely.errors.ShapelyError) as e:
            raise WorldFileError(f"{where}: unreadable geometry ({' '.join(str(e).split()) or type(e).__name__})") \
                from None
        check_coordinates(where, geom)
        kind = props.get("kind")
        if layer == "obstacle":
            _expect(where, geom, (Polygon, LineString))
            _kind(where, kind, OBSTACLE_KINDS)
            obstacles.append(Obstacle(kind, geom))
        elif layer == "hazard":
            _expect(where, geom, (Polygon,))
            _kind(where, kind, HAZARD_KINDS)
            hazards.append(Hazard(kind, geom))
        elif layer == "region":
            _expect(where, geom, (Polygon,))
            _kind(where, kind, tuple(REGION_KINDS))
            anchor = props.get("anchor")
            if is_directional(kind):
                anchor = _xy(where, "anchor", anchor)
            elif anchor is not None:
                anchor = _xy(where, "anchor", anchor)
            regions.append(Region(kind, geom, str(props.get("landmark", f"region-{i}")), anchor))
        elif layer == "walkable":
            _expect(where, geom, (Polygon,))
            walkable.append(geom)
        elif layer == "route":
            _expect(where, geom, (LineString,))
            routes.append(geom)
        elif layer == "field":
            _expect(where, geom, (Polygon,))
            fields.append((geom, _xy(where, "entrance", props.get("entrance"))))
            field_building.append((where, props.get("building_index")))
        elif layer == "landmark":
            _expect(where, geom, (Point,))
            _kind(where, kind, ("bridge", "building", "intersection"))
            landmarks.append(Landmark(str(props.get("id", f"landmark-{i}")), kind, (geom.x, geom.y)))
    if not walkable:
        raise WorldFileError(f"{source}: no 'walkable' feature: the world has no ground to stand on")
    field_objs = []
    for (geom, entrance), (where, bidx) in zip(fields, field_building):
        building = None
        if bidx is not None:
            if not isinstance(bidx, int) or not 0 <= bidx < len(features) or \
                    (features[bidx].get("properties") or {}).get("kind") != "building":
                raise WorldFileError(f"{where}: building_index {bidx!r} does not name a building obstacle")
            building = shape(features[bidx]["geometry"])
        field_objs.append(Field(geom, entrance, building))
    return World(
        name=str(meta.get("name", Path(source).stem)),
        obstacles=obstacles,
        hazards=hazards,
        regions=regions,
        walkable=shapely.union_all(walkable),
        routes=routes,
        fields=field_objs,
        landmarks=landmarks,
        seed=meta.get("seed"),
    )


def _expect(where: str, geom, types: tuple) -> None:
    if not isinstance(geom, types):
        names = " or ".join(t.__name__ for t in types)
        raise WorldFileError(f"{where}: geometry is a {geom.geom_type}, expected {names}")
    if geom.is_empty:
        raise WorldFileError(f"{where}: geometry is empty")
    if isinstance(geom, Polygon) and not geom.is_valid:
        raise WorldFileError(f"{where}: invalid polygon ({shapely.is_valid_reason(geom)})")


def _kind(where: str, kind, allowed: tuple) -> None:
    if kind not in allowed:
        raise WorldFileError(f"{where}: unknown kind {kind!r}; expected one of {', '.join(allowed)}")


def _xy(where: str, name: str, value) -> tuple[float, float]:
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            or not all(math.isfinite(v) and abs(v) <= MAX_EXTENT for v in value)):
        raise WorldFileError(f"{where}: '{name}' must be [x, y] in metres, finite and within +-{MAX_EXTENT:g}, "
                             f"got {_describe(value)}")
    return float(value[0]), float(value[1])


def _geojson_object(value, kind: str, where: str, whose: str = "") -> dict:
    """`value` checked to be a GeoJSON object of type `kind`; its properties ({} if none)."""
    if not isinstance(value, dict) or value.get("type") != kind:
        raise WorldFileError(f"{where}: expected a GeoJSON {kind} object, got {_describe(value)}")
    props = value.get("properties") or {}
    if not isinstance(props, dict):
        raise WorldFileError(f"{where}: {whose}'properties' must be an object, got {_describe(props)}")
    return props


def _describe(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else f"{text[:57]}..."
