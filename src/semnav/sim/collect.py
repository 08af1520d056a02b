"""Data collection: robots driven through a town by a scripted route follower that uses
ground truth (it generates data; it is not the method), recording scans, ground-truth
behaviours, poses and velocities.

Each robot takes a random walk over the road network. At a dead end it drives into the
field there: once around the building (hugging it, or passing at a distance), through the
open ground, and back out. The follower is a pure-pursuit tracker of that path.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np
from shapely.geometry import LineString, Point
from tqdm import tqdm

from semnav.sensors.scan import ScanSpec
from semnav.sensors.sensor_model import SensorModel, SensorModelConfig
from semnav.sim.batch import BatchSim
from semnav.sim.dynamics import RobotConfig
from semnav.vocabulary import BEHAVIOURS
from semnav.world.builder import RING_BAND, SIDE_BAND
from semnav.world.model import World

PATH_SPACING = 0.25  # m between resampled path points


@dataclass(frozen=True)
class FollowerConfig:
    """The scripted route follower's knobs."""

    lookahead: float = 2.5  # m ahead along the path that the robot steers toward
    speed: tuple[float, float] = (0.8, 2.0)  # m/s, range of cruise speeds drawn per leg
    lateral_offset: float = 0.8  # m, largest offset from a road's centre line
    response_time: float = 0.5  # s, time constant of the velocity tracking
    hug_offset: tuple[float, float] = (1.5, 3.0)  # m from a facade when hugging a building
    pass_offset: tuple[float, float] = (SIDE_BAND + 1.5, SIDE_BAND + RING_BAND - 1.0)  # m when passing it
    hug_share: float = 0.6  # share of building visits that hug the facade
    landmark_bias: float = 6.0  # relative odds of taking a road with a bridge or to a field


class RoadNetwork:
    """The world's routes as a graph: nodes are route end points, edges are routes."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.nodes: list[np.ndarray] = []
        self.edges: dict[int, list[tuple[int, np.ndarray]]] = defaultdict(list)
        keys: dict[tuple[int, int], int] = {}

        def node_of(p) -> int:
            key = (round(p[0] * 10), round(p[1] * 10))
            if key not in keys:
                keys[key] = len(self.nodes)
                self.nodes.append(np.asarray(p, dtype=float))
            return keys[key]

        for line in world.routes:
            c = np.asarray(line.coords)
            a, b = node_of(c[0]), node_of(c[-1])
            self.edges[a].append((b, c))
            self.edges[b].append((a, c[::-1]))
        self.field_at = {}
        for f in world.fields:
            nearest = min(range(len(self.nodes)), key=lambda k: np.linalg.norm(self.nodes[k] - f.entrance))
            self.field_at[nearest] = f
        decks = [r.geometry for r in world.regions if r.kind == "bridge_deck"]
        self.has_bridge = {id(c): any(LineString(c).intersects(d) for d in decks)
                           for options in self.edges.values() for _, c in options}


def _resample(points: np.ndarray) -> np.ndarray:
    line = LineString(points)
    n = max(int(line.length / PATH_SPACING), 1)
    return np.asarray([line.interpolate(s).coords[0] for s in np.linspace(0, line.length, n + 1)])


def _field_excursion(field, rng: np.random.Generator, cfg: FollowerConfig) -> list[np.ndarray]:
    entrance = np.asarray(field.entrance)
    legs = []
    start = entrance
    if field.building is not None:
        hug = rng.random() < cfg.hug_share
        offset = rng.uniform(*(cfg.hug_offset if hug else cfg.pass_offset))
        ring = np.asarray(field.building.buffer(offset, join_style="round", quad_segs=4).exterior.coords)[:-1]
        k = int(np.argmin(np.linalg.norm(ring - entrance, axis=1)))
        ring = np.roll(ring, -k, axis=0)
        if rng.random() < 0.5:
            ring = np.concatenate([ring[:1], ring[1:][::-1]])
        legs.append(np.vstack([entrance, ring, ring[:1]]))
        start = ring[0]
    inner = field.geometry.buffer(-3.0)
    avoid = field.building.buffer(SIDE_BAND + RING_BAND + 1.0) if field.building is not None else None
    here = start
    for _ in range(int(rng.integers(1, 3))):
        for _try in range(30):
            x0, y0, x1, y1 = inner.bounds
            p = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
            seg = LineString([here, p])
            if inner.contains(Point(p)) and (avoid is None or (not avoid.contains(Point(p))
                                                                and not seg.intersects(field.building.buffer(1.5)))):
                legs.append(np.vstack([here, p]))
                here = p
                break
    back = LineString([here, entrance])
    if field.building is not None and back.intersects(field.building.buffer(1.0)):
        legs.append(np.vstack([here, start]))
        here = start
    legs.append(np.vstack([here, entrance]))
    return legs


def random_route(net: RoadNetwork, length: float, rng: np.random.Generator, cfg: FollowerConfig) -> np.ndarray:
    """A path (P, 2) at least `length` metres long: a random walk over the roads, with a
    visit into the field at every dead end it reaches."""
    # Start at the beginning of a random road, leaning toward landmarks as the walk does.
    starts = [(a, m, c) for a, options in net.edges.items() for m, c in options]
    weights = np.array([cfg.landmark_bias if (net.has_bridge[id(c)] or m in net.field_at) else 1.0
                        for _, m, c in starts])
    node, _, _ = starts[int(rng.choice(len(starts), p=weights / weights.sum()))]
    prev = -1
    pieces: list[np.ndarray] = []
    total = 0.0
    while total < length:
        options = [(m, c) for m, c in net.edges[node] if m != prev] or net.edges[node]
        # Landmarks are rarer than plain road: lean the walk toward bridges and fields.
        weights = np.array([cfg.landmark_bias if (net.has_bridge[id(c)] or m in net.field_at) else 1.0
                            for m, c in options])
        nxt, coords = options[int(rng.choice(len(options), p=weights / weights.sum()))]
        offset = rng.uniform(-cfg.lateral_offset, cfg.lateral_offset)
        line = LineString(coords)
        shifted = line.offset_curve(offset) if abs(offset) > 1e-3 else line
        if shifted.is_empty or shifted.geom_type != "LineString":
            shifted = line
        pts = np.asarray(shifted.coords)
        pieces.append(pts)
        total += shifted.length
        prev, node = node, nxt
        if node in net.field_at and len(net.edges[node]) == 1:
            for leg in _field_excursion(net.field_at[node], rng, cfg):
                pieces.append(leg)
                total += LineString(leg).length
            prev = -1
    return _resample(np.vstack(pieces))


class RouteFollower:
    """Pure pursuit over a resampled path: steer toward the point `lookahead` metres ahead
    of the closest path point, tracking a cruise speed with a first-order response."""

    def __init__(self, path: np.ndarray, speed: float, cfg: FollowerConfig) -> None:
        self.path, self.speed, self.cfg = path, speed, cfg
        self.index = 0

    def command(self, pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
        window = self.path[self.index: self.index + 60]
        self.index += int(np.argmin(np.linalg.norm(window - pos, axis=1)))
        target = self.path[min(self.index + int(self.cfg.lookahead / PATH_SPACING), len(self.path) - 1)]
        d = target - pos
        dist = np.linalg.norm(d)
        desired = self.speed * d / max(dist, 1e-6) if dist > 0.3 else np.zeros(2)
        return (desired - vel) / self.cfg.response_time

    @property
    def finished(self) -> bool:
        return self.index >= len(self.path) - 2


def collect(world: World, robots: int, steps: int, seed: int, spec: ScanSpec = ScanSpec(),
            robot: RobotConfig = RobotConfig(), cfg: FollowerConfig = FollowerConfig(),
            progress: bool = True, sensor: SensorModelConfig | None = None) -> dict[str, np.ndarray]:
    """Drive `robots` robots for `steps` steps; returns arrays with one row per robot-step.

    sensor: record the scans of `semnav.sensors.sensor_model` (each robot its own drawn
    sensor and scene; raw REP-117 values, NaN for a no-return reported invalid) instead of
    the simulator's ideal ones; None (the default) records the simulator's scans, and the
    drive, poses and labels are the same either way."""
    rng = np.random.default_rng(seed)
    model = None if sensor is None else SensorModel(world, robots, spec, sensor, seed)
    net = RoadNetwork(world)
    sim = BatchSim([world], np.zeros(robots, dtype=np.int64), robot, spec)
    route_length = steps * robot.dt * cfg.speed[1] + 50.0

    def new_follower() -> RouteFollower:
        return RouteFollower(random_route(net, route_length, rng, cfg), float(rng.uniform(*cfg.speed)), cfg)

    followers = [new_follower() for _ in range(robots)]
    start = np.array([f.path[0] for f in followers])
    heading = np.array([np.arctan2(*(f.path[3] - f.path[0])[::-1]) for f in followers])
    obs = sim.reset(start, heading)
    rows = defaultdict(list)
    for t in tqdm(range(steps), desc=f"collect {world.name}", disable=not progress, unit="step"):
        accel = np.array([f.command(p, v) for f, p, v in zip(followers, sim.pos, sim.vel)])
        scan = obs.scan if model is None else model.scan(sim.pos, sim.yaw, obs.scan)
        rows["scans"].append(scan.astype(np.float32))
        rows["behaviour"].append(obs.behaviour.astype(np.int8))
        rows["pose"].append(np.column_stack([sim.pos, sim.yaw]).astype(np.float32))
        rows["velocity"].append(sim.vel.astype(np.float32))
        rows["robot"].append(np.arange(robots, dtype=np.int16))
        rows["step"].append(np.full(robots, t, dtype=np.int32))
        obs = sim.step(accel)
        rows["collided"].append(obs.collided | obs.in_hazard)
        bad = np.flatnonzero(obs.collided | obs.in_hazard | np.array([f.finished for f in followers]))
        for i in bad:
            followers[i] = new_follower()
            p = followers[i].path
            sim.reset_robots(i, p[0], np.arctan2(*(p[3] - p[0])[::-1]))
        if len(bad):
            obs = sim.sense()
    return {k: np.concatenate(v) for k, v in rows.items()}


def behaviour_histogram(behaviour: np.ndarray) -> dict[str, float]:
    counts = np.bincount(np.asarray(behaviour, dtype=np.int64), minlength=len(BEHAVIOURS))
    return {name: float(c) / max(int(counts.sum()), 1) for name, c in zip(BEHAVIOURS, counts)}

