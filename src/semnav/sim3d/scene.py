"""3D scenes built from 2D semnav worlds (issue 8, part 1).

A `Scene3D` is one triangle mesh made from a `World` and the same seed, so the 3D town is
the 2D town with height:

| 2D thing                   | 3D shape                                                     |
|----------------------------|--------------------------------------------------------------|
| building polygon           | prism 6-20 m tall (height drawn from the world's seed), flat roof |
| railing polygon            | 1.0 m prism on the bridge deck, following the deck's slope   |
| fence line                 | 1.2 m vertical wall (zero thickness) following the terrain   |
| clutter polygon            | box 0.5-1.5 m tall                                           |
| bridge deck region         | 0.5 m thick slab; level in flat towns, sloped and cambered in `rural` |
| water hazard               | a surface 1.5 m below the banks, over a channel bed 1 m deeper |
| everything else            | a ground heightfield: flat (z = 0) for suburban/urban, deformed for rural |

Rural deformation is a sum of long-wavelength swells (slopes of a few per cent) plus
short bumps, both seeded from the world; the deck then runs between the ground heights at
its two ends, so the bridge is not level. Coordinates: metres, world frame ENU (z up).

Every face carries a kind (`FACE_KINDS`), so LiDAR returns and collisions know what they
hit. Obstacle faces (buildings, railings, fences, clutter) are the ones a vehicle collides
with; ground, deck and water are surfaces it drives on (or falls into).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import cached_property

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry

from semnav.errors import ConfigError
from semnav.world.model import World

FACE_KINDS = ("ground", "water", "deck", "building", "railing", "fence", "clutter")
FACE_KIND_ID = {k: i for i, k in enumerate(FACE_KINDS)}
OBSTACLE_FACE_KINDS = ("building", "railing", "fence", "clutter")
_TOWN_SALT = {"suburban": 11, "urban": 12, "rural": 13}  # decorrelates 3D draws from the 2D town's


@dataclass(frozen=True)
class SceneConfig:
    """How a 2D world is given height."""

    building_height: tuple[float, float] = (6.0, 20.0)  # m, range a building's height is drawn from
    fence_height: float = 1.2  # m above the ground
    railing_height: float = 1.0  # m above the deck
    clutter_height: tuple[float, float] = (0.5, 1.5)  # m, range a clutter box's height is drawn from
    embed: float = 0.3  # m every obstacle reaches below the surface, so slopes leave no gap under it
    water_drop: float = 1.5  # m from the lowest bank down to the water surface
    channel_depth: float = 1.0  # m from the water surface down to the channel bed
    deck_thickness: float = 0.5  # m
    deck_strips: int = 12  # pieces along a deck, so a cambered deck is smooth
    grid_spacing: float = 2.0  # m between heightfield nodes
    margin: float = 20.0  # m of ground beyond the world's bounds
    deformed: bool | None = None  # None: deformed for rural only
    swell_amplitude: float = 1.5  # m, amplitude of each long-wavelength swell (rural)
    swell_wavelength: tuple[float, float] = (80.0, 200.0)  # m
    swells: int = 4  # number of superposed swells
    bump_height: tuple[float, float] = (0.15, 0.4)  # m, height of one short bump (rural)
    bump_radius: tuple[float, float] = (1.5, 4.0)  # m, Gaussian radius of one bump
    bump_density: float = 2e-3  # bumps per square metre
    deck_camber: float = 0.4  # m a rural deck rises at mid-span above the line between its ends
    fence_piece: float = 4.0  # m, longest fence piece (fences follow the terrain piece by piece)

    def __post_init__(self) -> None:
        if self.grid_spacing <= 0 or self.margin < 0:
            raise ConfigError("SceneConfig.grid_spacing must be > 0 m and margin >= 0 m")
        for name in ("building_height", "clutter_height"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ConfigError(f"SceneConfig.{name} must be 0 < low <= high metres, got {(lo, hi)}")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Heightfield:
    """Ground height on a regular grid: z[i, j] at (x0 + j * spacing, y0 + i * spacing)."""

    x0: float
    y0: float
    spacing: float
    z: np.ndarray  # (rows, cols) m

    def height(self, xy: np.ndarray) -> np.ndarray:
        """Bilinear ground height (m) at (N, 2) points; clamped at the grid's edge."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        rows, cols = self.z.shape
        fx = np.clip((xy[:, 0] - self.x0) / self.spacing, 0, cols - 1 - 1e-9)
        fy = np.clip((xy[:, 1] - self.y0) / self.spacing, 0, rows - 1 - 1e-9)
        j, i = fx.astype(np.int64), fy.astype(np.int64)
        tx, ty = fx - j, fy - i
        z = self.z
        return ((1 - ty) * ((1 - tx) * z[i, j] + tx * z[i, j + 1])
                + ty * ((1 - tx) * z[i + 1, j] + tx * z[i + 1, j + 1]))

    def nodes(self) -> np.ndarray:
        rows, cols = self.z.shape
        gx, gy = np.meshgrid(self.x0 + np.arange(cols) * self.spacing, self.y0 + np.arange(rows) * self.spacing)
        return np.stack([gx.ravel(), gy.ravel()], axis=1)


@dataclass(frozen=True)
class Deck:
    """A bridge deck: its footprint and a top surface linear along its axis plus a camber."""

    polygon: Polygon
    start: np.ndarray  # (2,) centre of one end
    axis: np.ndarray  # (2,) unit vector along the deck
    length: float  # m
    z_start: float  # m, top at the start end
    z_end: float  # m, top at the far end
    camber: float  # m, extra rise at mid-span

    def top(self, xy: np.ndarray) -> np.ndarray:
        s = np.clip((np.asarray(xy, float).reshape(-1, 2) - self.start) @ self.axis / self.length, 0.0, 1.0)
        return self.z_start + (self.z_end - self.z_start) * s + 4 * self.camber * s * (1 - s)


class _MeshBuilder:
    def __init__(self) -> None:
        self.vertices: list[np.ndarray] = []
        self.faces: list[np.ndarray] = []
        self.kinds: list[np.ndarray] = []
        self.n = 0

    def add(self, vertices: np.ndarray, faces: np.ndarray, kind: str) -> None:
        if len(faces) == 0:
            return
        self.vertices.append(np.asarray(vertices, np.float64))
        self.faces.append(np.asarray(faces, np.int64) + self.n)
        self.kinds.append(np.full(len(faces), FACE_KIND_ID[kind], np.int8))
        self.n += len(vertices)

    def wall(self, xy: np.ndarray, z_lo: np.ndarray, z_hi: np.ndarray, kind: str) -> None:
        """Vertical quads along the polyline xy (P, 2) from z_lo to z_hi (per vertex)."""
        p = len(xy)
        if p < 2:
            return
        v = np.vstack([np.column_stack([xy, z_lo]), np.column_stack([xy, z_hi])])
        k = np.arange(p - 1)
        faces = np.concatenate([np.stack([k, k + 1, p + k + 1], 1), np.stack([k, p + k + 1, p + k], 1)])
        self.add(v, faces, kind)

    def cap(self, poly: Polygon, z_of_xy, kind: str) -> None:
        """A polygon triangulated (constrained Delaunay, holes respected) at heights z_of_xy."""
        tris = shapely.get_parts(shapely.constrained_delaunay_triangles(poly))
        if len(tris) == 0:
            return
        corners = np.array([np.asarray(t.exterior.coords)[:3] for t in tris])  # (T, 3, 2)
        flat = corners.reshape(-1, 2)
        v = np.column_stack([flat, z_of_xy(flat)])
        self.add(v, np.arange(len(flat)).reshape(-1, 3), kind)

    def build(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (np.concatenate(self.vertices).astype(np.float32), np.concatenate(self.faces).astype(np.int32),
                np.concatenate(self.kinds))


@dataclass
class Scene3D:
    """A triangle mesh of a town with per-face kinds, plus the surfaces a vehicle rests on.

    `vertices` (V, 3) float32 m, `faces` (F, 3) int32, `face_kind` (F,) int8 indices into
    FACE_KINDS. `surface_height(xy)` is the drivable top (deck where there is one, else
    ground); `water_level(xy)` is the water surface (NaN away from water)."""

    world: World
    config: SceneConfig
    vertices: np.ndarray
    faces: np.ndarray
    face_kind: np.ndarray
    ground: Heightfield
    decks: list[Deck]
    waters: list[tuple[BaseGeometry, float]]  # (water polygon, surface height m)

    def surface_height(self, xy: np.ndarray, deck_margin: float = 0.0) -> np.ndarray:
        """Height (m) of the drivable top at (N, 2) points: a deck's top on it (or within
        `deck_margin` m of it, for things standing on its edge such as railings), else the
        ground."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        z = self.ground.height(xy)
        for deck in self.decks:
            if deck_margin > 0:
                on = shapely.dwithin(deck.polygon, shapely.points(xy), deck_margin)
            else:
                on = shapely.contains_xy(deck.polygon, xy[:, 0], xy[:, 1])
            if on.any():
                z[on] = deck.top(xy[on])
        return z

    @cached_property
    def obstacle_faces(self) -> np.ndarray:
        """Indices of the faces a vehicle must not touch."""
        ids = [FACE_KIND_ID[k] for k in OBSTACLE_FACE_KINDS]
        return np.flatnonzero(np.isin(self.face_kind, ids))

    @property
    def triangles(self) -> np.ndarray:
        """(F, 3, 3) float64 corner coordinates."""
        return self.vertices[self.faces].astype(np.float64)


def _is_deformed(world: World, cfg: SceneConfig) -> bool:
    return cfg.deformed if cfg.deformed is not None else world.name == "rural"


def _terrain(world: World, cfg: SceneConfig, rng: np.random.Generator) -> Heightfield:
    xmin, ymin, xmax, ymax = world.bounds
    x0, y0 = xmin - cfg.margin, ymin - cfg.margin
    cols = int(np.ceil((xmax + cfg.margin - x0) / cfg.grid_spacing)) + 1
    rows = int(np.ceil((ymax + cfg.margin - y0) / cfg.grid_spacing)) + 1
    hf = Heightfield(x0, y0, cfg.grid_spacing, np.zeros((rows, cols)))
    if not _is_deformed(world, cfg):
        return hf
    xy = hf.nodes()
    z = np.zeros(len(xy))
    for _ in range(cfg.swells):
        k = 2 * np.pi / rng.uniform(*cfg.swell_wavelength)
        phi = rng.uniform(0, 2 * np.pi)
        z += cfg.swell_amplitude / np.sqrt(cfg.swells) * np.sin(k * (xy @ [np.cos(phi), np.sin(phi)])
                                                                  + rng.uniform(0, 2 * np.pi))
    area = (xmax - xmin) * (ymax - ymin)
    n_bumps = rng.poisson(cfg.bump_density * area)
    centres = rng.uniform([xmin, ymin], [xmax, ymax], size=(n_bumps, 2))
    heights = rng.uniform(*cfg.bump_height, n_bumps) * rng.choice([-1.0, 1.0], n_bumps)
    radii = rng.uniform(*cfg.bump_radius, n_bumps)
    z = z.reshape(rows, cols)
    for c, h, r in zip(centres, heights, radii):
        # Only the window of nodes within 3 radii: a bump is local.
        j0, i0 = np.floor((c - 3 * r - (x0, y0)) / cfg.grid_spacing).astype(int).clip(0)
        j1, i1 = np.ceil((c + 3 * r - (x0, y0)) / cfg.grid_spacing).astype(int) + 1
        gx = x0 + np.arange(j0, min(j1, cols)) * cfg.grid_spacing
        gy = y0 + np.arange(i0, min(i1, rows)) * cfg.grid_spacing
        d2 = (gx[None, :] - c[0]) ** 2 + (gy[:, None] - c[1]) ** 2
        z[i0:i0 + len(gy), j0:j0 + len(gx)] += h * np.exp(-d2 / (2 * r * r))
    hf.z = z
    return hf


def _rivers(world: World) -> list[BaseGeometry]:
    """Each water hazard with the part of the river under its deck put back: a hazard is
    the river less the deck (the robot may drive on the deck), but the channel and the
    water surface run under it. The river is the convex hull of its pieces."""
    decks = [r.geometry for r in world.regions if r.kind == "bridge_deck"]
    out = []
    for hazard in world.hazards:
        hull = hazard.geometry.convex_hull
        under = [d.intersection(hull) for d in decks if d.intersects(hull)]
        out.append(shapely.union_all([hazard.geometry, *under]))
    return out


def _carve_water(world: World, hf: Heightfield, cfg: SceneConfig) -> list[tuple[BaseGeometry, float]]:
    """Sink the ground under each river to its bed; return (river polygon, surface height)."""
    out = []
    nodes = hf.nodes()
    z = hf.z.ravel().copy()
    for river in _rivers(world):
        bank = hf.height(np.concatenate([np.asarray(g.exterior.coords) for g in shapely.get_parts(river)]))
        level = float(bank.min()) - cfg.water_drop
        # Nodes within half a cell of the water too, so the bank edge stays near the water's.
        near = shapely.dwithin(river, shapely.points(nodes), 0.5 * hf.spacing)
        z[near] = np.minimum(z[near], level - cfg.channel_depth)
        out.append((river, level))
    hf.z = z.reshape(hf.z.shape)
    return out


def _cut_under_decks(hf: Heightfield, decks: list["Deck"], cfg: SceneConfig) -> None:
    """Lower any ground that would poke through a deck (a rural bank above the deck's line):
    below the slab along the span, but only to the deck's top within a cell of its ends,
    where the road runs onto it (cutting there dug a 0.55 m ditch in front of every deck)."""
    nodes = hf.nodes()
    z = hf.z.ravel().copy()
    pts = shapely.points(nodes)
    for deck in decks:
        near = np.flatnonzero(shapely.dwithin(deck.polygon, pts, hf.spacing))
        along = (nodes[near] - deck.start) @ deck.axis
        span = (along > hf.spacing) & (along < deck.length - hf.spacing)
        below = np.where(span, cfg.deck_thickness + 0.05, 0.0)
        z[near] = np.minimum(z[near], deck.top(nodes[near]) - below)
    hf.z = z.reshape(hf.z.shape)


def _join_deck_ends(hf: Heightfield, uncut: Heightfield, decks: list["Deck"]) -> None:
    """Give the ground within a cell of each deck's end, across its width, back its uncut
    height (at most the deck's top): the carved channel reaches the deck's ends, and its
    edge cells dug a ditch of up to 2 m in front of every deck, which a car's body struck
    and its LiDAR read as a wall. The road now runs level onto the deck."""
    nodes = hf.nodes()
    z, z0 = hf.z.ravel().copy(), uncut.z.ravel()
    for deck in decks:
        rel = nodes - deck.start
        along = rel @ deck.axis
        across = np.abs(rel @ np.array([-deck.axis[1], deck.axis[0]]))
        width = deck.polygon.area / deck.length
        at_end = (np.minimum(np.abs(along), np.abs(along - deck.length)) <= hf.spacing) & (
            across <= width / 2 + hf.spacing)
        z[at_end] = np.minimum(z0[at_end], deck.top(nodes[at_end]))
    hf.z = z.reshape(hf.z.shape)


def _decks(world: World, hf: Heightfield, cfg: SceneConfig, rng: np.random.Generator) -> list[Deck]:
    decks = []
    deformed = _is_deformed(world, cfg)
    for region in world.regions:
        if region.kind != "bridge_deck":
            continue
        rect = np.asarray(region.geometry.minimum_rotated_rectangle.exterior.coords)[:4]
        edges = np.diff(np.vstack([rect, rect[:1]]), axis=0)
        k = int(np.argmax(np.linalg.norm(edges, axis=1)))
        axis = edges[k] / np.linalg.norm(edges[k])
        centre = rect.mean(axis=0)
        proj = (rect - centre) @ axis
        length = float(proj.max() - proj.min())
        start = centre + axis * proj.min()
        end = centre + axis * proj.max()
        # The deck meets the ground beyond each end, past the carved channel's edge cells.
        reach = 2 * hf.spacing
        z_start, z_end = hf.height(np.array([start - axis * reach, end + axis * reach]))
        camber = cfg.deck_camber * rng.uniform(0.5, 1.0) if deformed else 0.0
        decks.append(Deck(region.geometry, start, axis, length, float(z_start), float(z_end), camber))
    return decks


def _densify(coords: np.ndarray, step: float) -> np.ndarray:
    out = [coords[:1]]
    for a, b in zip(coords[:-1], coords[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(out)


def build_scene(world: World, cfg: SceneConfig = SceneConfig()) -> Scene3D:
    """The 3D scene of `world`; the same world (same town and seed) gives the same scene."""
    salt = _TOWN_SALT.get(world.name, 0)
    rng = np.random.default_rng([world.seed if world.seed is not None else 0, salt, 3])
    hf = _terrain(world, cfg, rng)
    # Fences stand on the bank even where it drops into a channel: on the uncut ground.
    uncut = Heightfield(hf.x0, hf.y0, hf.spacing, hf.z.copy())
    waters = _carve_water(world, hf, cfg)
    decks = _decks(world, hf, cfg, rng)
    _cut_under_decks(hf, decks, cfg)
    _join_deck_ends(hf, uncut, decks)
    mb = _MeshBuilder()

    rows, cols = hf.z.shape
    idx = np.arange(rows * cols).reshape(rows, cols)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    mb.add(np.column_stack([hf.nodes(), hf.z.ravel()]),
           np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]), "ground")
    for geom, level in waters:
        for part in shapely.get_parts(geom):
            mb.cap(part, lambda p, lv=level: np.full(len(p), lv), "water")

    # A scene without its mesh yet: its surface_height places the obstacles on ground and decks.
    scene_tmp = Scene3D(world, cfg, np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32),
                        np.zeros(0, np.int8), hf, decks, waters)
    surface = scene_tmp.surface_height

    def railing_surface(xy: np.ndarray) -> np.ndarray:
        return scene_tmp.surface_height(xy, deck_margin=0.5)

    for deck in decks:
        s = np.linspace(0.0, deck.length, cfg.deck_strips + 1)
        for s0, s1 in zip(s[:-1], s[1:]):
            strip = deck.polygon.intersection(_strip(deck, s0, s1))
            for part in shapely.get_parts(strip):
                if part.geom_type != "Polygon" or part.area < 1e-6:
                    continue
                mb.cap(part, deck.top, "deck")
                mb.cap(part, lambda p, dk=deck: dk.top(p) - cfg.deck_thickness, "deck")
        ring = _densify(np.asarray(deck.polygon.exterior.coords), deck.length / cfg.deck_strips)
        top = deck.top(ring)
        mb.wall(ring, top - cfg.deck_thickness, top, "deck")

    heights = {"railing": lambda: cfg.railing_height, "fence": lambda: cfg.fence_height,
               "clutter": lambda: rng.uniform(*cfg.clutter_height),
               "building": lambda: rng.uniform(*cfg.building_height)}
    for obstacle in world.obstacles:
        h = float(heights[obstacle.kind]())
        for part in shapely.get_parts(obstacle.geometry):
            if isinstance(part, LineString):
                xy = _densify(np.asarray(part.coords)[:, :2], cfg.fence_piece)
                z = np.maximum(surface(xy), uncut.height(xy))
                mb.wall(xy, z - cfg.embed, z + h, obstacle.kind)
                continue
            _prism(mb, part, h, obstacle.kind, railing_surface if obstacle.kind == "railing" else surface, cfg)
    vertices, faces, kinds = mb.build()
    return Scene3D(world, cfg, vertices, faces, kinds, hf, decks, waters)


def _strip(deck: Deck, s0: float, s1: float) -> Polygon:
    n = np.array([-deck.axis[1], deck.axis[0]])
    w = 1e3  # wider than any deck; the intersection with the deck trims it
    a, b = deck.start + deck.axis * s0, deck.start + deck.axis * s1
    return Polygon([a - n * w, b - n * w, b + n * w, a + n * w])


def _prism(mb: _MeshBuilder, poly: Polygon, h: float, kind: str, surface, cfg: SceneConfig) -> None:
    """Walls and a top for a polygon obstacle. Buildings get a flat roof above their highest
    ground point; thin things (railings, clutter) follow the surface under each vertex."""
    rings = [poly.exterior, *poly.interiors]
    densify = cfg.fence_piece if kind == "railing" else np.inf
    if kind == "building":
        ring_xy = np.asarray(poly.exterior.coords)[:, :2]
        ground = surface(ring_xy)
        base, roof = float(ground.min()) - cfg.embed, float(ground.max()) + h
        for ring in rings:
            xy = np.asarray(ring.coords)[:, :2]
            mb.wall(xy, np.full(len(xy), base), np.full(len(xy), roof), kind)
        mb.cap(poly, lambda p: np.full(len(p), roof), kind)
        return
    for ring in rings:
        xy = np.asarray(ring.coords)[:, :2]
        if np.isfinite(densify):
            xy = _densify(xy, densify)
        z = surface(xy)
        mb.wall(xy, z - cfg.embed, z + h, kind)
    if kind == "railing":
        poly = shapely.segmentize(poly, cfg.fence_piece)
    mb.cap(poly, lambda p: surface(p) + h, kind)


def crop_scene(scene: Scene3D, center: np.ndarray, radius: float) -> Scene3D:
    """The faces of `scene` with a corner within `radius` m (in plan) of `center` (2,):
    a small scene for the brute-force reference caster."""
    tri = scene.vertices[scene.faces][:, :, :2].astype(np.float64)
    keep = np.flatnonzero((np.linalg.norm(tri - np.asarray(center, float), axis=2) <= radius).any(axis=1))
    used, inverse = np.unique(scene.faces[keep], return_inverse=True)
    return Scene3D(scene.world, scene.config, scene.vertices[used], inverse.reshape(-1, 3).astype(np.int32),
                   scene.face_kind[keep], scene.ground, scene.decks, scene.waters)
