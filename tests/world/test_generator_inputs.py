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
