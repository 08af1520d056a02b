"""A sensor model for training data (issue 16, point 2): what real 2D LiDAR scans of real
places have and the simulator's ideal ray caster does not.

Each robot draws, once, its own sensor and its own version of the surroundings, uniformly
within the ranges of `SensorModelConfig` (a `clean_share` of the robots keep the ideal
sensor, so that the simulator's own scans stay in the data):

| effect | drawn per robot | what it does to a beam |
|---|---|---|
| range noise | sd in `range_noise` m plus `range_noise_rel` x range | Gaussian error on every hit |
| beam width (divergence) | footprint in `beam_width` degrees | the nearest return over the footprint (what `semnav ingest` gives too: each beam keeps the minimum of the source readings in its 10-degree sector) |
| mixed pixels | probability in `mixed_pixel` | at an edge (a depth step over `edge_jump` m within the footprint) the beam reads a point between the near and the far surface |
| dropouts | probability in `dropout` per beam with a hit | no return; a share in `dropout_marked` of them is reported invalid (NaN), the rest as +inf ("nothing in range": some drivers cannot tell) |
| small clutter | `clutter_per_100m` objects per 100 m of road | posts (0.05-0.15 m), bushes (0.3-1 m) and parked boxes (car-sized) 2.4-6 m beside road centre lines, never on a bridge, in water or in an intersection core; seen only, never collided with |
| fence gaps | share in `fence_gap` of 10 m fence pieces | missing: a road edged by a kerb (below a 2D LiDAR) or by nothing |
| facade recesses | probability in `recess` per facade edge over 6 m | one or two notches 1.5-4 m wide, 0.3-1.5 m deep |
| glass | share in `glass` of 3 m facade panes | a beam that reaches glass first returns nothing (a dropout, reported as above) |

Beams are cast as `sub_rays` rays spread over each beam's sector (2 degrees apart with
the default 5), so that width, edges and mixed pixels come from geometry, not from a guess.
Behaviour labels do not change: they come from the regions, which the sensor model leaves
alone. With the sensor model off (`semnav.sim.collect.collect(..., sensor=None)`), scans
are the simulator's own, bit for bit.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import Polygon, box

from semnav.errors import ConfigError
from semnav.sensors.raycast import RayCaster
from semnav.sensors.scan import ScanSpec
from semnav.world.model import World, _edges

FENCE_PIECE = 10.0  # m, length of the fence pieces that go missing independently
GLASS_PANE = 3.0  # m, length of the facade pieces that are glass independently
NO_CLUTTER_REGIONS = ("bridge_deck", "bridge_end", "intersection_core")


@dataclass(frozen=True)
class SensorModelConfig:
    """The ranges each robot's sensor and surroundings are drawn from (uniform in [lo, hi])."""

    clean_share: float = 0.25  # share of robots with the ideal sensor in the unchanged world
    range_noise: tuple[float, float] = (0.0, 0.03)  # m, sd of the Gaussian range error
    range_noise_rel: tuple[float, float] = (0.0, 0.01)  # sd added per metre of range (share)
    beam_width: tuple[float, float] = (0.0, 10.0)  # degrees, footprint of the nearest return
    mixed_pixel: tuple[float, float] = (0.0, 0.5)  # probability that an edge beam reads between surfaces
    edge_jump: float = 0.5  # m, depth step within a footprint that makes it an edge
    dropout: tuple[float, float] = (0.0, 0.08)  # probability that a beam with a hit returns nothing
    dropout_marked: tuple[float, float] = (0.0, 1.0)  # share of no-returns reported NaN (the rest +inf)
    clutter_per_100m: tuple[float, float] = (0.0, 8.0)  # small objects per 100 m of road centre line
    fence_gap: tuple[float, float] = (0.0, 0.4)  # share of 10 m fence pieces missing
    recess: tuple[float, float] = (0.0, 0.5)  # probability that a facade edge over 6 m has recesses
    glass: tuple[float, float] = (0.0, 0.3)  # share of 3 m facade panes of glass
    sub_rays: int = 5  # rays per beam, spread evenly over its sector

    def __post_init__(self) -> None:
        if not 0.0 <= self.clean_share <= 1.0:
            raise ConfigError(f"SensorModelConfig.clean_share must be a share in [0, 1], got {self.clean_share}")
        for name in ("range_noise", "range_noise_rel", "beam_width", "mixed_pixel", "dropout", "dropout_marked",
                     "clutter_per_100m", "fence_gap", "recess", "glass"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi:
                raise ConfigError(f"SensorModelConfig.{name} must be a range 0 <= lo <= hi, got {(lo, hi)}")
        for name in ("mixed_pixel", "dropout", "dropout_marked", "fence_gap", "recess", "glass"):
            if getattr(self, name)[1] > 1.0:
                raise ConfigError(f"SensorModelConfig.{name} is a probability range within [0, 1], "
                                  f"got {getattr(self, name)}")
        if int(self.sub_rays) != self.sub_rays or self.sub_rays < 1 or self.sub_rays % 2 != 1:
            raise ConfigError(f"SensorModelConfig.sub_rays must be an odd integer >= 1, got {self.sub_rays}")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class RobotSensor:
    """One robot's drawn sensor and surroundings (see SensorModelConfig for the units)."""

    clean: bool
    range_noise: float = 0.0
    range_noise_rel: float = 0.0
    beam_width: float = 0.0
    mixed_pixel: float = 0.0
    dropout: float = 0.0
    dropout_marked: float = 0.0
    clutter_per_100m: float = 0.0
    fence_gap: float = 0.0
    recess: float = 0.0
    glass: float = 0.0

    @classmethod
    def draw(cls, cfg: SensorModelConfig, rng: np.random.Generator) -> "RobotSensor":
        if rng.random() < cfg.clean_share:
            return cls(clean=True)
        names = ("range_noise", "range_noise_rel", "beam_width", "mixed_pixel", "dropout", "dropout_marked",
                 "clutter_per_100m", "fence_gap", "recess", "glass")
        return cls(clean=False, **{n: float(rng.uniform(*getattr(cfg, n))) for n in names})


def _split_edges(edges: np.ndarray, piece: float) -> tuple[np.ndarray, np.ndarray]:
    """Edges (M, 4) cut into pieces at most `piece` m long; returns (pieces, index of the
    original edge of each piece)."""
    length = np.hypot(edges[:, 2] - edges[:, 0], edges[:, 3] - edges[:, 1])
    counts = np.maximum(np.ceil(length / piece).astype(int), 1)
    owner = np.repeat(np.arange(len(edges)), counts)
    k = np.concatenate([np.arange(c) for c in counts]) if len(counts) else np.zeros(0, int)
    t0, t1 = k / counts[owner], (k + 1) / counts[owner]
    a, d = edges[owner, :2], edges[owner, 2:] - edges[owner, :2]
    return np.hstack([a + t0[:, None] * d, a + t1[:, None] * d]), owner


def _recessed(building: Polygon, p: float, rng: np.random.Generator) -> Polygon:
    """The footprint with notches cut into some of its edges over 6 m long."""
    ring = np.asarray(building.exterior.coords)
    cuts = []
    for a, b in zip(ring[:-1], ring[1:]):
        d = b - a
        length = float(np.hypot(*d))
        if length < 6.0 or rng.random() >= p:
            continue
        u = d / length
        normal = np.array([u[1], -u[0]])  # one side; the notch is kept where it cuts the footprint
        for _ in range(int(rng.integers(1, 3))):
            w, depth = rng.uniform(1.5, 4.0), rng.uniform(0.3, 1.5)
            s = rng.uniform(w / 2 + 0.5, length - w / 2 - 0.5) if length > w + 1.0 else length / 2
            c = a + s * u
            for side in (normal, -normal):
                notch = Polygon([c - u * w / 2 - side * 0.05, c + u * w / 2 - side * 0.05,
                                 c + u * w / 2 + side * depth, c - u * w / 2 + side * depth])
                if building.contains(shapely.Point(*(c + side * depth / 2))):
                    cuts.append(notch)
                    break
    if not cuts:
        return building
    out = building.difference(shapely.union_all(cuts))
    if out.geom_type != "Polygon" or out.area < 0.5 * building.area:
        return building
    return out


def _clutter(world: World, per_100m: float, rng: np.random.Generator) -> np.ndarray:
    """Edges (M, 4) of small objects beside the roads: posts, bushes and parked boxes."""
    if per_100m <= 0 or not world.routes:
        return np.zeros((0, 4))
    forbidden = [r.geometry for r in world.regions if r.kind in NO_CLUTTER_REGIONS]
    forbidden += [h.geometry for h in world.hazards]
    forbidden += [o.geometry.buffer(0.5) for o in world.obstacles if o.kind == "building"]
    keep_clear = [ln.buffer(2.2) for ln in world.routes]  # semnav.world.clutter.CLEAR_PASSAGE
    bad = shapely.union_all(forbidden + keep_clear) if forbidden or keep_clear else Polygon()
    shapely.prepare(bad)
    shapes = []
    for line in world.routes:
        n = int(rng.poisson(per_100m * line.length / 100.0))
        for _ in range(n):
            s = rng.uniform(0, line.length)
            p0, p1 = np.asarray(line.interpolate(s).coords[0]), np.asarray(line.interpolate(min(s + 0.5, line.length)).coords[0])
            d = p1 - p0
            if np.hypot(*d) < 1e-6:
                continue
            u = d / np.hypot(*d)
            kind = rng.choice(3, p=[0.5, 0.35, 0.15])
            lateral = rng.uniform(3.4, 6.0) if kind == 2 else rng.uniform(2.4, 6.0)
            c = p0 + rng.choice([-1.0, 1.0]) * lateral * np.array([-u[1], u[0]])
            if bad.contains(shapely.Point(*c)):
                continue
            if kind == 0:
                shape = shapely.Point(*c).buffer(rng.uniform(0.05, 0.15), quad_segs=2)
            elif kind == 1:
                shape = shapely.Point(*c).buffer(rng.uniform(0.3, 1.0), quad_segs=2)
            else:
                shape = affinity.rotate(box(c[0] - rng.uniform(1.75, 2.4), c[1] - rng.uniform(0.8, 1.0),
                                            c[0] + rng.uniform(1.75, 2.4), c[1] + rng.uniform(0.8, 1.0)),
                                        float(np.arctan2(u[1], u[0])), origin=tuple(c), use_radians=True)
            shapes.append(_edges(shape))
    return np.concatenate(shapes) if shapes else np.zeros((0, 4))


def robot_scene(world: World, sensor: RobotSensor, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(opaque, glass) edge arrays (M, 4) of the world as this robot's LiDAR sees it:
    recessed facades, fence gaps and clutter in the first, glass facade panes in the second."""
    opaque, glass = [], []
    for o in world.obstacles:
        if o.kind == "building" and not sensor.clean:
            geom = _recessed(o.geometry, sensor.recess, rng) if isinstance(o.geometry, Polygon) else o.geometry
            panes, _ = _split_edges(_edges(geom), GLASS_PANE)
            is_glass = rng.random(len(panes)) < sensor.glass
            opaque.append(panes[~is_glass])
            glass.append(panes[is_glass])
        elif o.kind == "fence" and not sensor.clean:
            pieces, _ = _split_edges(_edges(o.geometry), FENCE_PIECE)
            opaque.append(pieces[rng.random(len(pieces)) >= sensor.fence_gap])
        else:
            opaque.append(_edges(o.geometry))
    if not sensor.clean:
        opaque.append(_clutter(world, sensor.clutter_per_100m, rng))
    cat = lambda parts: np.concatenate([p for p in parts if len(p)]) if any(len(p) for p in parts) \
        else np.zeros((0, 4))  # noqa: E731
    return cat(opaque), cat(glass)


class SensorModel:
    """Scans of `robots` robots in one world, each robot with its own drawn sensor and
    scene. `scan(pos, yaw)` returns raw REP-117 ranges (N, n_beams): NaN where a dropout is
    reported invalid, range_max where it is reported as nothing in range."""

    def __init__(self, world: World, robots: int, spec: ScanSpec, cfg: SensorModelConfig, seed: int) -> None:
        self.spec, self.cfg = spec, cfg
        self.rng = np.random.default_rng([seed, 16, 2])
        self.sensors = [RobotSensor.draw(cfg, self.rng) for _ in range(robots)]
        s = cfg.sub_rays
        step = 2 * np.pi / spec.n_beams / s
        # Sub-ray j of beam i points at angle_min + i * 2 pi / n + (j - (s - 1) / 2) * step.
        self.fine = ScanSpec(spec.n_beams * s, spec.range_max, spec.angle_min - (s - 1) / 2 * step)
        self.offsets = np.degrees((np.arange(s) - (s - 1) / 2) * step)  # (s,) degrees from the beam axis
        self.casters = []
        for sensor in self.sensors:
            if sensor.clean:
                self.casters.append(None)
                continue
            opaque, glass = robot_scene(world, sensor, self.rng)
            self.casters.append((RayCaster(opaque, self.fine, bounds=world.bounds),
                                 RayCaster(glass, self.fine, bounds=world.bounds) if len(glass) else None))
        self.noisy = np.array([not x.clean for x in self.sensors])

    def scan(self, pos: np.ndarray, yaw: np.ndarray, ideal: np.ndarray) -> np.ndarray:
        """This step's scans (N, n_beams) float64: `ideal` (the simulator's own scans) for
        the clean robots, the sensor model for the others."""
        out = np.array(ideal, dtype=np.float64, copy=True)
        n, s, rmax = self.spec.n_beams, self.cfg.sub_rays, self.spec.range_max
        for i in np.flatnonzero(self.noisy):
            sensor, (opaque, glass) = self.sensors[i], self.casters[i]
            sub = opaque.scan(pos[i:i + 1], yaw[i:i + 1]).reshape(n, s)
            glassy = np.zeros_like(sub, dtype=bool)
            if glass is not None:
                g = glass.scan(pos[i:i + 1], yaw[i:i + 1]).reshape(n, s)
                glassy = g < sub  # glass is reached first: that ray returns nothing
                sub = np.where(glassy, rmax, sub)
            out[i] = self._beams(sub, glassy, sensor)
        return out

    def _beams(self, sub: np.ndarray, glassy: np.ndarray, sensor: RobotSensor) -> np.ndarray:
        rng, rmax = self.rng, self.spec.range_max
        inside = np.abs(self.offsets) <= sensor.beam_width / 2 + 1e-9  # the footprint (centre ray always)
        edge_zone = np.abs(self.offsets) <= max(sensor.beam_width / 2, abs(self.offsets[1] - self.offsets[0])
                                                if len(self.offsets) > 1 else 0.0) + 1e-9
        r = sub[:, inside].min(axis=1)
        lost = (r >= rmax) & glassy[:, inside].any(axis=1)  # only glass in the footprint: no return
        # Mixed pixels: a depth step within the footprint gives a point between the surfaces.
        near, far = sub[:, edge_zone].min(axis=1), sub[:, edge_zone].max(axis=1)
        edge = (far - near > self.cfg.edge_jump) & (far < rmax) & (rng.random(len(r)) < sensor.mixed_pixel)
        r = np.where(edge, near + rng.random(len(r)) * (far - near), r)
        hit = r < rmax
        sd = sensor.range_noise + sensor.range_noise_rel * r
        r = np.where(hit, np.clip(r + rng.standard_normal(len(r)) * sd, 0.0, rmax), r)
        lost |= hit & (rng.random(len(r)) < sensor.dropout)
        marked = rng.random(len(r)) < sensor.dropout_marked
        return np.where(lost, np.where(marked, np.nan, rmax), r)

    def describe(self) -> list[dict]:
        """The drawn sensor of every robot (for a recording's manifest)."""
        return [asdict(x) for x in self.sensors]
