"""The plan cursor alone: synthetic label sequences against hand-worked phases, positions
and transitions (semnav.nav.cursor). A control period of 0.25 s keeps every time exact in
binary, so the answers below sit on no rounding boundary."""

from __future__ import annotations

import numpy as np
import pytest

from semnav.errors import ConfigError
from semnav.maps.plan import Plan, PlanStep
from semnav.nav.cursor import (CursorConfig, Phase, PlanCursor, SettleConfig, Transition, beyond_final, bend_entry,
                               heading_agrees, reached_step, returned_too_soon)
from semnav.nav.geometry import Wall
from semnav.nav.navigator import NavigatorConfig
from semnav.nav.smoothing import SmoothingConfig, TravelAverage
from semnav.nav.steering import FacadeConfig, SteeringConfig
from semnav.nav.watchdogs import WatchdogConfig
from semnav.sensors.scan import ScanSpec

DT = 0.25  # s
SPEC = ScanSpec()
OPEN = np.full(36, SPEC.range_max)  # nothing in sight
BRIDGE = Plan([PlanStep("approach_bridge", "on_bridge", 0.0), PlanStep("on_bridge", "exit_bridge", 0.0),
               PlanStep("exit_bridge", "road", 0.0)])
FAST = CursorConfig(min_dwell=0.0, confirm_steps=2, heading_tolerance=None)  # two readings confirm, any time


class Drive:
    """Steps a cursor through labels as the navigator does, at DT, moving east at `speed`."""

    def __init__(self, plan: Plan, cursor: CursorConfig = FAST, settle: SettleConfig = SettleConfig(),
                 facade: FacadeConfig = FacadeConfig()):
        self.cursor = PlanCursor(plan, SPEC, cursor, settle, facade, DT)
        self.travel = TravelAverage(DT, DT)  # follows the velocity at once
        self.t = 0.0

    def __call__(self, labels, speed: float = 1.0, ranges: np.ndarray = OPEN, wall: Wall | None = None):
        """(phase, position, transitions) after each label."""
        out = []
        for label in labels:
            if self.cursor.phase is Phase.FOLLOW:
                self.travel.update(np.array([speed, 0.0]))
            _, taken = self.cursor.step(self.t, label, ranges, wall, self.travel, speed)
            out.append((self.cursor.phase, self.cursor.position, taken))
            self.t += DT
        return out


def test_the_final_behaviour_confirmed_settles_then_brakes_then_is_done_below_done_speed():
    """Road is confirmed at its second reading (t = 1.5 s); 1 s of settling into road ends
    at t = 2.5 s, not a step sooner; braking ends only below done_speed."""
    drive = Drive(BRIDGE, settle=SettleConfig(duration=9.0, duration_open=1.0, done_speed=0.05))
    labels = ["approach_bridge", "on_bridge", "on_bridge", "exit_bridge", "exit_bridge", "road", "road"]
    got = drive(labels)
    assert [p for _, p, _ in got] == [0, 0, 1, 1, 2, 2, 3]
    assert got[-1][0] is Phase.SETTLE and got[-1][2] == [Transition.ADVANCE]
    settling = drive(["road"] * 3)  # t = 1.5 .. 2.0: 0.25 .. 0.75 s settled
    assert [phase for phase, _, _ in settling] == [Phase.SETTLE] * 3
    assert drive(["road"])[0] == (Phase.BRAKE, 3, [Transition.SETTLE_END])
    assert drive(["road"] * 5, speed=0.06)[-1][0] is Phase.BRAKE  # still moving
    assert drive(["road"], speed=0.04)[0] == (Phase.DONE, 3, [Transition.STOPPED])
    assert drive.cursor.reason == "reached road" and drive.cursor.fail("late") is None


def test_settling_into_a_landmark_takes_its_own_duration():
    plan = Plan([PlanStep("road", "approach_bridge", 0.0)])
    drive = Drive(plan, settle=SettleConfig(duration=0.5, duration_open=9.0))
    phases = [phase for phase, _, _ in drive(["approach_bridge"] * 5)]
    assert phases == [Phase.FOLLOW, Phase.SETTLE, Phase.SETTLE, Phase.BRAKE, Phase.BRAKE]


def test_a_flicker_shorter_than_confirm_steps_does_not_advance():
    drive = Drive(BRIDGE, CursorConfig(min_dwell=0.0, confirm_steps=3, heading_tolerance=None))
    got = drive(["approach_bridge", "on_bridge", "on_bridge", "approach_bridge", "on_bridge", "on_bridge"])
    assert [p for _, p, _ in got] == [0] * 6
    assert drive(["on_bridge"])[0][1:] == (1, [Transition.ADVANCE])


def test_no_step_is_confirmed_sooner_than_min_dwell_after_the_last():
    """on_bridge is confirmed at t = 0.25 s (the first step needs no dwell); exit_bridge,
    read from t = 0.5 s, counts only from t = 0.25 + 2 = 2.25 s (step 9)."""
    drive = Drive(BRIDGE, CursorConfig(min_dwell=2.0, confirm_steps=2, heading_tolerance=None))
    got = drive(["on_bridge"] * 2 + ["exit_bridge"] * 10)
    positions = [p for _, p, _ in got]
    assert positions[:2] == [0, 1] and positions.index(2) == 9


def test_a_missed_road_is_skipped_but_no_other_region():
    plan = Plan([PlanStep("exit_bridge", "road", 0.0), PlanStep("road", "approach_bridge", 0.0),
                 PlanStep("approach_bridge", "on_bridge", 0.0)])
    got = Drive(plan)(["exit_bridge", "approach_bridge", "approach_bridge"])
    assert got[-1][1:] == (2, [Transition.SKIP])
    assert reached_step(plan.steps, 0, "on_bridge", FAST) is None  # approach_bridge is no road
    assert reached_step(plan.steps, 0, "approach_bridge", CursorConfig(skip_ahead=0)) is None


def _corridors(open_world_deg):
    """A scan, facing east, that sees no return along the given directions (+-10 deg)."""
    beams = np.arange(36) * 10.0
    scan = np.full(36, 3.0)
    for d in open_world_deg:
        scan[np.abs((beams - d + 180.0) % 360.0 - 180.0) <= 10.0 + 1e-9] = SPEC.range_max
    return scan


@pytest.mark.parametrize("arms, expected", [([180.0, 90.0], (0, Transition.UNDO_BEND)),
                                            ([180.0, 90.0, 0.0], (3, Transition.ADVANCE))])
def test_a_crossing_with_fewer_than_junction_arms_open_directions_is_undone(arms, expected):
    """A road bend read as enter / in / exit intersection shows its two legs: the cursor
    goes back to the step entering the junction. A T junction's three arms complete it."""
    plan = Plan([PlanStep("road", "enter_intersection", 0.0), PlanStep("enter_intersection", "in_intersection", 0.0),
                 PlanStep("in_intersection", "exit_intersection", 0.0), PlanStep("exit_intersection", "road", 0.0)])
    drive = Drive(plan)
    got = drive(["enter_intersection"] * 2 + ["in_intersection"] * 2 + ["exit_intersection"] * 2,
                ranges=_corridors(arms))
    assert got[-1][1:] == (expected[0], [expected[1]])
    assert drive.cursor.arms == 0  # counted afresh on the next crossing


def test_bend_entry_needs_junction_arms_and_an_entry():
    plan = Plan([PlanStep("in_intersection", "exit_intersection", 0.0)])
    assert bend_entry(plan.steps, 0, 2, CursorConfig()) is None  # no entry in the plan to go back to
    steps = [PlanStep("road", "enter_intersection", 0.0), *plan.steps]
    assert bend_entry(steps, 1, 2, CursorConfig()) == 0
    assert bend_entry(steps, 1, 3, CursorConfig()) is None
    assert bend_entry(steps, 1, 0, CursorConfig(junction_arms=0)) is None


def test_the_final_region_passed_unnamed_ends_the_plan_after_beyond_time():
    """On the final step (exit_bridge -> road) the classifier reads the next junction's arm
    all the way: 1 s of it (4 steps) and the robot brakes; without the rule it follows on."""
    labels = ["exit_bridge"] * 2 + ["enter_intersection"] * 4
    plan = Plan(BRIDGE.steps[1:])
    got = Drive(plan, CursorConfig(min_dwell=0.0, confirm_steps=2, beyond_time=1.0))(labels)
    assert [p for _, p, _ in got] == [0, 1, 1, 1, 1, 2]
    assert got[-1][0] is Phase.BRAKE and got[-1][2] == [Transition.PASSED_FINAL_UNNAMED]
    got = Drive(plan, CursorConfig(min_dwell=0.0, confirm_steps=2, beyond_time=None))(labels)
    assert got[-1][:2] == (Phase.FOLLOW, 1)


def test_beyond_final_is_the_next_landmarks_entry():
    final = PlanStep("exit_bridge", "road", 0.0)
    assert beyond_final(final, "enter_intersection")  # the next junction's arm
    assert not beyond_final(final, "approach_bridge")  # the bridge's own approach, seen from its exit road
    assert not beyond_final(final, "exit_bridge")  # the final step's start


def test_heading_gate_needs_travel_within_tolerance_of_the_bearing():
    step = PlanStep("road", "enter_intersection", -np.pi / 2)
    config = CursorConfig(heading_tolerance=np.deg2rad(60.0), heading_min_speed=0.15)
    travel = TravelAverage(0.1, 0.1)
    assert not heading_agrees(step, travel, config)  # not moving: no direction yet
    travel.update(np.array([-1.0, 0.0]))
    assert not heading_agrees(step, travel, config)  # west, 90 deg off
    travel.update(np.array([-0.6, -1.0]))
    assert heading_agrees(step, travel, config)  # 31 deg off
    assert heading_agrees(PlanStep("road", "approach_bridge", 0.0), TravelAverage(1.0, 0.1),
                          CursorConfig(heading_gated=("enter_intersection",)))  # not gated


def test_a_corner_read_again_right_after_rounding_it_is_that_corner():
    runs = [(0.0, "around_building"), (1.0, "along_building"), (1.5, "around_building")]
    assert returned_too_soon(runs, "around_building", CursorConfig(return_dwell=2.0))
    assert not returned_too_soon(runs, "around_building", CursorConfig(return_dwell=0.5))
    assert not returned_too_soon(runs, "around_building", CursorConfig(return_dwell=0.0))
    assert not returned_too_soon(runs, "along_building", CursorConfig(return_gated=("along_building",)))


# A building rounded anticlockwise: east along its south facade, round the south-east corner,
# north along the east facade (tests/nav/test_facade.py draws it on a map).
ROUND = Plan([PlanStep("road", "open_space", -np.pi / 2), PlanStep("open_space", "past_building", np.pi / 2),
              PlanStep("past_building", "along_building", np.pi / 2),
              PlanStep("along_building", "around_building", 0.0),
              PlanStep("around_building", "along_building", np.pi / 2)])
ON_EAST_FACADE = Wall(direction=np.pi, distance=2.0)  # the building to the west: the way along it is north


def _met_at_the_corner(facade: FacadeConfig) -> Drive:
    drive = Drive(ROUND, CursorConfig(min_dwell=0.0, confirm_steps=1, heading_tolerance=None), facade=facade)
    drive.cursor.position = 2  # past -> along: the robot reaches the building on its east facade
    assert drive(["along_building"], wall=ON_EAST_FACADE)[0][1:] == (2, [Transition.BACKTRACK])
    assert drive.cursor.facade_sense(0.0) == -1  # going back round the corner, clockwise
    return drive


def test_a_robot_met_at_the_corner_goes_back_then_on_from_where_it_is():
    drive = _met_at_the_corner(FacadeConfig(backtrack_time=1.0))
    drive(["around_building"] * 4)  # t = 0.25 .. 1.0 s: back round the corner, not found
    got = drive(["along_building"], wall=ON_EAST_FACADE)  # the east facade again, after 1.25 s
    assert got[0][1:] == (5, [Transition.FACADE_BEYOND_CORNER]) and got[0][0] is Phase.SETTLE
    assert drive.cursor.back_since is None
    assert drive.cursor.facade_ref == pytest.approx(0.0)  # the first facade ran east


def test_a_timed_out_backtrack_steers_the_plan_sense_again():
    """Backtracking for up to 1 s: a robot that has not found the first facade by then
    goes on in the plan's sense, also while it reads no facade (the sense was kept
    reversed until the next confirmed step)."""
    drive = _met_at_the_corner(FacadeConfig(backtrack_time=1.0))
    drive(["around_building"] * 4)  # t = 0.25 .. 1.0 s: back round the corner, not found
    assert drive.cursor.facade_sense(0.75) == -1
    assert drive.cursor.position == 2 and drive.cursor.facade_sense(1.0) == 1  # 1 s since the backtrack began


def test_a_quarter_turn_round_puts_the_corner_behind_and_more_stops_the_robot():
    drive = Drive(ROUND, CursorConfig(min_dwell=99.0), facade=FacadeConfig())
    drive.cursor.position, drive.cursor.facade_ref = 3, 0.0  # the first facade ran east
    assert drive(["around_building"], wall=ON_EAST_FACADE)[0][1:] == (4, [Transition.CORNER_BEHIND])
    assert drive(["along_building"], wall=ON_EAST_FACADE)[0] == (Phase.SETTLE, 5, [Transition.FINAL_FACADE])
    beyond = Wall(direction=np.deg2rad(250.0), distance=2.0)  # the way along it: 160 deg round, a second corner
    assert drive(["along_building"], wall=beyond)[0] == (Phase.BRAKE, 5, [Transition.ROUNDED_TOO_FAR])


def test_fail_ends_any_running_phase_once():
    drive = Drive(BRIDGE)
    assert drive.cursor.fail("stuck") is Transition.FAIL and drive.cursor.phase is Phase.FAILED
    assert drive.cursor.fail("lost") is None and drive.cursor.reason == "stuck"
    assert drive(["on_bridge"] * 3)[-1][:2] == (Phase.FAILED, 0)  # a failed cursor moves no more


@pytest.mark.parametrize("make", [
    lambda: CursorConfig(confirm_steps=0), lambda: CursorConfig(min_dwell=-1.0),
    lambda: CursorConfig(skippable=("roads",)), lambda: CursorConfig(heading_tolerance=0.0),
    lambda: CursorConfig(beyond_time=0.0), lambda: CursorConfig(junction_arms=-1),
    lambda: SettleConfig(duration=-1.0), lambda: SettleConfig(done_speed=0.0), lambda: SettleConfig(beyond_steps=0),
    lambda: SmoothingConfig(window=0), lambda: SmoothingConfig(method="median"),
    lambda: SmoothingConfig(travel_time=0.0),
    lambda: SteeringConfig(steer_from=("bridge",)), lambda: SteeringConfig(open_range=0.0),
    lambda: FacadeConfig(backtrack_time=0.0), lambda: FacadeConfig(rounded_corner=3.0),
    lambda: FacadeConfig(wall_range=-1.0), lambda: WatchdogConfig(stuck_time=0.0),
    lambda: NavigatorConfig(fallback_landmark="bridges"), lambda: NavigatorConfig(stop_gain=0.0),
])
def test_a_bad_config_value_is_a_value_error_that_names_it(make):
    with pytest.raises(ConfigError) as error:
        make()
    assert isinstance(error.value, ValueError) and "Config" in str(error.value)
