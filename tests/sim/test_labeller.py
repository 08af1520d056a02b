import numpy as np

from semnav.sim.labeller import GroundTruthLabeller
from semnav.vocabulary import BEHAVIOUR_ID as B

from worlds import building_field, cross_intersection, straight_bridge

EAST, WEST, NORTH = 0.0, np.pi, np.pi / 2


def label(world, x, y, heading):
    return int(GroundTruthLabeller(world)(np.array([[x, y]]), np.array([heading]))[0])


def test_bridge_phases_depend_on_direction():
    w = straight_bridge()  # deck x in [-15, 15], ends 15 m beyond each side
    assert label(w, 0, 0, EAST) == B["on_bridge"]
    assert label(w, -20, 0, EAST) == B["approach_bridge"]
    assert label(w, -20, 0, WEST) == B["exit_bridge"]
    assert label(w, 20, 0, WEST) == B["approach_bridge"]
    assert label(w, 20, 0, EAST) == B["exit_bridge"]
    assert label(w, -40, 0, EAST) == B["road"]


def test_bridge_has_water_and_railings():
    w = straight_bridge()
    assert w.in_hazard(np.array([[0.0, 6.0]]))[0]  # beside the deck: river
    assert not w.in_hazard(np.array([[0.0, 0.0]]))[0]  # on the deck: dry
    assert sum(o.kind == "railing" for o in w.obstacles) == 2


def test_intersection_phases_depend_on_direction():
    w = cross_intersection()
    assert label(w, 0, 0, EAST) == B["in_intersection"]
    assert label(w, 8, 0, WEST) == B["enter_intersection"]
    assert label(w, 8, 0, EAST) == B["exit_intersection"]
    assert label(w, 0, -8, NORTH) == B["enter_intersection"]
    assert label(w, 30, 0, EAST) == B["road"]


def test_building_bands():
    w = building_field()  # building x in [80, 100], y in [-5, 5]
    assert label(w, 90, 7, EAST) == B["along_building"]  # 2 m off the long north facade
    assert label(w, 102, 7, EAST) == B["around_building"]  # diagonal off the north-east corner
    assert label(w, 90, 12, EAST) == B["past_building"]  # 7 m off the facade
    assert label(w, 90, 40, EAST) == B["open_space"]  # far out in the field
    assert label(w, 20, 0, EAST) == B["road"]


def test_batch_labels_equal_single_labels():
    w = cross_intersection()
    rng = np.random.default_rng(0)
    xy = rng.uniform(-50, 50, size=(400, 2))
    heading = rng.uniform(-np.pi, np.pi, 400)
    labeller = GroundTruthLabeller(w)
    batch = labeller(xy, heading)
    single = [labeller(xy[i:i + 1], heading[i:i + 1])[0] for i in range(len(xy))]
    np.testing.assert_array_equal(batch, single)
