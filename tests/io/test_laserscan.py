"""LaserScan -> ScanSpec: REP-117 readings, partial fields of view, fine and coarse sources."""

import math

import numpy as np
import pytest

from semnav.errors import SemnavError
from semnav.io.laserscan import (LaserScanGeometry, laserscan_to_ranges, laserscan_to_scan,
                                 reference_laserscan_to_ranges)
from semnav.sensors.scan import ScanSpec

SPEC = ScanSpec()  # 36 beams of 10 degrees


def test_full_circle_constant_scan():
    geom = LaserScanGeometry(-math.pi, math.radians(1.0), 360, 0.1, 30.0)
    scan, seen = laserscan_to_scan(np.full(360, 5.0), geom, SPEC)
    np.testing.assert_allclose(scan, 5.0)
    assert seen.all()


def test_minimum_over_the_beams_a_bin_overlaps():
    geom = LaserScanGeometry(-math.pi, math.radians(1.0), 360, 0.1, 30.0)
    ranges = np.full(360, 8.0)
    ranges[180 + 4] = 2.0   # +4 deg: in beam 0 (-5..5)
    ranges[180 + 15] = 3.0  # +15 deg: the edge of beams 1 and 2; its sector +-0.5 deg touches both
    scan, _ = laserscan_to_scan(ranges, geom, SPEC)
    assert scan[0] == 2.0
    assert scan[1] == 3.0 and scan[2] == 3.0
    assert scan[3] == 8.0


def test_rep117_readings():
    # Four readings per ScanSpec beam 0..3 (2.5 degrees apart from -3.75 deg), the rest invalid.
    geom = LaserScanGeometry(math.radians(-3.75), math.radians(2.5), 16, 0.5, 20.0)
    r = np.array([np.inf, 3.0, np.inf, np.inf,          # beam 0: the finite return wins
                  np.nan, np.nan, np.nan, np.nan,       # beam 1: all invalid -> NaN -> invalid fill
                  -np.inf, 4.0, 4.0, 4.0,               # beam 2: too close -> 0
                  25.0, np.inf, 0.2, np.nan])           # beam 3: above range_max = no return, 0.2 < range_min invalid
    raw, seen = laserscan_to_ranges(r, geom, SPEC)
    assert raw[0] == 3.0 and math.isnan(raw[1]) and raw[2] == 0.0 and math.isinf(raw[3])
    scan, _ = laserscan_to_scan(r, geom, SPEC)
    assert list(scan[:4]) == [3.0, 15.0, 0.0, 15.0]
    filled = ScanSpec(invalid_fill=0.0)
    assert laserscan_to_scan(r, geom, filled)[0][1] == 0.0


def test_unseen_sectors_of_a_270_degree_scanner():
    geom = LaserScanGeometry(math.radians(-135), math.radians(1.0), 271, 0.1, 30.0)
    raw, seen = laserscan_to_ranges(np.full(271, 4.0), geom, SPEC)
    # Beam 14 (140 deg) spans 135..145 and touches the last reading's sector (134.5..135.5);
    # beams 15..21 (150..210 deg) see nothing.
    np.testing.assert_array_equal(np.flatnonzero(~seen), np.arange(15, 22))
    assert np.isnan(raw[15:22]).all() and (raw[seen] == 4.0).all()
    scan, _ = laserscan_to_scan(np.full(271, 4.0), geom, SPEC)
    assert (scan[15:22] == SPEC.range_max).all()  # unseen -> invalid_fill (range_max when unset)


def test_coarse_scanner_reaches_every_bin_it_overlaps():
    geom = LaserScanGeometry(0.0, math.radians(45.0), 8, 0.1, 30.0)  # beams at 0, 45, ... 315 deg
    ranges = np.arange(1.0, 9.0)
    scan, seen = laserscan_to_scan(ranges, geom, SPEC)
    assert seen.all()
    assert scan[0] == 1.0            # -5..5 overlaps only the 0-deg reading (-22.5..22.5)
    assert scan[4] == 2.0            # 35..45 overlaps the 45-deg reading only
    assert scan[2] == 1.0            # 15..25 overlaps 0 deg (..22.5) and 45 deg (22.5..): min 1
    assert scan[9] == 3.0            # 90 deg


def test_clockwise_scanner_equals_reversed_counter_clockwise():
    rng = np.random.default_rng(3)
    r = rng.uniform(0.5, 20.0, 200)
    ccw = LaserScanGeometry(math.radians(-100), math.radians(1.0), 200, 0.1, 30.0)
    cw = LaserScanGeometry(math.radians(99), math.radians(-1.0), 200, 0.1, 30.0)
    a, sa = laserscan_to_scan(r, ccw, SPEC)
    b, sb = laserscan_to_scan(r[::-1], cw, SPEC)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(sa, sb)


@pytest.mark.parametrize("seed", range(3))
def test_matches_reference_loop(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 500))
    geom = LaserScanGeometry(rng.uniform(-4, 4), rng.choice([-1, 1]) * rng.uniform(0.002, 0.7), n, 0.3, 25.0)
    r = rng.uniform(0.0, 30.0, n)
    special = rng.random(n)
    r[special < 0.05] = np.nan
    r[(special >= 0.05) & (special < 0.1)] = np.inf
    r[(special >= 0.1) & (special < 0.12)] = -np.inf
    raw, _ = laserscan_to_ranges(r, geom, SPEC)
    np.testing.assert_array_equal(raw, reference_laserscan_to_ranges(r.tolist(), geom, SPEC))


def test_batched_scans():
    geom = LaserScanGeometry(-math.pi, math.radians(2.0), 180, 0.1, 30.0)
    r = np.random.default_rng(0).uniform(1, 10, (5, 180))
    batch, _ = laserscan_to_scan(r, geom, SPEC)
    for i in range(5):
        np.testing.assert_array_equal(batch[i], laserscan_to_scan(r[i], geom, SPEC)[0])


@pytest.mark.parametrize("args", [(0.0, 0.0, 10, 0.1, 30.0), (0.0, 0.1, 0, 0.1, 30.0), (0.0, 0.1, 10, 5.0, 1.0),
                                  (0.0, 0.1, 10, 0.1, math.inf), (math.nan, 0.1, 10, 0.1, 30.0)])
def test_bad_geometry(args):
    with pytest.raises(SemnavError):
        LaserScanGeometry(*args)


def test_length_mismatch():
    geom = LaserScanGeometry(0.0, 0.1, 10, 0.1, 30.0)
    with pytest.raises(SemnavError, match="10"):
        laserscan_to_scan(np.ones(9), geom, SPEC)


def test_scanner_on_the_scanspec_grid_maps_one_to_one():
    # LaserScan angles are float32: the edges of a 36-beam scanner's sectors miss the
    # ScanSpec's by ~1e-7 rad, which must not make neighbours overlap.
    geom = LaserScanGeometry(float(np.float32(0.0)), float(np.float32(2 * math.pi / 36)), 36, 0.0, 15.0)
    r = np.random.default_rng(1).uniform(1, 14, 36)
    np.testing.assert_allclose(laserscan_to_scan(r, geom, SPEC)[0], r, rtol=1e-6)
