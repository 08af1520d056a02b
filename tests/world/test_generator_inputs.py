"""Inputs checked at the door through the Python API (issue 17, point 3): the generators'
seeds and counts. The classifier's side is tests/perception/test_classifier_inputs.py."""

from __future__ import annotations

import numpy as np
import pytest

from semnav.errors import ConfigError
from semnav.world.clutter import MAX_CLUTTER, with_static_clutter
from semnav.world.scenarios import make_scenario
from semnav.world.towns import make_town


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True, 2 ** 64, None])
def test_generators_refuse_a_seed_that_is_not_a_non_negative_integer(seed):
    with pytest.raises(ConfigError, match="seed"):
        make_town("suburban", seed)
    with pytest.raises(ConfigError, match="seed"):
        make_scenario("bridge", seed)


def test_numpy_integer_seeds_are_seeds():
    assert make_scenario("bridge", np.int64(3)).regions == make_scenario("bridge", 3).regions


@pytest.mark.parametrize("count", [-1, MAX_CLUTTER + 1, 10 ** 12, 2.5])
def test_clutter_count_is_bounded(count):
    with pytest.raises(ConfigError, match="clutter count"):
        with_static_clutter(make_scenario("bridge", 0), count, 0)


@pytest.mark.parametrize("text, fits", [("1,2", True), ("-10000,10000", True), ("10000.5,0", False),
                                        ("0,nan", False), ("inf,0", False), ("1,2,3", False), ("east,1", False)])
def test_a_point_argument_is_two_finite_metres_within_the_world_extent(text, fits):
    """`--start X,Y` (semnav plan): bounded by the world extent that world files are also held to."""
    import argparse

    from semnav.world.commands import xy_pair
    from semnav.world.model import MAX_EXTENT

    assert MAX_EXTENT == 10_000.0
    if fits:
        assert xy_pair(text) == tuple(float(v) for v in text.split(","))
    else:
        with pytest.raises(argparse.ArgumentTypeError, match="expected X,Y in metres"):
            xy_pair(text)


@pytest.mark.parametrize("text, fits", [("1,2,90", True), ("1,2", False), ("10001,0,0", False), ("0,0,nan", False)])
def test_a_pose_argument_bounds_the_position_and_needs_a_finite_yaw(text, fits):
    import argparse

    from semnav.world.commands import pose_triple

    if fits:
        assert pose_triple(text) == (1.0, 2.0, 90.0)
    else:
        with pytest.raises(argparse.ArgumentTypeError, match="expected X,Y,YAW_DEG"):
            pose_triple(text)
