"""Going round a building to the facade the plan names: the rounding sense taken from the
plan's bearings, the way along a wall in that sense, the guard that turns a robot going
against it, and the facade identified when the robot met the building at the corner."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import box

from semnav.maps.overhead import OverheadMap, Segment
from semnav.maps.plan import Plan
from semnav.nav.method import Status
from semnav.nav.cursor import CursorConfig, Phase, rounding_senses
from semnav.nav.geometry import nearest_wall
from semnav.nav.navigator import NavigatorConfig, SemanticNavigator
from semnav.nav.smoothing import SmoothingConfig
from semnav.nav.steering import FacadeConfig
from semnav.sensors.scan import ScanSpec

SPEC = ScanSpec()
CURSOR = CursorConfig(min_dwell=0.0, confirm_steps=1)  # the first reading confirms


def _building_map() -> OverheadMap:
    """A 10 m square building at (0..10, 0..10) with 3 m facade strips and corner squares,
    a ring, a field to the south and a road south of it."""
    parts = [("building_side", box(0, -3, 10, 0)), ("building_side", box(10, 0, 13, 10)),
             ("building_side", box(0, 10, 10, 13)), ("building_side", box(-3, 0, 0, 10)),
             ("building_corner", box(10, -3, 13, 0)), ("building_corner", box(10, 10, 13, 13)),
             ("building_corner", box(-3, 10, 0, 13)), ("building_corner", box(-3, -3, 0, 0)),
             ("building_ring", box(-8, -8, 18, 18).difference(box(-3, -3, 13, 13))),
             ("open_space", box(-8, -20, 18, -8)), ("road", box(-8, -26, 18, -20))]
    return OverheadMap("one-building", [Segment(i, k, g, "building-0") for i, (k, g) in enumerate(parts)])


SIDE_S, SIDE_E, SIDE_W, CORNER_SE, CORNER_SW, RING, FIELD, ROAD = 0, 1, 3, 4, 7, 8, 9, 10
ANTICLOCKWISE = [ROAD, FIELD, RING, SIDE_S, CORNER_SE, SIDE_E]  # east along the south side, then north
CLOCKWISE = [ROAD, FIELD, RING, SIDE_S, CORNER_SW, SIDE_W]  # west along the south side, then north


def test_rounding_sense_from_the_bearings_survives_rotation():
    omap = _building_map()
    assert rounding_senses(Plan.from_route(omap, ANTICLOCKWISE)) == [0, 1, 1, 1, 1]
    assert rounding_senses(Plan.from_route(omap, CLOCKWISE)) == [0, -1, -1, -1, -1]
    c, s = np.cos(np.deg2rad(45)), np.sin(np.deg2rad(45))
    turned = omap.transformed(lambda xy: xy @ np.array([[c, s], [-s, c]]))
    assert rounding_senses(Plan.from_route(turned, ANTICLOCKWISE)) == [0, 1, 1, 1, 1]


def _wall_on_the_right(distance: float) -> np.ndarray:
    """The scan of a robot facing +x with an endless straight wall `distance` m to its right."""
    angles = SPEC.angles
    with np.errstate(divide="ignore"):
        r = np.where(np.sin(angles) < -1e-9, distance / -np.sin(angles), np.inf)
    return np.minimum(r, SPEC.range_max)


class _Policy:
    def __init__(self, accel):
        self.accel = np.asarray(accel, float)
        self.bearings = []

    def act(self, scan, velocity, yaw, current, start, goal, bearing):
        self.bearings.extend(bearing.tolist())
        return np.repeat(self.accel[None], len(scan), axis=0)


class _Reads:
    def __init__(self, label):
        self.label = label

    def predict(self, scan):
        class P:
            label, confidence = self.label, 1.0
        return P()


def _navigator(route, label, policy_accel=(1.0, 0.0), cursor=CursorConfig(), facade=FacadeConfig()):
    omap = _building_map()
    policy = _Policy(policy_accel)
    config = NavigatorConfig(smoothing=SmoothingConfig(window=1), cursor=cursor, facade=facade, safety=None)
    nav = SemanticNavigator(_Reads(label), {"building": policy, "bridge": policy, "intersection": policy}, config)
    nav.reset(omap, Plan.from_route(omap, route), 0.0)
    return nav, policy


def test_nearest_wall_is_the_foot_of_the_perpendicular():
    k, distance = nearest_wall(_wall_on_the_right(2.0), SPEC, 6.0)
    assert SPEC.angles[k] == pytest.approx(np.deg2rad(270)) and distance == pytest.approx(2.0)
    assert nearest_wall(np.full(36, 15.0), SPEC, 6.0) is None


@pytest.mark.parametrize("route, way", [(CLOCKWISE, 0.0), (ANTICLOCKWISE, np.pi)])
def test_the_policy_is_handed_the_way_along_the_wall_in_the_plan_sense(route, way):
    """Wall on the right at the standoff: clockwise (building on the right) is straight
    ahead, anticlockwise straight back."""
    nav, policy = _navigator(route, "along_building")
    nav.cursor.position = 3  # along -> around
    nav.step(_wall_on_the_right(nav.config.facade.standoff), 0.0, np.array([1.0, 0.0]))
    assert abs(np.angle(np.exp(1j * (policy.bearings[-1] - way)))) < 1e-6
    # farther than the standoff: turned toward the wall (to the right when going ahead)
    nav.step(_wall_on_the_right(nav.config.facade.standoff + 1.0), 0.0, np.array([1.0, 0.0]))
    turn = np.angle(np.exp(1j * (policy.bearings[-1] - way)))
    assert turn == pytest.approx(-nav.config.facade.gain if way == 0.0 else nav.config.facade.gain)


def test_a_robot_going_against_the_sense_is_turned_round():
    nav, _ = _navigator(ANTICLOCKWISE, "along_building", policy_accel=(1.0, 0.0))
    nav.cursor.position = 3
    accel, state = nav.step(_wall_on_the_right(2.0), 0.0, np.array([1.0, 0.0]))  # going clockwise
    np.testing.assert_allclose(accel, [-nav.config.facade.turn_accel, 0.0], atol=1e-9)
    assert state.status is Status.RUNNING
    nav, _ = _navigator(CLOCKWISE, "along_building", policy_accel=(1.0, 0.0))
    nav.cursor.position = 3
    np.testing.assert_allclose(nav.step(_wall_on_the_right(2.0), 0.0, np.array([1.0, 0.0]))[0], [1.0, 0.0])
    nav, _ = _navigator(ANTICLOCKWISE, "along_building", facade=FacadeConfig(guard=False))
    nav.cursor.position = 3
    np.testing.assert_allclose(nav.step(_wall_on_the_right(2.0), 0.0, np.array([1.0, 0.0]))[0], [1.0, 0.0])


@pytest.mark.parametrize("yaw, ahead", [(0.0, 0), (np.pi / 2, 2)])
def test_the_facade_beyond_the_corner_is_recognised(yaw, ahead):
    """Anticlockwise round the building, the first facade (south) runs east toward the
    corner and the next (east) runs north away from it. A robot that reads
    along_building for the first time with a wall on its right (so the way in the sense
    is back, along -x in the body frame) heading west is on the south facade; heading
    south, the wall runs north: it is on the east facade, two plan steps on. There it
    first goes back to the south facade (the cursor waits, the sense is reversed), and
    with backtracking off it goes on from the east facade."""
    scan = _wall_on_the_right(2.0)
    nav, _ = _navigator(ANTICLOCKWISE, "along_building", cursor=CURSOR, facade=FacadeConfig(backtrack_time=None))
    nav.cursor.position = 2  # past -> along
    nav.step(scan, yaw + np.pi, np.array([0.0, 0.0]))
    assert nav.cursor.position == 3 + ahead
    nav, policy = _navigator(ANTICLOCKWISE, "along_building", cursor=CURSOR)
    nav.cursor.position = 2
    nav.step(scan, yaw + np.pi, np.array([0.0, 0.0]))
    assert nav.cursor.position == (2 if ahead else 3) and (nav.cursor.back_since is not None) == bool(ahead)
    nav, _ = _navigator(ANTICLOCKWISE, "along_building", cursor=CURSOR, facade=FacadeConfig(identify=False))
    nav.cursor.position = 2
    nav.step(scan, yaw + np.pi, np.array([0.0, 0.0]))
    assert nav.cursor.position == 3


def test_a_timed_out_backtrack_hands_the_policy_the_plan_sense_again():
    """A robot met at the corner (on the east facade, heading south) goes back south, the
    sense reversed, for backtrack_time (1 s); reading the corner all the while, it is then
    handed the way north along the wall in the plan's sense, not sent back for ever."""
    nav, policy = _navigator(ANTICLOCKWISE, "along_building", cursor=CURSOR, facade=FacadeConfig(backtrack_time=1.0))
    nav.cursor.position = 2  # past -> along
    scan, yaw = _wall_on_the_right(nav.config.facade.standoff), 1.5 * np.pi  # heading south, the wall west
    nav.step(scan, yaw, np.zeros(2))
    assert nav.cursor.back_since == 0.0 and policy.bearings[-1] == pytest.approx(-np.pi / 2)
    nav.classifier.label = "around_building"
    for _ in range(15):  # 1.5 s
        nav.step(scan, yaw, np.zeros(2))
    assert policy.bearings[5] == pytest.approx(-np.pi / 2) and policy.bearings[-1] == pytest.approx(np.pi / 2)
    assert nav.cursor.position == 2


def test_the_first_facade_is_remembered_in_the_plan_sense():
    """Anticlockwise, wall on the right: the way along it is straight back (yaw + pi)."""
    nav, _ = _navigator(ANTICLOCKWISE, "along_building", cursor=CURSOR)
    nav.cursor.position = 2
    nav.step(_wall_on_the_right(2.0), np.pi, np.array([0.0, 0.0]))  # facing west: the way is east
    assert nav.cursor.position == 3 and np.cos(nav.cursor.facade_ref) == pytest.approx(1.0)
    nav, _ = _navigator(ANTICLOCKWISE, "along_building", cursor=CURSOR, facade=FacadeConfig(backtrack_time=None))
    nav.cursor.position = 2
    nav.step(_wall_on_the_right(2.0), -np.pi / 2, np.array([0.0, 0.0]))  # already on the east facade
    assert nav.cursor.position == 5 and np.cos(nav.cursor.facade_ref) == pytest.approx(1.0)


@pytest.mark.parametrize("label, subgoal", [("around_building", 4), ("along_building", 5)])
def test_a_quarter_turn_round_puts_the_corner_behind(label, subgoal):
    """The first facade ran east; the wall beside the robot now runs north (a quarter turn
    anticlockwise): the plan's corner is behind whatever the label says, and once the
    classifier reads along_building the final facade is reached."""
    nav, _ = _navigator(ANTICLOCKWISE, label, cursor=CursorConfig(min_dwell=10.0))
    nav.cursor.position, nav.cursor.facade_ref = 3, 0.0
    nav.step(_wall_on_the_right(2.0), -np.pi / 2, np.array([0.0, -1.0]))
    nav.step(_wall_on_the_right(2.0), -np.pi / 2, np.array([0.0, -1.0]))
    assert nav.cursor.position == subgoal


def test_rounding_another_corner_stops_the_robot():
    nav, _ = _navigator(ANTICLOCKWISE, "around_building", policy_accel=(2.0, 0.0))
    nav.cursor.position, nav.cursor.facade_ref = 4, 0.0
    accel, _ = nav.step(_wall_on_the_right(2.0), 0.0, np.array([1.0, 0.0]))  # the wall runs west: half a turn
    assert nav.cursor.phase is Phase.BRAKE and nav.cursor.position == 5
    np.testing.assert_allclose(accel, [-nav.config.stop_gain, 0.0])
    nav, _ = _navigator(ANTICLOCKWISE, "around_building", policy_accel=(2.0, 0.0),
                        facade=FacadeConfig(max_rounding=None))
    nav.cursor.position, nav.cursor.facade_ref = 4, 0.0
    nav.step(_wall_on_the_right(2.0), 0.0, np.array([1.0, 0.0]))
    assert nav.cursor.phase is Phase.FOLLOW and nav.cursor.position == 4
