import matplotlib
import pytest

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def world():
    """The suburban town at seed 0 (the training town), for tests that need a real town."""
    from semnav.world.towns import make_town

    return make_town("suburban", 0)


@pytest.fixture(scope="module")
def omap(world):
    """The overhead map of `world`."""
    from semnav.maps.overhead import OverheadMap

    return OverheadMap.from_world(world)
