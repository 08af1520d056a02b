"""Ground under a LiDAR point cloud, so that the scan's height band is measured from the
ground under each point, not from the sensor's frame (issue 15, point 4).

A height band fixed in the sensor frame (say 0.3-2.5 m above the ground under the
sensor) reads a swell 15 m ahead that rises 0.5 m, a bump, or the far end of a deck on a
slope as an obstacle, and it misses a kerb-high obstacle on ground that falls away. Here
the ground is estimated per cloud on a polar grid, in the manner of ray-based ground
filters (Himmelsbach et al., "Fast segmentation of 3D point clouds for ground vehicles",
IV 2010; Autoware's ray_ground_filter):

1. The cloud (x forward, y left, z up; the sensor over the origin) is cut into sectors of
   `sector_deg` of azimuth and cells of `cell` metres of planar range. A cell's returns
   form two layers: those within `layer_gap` of its lowest return, and those above (a
   deck over water, seen through the gap beneath it; the upper part of a wall).
2. Along each sector, from the sensor outward, the ground starts at `sensor_ground_z`
   (the ground under the sensor, in the cloud's frame). A layer is bare ground when its
   returns span at most `max_spread` of height (a layer holding a wall, a fence or a
   railing with the ground at its foot spans more) and its lowest return lies within
   reach of the last ground: no more than `max_slope` times the distance since the last
   ground cell above or below it, or else no more than `prior_slope` times its range
   from the ground under the sensor (so that the estimate comes back to the car's own
   level after a ditch, or after a box top taken for ground), plus `max_step` either
   way. The lowest bare layer within reach becomes the ground; a cell without one (a
   wall, the lone top of something, a drop into water, no return at all) carries the
   last ground on. So the estimate follows swells, bumps and decks on slopes, and stays
   at the bank's level over a river, where only the bank's level matters for the band.
3. A point's height above the ground is its z minus its cell's ground.

The sensor is kept honest: points are only measured, never made up. A bin with no return
in the band stays a no-return bin for the scan conversion (REP-117 +inf), as before.

`ground_elevation` is the fast version (over many clouds at once with `cloud`, compiled by numba);
`reference_ground_elevation` is the same rule written point by point and cell by cell, and
the fast one is tested against it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numba
import numpy as np

from semnav.errors import ConfigError

_TWO_PI = 2 * math.pi


@dataclass(frozen=True)
class GroundConfig:
    """The ground estimate under a point cloud (see the module docstring)."""

    sensor_ground_z: float  # m, z of the ground under the sensor in the cloud's frame (-mount height in the sensor frame)
    sector_deg: float = 2.0  # deg of azimuth per ground sector
    cell: float = 1.0  # m of planar range per ground cell
    max_range: float = 20.0  # m; points farther out take the ground of the last cell
    max_slope: float = 0.15  # m of rise or fall per m of range between ground cells (8.5 deg)
    max_step: float = 0.1  # m of rise or fall tolerated on top of the slopes (range noise, the spacing of rings)
    max_spread: float = 0.3  # m; a layer whose returns span more height holds something standing
    layer_gap: float = 0.5  # m of height between a cell's lowest return and the returns of its upper layer
    prior_slope: float = 0.02  # m per m of range: ground this close to the plane under the sensor is in reach

    def __post_init__(self) -> None:
        for name, v in asdict(self).items():
            if not math.isfinite(v):
                raise ConfigError(f"GroundConfig.{name} must be finite, got {v}")
        if not 0 < self.sector_deg <= 360 or self.cell <= 0 or self.max_range <= 0:
            raise ConfigError("GroundConfig needs 0 < sector_deg <= 360 deg, cell > 0 m and max_range > 0 m")
        if min(self.max_slope, self.max_step, self.max_spread, self.layer_gap, self.prior_slope) < 0:
            raise ConfigError("GroundConfig needs max_slope, max_step, max_spread, layer_gap and prior_slope >= 0")

    @property
    def sectors(self) -> int:
        return int(math.ceil(360.0 / self.sector_deg - 1e-9))

    @property
    def cells(self) -> int:
        return int(math.ceil(self.max_range / self.cell - 1e-9))

    def to_dict(self) -> dict:
        return asdict(self)


def _cell_of(x: np.ndarray, y: np.ndarray, cfg: GroundConfig,
             bearing: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(sector, cell) index of each point, vectorised; `bearing`: atan2(y, x) if known."""
    a = np.arctan2(y, x) if bearing is None else np.array(bearing, dtype=np.float64)
    a -= np.floor(a * (1 / _TWO_PI)) * _TWO_PI  # [0, 2 pi)
    sector = np.minimum((a * (cfg.sectors / _TWO_PI)).astype(np.int64), cfg.sectors - 1)
    r = np.sqrt(x * x + y * y)
    cell = np.minimum((r * (1 / cfg.cell)).astype(np.int64), cfg.cells - 1)
    return sector, cell


@numba.njit(cache=True)
def _in_reach(base: float, g: float, r_gap: float, rk: float, max_slope: float, max_step: float,
              prior_slope: float, sensor_ground_z: float) -> bool:
    """Whether a layer whose lowest return is `base` is within reach of the last ground `g`
    (found `r_gap` m before this cell, at range `rk`); the GroundConfig fields by name.
    An empty layer's infinite base is never in reach."""
    return (abs(base - g) <= max_slope * r_gap + max_step
            or abs(base - sensor_ground_z) <= prior_slope * rk + max_step)


def ground_elevation(points: np.ndarray, cfg: GroundConfig, cloud: np.ndarray | None = None,
                     n_clouds: int | None = None, bearing: np.ndarray | None = None) -> np.ndarray:
    """z (N,) float64 of the ground under each point of `points` (N, >=3: x, y, z), in the
    cloud's frame. `cloud` (N,) int: which of `n_clouds` clouds each point belongs to (each
    has its own ground; all share `cfg`); None: one cloud. Points with a NaN coordinate get
    NaN. `bearing` (N,) rad: atan2(y, x) of each point where the caller knows it (a LiDAR
    knows each return's firing azimuth), sparing the arctangents; the caller vouches that
    none lies within rounding of a sector edge (`semnav.sim3d.lidar.edge_clear_bearings`),
    so the sectors are those of atan2."""
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise ValueError(f"points must have shape (N, >=3) holding x, y, z; got {pts.shape}")
    x, y, z = (pts[:, i].astype(np.float64) for i in range(3))
    n = len(pts)
    if cloud is None:
        cloud, n_clouds = np.zeros(n, np.int64), 1
    else:
        cloud = np.asarray(cloud, np.int64)
        n_clouds = int(cloud.max()) + 1 if n_clouds is None and n else int(n_clouds or 0)
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(z)
    if bearing is not None:
        bearing = np.asarray(bearing, dtype=np.float64)
        ok &= np.isfinite(bearing)  # a NaN bearing would index no sector
        bearing = np.where(ok, bearing, 0.0)
    S, K = cfg.sectors, cfg.cells
    sector, cell = _cell_of(np.where(ok, x, 0.0), np.where(ok, y, 0.0), cfg, bearing)
    flat = (cloud * S + sector) * K + cell  # cell of each point; rows of K cells are (cloud, sector)
    ground = _ground_cells(flat[ok], z[ok], n_clouds * S, K, float(cfg.sensor_ground_z), float(cfg.cell),
                           float(cfg.layer_gap), float(cfg.max_spread), float(cfg.max_slope), float(cfg.max_step),
                           float(cfg.prior_slope))
    return np.where(ok, ground[flat], np.nan)


@numba.njit(cache=True)
def _ground_cells(flat, z, rows, cells, sensor_ground_z, cell, layer_gap, max_spread, max_slope, max_step,
                  prior_slope):
    """Ground z (rows * cells,) of every cell, from the cell `flat` (N,) and height `z` (N,)
    of each finite point; rows of `cells` cells are (cloud, sector). One compiled pass over
    the points and one over the cells: as numpy scatters (`np.minimum.at`) and a sweep over
    whole columns this step took 2 ms a frame for 8 cars."""
    size = rows * cells
    lo, top = np.full(size, np.inf), np.full(size, -np.inf)  # the lower layer's lowest and highest return
    lo2, top2 = np.full(size, np.inf), np.full(size, -np.inf)  # the upper layer's
    for i in range(len(flat)):
        if z[i] < lo[flat[i]]:
            lo[flat[i]] = z[i]
    for i in range(len(flat)):
        f, v = flat[i], z[i]
        if v > lo[f] + layer_gap:
            lo2[f] = min(lo2[f], v)
            top2[f] = max(top2[f], v)
        else:
            top[f] = max(top[f], v)
    ground = np.empty(size)
    for row in range(rows):
        g, r_last = sensor_ground_z, 0.0
        for k in range(cells):
            c = row * cells + k
            rk = (k + 0.5) * cell
            r_gap = rk - r_last
            # An empty layer's spread is -inf - inf = -inf, but its base is never in reach.
            if top[c] - lo[c] <= max_spread and _in_reach(lo[c], g, r_gap, rk, max_slope, max_step, prior_slope,
                                                           sensor_ground_z):
                g, r_last = lo[c], rk
            elif top2[c] - lo2[c] <= max_spread and _in_reach(lo2[c], g, r_gap, rk, max_slope, max_step,
                                                               prior_slope, sensor_ground_z):
                g, r_last = lo2[c], rk
            ground[c] = g
    return ground


def height_above_ground(points: np.ndarray, cfg: GroundConfig, cloud: np.ndarray | None = None,
                        n_clouds: int | None = None, bearing: np.ndarray | None = None) -> np.ndarray:
    """Height (N,) float64 of each point above the ground estimated under it (NaN where a
    coordinate is NaN); the arguments as in `ground_elevation`."""
    pts = np.asarray(points)
    return pts[:, 2].astype(np.float64) - ground_elevation(pts, cfg, cloud, n_clouds, bearing)


def reference_ground_elevation(points: np.ndarray, cfg: GroundConfig) -> np.ndarray:
    """The rule of `ground_elevation` for one cloud, point by point and cell by cell
    (obviously correct, slow: for tests)."""
    cells: dict[tuple[int, int], list[float]] = {}
    where = []
    for p in np.asarray(points, dtype=np.float64).tolist():
        x, y, z = p[0], p[1], p[2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            where.append(None)
            continue
        a = math.atan2(y, x)
        a -= math.floor(a * (1 / _TWO_PI)) * _TWO_PI
        s = min(int(a * (cfg.sectors / _TWO_PI)), cfg.sectors - 1)
        k = min(int(math.sqrt(x * x + y * y) * (1 / cfg.cell)), cfg.cells - 1)
        cells.setdefault((s, k), []).append(z)
        where.append((s, k))
    ground: dict[tuple[int, int], float] = {}
    for s in {w[0] for w in where if w is not None}:
        g, r_last = float(cfg.sensor_ground_z), 0.0
        for k in range(cfg.cells):
            rk = (k + 0.5) * cfg.cell
            zs = cells.get((s, k), [])
            lowest = min(zs, default=math.inf)
            layers = ([v for v in zs if v <= lowest + cfg.layer_gap], [v for v in zs if v > lowest + cfg.layer_gap])
            for layer in layers:  # the lower layer first
                if layer and max(layer) - min(layer) <= cfg.max_spread and _in_reach(
                        min(layer), g, rk - r_last, rk, cfg.max_slope, cfg.max_step, cfg.prior_slope,
                        cfg.sensor_ground_z):
                    g, r_last = min(layer), rk
                    break
            ground[s, k] = g
    return np.array([math.nan if w is None else ground[w] for w in where], dtype=np.float64)
