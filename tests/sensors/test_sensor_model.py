"""The sensor model of the training data (issue 16, point 2)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import shapely

from semnav.errors import ConfigError
from semnav.sensors.scan import ScanSpec
from semnav.sensors.sensor_model import RobotSensor, SensorModel, SensorModelConfig, _split_edges, robot_scene
from semnav.sim.collect import collect
from semnav.world import make_town

ZERO = (0.0, 0.0)
IDEAL = SensorModelConfig(clean_share=0.0, range_noise=ZERO, range_noise_rel=ZERO, beam_width=ZERO, mixed_pixel=ZERO,
                          dropout=ZERO, dropout_marked=ZERO, clutter_per_100m=ZERO, fence_gap=ZERO, recess=ZERO,
                          glass=ZERO)


@pytest.fixture(scope="module")
def town():
    return make_town("suburban", 0)


@pytest.fixture(scope="module")
def ideal(town):
    return collect(town, 8, 120, seed=0, progress=False)


def test_sensor_model_off_is_the_simulators_scans(town, ideal):
    again = collect(town, 8, 120, seed=0, progress=False, sensor=None)
    for k in ideal:
        assert np.array_equal(ideal[k], again[k]), k
    clean = collect(town, 8, 120, seed=0, progress=False, sensor=replace(SensorModelConfig(), clean_share=1.0))
    assert np.array_equal(clean["scans"], ideal["scans"])


def test_a_sensor_with_nothing_drawn_casts_the_same_beams(town, ideal):
    d = collect(town, 8, 120, seed=0, progress=False, sensor=IDEAL)
    assert np.array_equal(d["pose"], ideal["pose"]) and np.array_equal(d["behaviour"], ideal["behaviour"])
    diff = np.abs(d["scans"] - ideal["scans"])
    assert np.mean(diff > 1e-3) < 1e-3  # the sub-ray fan's centre ray is the beam (grazing hits aside)


def test_each_effect_changes_the_scans_within_its_range(town, ideal):
    def run(**kw):
        return collect(town, 8, 120, seed=0, progress=False, sensor=replace(IDEAL, **kw))["scans"]

    noisy = run(range_noise=(0.05, 0.05))
    hit = ideal["scans"] < 14.0
    err = (noisy - ideal["scans"])[hit]
    robust_sd = 1.4826 * np.median(np.abs(err))  # grazing hits aside
    assert 0.04 < robust_sd < 0.06 and abs(np.median(err)) < 0.005
    dropped = run(dropout=(0.2, 0.2), dropout_marked=(1.0, 1.0))
    assert 0.15 < np.isnan(dropped[hit]).mean() < 0.25 and not np.isnan(dropped[ideal["scans"] >= 15.0]).any()
    unmarked = run(dropout=(0.2, 0.2), dropout_marked=(0.0, 0.0))
    assert not np.isnan(unmarked).any() and np.mean(unmarked[hit] == 15.0) > 0.15
    wide = run(beam_width=(10.0, 10.0))
    assert (wide <= ideal["scans"] + 1e-4).mean() > 0.999 and np.mean(wide < ideal["scans"] - 0.5) > 0.01
    gaps = run(fence_gap=(1.0, 1.0))
    assert (gaps >= ideal["scans"] - 1e-4).mean() > 0.999 and np.mean(gaps > ideal["scans"] + 0.5) > 0.05


def test_scene_draws_keep_roads_clear_and_split_pieces(town):
    edges = np.array([[0.0, 0.0, 25.0, 0.0]])
    pieces, owner = _split_edges(edges, 10.0)
    assert len(pieces) == 3 and np.allclose(pieces[-1], [50 / 3, 0, 25, 0]) and (owner == 0).all()
    rng = np.random.default_rng(0)
    sensor = replace(RobotSensor.draw(SensorModelConfig(clean_share=0.0), rng), clutter_per_100m=8.0, glass=0.5)
    opaque, glass = robot_scene(town, sensor, rng)
    assert len(glass) > 0
    mids = shapely.points((opaque[:, :2] + opaque[:, 2:]) / 2)
    for line in town.routes:
        assert shapely.distance(line, mids).min() > 1.5  # nothing on the drivable centre of a road


def test_sensor_model_is_seeded_and_recorded(town):
    a = SensorModel(town, 4, ScanSpec(), SensorModelConfig(), 3)
    b = SensorModel(town, 4, ScanSpec(), SensorModelConfig(), 3)
    assert a.describe() == b.describe() and len(a.describe()) == 4


def test_bad_ranges_are_refused():
    with pytest.raises(ConfigError):
        SensorModelConfig(dropout=(0.5, 0.1))
    with pytest.raises(ConfigError):
        SensorModelConfig(glass=(0.0, 1.5))
    with pytest.raises(ConfigError):
        SensorModelConfig(sub_rays=4)
