"""The car as an agent of the 2D batch simulator: footprint contacts against known geometry
and an exact shapely reference, the scan from its centre, and its motion (CarFleet)."""

import math

import numpy as np
import shapely
from shapely.affinity import rotate, translate
from shapely.geometry import box

from semnav.sim.batch import OUTLINE_SPACING, BatchSim
from semnav.sim.car import CarConfig, CarFleet

from worlds import building_field, straight_bridge

CAR = CarConfig()


def car_sim(world, n=1):
    return BatchSim([world], np.zeros(n, dtype=np.int64), car=CAR)


def test_the_box_touches_the_wall_in_front_and_beside_at_the_footprint_edge():
    sim = car_sim(building_field(), 4)
    # The building's west wall is x = 80 (y in [-5, 5]).
    xs = [80 - 1.9 - 0.3, 80 - 1.9 - 0.02, 80 - 0.85 - 0.3, 80 - 0.85 - 0.02]
    yaws = [0.0, 0.0, math.pi / 2, math.pi / 2]
    step = sim.reset(np.column_stack([xs, np.zeros(4)]), np.array(yaws))
    assert list(step.collided) == [False, True, False, True]
    # The disk robot at the same centres touches none: the car's box is what touches.
    disk = BatchSim([building_field()], np.zeros(4, dtype=np.int64))
    assert not disk.reset(np.column_stack([xs, np.zeros(4)]), np.array(yaws)).collided.any()


def test_contacts_agree_with_the_exact_box_within_the_outline_tolerance():
    world = straight_bridge()
    rng = np.random.default_rng(0)
    n = 400
    pos = np.column_stack([rng.uniform(-25, 25, n), rng.uniform(-8, 8, n)])
    yaw = rng.uniform(-math.pi, math.pi, n)
    step = car_sim(world, n).reset(pos, yaw)
    walls = shapely.union_all([o.geometry for o in world.obstacles])
    body = box(-CAR.length / 2, -CAR.width / 2, CAR.length / 2, CAR.width / 2)
    boxes = [translate(rotate(body, float(y), origin=(0, 0), use_radians=True), *p) for p, y in zip(pos, yaw)]
    exact = np.array([b.intersects(walls) for b in boxes])
    near = np.array([b.buffer(OUTLINE_SPACING / 2).intersects(walls) for b in boxes])
    assert exact.sum() > 20 and (~near).sum() > 20  # both kinds of pose are drawn
    assert (step.collided | ~exact).all(), "a box touching a wall was not reported"
    assert (~step.collided | near).all(), "a contact was reported farther than the tolerance"
    water = shapely.union_all([h.geometry for h in world.hazards])
    # Over water by more than the outline spacing: some edge point is over it.
    wet_deep = np.array([b.buffer(-OUTLINE_SPACING).intersects(water) for b in boxes])
    assert wet_deep.sum() > 5
    assert (step.in_hazard | ~wet_deep).all()
    assert (~step.in_hazard | np.array([b.intersects(water) for b in boxes])).all()


def test_the_scan_is_taken_from_the_cars_centre_and_the_motion_is_the_fleets():
    world = straight_bridge()
    car, disk = car_sim(world, 2), BatchSim([world], np.zeros(2, dtype=np.int64))
    pos, yaw = np.array([[-40.0, 0.0], [-30.0, 1.0]]), np.array([0.0, 0.3])
    np.testing.assert_array_equal(car.reset(pos, yaw).scan, disk.reset(pos, yaw).scan)
    fleet = CarFleet(2, CAR)
    fleet.place(np.arange(2), pos, yaw, 1.5)
    car.launch(np.arange(2), 1.5)
    for k in range(30):
        a = np.array([[1.0, 0.5 * math.sin(k / 5)], [-0.5, 1.0]])
        car.step(a)
        fleet.step(a)
    np.testing.assert_allclose(car.pos, fleet.pos)
    np.testing.assert_allclose(car.vel, fleet.velocity())
    assert math.isclose(car.t, 30 * CAR.dt)


def test_touching_is_the_steps_contact_for_the_same_robots():
    world = straight_bridge()
    rng = np.random.default_rng(1)
    pos = np.column_stack([rng.uniform(-25, 25, 50), rng.uniform(-8, 8, 50)])
    yaw = rng.uniform(-math.pi, math.pi, 50)
    for sim in (car_sim(world, 50), BatchSim([world], np.zeros(50, dtype=np.int64))):
        step = sim.reset(pos, yaw)
        idx = np.arange(0, 50, 3)
        np.testing.assert_array_equal(sim.touching(idx), (step.collided | step.in_hazard)[idx])
