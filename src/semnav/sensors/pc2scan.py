"""Point cloud -> planar scan, with the semantics of ROS's `pointcloud_to_laserscan`
(issue 7, part 1).

The ROS node keeps the points whose height lies in `[min_height, max_height]`, whose
planar range `hypot(x, y)` lies in `[range_min, range_max]` and whose bearing
`atan2(y, x)` lies in `[angle_min, angle_max]`; each lands in bin
`int((angle - angle_min) / angle_increment)` of `ceil((angle_max - angle_min) /
angle_increment)` bins, and a bin keeps its smallest range. A bin no point reached reads
`+inf` when `use_inf` is on, else `range_max + inf_epsilon` (the ROS package's way of
marking "no return" for consumers that cannot read inf). Points with a NaN coordinate are
skipped. All bounds are inclusive, as in the package.

Two documented departures, both where the ROS code has no defined answer:

* Bearings are wrapped into `[angle_min, angle_min + 2 pi)` before the window test, so a
  window may cross +-pi (the ScanSpec's bin 0 spans -5..5 degrees). For windows inside
  `[-pi, pi]`, which is all the ROS node accepts, this changes nothing: a bearing below
  `angle_min` wraps to at least `pi` and still fails the `angle_max` test.
* A point exactly at `angle_max` whose index equals the bin count (the ROS code writes
  one past its array there) is dropped, so every bin is half-open.

With `PointCloudToScanConfig.ground` set (not in ROS; issue 15), the height band is
measured from the ground estimated under each point (`semnav.sensors.cloud`), so that
slopes, swells and bumps do not enter it.

`ceil` of the bin count is taken after rounding away float noise of 1e-9 bins, so that a
full circle of 36 bins of 10 degrees is 36 bins and not 37.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from semnav.errors import ConfigError
from semnav.sensors.cloud import GroundConfig, height_above_ground, reference_ground_elevation
from semnav.sensors.scan import ScanSpec

_BIN_COUNT_TOLERANCE = 1e-9  # bins; float noise ignored when counting bins
_TWO_PI = 2 * math.pi
_ORIGIN = 1e-9  # m: a point nearer the sensor than this is a (0, 0, 0) "no return" point, not a hit


@dataclass(frozen=True)
class PointCloudToScanConfig:
    """Parameters of the point cloud -> scan conversion, named as in ROS's
    pointcloud_to_laserscan. No field has a default: each one changes the scan."""

    min_height: float  # m, lowest point height kept (sensor frame z, inclusive)
    max_height: float  # m, highest point height kept (inclusive)
    angle_min: float  # rad, start of the angular window (CCW from the x axis)
    angle_max: float  # rad, end of the angular window (at most angle_min + 2 pi)
    angle_increment: float  # rad, width of one bin
    range_min: float  # m, closest planar range kept (inclusive)
    range_max: float  # m, farthest planar range kept (inclusive)
    use_inf: bool  # empty bins read +inf (True) or range_max + inf_epsilon (False)
    inf_epsilon: float  # m added to range_max for empty bins when use_inf is off
    # Not in ROS (issue 15): with a GroundConfig, min_height and max_height are heights above
    # the ground estimated under each point (semnav.sensors.cloud), not the cloud frame's z.
    ground: GroundConfig | None = None

    def __post_init__(self) -> None:
        values = asdict(self)
        for name, v in values.items():
            if name not in ("use_inf", "ground") and not math.isfinite(v):
                raise ConfigError(f"PointCloudToScanConfig.{name} must be finite, got {v}")
        if self.max_height < self.min_height:
            raise ConfigError(f"max_height {self.max_height} m is below min_height {self.min_height} m")
        if self.angle_increment <= 0:
            raise ConfigError(f"angle_increment must be positive, got {self.angle_increment} rad")
        if not 0 < self.angle_max - self.angle_min <= 2 * math.pi + 1e-12:
            raise ConfigError(f"angle window [{self.angle_min}, {self.angle_max}] rad must be non-empty and "
                              f"at most 2 pi wide")
        if not 0 <= self.range_min < self.range_max:
            raise ConfigError(f"need 0 <= range_min < range_max, got {self.range_min}, {self.range_max} m")
        if self.inf_epsilon < 0:
            raise ConfigError(f"inf_epsilon must be >= 0 m, got {self.inf_epsilon}")

    @property
    def n_bins(self) -> int:
        """Number of bins, `ceil((angle_max - angle_min) / angle_increment)`."""
        return int(math.ceil((self.angle_max - self.angle_min) / self.angle_increment - _BIN_COUNT_TOLERANCE))

    @property
    def empty_value(self) -> float:
        """What a bin no point reached reads."""
        return math.inf if self.use_inf else self.range_max + self.inf_epsilon

    @classmethod
    def for_spec(cls, spec: ScanSpec, *, min_height: float, max_height: float,
                 range_min: float = 0.0, ground: GroundConfig | None = None) -> "PointCloudToScanConfig":
        """Bins centred on the beams of `spec`: bin i spans `spec.angles[i] +- pi / n_beams`.

        The height band is the caller's (it depends on where the sensor is mounted). The
        rest follows from the ScanSpec: range_max is the spec's, range_min is 0 unless
        given (a ScanSpec reads [0, range_max]; real sensors want their blind zone here,
        which also drops the all-zero points some drivers publish for "no return"), and
        empty bins read +inf (REP-117 "no return", which `ScanSpec.sanitize` turns into
        range_max); inf_epsilon is then unused and set to 0. `ground`: the band is measured
        from the ground under each point (see the `ground` field)."""
        inc = 2 * math.pi / spec.n_beams
        start = spec.angle_min - inc / 2
        return cls(min_height=min_height, max_height=max_height, angle_min=start,
                   angle_max=start + 2 * math.pi, angle_increment=inc, range_min=range_min,
                   range_max=spec.range_max, use_inf=True, inf_epsilon=0.0, ground=ground)

    def to_dict(self) -> dict:
        return asdict(self)


def _bin_points(points: np.ndarray, cfg: PointCloudToScanConfig, cloud: np.ndarray | None = None,
                n_clouds: int | None = None, bearing: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(kept point indices, their bins, their ranges), vectorised. `cloud`, `n_clouds`: the
    cloud of each point when several are binned at once (each has its own ground).
    `bearing` (N,) rad: atan2(y, x) of each point if the caller knows it; it must lie
    farther than rounding from every bin and ground-sector edge
    (`semnav.sim3d.lidar.edge_clear_bearings`), so that the bins are those of atan2."""
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise ValueError(f"points must have shape (N, >=3) holding x, y, z; got {pts.shape}")
    x = pts[:, 0].astype(np.float64)
    y = pts[:, 1].astype(np.float64)
    z = (pts[:, 2].astype(np.float64) if cfg.ground is None
         else height_above_ground(pts, cfg.ground, cloud, n_clouds, bearing))
    # NaN compares False, so NaN heights fail the band test; NaN x or y give a NaN range.
    # sqrt(x^2 + y^2), not np.hypot: 5x faster here, and LiDAR ranges cannot overflow it.
    r = np.sqrt(x * x + y * y)
    keep = (z >= cfg.min_height) & (z <= cfg.max_height) & (r >= cfg.range_min) & (r <= cfg.range_max)
    idx = np.flatnonzero(keep)
    r = r[idx]
    rel = (np.arctan2(y[idx], x[idx]) if bearing is None else np.asarray(bearing, np.float64)[idx]) - cfg.angle_min
    rel -= np.floor(rel * (1 / _TWO_PI)) * _TWO_PI  # wrap into [0, 2 pi): np.mod is ~10x slower
    inside = (rel >= 0) & (rel <= cfg.angle_max - cfg.angle_min)
    bins = (rel / cfg.angle_increment).astype(np.int64)
    inside &= bins < cfg.n_bins
    return idx[inside], bins[inside], r[inside]


def pointcloud_to_ranges(points: np.ndarray, cfg: PointCloudToScanConfig, return_index: bool = False,
                         bearing: np.ndarray | None = None) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Ranges (n_bins,) float64 of one cloud `points` (N, >=3: x, y, z, ...) as
    pointcloud_to_laserscan would publish them. With `return_index`, also the index of the
    point that set each bin (-1 for an empty bin; among equal ranges, the last point).
    `bearing` (N,) rad: atan2(y, x) of each point where the caller knows it (a LiDAR knows
    each return's firing azimuth), sparing the arctangents, which were a third of the
    conversion's time; it must lie farther than rounding from every bin and ground-sector
    edge (`semnav.sim3d.lidar.edge_clear_bearings`), so the scan is the same."""
    idx, bins, r = _bin_points(points, cfg, bearing=bearing)
    out = np.full(cfg.n_bins, np.inf)
    np.minimum.at(out, bins, r)
    empty = np.isinf(out)
    out[empty] = cfg.empty_value
    if not return_index:
        return out
    winner = np.full(cfg.n_bins, -1, dtype=np.int64)
    hit = r == out[bins]
    winner[bins[hit]] = idx[hit]
    return out, winner


def reference_pointcloud_to_ranges(points: np.ndarray, cfg: PointCloudToScanConfig) -> np.ndarray:
    """Plain per-point loop, line by line the ROS node's callback (plus the two documented
    departures); the fast path is tested against it."""
    out = [math.inf if cfg.use_inf else cfg.range_max + cfg.inf_epsilon] * cfg.n_bins
    pts = np.asarray(points, dtype=np.float64)
    ground = (np.zeros(len(pts)) if cfg.ground is None else reference_ground_elevation(pts, cfg.ground)).tolist()
    for p, g in zip(pts.tolist(), ground):
        x, y, z = p[0], p[1], p[2] - g
        if math.isnan(x) or math.isnan(y) or math.isnan(z):
            continue
        if z > cfg.max_height or z < cfg.min_height:
            continue
        rng = math.hypot(x, y)
        if rng < cfg.range_min or rng > cfg.range_max:
            continue
        angle = cfg.angle_min + (math.atan2(y, x) - cfg.angle_min) % (2 * math.pi)
        if angle < cfg.angle_min or angle > cfg.angle_max:
            continue
        index = int((angle - cfg.angle_min) / cfg.angle_increment)
        if index >= cfg.n_bins:
            continue
        if rng < out[index]:
            out[index] = rng
    return np.asarray(out)


def pointcloud_to_scan(points: np.ndarray, spec: ScanSpec, cfg: PointCloudToScanConfig) -> np.ndarray:
    """One cloud -> one ScanSpec scan (n_beams,) float32 in [0, range_max].

    `cfg` must have one bin per beam, centred on the beams (`PointCloudToScanConfig.for_spec`);
    empty bins follow REP-117 through `spec.sanitize` (+inf and range_max + inf_epsilon
    both read range_max)."""
    _check_bins(spec, cfg)
    return spec.sanitize(pointcloud_to_ranges(points, cfg)).astype(np.float32)


def _check_bins(spec: ScanSpec, cfg: PointCloudToScanConfig) -> None:
    inc = 2 * math.pi / spec.n_beams
    offset = (cfg.angle_min - (spec.angle_min - inc / 2) + math.pi) % (2 * math.pi) - math.pi
    if cfg.n_bins != spec.n_beams or not math.isclose(cfg.angle_increment, inc) or abs(offset) > 1e-9:
        raise ConfigError(f"conversion has {cfg.n_bins} bins of {cfg.angle_increment:.4f} rad; the ScanSpec "
                          f"needs {spec.n_beams} of {inc:.4f} centred on its beams: use "
                          f"PointCloudToScanConfig.for_spec")


def pointclouds_to_ranges(points: np.ndarray, cloud: np.ndarray, n_clouds: int,
                          cfg: PointCloudToScanConfig, bearing: np.ndarray | None = None) -> np.ndarray:
    """Ranges (n_clouds, n_bins) of many clouds at once: `points` (N, >=3) concatenated,
    `cloud` (N,) the cloud of each point. Row i equals `pointcloud_to_ranges` of cloud i.
    `bearing`: as in `pointcloud_to_ranges`."""
    idx, bins, r = _bin_points(points, cfg, cloud, n_clouds, bearing)
    out = np.full(n_clouds * cfg.n_bins, np.inf)
    np.minimum.at(out, np.asarray(cloud, np.int64)[idx] * cfg.n_bins + bins, r)
    out[np.isinf(out)] = cfg.empty_value
    return out.reshape(n_clouds, cfg.n_bins)



def pointcloud_to_raw_scan(points: np.ndarray, spec: ScanSpec, cfg: PointCloudToScanConfig) -> np.ndarray:
    """One cloud -> REP-117 ranges (n_beams,) float64, before `spec.sanitize`: a beam's
    smallest kept range, +inf where no point reached it, and NaN (invalid) where only
    returns closer than `cfg.range_min` did (points at the origin excepted: drivers publish
    (0, 0, 0) for "no return"). A LaserScan reading below range_min is invalid too
    (`semnav.io.laserscan.rep117_values`), so the two paths of one scanner agree beam by
    beam, hits inside the blind zone included (issue 16, point 5). Sanitised, this is
    `pointcloud_to_scan`, except that such beams read `spec.invalid_fill`."""
    _check_bins(spec, cfg)
    # One binning down to (not at) the origin; the blind-zone points are then set apart.
    _, bins, r = _bin_points(points, replace(cfg, range_min=min(cfg.range_min, _ORIGIN)))
    kept = r >= cfg.range_min
    raw = np.full(cfg.n_bins, np.inf)
    np.minimum.at(raw, bins[kept], r[kept])
    blind = np.zeros(cfg.n_bins, dtype=bool)
    blind[bins[~kept]] = True
    return np.where(np.isinf(raw) & blind, np.nan, raw)
