"""The ground under a point cloud (semnav.sensors.cloud, issue 15): the fast estimate
against the cell-by-cell reference, and the scan it gives on known geometry: a sloped
ground plane, a wall on the slope, a kerb below the band, a deck over water."""

import math

import numpy as np
import pytest

from semnav.errors import ConfigError
from semnav.sensors.pc2scan import (PointCloudToScanConfig, pointcloud_to_ranges, pointclouds_to_ranges,
                               reference_pointcloud_to_ranges)
from semnav.sensors.cloud import GroundConfig, ground_elevation, height_above_ground, reference_ground_elevation
from semnav.sensors.scan import ScanSpec

MOUNT = 1.7  # m, sensor above the ground under it
SPEC = ScanSpec()
GROUND = GroundConfig(sensor_ground_z=-MOUNT)
BAND = dict(min_height=0.3, max_height=2.5)


def _rays(h_res_deg: float = 0.5) -> np.ndarray:
    """(N, 3) unit directions of a 32-channel spinning LiDAR (-30.67..+10.67 deg)."""
    el = np.deg2rad(np.linspace(-30.67, 10.67, 32))
    az = np.deg2rad((np.arange(int(360 / h_res_deg)) + 0.5) * h_res_deg)
    el, az = (a.ravel() for a in np.meshgrid(el, az))
    return np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def _cast(dirs: np.ndarray, slope: float, boxes=(), max_range: float = 40.0) -> np.ndarray:
    """First hits (sensor frame, sensor at the origin) against the ground plane
    z = -MOUNT + slope * x and axis-aligned boxes (x0, x1, y0, y1, height above the ground):
    the exact answer for a LiDAR over a slope, computed analytically."""
    dx, dy, dz = dirs.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dz - slope * dx < 0, -MOUNT / (dz - slope * dx), np.inf)
        for x0, x1, y0, y1, height in boxes:
            tb = np.full(len(dirs), np.inf)
            for axis, lo, hi in ((0, x0, x1), (1, y0, y1)):  # the box's four sides, then its top
                d = dirs[:, axis]
                for plane in (lo, hi):
                    tt = plane / d
                    p = dirs * tt[:, None]
                    inside = ((p[:, 0] >= x0 - 1e-9) & (p[:, 0] <= x1 + 1e-9) & (p[:, 1] >= y0 - 1e-9)
                              & (p[:, 1] <= y1 + 1e-9))
                    ground = -MOUNT + slope * p[:, 0]
                    ok = (tt > 0) & inside & (p[:, 2] >= ground) & (p[:, 2] <= ground + height)
                    tb = np.where(ok & (tt < tb), tt, tb)
            t = np.minimum(t, tb)
    t = np.where(t <= max_range, t, np.nan)
    pts = dirs * t[:, None]
    return pts[np.isfinite(t)]


def _scan(points: np.ndarray, ground: GroundConfig | None = GROUND) -> np.ndarray:
    if ground is None:  # issue 8's band: fixed in the sensor frame
        cfg = PointCloudToScanConfig.for_spec(SPEC, min_height=0.3 - MOUNT, max_height=2.5 - MOUNT)
    else:
        cfg = PointCloudToScanConfig.for_spec(SPEC, **BAND, ground=ground)
    return pointcloud_to_ranges(points, cfg)


def _random_cloud(rng: np.random.Generator, n: int = 3000) -> np.ndarray:
    """Ground on a random slope with bumps, walls and a few NaN points."""
    pts = _cast(_rays(2.0), slope=float(rng.uniform(-0.1, 0.1)),
                boxes=[(6.0, 7.0, -3.0, 3.0, 2.0), (-9.0, -8.5, -20.0, 20.0, 1.0), (2.0, 4.0, 5.0, 5.2, 0.4)])
    pts = pts[rng.choice(len(pts), size=min(n, len(pts)), replace=False)]
    pts[:, 2] += rng.normal(0.0, 0.03, size=len(pts))
    pts[rng.choice(len(pts), 5, replace=False), rng.integers(0, 3, 5)] = np.nan
    return pts


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_ground_matches_the_reference(seed):
    pts = _random_cloud(np.random.default_rng(seed))
    fast, ref = ground_elevation(pts, GROUND), reference_ground_elevation(pts, GROUND)
    np.testing.assert_array_equal(np.isnan(fast), np.isnan(ref))
    np.testing.assert_allclose(fast[~np.isnan(fast)], ref[~np.isnan(ref)], rtol=0, atol=1e-12)
    cfg = PointCloudToScanConfig.for_spec(SPEC, **BAND, ground=GROUND)
    np.testing.assert_allclose(pointcloud_to_ranges(pts, cfg), reference_pointcloud_to_ranges(pts, cfg), atol=1e-12)


def test_many_clouds_at_once_equal_one_at_a_time():
    rng = np.random.default_rng(5)
    clouds = [_random_cloud(rng, n) for n in (3000, 1500, 2500)]
    index = np.repeat(np.arange(3), [len(c) for c in clouds])
    joined = np.concatenate(clouds)
    together = ground_elevation(joined, GROUND, index, 3)
    alone = np.concatenate([ground_elevation(c, GROUND) for c in clouds])
    np.testing.assert_array_equal(together, alone)
    cfg = PointCloudToScanConfig.for_spec(SPEC, **BAND, ground=GROUND)
    np.testing.assert_array_equal(pointclouds_to_ranges(joined, index, 3, cfg),
                                  np.stack([pointcloud_to_ranges(c, cfg) for c in clouds]))


@pytest.mark.parametrize("slope", [-0.08, 0.05, 0.08])
def test_sloped_ground_with_no_obstacle_gives_no_returns(slope):
    """A plane rising (or falling) 5-8% ahead of the car: nothing stands on it, so every
    beam reads no return (+inf); the band fixed in the sensor frame reads the rising
    ground as a wall ahead (the failure this fixes)."""
    pts = _cast(_rays(), slope)
    assert np.isposinf(_scan(pts)).all()
    h = height_above_ground(pts, GROUND)
    near = np.hypot(pts[:, 0], pts[:, 1]) <= SPEC.range_max
    assert np.abs(h[near]).max() < 0.15
    if slope > 0.06:
        assert np.isfinite(_scan(pts, ground=None)[0])


@pytest.mark.parametrize("slope", [-0.08, 0.0, 0.08])
def test_a_wall_on_a_slope_is_seen(slope):
    """A 2 m wall across the way 8 m ahead, standing on the slope: the forward beam reads
    8 m, and the beams beside it the wall's slant distance."""
    pts = _cast(_rays(), slope, boxes=[(8.0, 8.5, -3.0, 3.0, 2.0)])
    scan = _scan(pts)
    assert scan[0] == pytest.approx(8.0, abs=0.05)
    assert scan[1] == pytest.approx(8.0 / math.cos(math.radians(10)), abs=0.3)
    assert np.isposinf(scan[5:32]).all()


def test_a_kerb_below_the_band_is_not_seen_and_a_box_is():
    """A 0.15 m kerb 5 m ahead is below the 0.3 m band; a 0.6 m box 6 m to the left is not."""
    pts = _cast(_rays(), 0.05, boxes=[(5.0, 5.3, -4.0, 4.0, 0.15), (-0.5, 0.5, 6.0, 7.0, 0.6)])
    scan = _scan(pts)
    assert np.isposinf(scan[0])
    assert scan[9] == pytest.approx(6.0, abs=0.05)


def test_a_deck_over_water_is_ground_and_its_railing_is_not():
    """On a deck (at the sensor's ground) over water 2 m below: a cell holding both the
    deck and the water seen through a gap is judged by the deck, so the deck is no
    obstacle and a 1 m railing on it is one."""
    r = np.linspace(3.0, 14.0, 60)
    deck = np.column_stack([r, np.full(60, 0.1), np.full(60, -MOUNT)])
    water = np.column_stack([r + 0.3, np.full(60, 0.15), np.full(60, -MOUNT - 2.0)])
    railing = np.array([[10.0, 0.12, -MOUNT + z] for z in (0.2, 0.5, 0.8, 1.0)])
    pts = np.concatenate([deck, water, railing])
    g = ground_elevation(pts, GROUND)
    np.testing.assert_allclose(g[:60], -MOUNT)
    scan = _scan(pts)
    assert scan[0] == pytest.approx(math.hypot(10.0, 0.12)) and np.isposinf(scan[1:]).all()


def test_ground_config_is_checked():
    with pytest.raises(ConfigError, match="sector_deg"):
        GroundConfig(sensor_ground_z=-1.0, sector_deg=0.0)
    with pytest.raises(ConfigError, match="finite"):
        GroundConfig(sensor_ground_z=math.nan)
    with pytest.raises(ConfigError, match="max_slope"):
        GroundConfig(sensor_ground_z=-1.0, max_slope=-0.1)
