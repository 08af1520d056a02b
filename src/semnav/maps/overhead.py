"""The overhead map: a town as a commander sees it (paper section II).

A map is a set of segments, polygons labelled with a region kind (and so a behaviour),
each with its true area centroid G_i, the adjacency between segments, and what a person
would trace from above: building footprints, walls and fences (roads are fenced
corridors), railings and water. It is a source of topology and rough geometry, never of
localisation: the semantic method reads only behaviours and bearings from it, the
waypoint baseline plans metric paths on it.

Segments are built from a World's regions in labelling priority (REGION_KINDS): each
segment is the part of its region that the ground-truth labeller gives that region's
behaviour, clipped to walkable ground and split into connected pieces, so that the road
network falls into one segment per stretch of road between landmarks.

Direction-dependent kinds (bridge_end, intersection_arm) carry an anchor (deck centre,
junction node); their behaviour is resolved for a route by the direction of travel, as
the labeller does for a heading: toward the anchor is approach/enter, away is exit.

GeoJSON (`save_map`, `load_map`): a FeatureCollection with a `layer` property per feature:

| layer    | geometry            | properties                                                 |
|----------|---------------------|------------------------------------------------------------|
| segment  | Polygon             | id; kind (REGION_KINDS key) or behaviour (non-directional); |
|          |                     | landmark; anchor [x, y] (directional kinds; else inferred) |
| obstacle | Polygon, LineString | kind: building, railing, fence, wall                       |
| water    | Polygon             |                                                            |

Adjacency is recomputed on load, so a map drawn by hand needs only its polygons.
Coordinates are metres, x east, y north.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Callable

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon, mapping, shape
from shapely.geometry.base import BaseGeometry
from shapely.ops import polylabel

from semnav.artifacts import atomic_path
from semnav.errors import WorldFileError
from semnav.world.model import MAX_EXTENT, REGION_KINDS, REGION_PRIORITY, World, is_directional

FORMAT = "semnav-map/1"
MIN_SEGMENT_AREA = 6.0  # m^2, slivers smaller than this (road beside a deck's overhang) are dropped
MIN_SEGMENT_RADIUS = 1.0  # m, pieces that cannot hold a disk this big (a sliver of road beside an angled deck) are dropped
ADJACENCY_TOLERANCE = 0.1  # m, gap across which two segments still touch
ADJACENCY_MIN_SHARED = 0.5  # m of shared boundary for two segments to be neighbours
CENTRAL_KIND = {"bridge_end": "bridge_deck", "intersection_arm": "intersection_core"}
MAP_OBSTACLE_KINDS = ("building", "railing", "fence", "wall")
# A behaviour written in a hand-drawn map instead of a region kind.
_KIND_OF_BEHAVIOUR = {b: k for k, b in REGION_KINDS.items() if isinstance(b, str)}


@dataclass(frozen=True)
class Segment:
    """One labelled polygon of the overhead map. `centroid` is the true area centroid G_i
    (it may fall outside a ring-shaped segment); `label_point` is a point well inside it,
    where a commander would click to mean "this segment"."""

    id: int
    kind: str
    geometry: Polygon
    landmark: str
    anchor: tuple[float, float] | None = None

    @cached_property
    def centroid(self) -> np.ndarray:
        return np.asarray(self.geometry.centroid.coords[0])

    @cached_property
    def label_point(self) -> np.ndarray:
        return np.asarray(polylabel(self.geometry, tolerance=0.25).coords[0])

    @property
    def directional(self) -> bool:
        return is_directional(self.kind)

    def behaviour(self, heading: np.ndarray | None = None) -> str:
        """The behaviour of this segment for a direction of travel `heading` (a 2-vector,
        world frame); directional kinds need it, others ignore it."""
        b = REGION_KINDS[self.kind]
        if isinstance(b, str):
            return b
        if heading is None:
            raise ValueError(f"segment {self.id} ({self.kind}) needs a direction of travel")
        toward = np.dot(np.subtract(self.anchor, self.centroid), heading) >= 0.0
        return b[0] if toward else b[1]


@dataclass(frozen=True)
class MapObstacle:
    """A wall, fence, railing or building footprint as traced from above."""

    kind: str
    geometry: Polygon | LineString


@dataclass
class OverheadMap:
    """The segmented overhead map M: segments (ids are their list positions), obstacles
    and water. Build one with `OverheadMap.from_world` or `load_map`."""

    name: str
    segments: list[Segment]
    obstacles: list[MapObstacle] = field(default_factory=list)
    water: list[Polygon] = field(default_factory=list)

    def __post_init__(self) -> None:
        for i, s in enumerate(self.segments):
            if s.id != i:
                raise WorldFileError(f"segment ids must be 0..{len(self.segments) - 1} in order; found {s.id} at {i}")

    @classmethod
    def from_world(cls, world: World) -> "OverheadMap":
        """The map a commander would trace of `world`: its labelled regions as segments,
        its buildings, railings and fences, and its water (clutter is left off)."""
        regions = sorted(world.regions, key=lambda r: REGION_PRIORITY[r.kind])
        walkable = world.walkable
        claimed: BaseGeometry = Polygon()
        segments: list[Segment] = []
        for r in regions:
            own = r.geometry.difference(claimed).intersection(walkable)
            claimed = claimed.union(r.geometry)
            for poly in _polygons(own):
                poly = shapely.make_valid(poly.simplify(0.02))
                for part in _polygons(poly):
                    if part.area >= MIN_SEGMENT_AREA and _inscribed_radius(part) >= MIN_SEGMENT_RADIUS:
                        segments.append(Segment(len(segments), r.kind, part, r.landmark, r.anchor))
        obstacles = [MapObstacle(o.kind, o.geometry) for o in world.obstacles if o.kind != "clutter"]
        water = [p for h in world.hazards if h.kind == "water" for p in _polygons(h.geometry)]
        return cls(world.name, segments, obstacles, water)

    @cached_property
    def fingerprint(self) -> str:
        """A content hash of the map (segments with their kinds, landmarks and anchors,
        obstacles, water; coordinates to the millimetre), not of its name: a plan records
        the fingerprint of the map it was drawn on."""
        h = hashlib.sha256(FORMAT.encode())

        def add(geom: BaseGeometry, *tags) -> None:
            h.update(json.dumps(tags).encode())
            h.update(shapely.to_wkb(shapely.set_precision(geom, 0.001), output_dimension=2))

        for s in self.segments:
            anchor = None if s.anchor is None else [round(float(v), 3) for v in s.anchor]
            add(s.geometry, int(s.id), s.kind, str(s.landmark), anchor)
        for o in self.obstacles:
            add(o.geometry, o.kind)
        for w in self.water:
            add(w, "water")
        return h.hexdigest()[:16]

    # --- queries -----------------------------------------------------------------------

    @cached_property
    def _tree(self) -> shapely.STRtree:
        return shapely.STRtree([s.geometry for s in self.segments])

    def segment_at(self, xy: np.ndarray) -> np.ndarray:
        """(N,) id of the segment containing each point (highest priority first), -1
        where none does."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        out = np.full(len(xy), -1, dtype=np.int64)
        best = np.full(len(xy), np.inf)
        pts, segs = self._tree.query(shapely.points(xy), predicate="within")
        for p, s in zip(pts, segs):
            rank = REGION_PRIORITY[self.segments[s].kind]
            if rank < best[p]:
                best[p], out[p] = rank, s
        return out

    def nearest_segment(self, xy: np.ndarray) -> int:
        """The segment containing `xy`, or the nearest one when none does."""
        inside = int(self.segment_at(xy)[0])
        if inside >= 0:
            return inside
        return int(self._tree.query_nearest(shapely.Point(np.asarray(xy, float).reshape(2)))[0])

    @cached_property
    def adjacency(self) -> list[frozenset[int]]:
        """For each segment, the ids of segments sharing at least ADJACENCY_MIN_SHARED
        metres of boundary with it."""
        nbrs: list[set[int]] = [set() for _ in self.segments]
        geoms = [s.geometry for s in self.segments]
        left, right = self._tree.query(geoms, predicate="dwithin", distance=ADJACENCY_TOLERANCE)
        for a, b in zip(left, right):
            if a >= b:
                continue
            shared = geoms[a].boundary.intersection(geoms[b].buffer(ADJACENCY_TOLERANCE)).length
            if shared >= ADJACENCY_MIN_SHARED:
                nbrs[a].add(int(b))
                nbrs[b].add(int(a))
        return [frozenset(n) for n in nbrs]

    def landmark_segments(self, landmark: str) -> list[int]:
        return [s.id for s in self.segments if s.landmark == landmark]

    @cached_property
    def landmarks(self) -> dict[str, str]:
        """Landmark id -> kind (bridge, intersection, building), for landmarks on the map."""
        kind_of = {"bridge_deck": "bridge", "bridge_end": "bridge", "intersection_core": "intersection",
                   "intersection_arm": "intersection", "building_side": "building",
                   "building_corner": "building", "building_ring": "building"}
        return {s.landmark: kind_of[s.kind] for s in self.segments if s.kind in kind_of}

    def landmark_center(self, landmark: str) -> np.ndarray:
        """The area centroid of all of a landmark's segments."""
        ids = self.landmark_segments(landmark)
        if not ids:
            raise KeyError(f"no landmark {landmark!r} on map {self.name}")
        return np.asarray(shapely.union_all([self.segments[i].geometry for i in ids]).centroid.coords[0])

    def central_segment(self, seg: Segment) -> int | None:
        """For a directional segment, the deck or core of its landmark that it adjoins."""
        want = CENTRAL_KIND.get(seg.kind)
        for n in self.adjacency[seg.id]:
            if self.segments[n].kind == want and self.segments[n].landmark == seg.landmark:
                return n
        return None

    @cached_property
    def obstacle_union(self) -> BaseGeometry:
        """Every traced obstacle and all water as one prepared geometry."""
        geoms = [o.geometry for o in self.obstacles] + list(self.water)
        geom = shapely.union_all(geoms) if geoms else Polygon()
        shapely.prepare(geom)
        return geom

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        geoms = [s.geometry for s in self.segments] + [o.geometry for o in self.obstacles] + list(self.water)
        return tuple(shapely.total_bounds(np.array(geoms, dtype=object)).tolist())

    def resolve_behaviours(self, route: list[int]) -> list[str]:
        """The behaviour of each segment along `route` (segment ids in travel order).
        Directional segments take the direction from the previous segment's centroid to
        the next one's (or from/to their own centroid at the ends of the route)."""
        out = []
        for k, sid in enumerate(route):
            seg = self.segments[sid]
            if not seg.directional:
                out.append(seg.behaviour())
                continue
            a = self.segments[route[k - 1]].centroid if k > 0 else seg.centroid
            b = self.segments[route[k + 1]].centroid if k + 1 < len(route) else seg.centroid
            if np.allclose(a, b):
                b = seg.anchor  # a one-segment route: assume travel toward the landmark
            out.append(seg.behaviour(np.subtract(b, a)))
        return out

    def transformed(self, fn: Callable[[np.ndarray], np.ndarray], name: str | None = None,
                    max_edge: float = 2.0) -> "OverheadMap":
        """A copy with every coordinate mapped by `fn` ((N, 2) -> (N, 2)), after densifying
        edges to `max_edge` metres so that a non-linear warp bends them."""
        def tf(g):
            return shapely.transform(densify(g, max_edge), fn)

        segments = []
        for s in self.segments:
            geom = tf(s.geometry)
            if not geom.is_valid:
                geom = max(_polygons(shapely.make_valid(geom)), key=lambda p: p.area)
            anchor = None if s.anchor is None else tuple(fn(np.asarray([s.anchor], float))[0].tolist())
            segments.append(replace(s, geometry=geom, anchor=anchor))
        return OverheadMap(name or self.name, segments, [MapObstacle(o.kind, tf(o.geometry)) for o in self.obstacles],
                           [tf(w) for w in self.water])


# --- GeoJSON ------------------------------------------------------------------------------


def map_to_geojson(omap: OverheadMap) -> dict:
    features = []
    for s in omap.segments:
        props = {"layer": "segment", "id": s.id, "kind": s.kind, "landmark": s.landmark,
                 "centroid": [round(float(v), 4) for v in s.centroid],
                 "neighbours": sorted(omap.adjacency[s.id])}
        if not s.directional:
            props["behaviour"] = s.behaviour()
        if s.anchor is not None:
            props["anchor"] = [float(v) for v in s.anchor]
        features.append({"type": "Feature", "geometry": mapping(s.geometry), "properties": props})
    for o in omap.obstacles:
        features.append({"type": "Feature", "geometry": mapping(o.geometry), "properties": {"layer": "obstacle", "kind": o.kind}})
    for w in omap.water:
        features.append({"type": "Feature", "geometry": mapping(w), "properties": {"layer": "water"}})
    return {"type": "FeatureCollection", "format": FORMAT, "name": omap.name, "features": features}


def map_from_geojson(data: dict, name: str = "map") -> OverheadMap:
    """Parse a GeoJSON FeatureCollection into a map; a broken feature is reported in one
    line naming it."""
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise WorldFileError("map file is not a GeoJSON FeatureCollection")
    from semnav.world.geojson import MAX_FEATURES, check_coordinates

    raw_segments, obstacles, water = [], [], []
    features = data.get("features", [])
    if not isinstance(features, list) or len(features) > MAX_FEATURES:
        raise WorldFileError(f"'features' must be a list of at most {MAX_FEATURES:,} features")
    for k, feat in enumerate(features):
        where = f"feature {k}"
        try:
            props = feat.get("properties") or {}
            if not isinstance(props, dict):
                raise TypeError("'properties' is not an object")
            layer = props.get("layer", "segment")
            with np.errstate(invalid="ignore"):  # NaN coordinates are refused just below
                geom = shape(feat["geometry"])
        except Exception as e:  # any malformed geometry is the user's file at fault
            raise WorldFileError(f"{where}: unreadable geometry ({' '.join(str(e).split()) or type(e).__name__})") \
                from None
        check_coordinates(where, geom)
        if layer == "segment":
            raw_segments.append((k, props, geom))
        elif layer == "obstacle":
            kind = props.get("kind", "wall")
            if kind not in MAP_OBSTACLE_KINDS:
                raise WorldFileError(f"{where}: obstacle kind {kind!r} is not one of {', '.join(MAP_OBSTACLE_KINDS)}")
            if geom.geom_type not in ("Polygon", "LineString"):
                raise WorldFileError(f"{where}: an obstacle must be a Polygon or LineString, not {geom.geom_type}")
            obstacles.append(MapObstacle(kind, geom))
        elif layer == "water":
            if geom.geom_type not in ("Polygon", "MultiPolygon"):
                raise WorldFileError(f"{where}: water must be a Polygon, not {geom.geom_type}")
            water.extend(_polygons(geom))
        else:
            raise WorldFileError(f"{where}: unknown layer {layer!r}; expected segment, obstacle or water")
    if not raw_segments:
        raise WorldFileError("map file has no segment features")
    raw_segments.sort(key=lambda t: t[1].get("id", t[0]))
    segments = []
    for i, (k, props, geom) in enumerate(raw_segments):
        where = f"feature {k}"
        if geom.geom_type != "Polygon" or not geom.is_valid or geom.area <= 0:
            raise WorldFileError(f"{where}: a segment must be a valid Polygon with area")
        kind = props.get("kind")
        if kind is None:
            behaviour = props.get("behaviour")
            if behaviour not in _KIND_OF_BEHAVIOUR:
                raise WorldFileError(f"{where}: needs a kind ({', '.join(REGION_KINDS)}) or a non-directional "
                                     f"behaviour ({', '.join(_KIND_OF_BEHAVIOUR)}); got {behaviour!r}")
            kind = _KIND_OF_BEHAVIOUR[behaviour]
        if kind not in REGION_KINDS:
            raise WorldFileError(f"{where}: unknown segment kind {kind!r}; expected one of {', '.join(REGION_KINDS)}")
        anchor = props.get("anchor")
        if anchor is not None:
            if not (isinstance(anchor, list) and len(anchor) == 2):
                raise WorldFileError(f"{where}: anchor must be [x, y]")
            anchor = (float(anchor[0]), float(anchor[1]))
            if not all(np.isfinite(anchor)) or max(map(abs, anchor)) > MAX_EXTENT:
                raise WorldFileError(f"{where}: anchor must be finite and within +-{MAX_EXTENT:g} m, got {anchor}")
        segments.append(Segment(i, kind, geom, str(props.get("landmark", f"segment-{i}")), anchor))
    omap = OverheadMap(str(data.get("name", name)), segments, obstacles, water)
    return _infer_anchors(omap)


def _infer_anchors(omap: OverheadMap) -> OverheadMap:
    """A hand-drawn directional segment without an anchor gets the centroid of the deck or
    core it touches."""
    fixed = []
    for s in omap.segments:
        if s.directional and s.anchor is None:
            want = CENTRAL_KIND[s.kind]
            central = [omap.segments[n] for n in omap.adjacency[s.id] if omap.segments[n].kind == want]
            if not central:
                raise WorldFileError(f"segment {s.id} ({s.kind}) has no anchor and touches no {want} to infer one from")
            s = replace(s, anchor=tuple(central[0].centroid.tolist()), landmark=central[0].landmark)
        fixed.append(s)
    return OverheadMap(omap.name, fixed, omap.obstacles, omap.water)


def save_map(omap: OverheadMap, path: str | Path) -> None:
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(map_to_geojson(omap)))


def load_map(path: str | Path) -> OverheadMap:
    """Read a map file; every way it can be broken is one WorldFileError naming the file
    (and the feature at fault), issue 17."""
    from semnav.world.geojson import read_json

    path = Path(path)
    if not path.exists():
        raise WorldFileError(f"map file {path} does not exist")
    data = read_json(path, "map GeoJSON file")
    try:
        return map_from_geojson(data, name=path.stem)
    except WorldFileError as e:
        raise WorldFileError(f"map file {path}: {e}") from None
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, RecursionError,
            shapely.errors.ShapelyError) as e:
        raise WorldFileError(f"map file {path}: not a semnav map ({type(e).__name__}: "
                             f"{' '.join(str(e).split())})") from None


def _inscribed_radius(poly: Polygon) -> float:
    """Radius (m) of the largest disk inside `poly`, about (polylabel's tolerance)."""
    return float(poly.boundary.distance(polylabel(poly, tolerance=0.1)))


def _densify_coords(c: np.ndarray, max_edge: float) -> np.ndarray:
    seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
    n = np.maximum(1, np.ceil(seg / max_edge)).astype(int)
    edge = np.repeat(np.arange(len(seg)), n)
    t = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + 1) / np.repeat(n, n)
    pts = c[edge] + t[:, None] * (c[edge + 1] - c[edge])
    return np.vstack([c[:1], pts])


def densify(geom: BaseGeometry, max_edge: float) -> BaseGeometry:
    """`geom` with extra vertices so that no edge is longer than `max_edge` (m).
    (shapely.segmentize returned an empty polygon for some valid inputs, GEOS 3.12.)"""
    if geom.geom_type == "Polygon":
        return Polygon(_densify_coords(np.asarray(geom.exterior.coords)[:, :2], max_edge),
                       [_densify_coords(np.asarray(r.coords)[:, :2], max_edge) for r in geom.interiors])
    if geom.geom_type == "LineString":
        return LineString(_densify_coords(np.asarray(geom.coords)[:, :2], max_edge))
    if hasattr(geom, "geoms"):
        return type(geom)([densify(g, max_edge) for g in geom.geoms])
    return geom


def _polygons(geom) -> list[Polygon]:
    if geom.is_empty:
        return []
    if geom.geom_type == "Polygon":
        return [geom]
    return [g for part in getattr(geom, "geoms", []) for g in _polygons(part)]

