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

`ground_elevation` is the vectorised version (over many clouds at once with `cloud`);
`reference_ground_elevation` is the same rule written point by point and cell by cell, and
the fast one is tested against it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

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


def _cell_of(x: np.ndarray, y: np.ndarray, cfg: GroundConfig) -> tuple[np.ndarray, np.ndarray]:
    """(sector, cell) index of each point, vectorised."""
    a = np.arctan2(y, x)
    a -= np.floor(a * (1 / _TWO_PI)) * _TWO_PI  # [0, 2 pi)
    sector = np.minimum((a * (cfg.sectors / _TWO_PI)).astype(np.int64), cfg.sectors - 1)
    r = np.sqrt(x * x + y * y)
    cell = np.minimum((r * (1 / cfg.cell)).astype(np.int64), cfg.cells - 1)
    return sector, cell


def _in_reach(base, g, r_gap, rk, cfg: GroundConfig):
    """Whether a layer whose lowest return is `base` is within reach of the last ground `g`
    (found `r_gap` m before this cell, at range `rk`); works on floats and arrays alike."""
    slope = abs(base - g) <= cfg.max_slope * r_gap + cfg.max_step
    prior = abs(base - cfg.sensor_ground_z) <= cfg.prior_slope * rk + cfg.max_step
    return slope | prior


def ground_elevation(points: np.ndarray, cfg: GroundConfig, cloud: np.ndarray | None = None,
                     n_clouds: int | None = None) -> np.ndarray:
    """z (N,) float64 of the ground under each point of `points` (N, >=3: x, y, z), in the
    cloud's frame. `cloud` (N,) int: which of `n_clouds` clouds each point belongs to (each
    has its own ground; all share `cfg`); None: one cloud. Points with a NaN coordinate get
    NaN."""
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
    S, K = cfg.sectors, cfg.cells
    sector, cell = _cell_of(np.where(ok, x, 0.0), np.where(ok, y, 0.0), cfg)
    flat = (cloud * S + sector) * K + cell  # cell of each point; rows of K cells are (cloud, sector)
    size = n_clouds * S * K
    fo, zo = flat[ok], z[ok]
    lo = np.full(size, np.inf)
    np.minimum.at(lo, fo, zo)
    upper = zo > lo[fo] + cfg.layer_gap
    top = np.full(size, -np.inf)  # highest return of the lower layer
    np.maximum.at(top, fo[~upper], zo[~upper])
    lo2, top2 = np.full(size, np.inf), np.full(size, -np.inf)  # the upper layer
    np.minimum.at(lo2, fo[upper], zo[upper])
    np.maximum.at(top2, fo[upper], zo[upper])
    lo, top, lo2, top2 = (a.reshape(-1, K) for a in (lo, top, lo2, top2))
    ground = np.empty_like(lo)
    g = np.full(len(lo), float(cfg.sensor_ground_z))
    r_last = np.zeros(len(lo))
    with np.errstate(invalid="ignore"):  # inf - inf in empty cells: NaN compares False
        for k in range(K):
            rk = (k + 0.5) * cfg.cell
            first = (top[:, k] - lo[:, k] <= cfg.max_spread) & _in_reach(lo[:, k], g, rk - r_last, rk, cfg)
            second = (top2[:, k] - lo2[:, k] <= cfg.max_spread) & _in_reach(lo2[:, k], g, rk - r_last, rk, cfg)
            new = np.where(first, lo[:, k], np.where(second, lo2[:, k], g))
            r_last = np.where(first | second, rk, r_last)
            g = new
            ground[:, k] = g
    return np.where(ok, ground.ravel()[flat], np.nan)


def height_above_ground(points: np.ndarray, cfg: GroundConfig, cloud: np.ndarray | None = None,
                        n_clouds: int | None = None) -> np.ndarray:
    """Height (N,) float64 of each point above the ground estimated under it (NaN where a
    coordinate is NaN)."""
    pts = np.asarray(points)
    return pts[:, 2].astype(np.float64) - ground_elevation(pts, cfg, cloud, n_clouds)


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
                if layer and max(layer) - min(layer) <= cfg.max_spread and _in_reach(min(layer), g, rk - r_last,
                                                                                       rk, cfg):
                    g, r_last = min(layer), rk
                    break
            ground[s, k] = g
    return np.array([math.nan if w is None else ground[w] for w in where], dtype=np.float64)
