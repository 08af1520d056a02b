"""The watchdogs alone (semnav.nav.watchdogs), and the steering's open way, against
hand-worked answers."""

from __future__ import annotations

import numpy as np
import pytest

from semnav.maps.plan import PlanStep
from semnav.nav.geometry import Wall
from semnav.nav.steering import FacadeConfig, SteeringConfig, along_wall_bearing, facade_guard, open_way_bearing
from semnav.nav.watchdogs import LostWatchdog, StuckWatchdog, WatchdogConfig
from semnav.sensors.scan import ScanSpec

CONFIG = WatchdogConfig(stuck_speed=0.15, stuck_time=1.0, lost_time=1.0)


def test_stuck_fires_after_stuck_time_slow_and_a_move_restarts_it():
    dog = StuckWatchdog(CONFIG)
    assert [dog.update(t, 0.1, "road") for t in (0.0, 0.5, 0.75)] == [None] * 3
    assert dog.update(1.0, 0.1, "road") == "stuck for 1 s in road"
    dog.update(1.25, 0.2, "road")  # moving again
    assert dog.update(1.5, 0.0, "road") is None and dog.update(2.25, 0.0, "road") is None
    assert dog.update(2.5, 0.0, "road") is not None


def test_lost_fires_only_in_behaviours_unrelated_to_the_step_and_resets_on_confirmation():
    step = PlanStep("road", "approach_bridge", 0.0)
    dog = LostWatchdog(CONFIG)
    assert dog.update(0.0, "on_bridge", step) is None  # adjacent to the goal: not lost
    assert dog.update(0.25, "along_building", step) is None  # adjacent to the start (a road beside a facade)
    assert dog.update(0.5, "in_intersection", step) is None  # unrelated from 0.5 s
    assert dog.update(1.25, "in_intersection", step) is None
    assert dog.update(1.5, "in_intersection", step) == (
        "lost: in_intersection for 1 s while going road -> approach_bridge")
    dog.reset()
    assert dog.update(2.0, "in_intersection", step) is None and dog.lost_since == 2.0


@pytest.mark.parametrize("make", [lambda: WatchdogConfig(stuck_speed=0.0), lambda: WatchdogConfig(lost_time=-1.0)])
def test_a_bad_watchdog_value_is_an_error(make):
    with pytest.raises(ValueError, match="WatchdogConfig"):
        make()


def test_the_open_way_nearest_the_bearing_never_the_way_back():
    """Beams every 10 deg, open (15 m) at 0, 90 and 180 deg, facing east at yaw 0 and
    travelling east: a bearing of 170 deg is the way back (beyond max_turn 100 deg), so
    the open way nearest it that is ahead is north (90 deg)."""
    spec = ScanSpec()
    ranges = np.full(36, 3.0)
    ranges[[0, 9, 18]] = 15.0
    cfg = SteeringConfig()
    assert open_way_bearing(ranges, spec, 0.0, 0.0, np.deg2rad(170.0), cfg) == pytest.approx(np.pi / 2)
    assert open_way_bearing(ranges, spec, 0.0, 0.0, np.deg2rad(-20.0), cfg) == pytest.approx(0.0)
    assert open_way_bearing(np.full(36, 3.0), spec, 0.0, 0.0, 0.0, cfg) is None


def test_along_the_wall_turned_toward_it_when_far_and_the_guard_turns_round_a_robot_going_against_it():
    facade = FacadeConfig(standoff=2.0, gain=np.deg2rad(20.0))
    wall = Wall(direction=-np.pi / 2, distance=3.0)  # south of the robot, 1 m farther than the standoff
    # clockwise (the building on the right): east, turned 20 deg toward the wall
    assert along_wall_bearing(wall, -1, facade) == pytest.approx(np.deg2rad(-20.0))
    # counter-clockwise at the standoff: straight west
    assert np.cos(along_wall_bearing(Wall(-np.pi / 2, 2.0), 1, facade)) == pytest.approx(-1.0)
    np.testing.assert_allclose(facade_guard(np.array([-1.0, 0.0]), 0.0, 2.0), [2.0, 0.0])
    assert facade_guard(np.array([1.0, 0.0]), 0.0, 2.0) is None
