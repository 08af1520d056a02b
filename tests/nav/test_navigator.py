from dataclasses import dataclass

import numpy as np
import pytest

from semnav.maps.plan import Plan, PlanStep
from semnav.nav.method import Observation, Status
from semnav.nav.cursor import CursorConfig, SettleConfig
from semnav.nav.navigator import NavigatorConfig, SemanticNavigator
from semnav.nav.smoothing import SmoothingConfig
from semnav.nav.steering import FacadeConfig, SteeringConfig
from semnav.nav.watchdogs import WatchdogConfig
from semnav.vocabulary import BEHAVIOUR_ID

RAW = SmoothingConfig(window=1)  # every label acted on as read
NO_SETTLE = SettleConfig(duration=0.0, duration_open=0.0)  # brake as soon as the final behaviour is confirmed


def undwelt(**fields) -> CursorConfig:
    """A cursor that confirms a step however soon after the last (min_dwell 0 s)."""
    return CursorConfig(min_dwell=0.0, **fields)


@dataclass
class Pred:
    label: str
    confidence: float = 1.0


class ScriptedClassifier:
    """Returns the next label of a script for every scan (the navigator's only sensor model)."""

    def __init__(self, labels):
        self.labels = list(labels)
        self.k = 0

    def predict(self, scan):
        label = self.labels[min(self.k, len(self.labels) - 1)]
        self.k += 1
        return Pred(label)


class RecordingPolicy:
    def __init__(self, accel=(1.0, 0.0)):
        self.accel = np.asarray(accel)
        self.calls = []

    def act(self, scan, velocity, yaw, current, start, goal, bearing):
        self.calls.append((int(current[0]), int(start[0]), int(goal[0]), float(bearing[0])))
        return self.accel[None].copy()


CROSS = Plan([PlanStep("approach_bridge", "on_bridge", 0.1), PlanStep("on_bridge", "exit_bridge", 0.2),
              PlanStep("exit_bridge", "road", 0.3)])


def navigator(labels, cfg=NavigatorConfig(cursor=undwelt(confirm_steps=2), smoothing=RAW, settle=NO_SETTLE)):
    policies = {"bridge": RecordingPolicy(), "building": RecordingPolicy(), "intersection": RecordingPolicy()}
    nav = SemanticNavigator(ScriptedClassifier(labels), policies, cfg)
    nav.reset(None, CROSS, 0.0)
    return nav, policies


def run(nav, steps, velocity=(1.0, 0.0)):
    states = []
    for t in range(steps):
        states.append(nav.step(np.full(36, 10.0), 0.0, np.asarray(velocity))[1])
    return states


def test_cursor_advances_after_confirmation_and_uses_the_pair():
    labels = ["approach_bridge"] * 3 + ["on_bridge"] * 4 + ["exit_bridge"] * 3
    nav, policies = navigator(labels)
    states = run(nav, 10)
    assert [s.subgoal for s in states] == [0, 0, 0, 0, 1, 1, 1, 1, 2, 2]
    calls = policies["bridge"].calls
    assert calls[0][1:] == (BEHAVIOUR_ID["approach_bridge"], BEHAVIOUR_ID["on_bridge"], 0.1)
    assert calls[-1][1:] == (BEHAVIOUR_ID["exit_bridge"], BEHAVIOUR_ID["road"], 0.3)
    # one flicker into the goal does not advance
    nav, _ = navigator(["approach_bridge", "on_bridge", "approach_bridge", "approach_bridge"])
    assert [s.subgoal for s in run(nav, 4)] == [0, 0, 0, 0]


def test_no_advance_sooner_than_min_dwell_after_the_last():
    """on_bridge is confirmed at step 3 (t = 0.2 s); exit_bridge, read from step 4, may be
    confirmed only once 1 s has passed since then (t >= 1.2 s, step 13), however long it held."""
    cfg = NavigatorConfig(cursor=CursorConfig(min_dwell=1.0, confirm_steps=2), smoothing=RAW, settle=NO_SETTLE)
    nav, _ = navigator(["approach_bridge", "on_bridge", "on_bridge"] + ["exit_bridge"] * 20, cfg)
    subgoals = [s.subgoal for s in run(nav, 20)]
    assert subgoals[:3] == [0, 0, 1]
    assert subgoals.index(2) == 12


def test_final_behaviour_brakes_to_done():
    labels = ["approach_bridge"] + ["on_bridge"] * 2 + ["exit_bridge"] * 2 + ["road"] * 10
    nav, _ = navigator(labels)
    run(nav, 6)
    assert nav.status is Status.RUNNING
    accel, state = nav.step(np.full(36, 10.0), 0.0, np.array([1.0, 0.5]))
    np.testing.assert_allclose(accel, [-2.0, -1.0])  # -stop_gain * v
    nav.step(np.full(36, 10.0), 0.0, np.array([0.01, 0.0]))
    assert nav.status is Status.DONE


def test_unknown_labels_keep_the_last_known_behaviour():
    nav, policies = navigator(["approach_bridge", "unknown", "unknown"])
    run(nav, 3)
    assert all(c[0] == BEHAVIOUR_ID["approach_bridge"] for c in policies["bridge"].calls)


def test_lost_and_stuck_are_failures():
    cfg = NavigatorConfig(cursor=undwelt(), smoothing=RAW, watchdog=WatchdogConfig(lost_time=1.0), settle=NO_SETTLE)
    nav, _ = navigator(["along_building"] * 30, cfg)
    states = run(nav, 15)
    assert states[-1].status is Status.FAILED and "lost" in states[-1].reason
    cfg = NavigatorConfig(cursor=undwelt(), smoothing=RAW, watchdog=WatchdogConfig(stuck_time=1.0), settle=NO_SETTLE)
    nav, _ = navigator(["approach_bridge"] * 30, cfg)
    states = run(nav, 15, velocity=(0.0, 0.0))
    assert states[-1].status is Status.FAILED and "stuck" in states[-1].reason


def test_method_interface_never_needs_the_pose():
    nav, _ = navigator(["approach_bridge"] * 5)
    obs = Observation(np.full(36, 5.0), np.array([0.5, 0.0]), 0.0, 0.0, pose=None)
    accel = nav.act(obs)
    assert accel.shape == (2,) and not nav.uses_true_pose


def test_step_before_reset_is_an_error():
    nav = SemanticNavigator(ScriptedClassifier(["road"]), {}, NavigatorConfig())
    with pytest.raises(RuntimeError, match="reset"):
        nav.step(np.zeros(36), 0.0, np.zeros(2))


class BatchClassifier:
    """Labels a scan by its first range, for batch-vs-single agreement."""

    NAMES = ["approach_bridge", "on_bridge", "exit_bridge", "road"]

    def predict(self, scans):
        if np.ndim(scans) == 1:  # one scan: scalars, as BehaviorClassifier returns
            return Pred(self.NAMES[int(scans[0]) % 4])
        labels = np.array([self.NAMES[int(s[0]) % 4] for s in scans], dtype=object)
        return type("P", (), {"label": labels, "confidence": np.ones(len(labels))})()


class LinearPolicy:
    def act(self, scan, velocity, yaw, current, start, goal, bearing):
        return np.stack([scan[:, 1] * 0.1 + goal, velocity[:, 0] - current * 0.01 + bearing], axis=1)


def test_act_batch_equals_act_one_by_one():
    rng = np.random.default_rng(0)
    policies = {"bridge": LinearPolicy(), "building": LinearPolicy(), "intersection": LinearPolicy()}
    cfg = NavigatorConfig(cursor=undwelt(confirm_steps=1), smoothing=SmoothingConfig(window=2),
                          settle=SettleConfig(duration=0.5))
    batch = [SemanticNavigator(BatchClassifier(), policies, cfg) for _ in range(5)]
    single = [SemanticNavigator(BatchClassifier(), policies, cfg) for _ in range(5)]
    for nav in batch + single:
        nav.reset(None, CROSS, 0.0)
    for _ in range(20):
        obs = [Observation(np.concatenate([[rng.integers(0, 4)], rng.uniform(0, 15, 35)]),
                           rng.uniform(-1, 1, 2), float(rng.uniform(-3, 3)), 0.0) for _ in range(5)]
        got = SemanticNavigator.act_batch(batch, obs)
        want = np.stack([nav.act(o) for nav, o in zip(single, obs)])
        np.testing.assert_allclose(got, want)
        assert [n.status for n in batch] == [n.status for n in single]


def test_final_behaviour_settles_before_braking():
    cfg = NavigatorConfig(cursor=undwelt(confirm_steps=1), smoothing=RAW,
                          settle=SettleConfig(duration=9.0, duration_open=0.5))
    nav, policies = navigator(["approach_bridge", "on_bridge", "exit_bridge"] + ["road"] * 20, cfg)
    run(nav, 4)  # the fourth step confirms road
    before = len(policies["bridge"].calls)
    run(nav, 5)  # 0.5 s of settling: still driving the last pair's policy
    assert len(policies["bridge"].calls) == before + 5
    accel, _ = nav.step(np.full(36, 10.0), 0.0, np.array([1.0, 0.0]))
    np.testing.assert_allclose(accel, [-2.0, 0.0])


def test_a_missed_short_region_is_skipped_but_not_a_repeated_start():
    nav, _ = navigator(["approach_bridge"] * 2 + ["exit_bridge"] * 3)  # on_bridge is not skippable
    assert [st.subgoal for st in run(nav, 5)][-1] == 0
    skip = NavigatorConfig(cursor=undwelt(confirm_steps=2, skippable=("on_bridge",)), smoothing=RAW, settle=NO_SETTLE)
    nav, _ = navigator(["approach_bridge"] * 2 + ["exit_bridge"] * 3, skip)
    assert [st.subgoal for st in run(nav, 5)][-1] == 2
    plan = Plan([PlanStep("past_building", "along_building", 0.0), PlanStep("along_building", "around_building", 0.0),
                 PlanStep("around_building", "along_building", 0.0)])
    nav = SemanticNavigator(ScriptedClassifier(["past_building"] + ["along_building"] * 8),
                            {"building": RecordingPolicy()},
                            NavigatorConfig(cursor=undwelt(confirm_steps=2), smoothing=RAW,
                                            settle=SettleConfig(duration=0.0)))
    nav.reset(None, plan, 0.0)
    assert [st.subgoal for st in run(nav, 9)][-1] == 1  # along is step 1's start: no jump to step 3


def test_settling_stops_when_the_next_landmark_is_seen():
    # one step confirms, one step beyond ends settling
    cfg = NavigatorConfig(cursor=undwelt(confirm_steps=1), smoothing=RAW,
                          settle=SettleConfig(duration_open=5.0, beyond_steps=1))
    nav, policies = navigator(["approach_bridge", "on_bridge", "exit_bridge", "road", "exit_bridge", "road",
                               "approach_bridge", "exit_intersection", "road", "enter_intersection", "road",
                               "road"], cfg)
    # A flicker back to exit_bridge, the bridge's own approach (its exit road read the other
    # way) and an exit_intersection (which cannot follow road) do not end settling ...
    run(nav, 9)
    calls = len(policies["bridge"].calls)
    assert calls == 9
    run(nav, 3)  # ... the next landmark's entry does, for good
    assert len(policies["bridge"].calls) == calls


def test_an_entry_read_while_travelling_away_from_its_bearing_does_not_count():
    """The plan enters an intersection heading south (bearing -90 deg). An arm read while
    the robot drives west (a road bend that looks like a junction) is not the arm; the
    same reading once the robot travels south is."""
    plan = Plan([PlanStep("road", "enter_intersection", -np.pi / 2),
                 PlanStep("enter_intersection", "in_intersection", -np.pi / 2)])
    cfg = NavigatorConfig(cursor=undwelt(confirm_steps=2), smoothing=SmoothingConfig(window=1, travel_time=0.1))
    nav = SemanticNavigator(ScriptedClassifier(["road"] * 3 + ["enter_intersection"] * 20),
                            {"intersection": RecordingPolicy()}, cfg)
    nav.reset(None, plan, 0.0)
    assert [s.subgoal for s in run(nav, 6, velocity=(0.0, 0.0))][-1] == 0  # no travel, no direction
    west = [s.subgoal for s in run(nav, 10, velocity=(-1.0, 0.0))]
    assert west[-1] == 0
    south_west = [s.subgoal for s in run(nav, 3, velocity=(-0.6, -1.0))]  # 31 deg off the bearing
    assert south_west[-1] == 1
    ungated = NavigatorConfig(cursor=undwelt(confirm_steps=2, heading_tolerance=None), smoothing=RAW)
    nav = SemanticNavigator(ScriptedClassifier(["road"] * 3 + ["enter_intersection"] * 20),
                            {"intersection": RecordingPolicy()}, ungated)
    nav.reset(None, plan, 0.0)
    assert [s.subgoal for s in run(nav, 10, velocity=(-1.0, 0.0))][-1] == 1


def test_a_short_read_of_the_next_landmark_does_not_end_settling():
    """An approach_bridge read for 2 steps in an intersection's exit road (a false reading
    there) does not stop the robot short of the road; 3 steps do, with settle_exit_steps 3."""
    cfg = NavigatorConfig(cursor=undwelt(confirm_steps=1), smoothing=RAW,
                          settle=SettleConfig(duration_open=5.0, beyond_steps=3))
    nav, policies = navigator(["approach_bridge", "on_bridge", "exit_bridge", "road"] + ["enter_intersection"] * 2
                              + ["road"] * 3 + ["enter_intersection"] * 3 + ["road"] * 3, cfg)
    run(nav, 9)
    assert len(policies["bridge"].calls) == 9
    run(nav, 6)
    assert len(policies["bridge"].calls) == 11  # the third step beyond ends it


def _corridor_scan(open_world_deg, yaw, long=15.0, short=3.0):
    """A 36-beam scan that reads `long` along the given world directions (+-10 deg) and
    `short` elsewhere: fenced road arms seen from inside."""
    beams = np.rad2deg(yaw) + np.arange(36) * 10.0
    scan = np.full(36, short)
    for d in open_world_deg:
        scan[np.abs((beams - d + 180.0) % 360.0 - 180.0) <= 10.0 + 1e-9] = long
    return scan


def test_on_a_road_the_policy_follows_the_open_road_nearest_the_bearing_never_back():
    """Heading west along a fenced road whose next junction lies south-south-east (the
    bearing joins centroids across a bend): the policy is steered along the road ahead,
    the open beam nearest the bearing (190 deg), not back east, which is nearer; once the
    bend opens south it is steered south. Steps that do not start on a road keep the
    plan's bearing."""
    south = np.deg2rad(-85.0)
    plan = Plan([PlanStep("road", "enter_intersection", south),
                 PlanStep("enter_intersection", "in_intersection", south)])
    policy = RecordingPolicy()
    nav = SemanticNavigator(ScriptedClassifier(["road"]), {"intersection": policy},
                            NavigatorConfig(smoothing=SmoothingConfig(travel_time=0.1)))
    nav.reset(None, plan, 0.0)
    west, yaw = np.array([-1.0, 0.0]), np.pi
    for _ in range(5):
        nav.step(_corridor_scan([0.0, 180.0], yaw), yaw, west)
    assert np.isclose(np.angle(np.exp(1j * (policy.calls[-1][3] - np.deg2rad(190.0)))), 0.0)
    nav.step(_corridor_scan([0.0, 180.0, 270.0], yaw), yaw, west)
    assert np.isclose(policy.calls[-1][3], -np.pi / 2)
    nav.step(_corridor_scan([0.0], yaw), yaw, west)  # only the way back is open
    assert np.isclose(policy.calls[-1][3], south)

    off = SemanticNavigator(ScriptedClassifier(["road"]), {"intersection": policy},
                            NavigatorConfig(smoothing=SmoothingConfig(travel_time=0.1),
                                            steering=SteeringConfig(open_way=False)))
    off.reset(None, plan, 0.0)
    for _ in range(5):
        off.step(_corridor_scan([0.0, 180.0], yaw), yaw, west)
    assert np.isclose(policy.calls[-1][3], south)

    nav, policies = navigator(["approach_bridge"], NavigatorConfig(smoothing=SmoothingConfig(travel_time=0.1)))
    for _ in range(5):
        nav.step(_corridor_scan([0.0, 180.0], yaw), yaw, west)
    assert np.isclose(policies["bridge"].calls[-1][3], CROSS.steps[0].bearing)


def test_a_crossing_that_never_showed_three_arms_was_a_bend_and_is_undone():
    """A road bend read as enter / in / exit intersection shows two open directions
    throughout (the legs); the plan cursor goes back to the step that enters the junction.
    The same readings at a T junction, whose core shows three arms, complete the crossing."""
    plan = Plan([PlanStep("road", "enter_intersection", 0.0), PlanStep("enter_intersection", "in_intersection", 0.0),
                 PlanStep("in_intersection", "exit_intersection", 0.0), PlanStep("exit_intersection", "road", 0.0)])
    crossing = ["road"] * 3 + ["enter_intersection"] * 3 + ["in_intersection"] * 3 + ["exit_intersection"] * 3
    cfg = NavigatorConfig(cursor=undwelt(confirm_steps=2, heading_tolerance=None), smoothing=RAW,
                          steering=SteeringConfig(open_way=False))

    def cross(open_world_deg):
        nav = SemanticNavigator(ScriptedClassifier(crossing + ["road"]), {"intersection": RecordingPolicy()}, cfg)
        nav.reset(None, plan, 0.0)
        scan = _corridor_scan(open_world_deg, 0.0, long=15.0)
        return [nav.step(scan, 0.0, np.array([1.0, 0.0]))[1].subgoal for _ in crossing]

    bend = cross([180.0, 90.0])
    assert max(bend) == 2 and bend[-1] == 0
    junction = cross([180.0, 90.0, 0.0])
    assert junction[-1] == 3
    off = SemanticNavigator(ScriptedClassifier(crossing), {"intersection": RecordingPolicy()},
                            NavigatorConfig(cursor=undwelt(confirm_steps=2, heading_tolerance=None, junction_arms=0),
                                            smoothing=RAW, steering=SteeringConfig(open_way=False)))
    off.reset(None, plan, 0.0)
    assert [off.step(_corridor_scan([180.0, 90.0], 0.0), 0.0, np.array([1.0, 0.0]))[1].subgoal
            for _ in crossing][-1] == 3


def test_open_directions_counts_circular_runs_of_at_least_two_beams():
    from semnav.nav.geometry import open_directions

    def mask(text):
        return np.array([c == "#" for c in text])

    assert open_directions(mask(".##.....###.....####.")) == 3
    assert open_directions(mask("#.....###.....###..#")) == 3  # the last beam joins the first
    assert open_directions(mask(".##.....#.....##.")) == 2  # a one-beam glimpse is no arm
    assert open_directions(mask("#" * 36)) == 1 and open_directions(mask("." * 36)) == 0


@pytest.mark.parametrize("wall_y", [3.0, -3.0])
@pytest.mark.parametrize("yaw_deg", [0.0, 20.0, -20.0])
def test_past_facade_middle_on_a_known_wall(wall_y, yaw_deg):
    """A 10 m wall 3 m to the side: not past its middle before x = 5, past it from 5.5 m
    whatever the robot's heading or side, and not any more within 3 m of the wall's end
    (the end of a facade is no place to stop). No wall, no middle."""
    from semnav.nav.geometry import past_facade_middle
    from semnav.sensors.raycast import reference_scan
    from semnav.sensors.scan import ScanSpec

    spec, wall = ScanSpec(), np.array([[0.0, wall_y, 10.0, wall_y]])
    xs = np.array([1.0, 3.0, 4.5, 5.5, 6.0, 8.0, 9.0])
    scans = reference_scan(wall, np.column_stack([xs, np.zeros_like(xs)]), np.full(len(xs), np.deg2rad(yaw_deg)), spec)
    assert [past_facade_middle(s, spec) for s in scans] == [False, False, False, True, True, False, False]
    assert not past_facade_middle(np.full(36, spec.range_max), spec)


def test_settling_along_a_final_facade_ends_at_its_middle():
    """The final along_building is confirmed at a facade's start; with 9 s of settling the
    robot is stopped once the scan shows it level with the wall's middle, not 9 s later."""
    from semnav.sensors.raycast import reference_scan
    from semnav.sensors.scan import ScanSpec

    plan = Plan([PlanStep("around_building", "along_building", 0.0)])
    wall = np.array([[0.0, 3.0, 10.0, 3.0]])
    xs = np.arange(0.5, 9.0, 0.5)
    scans = reference_scan(wall, np.column_stack([xs, np.zeros_like(xs)]), np.zeros(len(xs)), ScanSpec())
    for middle, driven in ((True, 10), (False, len(xs))):
        policy = RecordingPolicy()
        nav = SemanticNavigator(ScriptedClassifier(["along_building"]), {"building": policy},
                                NavigatorConfig(cursor=undwelt(confirm_steps=1), smoothing=RAW,
                                                settle=SettleConfig(duration=9.0), facade=FacadeConfig(middle=middle),
                                                steering=SteeringConfig(open_way=False)))
        nav.reset(None, plan, 0.0)
        for scan in scans:
            nav.step(scan, 0.0, np.array([2.0, 0.0]))
        assert len(policy.calls) == driven  # x = 0.5 .. 5.0 driven, stopped from x = 5.5


def test_in_a_junction_core_the_policy_is_steered_down_the_open_arm_nearest_the_bearing():
    """Crossing a four-way core eastwards with the exit's bearing 20 deg (a rotated map
    puts it between the east and north arms): the policy is handed the open beam nearest
    it (10 deg, the east arm's edge); without in_intersection among the steered steps it
    gets the plan's 20 deg."""
    plan = Plan([PlanStep("in_intersection", "exit_intersection", np.deg2rad(20.0)),
                 PlanStep("exit_intersection", "road", np.deg2rad(20.0))])
    scan = _corridor_scan([0.0, 90.0, 180.0, 270.0], 0.0)
    for steer_from, expected in ((("road", "in_intersection"), 10.0), (("road",), 20.0)):
        policy = RecordingPolicy()
        nav = SemanticNavigator(ScriptedClassifier(["in_intersection"]), {"intersection": policy},
                                NavigatorConfig(smoothing=SmoothingConfig(travel_time=0.1),
                                                steering=SteeringConfig(steer_from=steer_from)))
        nav.reset(None, plan, 0.0)
        for _ in range(5):
            nav.step(scan, 0.0, np.array([1.0, 0.0]))
        assert np.isclose(policy.calls[-1][3], np.deg2rad(expected))


def test_a_final_road_never_named_ends_after_beyond_time_read_beyond_it():
    """The classifier reads the final road as the next junction's arm all the way: after
    1 s of that on the final step (beyond_time) the plan is done and the robot brakes;
    with the rule off it keeps driving the last pair's policy."""
    labels = ["approach_bridge", "on_bridge", "exit_bridge"] + ["enter_intersection"] * 40
    for rule_on in (True, False):
        cfg = NavigatorConfig(cursor=undwelt(confirm_steps=1, beyond_time=1.0 if rule_on else None), smoothing=RAW,
                              settle=SettleConfig(duration_open=1.0, beyond_steps=100))
        nav, policies = navigator(labels, cfg)
        states = run(nav, 3 + 9)
        assert states[-1].subgoal == 2 and len(policies["bridge"].calls) == 12
        states = run(nav, 30, velocity=(0.0, 0.0))
        if rule_on:
            assert len(policies["bridge"].calls) == 12 and states[-1].status is Status.DONE
        else:
            assert len(policies["bridge"].calls) == 42 and states[-1].status is Status.RUNNING


@pytest.mark.parametrize("facade_steps, return_dwell, expected", [(5, 2.0, 1), (25, 2.0, 2), (5, 0.0, 2)])
def test_a_corner_seen_again_right_after_rounding_it_is_not_the_next_corner(facade_steps, return_dwell, expected):
    """The robot reaches the plan's first facade round a corner (past -> around -> along).
    A reading of around_building 0.5 s into the facade is that corner again, and with
    return_dwell 2 s does not complete the plan's "along -> around" step; after 2.5 s
    along the facade it is the next corner and does."""
    plan = Plan([PlanStep("past_building", "along_building", 0.0), PlanStep("along_building", "around_building", 0.0),
                 PlanStep("around_building", "along_building", 0.0)])
    labels = (["past_building"] * 3 + ["around_building"] * 5 + ["along_building"] * facade_steps
              + ["around_building"] * 10)
    cfg = NavigatorConfig(cursor=undwelt(confirm_steps=2, return_dwell=return_dwell, heading_tolerance=None),
                          smoothing=RAW)
    nav = SemanticNavigator(ScriptedClassifier(labels), {"building": RecordingPolicy()}, cfg)
    nav.reset(None, plan, 0.0)
    assert run(nav, len(labels))[-1].subgoal == expected
