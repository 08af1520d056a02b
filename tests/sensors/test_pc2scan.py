"""Point cloud -> scan: hand-computed clouds, the reference loop, the ScanSpec binding."""

import math

import numpy as np
import pytest

from semnav.errors import ConfigError
from semnav.sensors.bench import bench_pc2scan
from semnav.sensors.pc2scan import (PointCloudToScanConfig, pointcloud_to_ranges, pointcloud_to_scan,
                               reference_pointcloud_to_ranges)
from semnav.sensors.scan import ScanSpec

# Four bins of 45 degrees over the front half: [-90,-45), [-45,0), [0,45), [45,90].
HALF = dict(min_height=-0.5, max_height=0.5, angle_min=-math.pi / 2, angle_max=math.pi / 2,
            angle_increment=math.pi / 4, range_min=0.5, range_max=10.0, inf_epsilon=1.0)

CLOUD = np.array([
    [2.0, 0.1, 0.0],      # bin 2
    [3.0, 0.2, 0.0],      # bin 2, farther: loses
    [1.0, 1.0, 0.6],      # above max_height: skipped
    [2.0, -1.0, 0.5],     # bin 1, z == max_height (inclusive)
    [0.3, 0.0, 0.0],      # closer than range_min: skipped
    [-1.0, 0.1, 0.0],     # behind (outside the window): skipped
    [np.nan, 1.0, 0.0],   # NaN: skipped
    [0.0, 5.0, 0.0],      # exactly angle_max: index == n_bins, dropped
    [0.1, 4.0, -0.5],     # bin 3, z == min_height (inclusive)
    [0.0, -9.99, 0.0],    # exactly angle_min: bin 0
    [0.0, -12.0, 0.0],    # beyond range_max: skipped
])
EXPECTED = [9.99, math.sqrt(5.0), math.hypot(2.0, 0.1), math.hypot(0.1, 4.0)]


def test_hand_computed_cloud():
    cfg = PointCloudToScanConfig(**HALF, use_inf=True)
    assert cfg.n_bins == 4
    np.testing.assert_allclose(pointcloud_to_ranges(CLOUD, cfg), EXPECTED, rtol=1e-12)
    np.testing.assert_allclose(reference_pointcloud_to_ranges(CLOUD, cfg), EXPECTED, rtol=1e-12)


def test_empty_bins_inf_or_range_max_plus_epsilon():
    cloud = CLOUD[[0, 3]]  # only bins 1 and 2 hit
    with_inf = pointcloud_to_ranges(cloud, PointCloudToScanConfig(**HALF, use_inf=True))
    assert np.isposinf(with_inf[[0, 3]]).all()
    without = pointcloud_to_ranges(cloud, PointCloudToScanConfig(**HALF, use_inf=False))
    np.testing.assert_array_equal(without[[0, 3]], [11.0, 11.0])  # range_max + inf_epsilon
    np.testing.assert_allclose(without[[1, 2]], EXPECTED[1:3])


def test_return_index_names_the_nearest_point():
    _, winner = pointcloud_to_ranges(CLOUD, PointCloudToScanConfig(**HALF, use_inf=True), return_index=True)
    np.testing.assert_array_equal(winner, [9, 3, 0, 8])
    _, winner = pointcloud_to_ranges(CLOUD[[0, 3]], PointCloudToScanConfig(**HALF, use_inf=True), return_index=True)
    np.testing.assert_array_equal(winner, [-1, 1, 0, -1])


@pytest.mark.parametrize("seed", range(4))
def test_fast_path_matches_reference_loop(seed):
    rng = np.random.default_rng(seed)
    cloud = rng.normal(0.0, 6.0, (3000, 4))
    cloud[rng.random(3000) < 0.02, rng.integers(0, 3)] = np.nan
    start = rng.uniform(-4, 3)
    cfg = PointCloudToScanConfig(min_height=-1.0, max_height=rng.uniform(0, 3), angle_min=start,
                                 angle_max=start + rng.uniform(0.5, 2 * math.pi),
                                 angle_increment=rng.uniform(0.01, 0.5),
                                 range_min=rng.uniform(0, 1), range_max=rng.uniform(5, 20), use_inf=bool(seed % 2),
                                 inf_epsilon=0.5)
    np.testing.assert_allclose(pointcloud_to_ranges(cloud, cfg), reference_pointcloud_to_ranges(cloud, cfg),
                               rtol=1e-12)


def test_window_crossing_pi_wraps_bearings():
    # One bin of 90 degrees centred on the rear: ROS cannot express it, the wrap can.
    cfg = PointCloudToScanConfig(min_height=-1, max_height=1, angle_min=3 * math.pi / 4, angle_max=5 * math.pi / 4,
                                 angle_increment=math.pi / 2, range_min=0, range_max=10, use_inf=True, inf_epsilon=0)
    cloud = np.array([[-3.0, 0.5, 0.0], [-2.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(pointcloud_to_ranges(cloud, cfg), [math.hypot(2, 1)])


@pytest.mark.parametrize("n", [4, 7, 36, 360, 1024])
def test_for_spec_has_one_bin_per_beam(n):
    assert PointCloudToScanConfig.for_spec(ScanSpec(n_beams=n), min_height=0, max_height=1).n_bins == n


def test_for_spec_bins_are_centred_on_the_beams():
    spec = ScanSpec()  # 36 beams, 10 degrees apart, beam 0 forward
    cfg = PointCloudToScanConfig.for_spec(spec, min_height=-0.2, max_height=0.2)
    deg = np.radians([4.9, 5.1, -4.9, 180.0, 263.0])
    r = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    cloud = np.column_stack([r * np.cos(deg), r * np.sin(deg), np.zeros(5)])
    scan = pointcloud_to_scan(cloud, spec, cfg)
    expected = np.full(36, spec.range_max)
    expected[[0, 1, 18, 26]] = [1.0, 2.0, 4.0, 5.0]  # -4.9 deg loses beam 0 to the 1 m point
    np.testing.assert_allclose(scan, expected, rtol=1e-6)
    assert scan.dtype == np.float32


def test_for_spec_range_min_drops_zero_points():
    spec = ScanSpec()
    zero = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    assert pointcloud_to_scan(zero, spec, PointCloudToScanConfig.for_spec(spec, min_height=-1, max_height=1))[0] == 0.0
    cfg = PointCloudToScanConfig.for_spec(spec, min_height=-1, max_height=1, range_min=0.1)
    assert cfg.range_min == 0.1 and pointcloud_to_scan(zero, spec, cfg)[0] == 3.0


def test_for_spec_fields_follow_the_spec():
    spec = ScanSpec(n_beams=36, range_max=12.0, angle_min=0.3)
    cfg = PointCloudToScanConfig.for_spec(spec, min_height=-0.1, max_height=0.7)
    assert (cfg.min_height, cfg.max_height, cfg.range_min, cfg.range_max, cfg.use_inf) == (-0.1, 0.7, 0.0, 12.0, True)
    assert cfg.angle_min == pytest.approx(0.3 - math.pi / 36)
    assert cfg.angle_max - cfg.angle_min == pytest.approx(2 * math.pi)


def test_every_parameter_is_required():
    with pytest.raises(TypeError):
        PointCloudToScanConfig(min_height=0.0, max_height=1.0)  # type: ignore[call-arg]
    with pytest.raises(TypeError):
        PointCloudToScanConfig.for_spec(ScanSpec(), min_height=0.0)  # type: ignore[call-arg]


@pytest.mark.parametrize("change", [dict(max_height=-1.0), dict(angle_increment=0.0), dict(angle_max=-math.pi / 2),
                                    dict(angle_max=4 * math.pi), dict(range_min=20.0), dict(inf_epsilon=-1.0),
                                    dict(range_max=math.inf)])
def test_bad_parameters_raise_config_error(change):
    with pytest.raises(ConfigError):
        PointCloudToScanConfig(**{**HALF, "use_inf": True, **change})


def test_scan_needs_a_matching_config():
    with pytest.raises(ConfigError, match="for_spec"):
        pointcloud_to_scan(CLOUD, ScanSpec(), PointCloudToScanConfig(**HALF, use_inf=True))
    offset = PointCloudToScanConfig.for_spec(ScanSpec(angle_min=0.05), min_height=-1, max_height=1)
    with pytest.raises(ConfigError):
        pointcloud_to_scan(CLOUD, ScanSpec(), offset)


def test_bad_cloud_shape():
    with pytest.raises(ValueError, match="x, y, z"):
        pointcloud_to_ranges(np.zeros((5, 2)), PointCloudToScanConfig(**HALF, use_inf=True))


def test_bench_quick_reports_both_paths():
    out = bench_pc2scan(quick=True)
    assert out["points"] == 2000
    assert out["ms_per_cloud"] > 0 and out["reference_ms_per_cloud"] > 0
    assert out["ratio"] == pytest.approx(out["reference_ms_per_cloud"] / out["ms_per_cloud"], rel=0.05)
