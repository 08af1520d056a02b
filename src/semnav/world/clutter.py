"""Clutter the overhead map does not show: static boxes and moving agents on the roads."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, box

from semnav.errors import ConfigError
from semnav.world.model import Obstacle, World

CLUTTER_SIZE = (0.6, 1.5)  # m, side of a clutter box
MAX_CLUTTER = 2000  # boxes: placing each checks the others, so 10^4 already takes minutes (issue 17)
CLEAR_PASSAGE = 2.2  # m kept free either side of every road's centre line
# m/s: a robot closing on an agent slower than this is not moving into it. The scripted
# agents never yield: one walks into a robot that stands or backs away from it, and on
# through it. The simulators count a contact with an agent as the robot's collision when
# it begins while the robot closes on the agent (`closing_on`), as nuPlan counts only
# at-fault collisions (not those of a stopped ego, nor being run into from behind), once
# each, when they begin.
STANDSTILL_SPEED = 0.1


def closing_on(velocity: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(N, K) bool: whether robot i, moving at `velocity[i]` (N, 2) m/s, closes on agent k
    at `offsets[i, k]` (N, K, 2) m from its centre at STANDSTILL_SPEED or faster."""
    distance = np.maximum(np.linalg.norm(offsets, axis=-1), 1e-9)
    return np.einsum("nk,nak->na", velocity, offsets) / distance >= STANDSTILL_SPEED


def with_static_clutter(world: World, count: int, seed: int) -> World:
    """A copy of `world` with up to `count` boxes on roads and in fields, never on a deck
    or in an intersection, and never within CLEAR_PASSAGE of a road's centre line."""
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or not 0 <= count <= MAX_CLUTTER:
        raise ConfigError(f"clutter count must be an integer in [0, {MAX_CLUTTER}], got {count!r}")
    rng = np.random.default_rng(seed)
    keep_clear = [r.geometry for r in world.regions if r.kind in ("bridge_deck", "intersection_core", "bridge_end")]
    keep_clear += [ln.buffer(CLEAR_PASSAGE) for ln in world.routes]
    keep_clear += [f.building.buffer(1.5) for f in world.fields if f.building is not None]
    forbidden = shapely.union_all(keep_clear) if keep_clear else shapely.Polygon()
    shapely.prepare(forbidden)
    inner = world.walkable.buffer(-1.0)
    xmin, ymin, xmax, ymax = inner.bounds
    boxes = []
    for _ in range(count * 50):
        if len(boxes) == count:
            break
        x, y = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
        if not inner.contains(shapely.Point(x, y)) or forbidden.contains(shapely.Point(x, y)):
            continue
        w, d = rng.uniform(*CLUTTER_SIZE, size=2)
        b = affinity.translate(affinity.rotate(box(-w / 2, -d / 2, w / 2, d / 2), rng.uniform(0, 180)), x, y)
        if any(b.distance(o) < 1.0 for o in boxes):
            continue
        boxes.append(b)
    return replace(world, obstacles=world.obstacles + [Obstacle("clutter", b) for b in boxes], name=world.name)


@dataclass(frozen=True)
class DynamicAgents:
    """Disks that drive back and forth along polylines at constant speed.

    `paths` are (P_i, 2) arrays; agent i is at arc length (phase_i + speed_i * t) folded
    into [0, L_i] (there and back)."""

    paths: tuple[np.ndarray, ...]
    speeds: np.ndarray  # m/s
    radii: np.ndarray  # m
    phases: np.ndarray  # m of arc length at t = 0

    def disks(self, t: float) -> np.ndarray:
        """(K, 3) array of (x, y, radius) at time t seconds."""
        out = np.empty((len(self.paths), 3))
        for i, path in enumerate(self.paths):
            seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
            cum = np.concatenate([[0.0], np.cumsum(seg)])
            total = cum[-1]
            s = (self.phases[i] + self.speeds[i] * t) % (2 * total)
            s = 2 * total - s if s > total else s
            out[i, 0] = np.interp(s, cum, path[:, 0])
            out[i, 1] = np.interp(s, cum, path[:, 1])
            out[i, 2] = self.radii[i]
        return out


def make_dynamic_agents(world: World, count: int, seed: int) -> DynamicAgents:
    """`count` agents (pedestrians, carts) on the world's roads, each keeping to one side."""
    rng = np.random.default_rng(seed)
    paths = []
    for _ in range(count):
        line: LineString = world.routes[rng.integers(len(world.routes))]
        side = rng.choice([-1.0, 1.0]) * rng.uniform(1.0, 2.0)
        offset = line.offset_curve(side)
        if offset.is_empty or offset.geom_type != "LineString":
            offset = line
        paths.append(np.asarray(offset.coords))
    return DynamicAgents(
        paths=tuple(paths),
        speeds=rng.uniform(0.5, 1.2, size=count),
        radii=rng.uniform(0.3, 0.5, size=count),
        phases=rng.uniform(0, 200, size=count),
    )
