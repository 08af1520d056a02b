"""The waypoint baseline's cost function: a grid rasterised from an overhead map, and A*
over it (paper section IV-C: "a map-derived cost function to generate a reference
trajectory").

Cells in buildings, water, on traced walls, fences and railings, and off every segment
are lethal; free cells cost their segment's base cost (cheap on roads, bridge decks and
intersections, dearer across open ground), times `off_route_cost` outside the plan's
segments, plus an inflation term that decays exponentially from the inscribed radius, as
Nav2's inflation layer does (inflation_radius, cost_scaling_factor). The static grid of
a map is cached on the map; a plan only adds its route mask.

`astar` is the fast A* (numba, 8-connected, binary heap); `reference_astar` is the plain
Dijkstra over the same graph that it is tested against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from numba import njit
from PIL import Image, ImageDraw
from scipy import ndimage

from semnav.maps.graph import dijkstra
from semnav.maps.overhead import OverheadMap
from semnav.world.model import REGION_KINDS, REGION_PRIORITY

# Base traversal cost per segment kind: roads and bridge decks are what a planner prefers.
BASE_COST: dict[str, float] = {
    "bridge_deck": 1.0, "bridge_end": 1.0, "intersection_core": 1.0, "intersection_arm": 1.0, "road": 1.0,
    "building_corner": 1.5, "building_side": 1.5, "building_ring": 1.5, "open_space": 1.5,
}
assert set(BASE_COST) == set(REGION_KINDS)
LINE_THICKNESS = 0.3  # m, width a traced wall, fence or railing line is drawn with
GRID_CACHE_SIZE = 16  # grids kept per map
WINDOW_LATTICE = 20.0  # m; planning windows snap outward to this lattice so nearby plans share a grid


@dataclass(frozen=True)
class CostmapConfig:
    """The baseline's cost grid."""

    resolution: float = 0.5  # m per cell
    inscribed_radius: float = 0.6  # m from an obstacle within which a cell is lethal (robot radius 0.3 + margin)
    inflation_radius: float = 4.0  # m from an obstacle beyond which inflation adds nothing
    cost_scaling_factor: float = 1.2  # 1/m, exponential decay rate of the inflation cost (Nav2)
    inflation_weight: float = 8.0  # cost added at the inscribed radius
    off_route_cost: float = 6.0  # multiplier on cells of segments the plan does not pass through
    margin: float = 30.0  # m of map kept around the plan's segments and the start


@dataclass
class CostGrid:
    """A static grid for one map: `segment` (H, W) segment id or -1, `lethal` (H, W)
    bool, `distance` (H, W) m to the nearest lethal cell; cell (r, c) is centred at
    (x0 + (c + 0.5) res, y0 + (r + 0.5) res)."""

    x0: float
    y0: float
    resolution: float
    segment: np.ndarray
    lethal: np.ndarray
    distance: np.ndarray
    nearest_free: np.ndarray  # (2, H, W) row, col of the nearest non-lethal cell

    def cell_of(self, xy: np.ndarray) -> tuple[int, int]:
        c = int(np.clip((xy[0] - self.x0) / self.resolution, 0, self.segment.shape[1] - 1))
        r = int(np.clip((xy[1] - self.y0) / self.resolution, 0, self.segment.shape[0] - 1))
        return r, c

    def xy_of(self, cells: np.ndarray) -> np.ndarray:
        cells = np.asarray(cells).reshape(-1, 2)
        return np.column_stack([self.x0 + (cells[:, 1] + 0.5) * self.resolution,
                                self.y0 + (cells[:, 0] + 0.5) * self.resolution])


def rasterise(omap: OverheadMap, cfg: CostmapConfig = CostmapConfig(),
              bounds: tuple[float, float, float, float] | None = None) -> CostGrid:
    """The static cost grid of `bounds` (xmin, ymin, xmax, ymax; default the whole map),
    cached on the map object (the last GRID_CACHE_SIZE windows)."""
    cache = omap.__dict__.setdefault("_semnav_costgrid", {})
    key = (cfg, bounds)
    if key in cache:
        return cache[key]
    res = cfg.resolution
    xmin, ymin, xmax, ymax = bounds or omap.bounds
    x0, y0 = xmin - 2.0, ymin - 2.0
    w, h = int(np.ceil((xmax + 2.0 - x0) / res)), int(np.ceil((ymax + 2.0 - y0) / res))

    def px(coords) -> list[tuple[float, float]]:
        a = np.asarray(coords)[:, :2]
        return list(map(tuple, np.column_stack([(a[:, 0] - x0) / res - 0.5, (a[:, 1] - y0) / res - 0.5])))

    seg_img = Image.new("I", (w, h), 0)
    draw = ImageDraw.Draw(seg_img)
    # Lowest priority first so that higher-priority segments overwrite, as the labeller ranks them.
    for s in sorted(omap.segments, key=lambda s: -REGION_PRIORITY[s.kind]):
        draw.polygon(px(s.geometry.exterior.coords), fill=s.id + 1)
        for hole in s.geometry.interiors:
            draw.polygon(px(hole.coords), fill=0)
    segment = np.asarray(seg_img, dtype=np.int64) - 1

    block = Image.new("L", (w, h), 0)
    bdraw = ImageDraw.Draw(block)
    width = max(1, int(round(LINE_THICKNESS / res)))
    for o in omap.obstacles:
        for g in getattr(o.geometry, "geoms", [o.geometry]):
            if g.geom_type == "Polygon":
                bdraw.polygon(px(g.exterior.coords), fill=1, outline=1)
            else:
                bdraw.line(px(g.coords), fill=1, width=width)
    for wpoly in omap.water:
        for g in getattr(wpoly, "geoms", [wpoly]):
            bdraw.polygon(px(g.exterior.coords), fill=1, outline=1)
    blocked = (np.asarray(block) > 0) | (segment < 0)
    distance = ndimage.distance_transform_edt(~blocked) * res
    lethal = blocked | (distance < cfg.inscribed_radius)
    # Nearest free cell, for starts and goals that fall on lethal ground of a distorted map.
    _, nearest = ndimage.distance_transform_edt(lethal, return_indices=True)
    grid = CostGrid(x0, y0, res, segment.astype(np.int32), lethal, distance.astype(np.float32),
                    nearest.astype(np.int32))
    if len(cache) >= GRID_CACHE_SIZE:
        cache.pop(next(iter(cache)))
    cache[key] = grid
    return grid


def cost_field(grid: CostGrid, omap: OverheadMap, route: list[int] | None, cfg: CostmapConfig,
               window: tuple[int, int, int, int]) -> np.ndarray:
    """Per-cell cost (inf where lethal) inside `window` (r0, r1, c0, c1)."""
    r0, r1, c0, c1 = window
    seg = grid.segment[r0:r1, c0:c1]
    base = np.array([BASE_COST[s.kind] for s in omap.segments] + [np.inf])  # index -1 -> inf
    cost = base[seg]
    if route is not None:
        on = np.zeros(len(omap.segments) + 1, dtype=bool)
        on[list(route)] = True
        cost = np.where(on[seg], cost, cost * cfg.off_route_cost)
    d = grid.distance[r0:r1, c0:c1]
    inflation = cfg.inflation_weight * np.exp(-cfg.cost_scaling_factor * (d - cfg.inscribed_radius))
    cost = cost + np.where(d < cfg.inflation_radius, inflation, 0.0)
    return np.where(grid.lethal[r0:r1, c0:c1], np.inf, cost)


@njit(cache=True)
def _astar(cost: np.ndarray, sr: int, sc: int, gr: int, gc: int, hmin: float) -> np.ndarray:
    h, w = cost.shape
    n = h * w
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    heap_f = np.empty(8 * n + 16)
    heap_i = np.empty(8 * n + 16, dtype=np.int64)
    size = 0
    start, goal = sr * w + sc, gr * w + gc
    g[start] = 0.0
    heap_f[0], heap_i[0], size = 0.0, start, 1
    dr = np.array([-1, -1, -1, 0, 0, 1, 1, 1])
    dc = np.array([-1, 0, 1, -1, 1, -1, 0, 1])
    step = np.array([1.4142135623730951, 1.0, 1.4142135623730951, 1.0, 1.0, 1.4142135623730951, 1.0,
                     1.4142135623730951])
    while size > 0:
        cur = heap_i[0]
        # pop the heap's minimum
        size -= 1
        last_f, last_i = heap_f[size], heap_i[size]
        k = 0
        while True:
            child = 2 * k + 1
            if child >= size:
                break
            if child + 1 < size and heap_f[child + 1] < heap_f[child]:
                child += 1
            if heap_f[child] >= last_f:
                break
            heap_f[k], heap_i[k] = heap_f[child], heap_i[child]
            k = child
        heap_f[k], heap_i[k] = last_f, last_i
        if closed[cur]:
            continue
        closed[cur] = True
        if cur == goal:
            break
        r, c = cur // w, cur % w
        for j in range(8):
            rr, cc = r + dr[j], c + dc[j]
            if rr < 0 or rr >= h or cc < 0 or cc >= w:
                continue
            nb = rr * w + cc
            if closed[nb] or not np.isfinite(cost[rr, cc]):
                continue
            ng = g[cur] + step[j] * 0.5 * (cost[r, c] + cost[rr, cc])
            if ng < g[nb]:
                g[nb] = ng
                parent[nb] = cur
                f = ng + hmin * np.sqrt(float((rr - gr) ** 2 + (cc - gc) ** 2))
                # push
                k = size
                size += 1
                while k > 0:
                    p = (k - 1) // 2
                    if heap_f[p] <= f:
                        break
                    heap_f[k], heap_i[k] = heap_f[p], heap_i[p]
                    k = p
                heap_f[k], heap_i[k] = f, nb
    if not closed[goal]:
        return np.zeros((0, 2), dtype=np.int64)
    length = 1
    cur = goal
    while cur != start:
        cur = parent[cur]
        length += 1
    out = np.empty((length, 2), dtype=np.int64)
    cur = goal
    for k in range(length - 1, -1, -1):
        out[k, 0], out[k, 1] = cur // w, cur % w
        cur = parent[cur]
    return out


def astar(cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> np.ndarray:
    """Cheapest 8-connected path of cells (K, 2) (row, col) from `start` to `goal` over
    `cost` (inf = lethal); a step costs its length (cells) times the mean of its two
    cells' costs. Empty when the goal cannot be reached."""
    finite = cost[np.isfinite(cost)]
    hmin = float(finite.min()) if len(finite) else 1.0
    return _astar(np.ascontiguousarray(cost, dtype=np.float64), int(start[0]), int(start[1]),
                  int(goal[0]), int(goal[1]), hmin)


def path_cost(cost: np.ndarray, cells: np.ndarray) -> float:
    """The cost `astar` assigns to a path of cells."""
    if len(cells) < 2:
        return 0.0
    a, b = cells[:-1], cells[1:]
    step = np.linalg.norm(b - a, axis=1)
    return float(np.sum(step * 0.5 * (cost[a[:, 0], a[:, 1]] + cost[b[:, 0], b[:, 1]])))


def reference_astar(cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Plain Dijkstra (heapq, `semnav.maps.graph`) over the same graph: the cheapest path's
    cost, inf if none."""
    h, w = cost.shape

    def edges(cur: tuple[int, int]):
        r, c = cur
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr or dc) and 0 <= rr < h and 0 <= cc < w and np.isfinite(cost[rr, cc]):
                    yield (rr, cc), np.hypot(dr, dc) * 0.5 * (cost[r, c] + cost[rr, cc])

    return float(dijkstra(start, goal, edges)[0])


def planning_window(omap: OverheadMap, route: list[int] | None, points: np.ndarray,
                    margin: float) -> tuple[float, float, float, float]:
    """Bounds (m) of the route's segments and `points` plus `margin`, snapped outward to
    WINDOW_LATTICE and clipped to the map."""
    geoms = [omap.segments[i].geometry for i in (route or [])]
    lo = np.asarray(points, float).min(axis=0)
    hi = np.asarray(points, float).max(axis=0)
    if geoms:
        b = shapely.total_bounds(np.array(geoms, dtype=object))
        lo, hi = np.minimum(lo, b[:2]), np.maximum(hi, b[2:])
    mb = np.asarray(omap.bounds)
    lo = np.maximum(np.floor((lo - margin) / WINDOW_LATTICE) * WINDOW_LATTICE, mb[:2] - margin)
    hi = np.minimum(np.ceil((hi + margin) / WINDOW_LATTICE) * WINDOW_LATTICE, mb[2:] + margin)
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def reference_path(omap: OverheadMap, route: list[int] | None, points: np.ndarray,
                   cfg: CostmapConfig = CostmapConfig()) -> np.ndarray:
    """The metric reference path (K, 2) on `omap` through `points` (P, 2) in order (a
    start, then waypoints), preferring the segments of `route`; points on lethal cells
    move to the nearest free cell. Empty when the map offers no way through some leg."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    grid = rasterise(omap, cfg, planning_window(omap, route, points, cfg.margin))
    cost = cost_field(grid, omap, route, cfg, (0, grid.segment.shape[0], 0, grid.segment.shape[1]))
    cells = []
    for p in points:
        c = grid.cell_of(p)
        cells.append((int(grid.nearest_free[0][c]), int(grid.nearest_free[1][c])))
    legs = []
    for a, b in zip(cells[:-1], cells[1:]):
        leg = astar(cost, a, b)
        if len(leg) == 0:
            return np.zeros((0, 2))
        legs.append(leg if not legs else leg[1:])
    if not legs:
        return grid.xy_of(np.array([cells[0]]))
    return grid.xy_of(np.vstack(legs))
