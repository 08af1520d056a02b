"""The ROS 2 node without ROS (issue 18): its pure parts (parameters, QoS, mount, odometry
matching, command modes on known inputs, bounds) and a stand-in rclpy (tests/ros2_fakes.py)
that replays a recorded bag of LaserScan and Odometry messages through the node."""

import math
from types import SimpleNamespace as NS

import numpy as np
import pytest

import ros2_fakes
from semnav.errors import ConfigError, SemnavError
from semnav.io.ros2_node import (COMMAND_MODES, STATUS, Command, Mount, NavigatorLoop, NodeParams, OdometryBuffer,
                                 ScanConverter, behaviour_of, command, execute_plan_goal, make_navigator,
                                 qos_settings, state_fields)
from semnav.sensors.scan import ScanSpec


def stamp(t: float):
    sec = int(math.floor(t))
    return NS(sec=sec, nanosec=int(round((t - sec) * 1e9)))


def header(t: float, frame: str = "base_link"):
    return NS(stamp=stamp(t), frame_id=frame)


def odom_msg(t: float, yaw: float, v_body=(1.0, 0.0), x=0.0, y=0.0):
    q = NS(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    return NS(header=header(t, "odom"), pose=NS(pose=NS(position=NS(x=x, y=y, z=0.0), orientation=q)),
              twist=NS(twist=NS(linear=NS(x=v_body[0], y=v_body[1], z=0.0))))


def laserscan_msg(t: float = 0.0, ranges=None, frame="base_link"):
    ranges = [4.0] * 360 if ranges is None else list(ranges)
    return NS(header=header(t, frame), angle_min=-math.pi, angle_increment=2 * math.pi / len(ranges),
              range_min=0.1, range_max=30.0, ranges=ranges)


class FakeNavigator:
    """Records its calls; returns `accel` and a state."""

    def __init__(self, state=None, accel=(0.0, 1.0)) -> None:
        self.calls, self.resets = [], []
        self.state = state or {"behaviour": "on_bridge", "confidence": 0.8, "subgoal": 0, "status": "running"}
        self.accel = np.array(accel, dtype=float)

    def reset(self, overhead_map, plan, start_yaw=0.0):
        self.resets.append(plan)

    def step(self, scan, yaw, velocity):
        self.calls.append((np.array(scan), yaw, np.array(velocity)))
        return self.accel, self.state


class TwoStepPlan:
    def __len__(self):
        return 2


# --- parameters and QoS ----------------------------------------------------------------

def test_parameters_coerce_and_validate():
    p = NodeParams.from_parameters({"dt": 1, "input_type": "pointcloud2", "speed_max": "1.5", "use_tf": "false"})
    assert p.dt == 1.0 and isinstance(p.dt, float) and p.speed_max == 1.5 and p.use_tf is False
    with pytest.raises(ConfigError, match="unknown semnav node parameters"):
        NodeParams.from_parameters({"speed": 1.0})
    with pytest.raises(ConfigError, match="is not a float"):
        NodeParams.from_parameters({"dt": "fast"})
    with pytest.raises(ConfigError, match="is not a bool"):
        NodeParams.from_parameters({"use_tf": 3})
    for bad in ({"input_type": "radar"}, {"command_mode": "joy"}, {"scan_qos": "fast"}, {"dt": 0.0},
                {"turn_gain": -1.0}, {"speed_max": math.inf}, {"steering_max": 2.0}, {"qos_depth": 0},
                {"min_height": 2.0, "max_height": 1.0}, {"reverse_speed_max": math.nan}):
        with pytest.raises(ConfigError):
            NodeParams(**bad)


def test_sensor_data_qos_is_best_effort_by_default():
    p = NodeParams()
    assert qos_settings(p.scan_qos, p.qos_depth) == {"reliability": "best_effort", "durability": "volatile",
                                                     "history": "keep_last", "depth": 5}
    assert qos_settings("reliable", 3)["reliability"] == "reliable"
    with pytest.raises(ConfigError):
        qos_settings("fast", 3)


# --- command modes on known inputs ---------------------------------------------------------

DIFF = NodeParams(command_mode="diff_drive", dt=0.1, speed_max=1.0, omega_max=1.0, turn_gain=1.5)
CAR = NodeParams(command_mode="ackermann", dt=0.1, speed_max=1.0, omega_max=1.5, turn_gain=1.5, wheelbase=0.5,
                 steering_max=0.5, creep_speed=0.3)


def test_diff_drive_pure_turn_stop_forward_and_reverse():
    # Standing still facing east, the navigator asks for north: turn on the spot, left, at the limit.
    turn = command(np.array([0.0, 1.0]), np.zeros(2), 0.0, DIFF)
    assert turn.linear == (0.0, 0.0, 0.0) and turn.angular == (0.0, 0.0, 1.0)
    # Stop: nothing asked, nothing moving.
    assert command(np.zeros(2), np.zeros(2), 0.0, DIFF) == Command.stop()
    # Moving north at 0.5 m/s facing north, a push north: v = 0.5 + 1 * 0.1, no turn.
    ahead = command(np.array([0.0, 1.0]), np.array([0.0, 0.5]), math.pi / 2, DIFF)
    assert ahead.linear == pytest.approx((0.6, 0.0, 0.0)) and ahead.angular[2] == pytest.approx(0.0, abs=1e-12)
    # Braking past zero: desired velocity behind the robot. Without reverse: stop and turn around
    # (err = pi, the turn at its limit); with reverse allowed: back up, no turn.
    back = command(np.array([-10.0, 0.0]), np.array([0.5, 0.0]), 0.0, DIFF)
    assert back.linear[0] == 0.0 and abs(back.angular[2]) == pytest.approx(1.0)
    rev = command(np.array([-10.0, 0.0]), np.array([0.5, 0.0]), 0.0, NodeParams(command_mode="diff_drive",
                                                                              reverse_speed_max=0.3))
    assert rev.linear == pytest.approx((-0.3, 0.0, 0.0)) and rev.angular[2] == pytest.approx(0.0, abs=1e-12)
    # Sideways wish while driving east: no sideways velocity ever, a left turn at the gain.
    side = command(np.array([0.0, 2.0]), np.array([1.0, 0.0]), 0.0, DIFF)
    assert side.linear[1] == 0.0 and side.linear[0] == pytest.approx(1.0)
    assert side.angular[2] == pytest.approx(min(1.5 * math.atan2(0.2, 1.0), 1.0))


def test_ackermann_pure_turn_stop_forward_and_reverse():
    # A car standing still cannot turn on the spot: it creeps forward at full left lock.
    turn = command(np.array([0.0, 1.0]), np.zeros(2), 0.0, CAR)
    assert turn.linear == (0.3, 0.0, 0.0) and turn.steering == pytest.approx(0.5)
    assert turn.angular[2] == pytest.approx(0.3 * math.tan(0.5) / 0.5)  # the yaw rate that steering gives
    assert command(np.zeros(2), np.zeros(2), 0.0, CAR) == Command.stop()
    # Straight ahead: no steering.
    ahead = command(np.array([1.0, 0.0]), np.array([0.5, 0.0]), 0.0, CAR)
    assert ahead.linear == pytest.approx((0.6, 0.0, 0.0)) and ahead.steering == pytest.approx(0.0, abs=1e-12)
    # A gentle left: delta = atan(L * omega / v) with omega = gain * heading error.
    left = command(np.array([0.0, 1.0]), np.array([1.0, 0.0]), 0.0, CAR)
    v, err = 1.0, math.atan2(0.1, 1.0)
    assert left.linear[0] == pytest.approx(v)
    assert left.steering == pytest.approx(math.atan(0.5 * 1.5 * err / v))
    # Reverse straight back (reverse allowed): negative speed, no steering.
    rev = command(np.array([-10.0, 0.0]), np.array([0.5, 0.0]), 0.0,
                  NodeParams(command_mode="ackermann", reverse_speed_max=0.4))
    assert rev.linear[0] == pytest.approx(-0.4) and rev.steering == pytest.approx(0.0, abs=1e-12)
    # Reversing while the wanted travel is back and to the left: the heading must turn so
    # the rear points there (err = -pi/4 + ...); with v < 0, a yaw rate to the right is
    # steering to the left, and the twist's yaw rate matches the steering.
    rl = command(np.array([-10.0, 5.0]), np.array([0.0, 0.0]), 0.0,
                 NodeParams(command_mode="ackermann", reverse_speed_max=0.4))
    assert rl.linear[0] < 0 and rl.steering > 0 and rl.angular[2] < 0
    assert rl.angular[2] == pytest.approx(rl.linear[0] * math.tan(rl.steering) / 0.5)


def test_holonomic_and_accel_modes():
    h = NodeParams(command_mode="holonomic", dt=0.1, speed_max=2.0, turn_gain=1.5, omega_max=3.0)
    out = command(np.array([0.0, 1.0]), np.array([0.0, 1.0]), math.pi / 2, h)
    assert out.linear == pytest.approx((1.1, 0.0, 0.0), abs=1e-12) and out.angular[2] == pytest.approx(0, abs=1e-12)
    fast = command(np.array([10.0, 0.0]), np.array([1.9, 0.0]), 0.0, h)
    assert math.hypot(*fast.linear[:2]) == pytest.approx(2.0)
    a = command(np.array([1.0, 0.0]), np.zeros(2), math.pi / 2, NodeParams(command_mode="accel"))
    assert a.linear == pytest.approx((0.0, -1.0, 0.0), abs=1e-12)  # east while facing north: to the right
    big = command(np.array([50.0, -50.0]), np.zeros(2), 0.0, NodeParams(command_mode="accel", accel_max=2.0))
    assert big.linear == (2.0, -2.0, 0.0)


@pytest.mark.parametrize("mode", COMMAND_MODES)
def test_commands_are_always_finite_and_bounded(mode):
    """Random, huge and non-finite inputs: every output finite and inside the limits."""
    p = NodeParams(command_mode=mode, reverse_speed_max=0.3)
    rng = np.random.default_rng(0)
    specials = np.array([np.nan, np.inf, -np.inf, 1e300, -1e300, 0.0])
    for k in range(400):
        x = rng.normal(0, 10 ** rng.uniform(-2, 3), 5)
        if k % 4 == 0:
            x[rng.integers(0, 5)] = rng.choice(specials)
        c = command(x[:2], x[2:4], float(x[4]), p)
        values = c.values()
        assert np.isfinite(values).all()
        if mode == "accel":
            assert np.all(np.abs(values[:2]) <= p.accel_max) and not values[3:].any()
            continue
        assert abs(values[5]) <= p.omega_max and abs(values[6]) <= p.steering_max
        if mode == "holonomic":
            assert math.hypot(values[0], values[1]) <= p.speed_max + 1e-9
        else:
            assert values[1] == 0.0 and -p.reverse_speed_max <= values[0] <= p.speed_max
        if not np.isfinite(x).all():
            assert c == Command.stop()


# --- scans, mount and odometry ----------------------------------------------------------------

def test_scan_conversion_sanitises_rep117_values():
    spec = ScanSpec()
    ranges = np.full(360, 4.0)
    ranges[::7] = np.nan
    ranges[3] = -np.inf
    ranges[100:140] = np.inf
    scan = ScanConverter(NodeParams(), spec)(laserscan_msg(ranges=ranges))
    assert scan.shape == (36,) and np.isfinite(scan).all() and scan.min() >= 0 and scan.max() <= spec.range_max
    all_nan = ScanConverter(NodeParams(), spec)(laserscan_msg(ranges=np.full(360, np.nan)))
    np.testing.assert_array_equal(all_nan, spec.range_max)  # invalid -> the invalid fill, as ScanSpec.sanitize


def test_mount_yaw_and_upside_down_laserscan():
    spec = ScanSpec()
    ranges = np.full(360, 10.0)
    ranges[176:185] = 2.0  # an obstacle straight ahead of the sensor (-4..4 degrees, angle_min = -pi)
    conv = ScanConverter(NodeParams(), spec)
    ahead = conv(laserscan_msg(ranges=ranges))
    assert np.argmin(ahead) == 0
    left = conv(laserscan_msg(ranges=ranges), Mount.from_params(NodeParams(mount_yaw=math.pi / 2)))
    assert np.argmin(left) == 9  # sensor facing left: its "ahead" is the base's 90 degrees
    ranges2 = np.full(360, 10.0)
    ranges2[266:275] = 2.0  # sensor's +90 degrees
    flipped = conv(laserscan_msg(ranges=ranges2), Mount.from_params(NodeParams(mount_roll=math.pi)))
    assert np.argmin(flipped) == 27  # upside down: its left is the base's right


def test_mount_from_tf_moves_cloud_points_into_the_base_frame():
    q = NS(x=0.0, y=0.0, z=math.sin(math.pi / 4), w=math.cos(math.pi / 4))  # 90 degrees left
    tf = NS(transform=NS(translation=NS(x=0.5, y=0.0, z=1.2), rotation=q))
    mount = Mount.from_transform(tf)
    assert mount.source == "tf" and mount.planar[0] == pytest.approx(math.pi / 2)
    p = mount.points_to_base(np.array([[2.0, 0.0, 0.3]]))
    np.testing.assert_allclose(p, [[0.5, 2.0, 0.3]], atol=1e-12)  # height stays sensor-relative
    with pytest.raises(SemnavError):
        Mount.from_transform(NS(transform=NS(translation=NS(x=0.0, y=0.0, z=0.0), rotation=NS(x=0, y=0, z=0, w=0))))


def test_odometry_is_matched_by_stamp():
    buf = OdometryBuffer(timeout=0.5)
    assert buf.at(10.0) is None
    buf.add(odom_msg(10.0, 0.0, (1.0, 0.0)))
    buf.add(odom_msg(10.2, 0.2, (1.0, 0.0)))
    yaw, vel = buf.at(10.1)
    assert yaw == pytest.approx(0.1)
    np.testing.assert_allclose(vel, [(1 + math.cos(0.2)) / 2, math.sin(0.2) / 2], atol=1e-12)
    assert buf.at(10.6) is not None and buf.at(10.8) is None  # nearest 0.6 s away > timeout
    buf.add(odom_msg(10.3, math.nan))  # a non-finite odometry message
    assert buf.at(10.3) is None


# --- the loop -----------------------------------------------------------------------------

def loop_with(nav, **kw):
    loop = NavigatorLoop(nav, NodeParams(**{"warmup_steps": 0, **kw}))
    return loop


def test_loop_idle_waiting_then_running_by_stamps():
    nav = FakeNavigator()
    loop = loop_with(nav, command_mode="diff_drive", odom_timeout=0.5)
    out = loop.on_scan(laserscan_msg(100.0))
    assert out.state["status"] == "idle" and out.command == Command.stop() and not nav.calls
    loop.start_plan(TwoStepPlan())
    out = loop.on_scan(laserscan_msg(100.1))
    assert out.state["status"] == "waiting" and out.command == Command.stop() and not nav.calls
    loop.on_odometry(odom_msg(100.15, math.pi / 2, (1.0, 0.0)))
    loop.on_odometry(odom_msg(100.25, math.pi / 2, (1.0, 0.0)))
    out = loop.on_scan(laserscan_msg(100.2))
    assert out.stamp == pytest.approx(100.2) and out.state["status"] == "running"
    assert out.state["behaviour"] == "on_bridge" and out.state["plan_length"] == 2
    scan, yaw, vel = nav.calls[0]
    assert scan.shape == (36,) and yaw == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(vel, [0.0, 1.0], atol=1e-12)  # body (1, 0) facing north
    np.testing.assert_allclose(out.command.linear, (1.0, 0.0, 0.0), atol=1e-12)  # world (0, 1.1) capped at 1
    assert loop.on_scan(laserscan_msg(100.25)) is None  # stamped 50 ms after the last step: skipped
    assert loop.on_scan(laserscan_msg(101.0)).state["status"] == "waiting"  # odometry 0.75 s old
    assert loop.on_scan(laserscan_msg(5.0)).state["status"] == "waiting"  # time restarted: stepped, not skipped
    assert len(nav.calls) == 1
    with pytest.raises(SemnavError, match="does not stamp"):
        loop.on_scan(laserscan_msg(0.0))


def test_loop_guards_the_navigator():
    nav = FakeNavigator(accel=(math.nan, 0.0))
    loop = loop_with(nav)
    loop.start_plan(TwoStepPlan())
    loop.on_odometry(odom_msg(1.0, 0.0))
    ranges = np.full(360, np.nan)
    out = loop.on_scan(laserscan_msg(1.0, ranges))
    assert np.isfinite(nav.calls[0][0]).all()  # the navigator never sees a NaN beam
    assert out.command == Command.stop()  # a NaN acceleration becomes a stop

    class Broken(FakeNavigator):
        def step(self, scan, yaw, velocity):
            raise SemnavError("policy exploded")

    loop = loop_with(Broken())
    loop.start_plan(TwoStepPlan())
    loop.on_odometry(odom_msg(1.0, 0.0))
    out = loop.on_scan(laserscan_msg(1.0))
    assert out.state["status"] == "failed" and "policy exploded" in out.state["reason"]
    assert out.command == Command.stop() and loop.diagnostics()["level"] == 2


def test_state_fields_of_navigator_states():
    from semnav.nav.method import Status

    s = state_fields(NS(behaviour="road", raw_behaviour="open_space", confidence=0.5, subgoal=2, start="road",
                        goal="approach_bridge", bearing=0.3, policy="bridge", status=Status.DONE, reason=""))
    assert s["status"] == "done" and s["plan_step"] == 2 and s["raw_behaviour"] == "open_space"
    assert behaviour_of({"label": "open_space"}) == "open_space"
    with pytest.raises(SemnavError, match="no 'behaviour'"):
        behaviour_of(NS(accel=1))
    assert set(STATUS) == {"idle", "waiting", "running", "done", "failed"}


def test_navigate_plan_goal_runs_to_the_result():
    nav = FakeNavigator()
    loop = loop_with(nav)
    goal_types = NS(Result=lambda: NS(done=False, status="", reason="", steps_completed=0),
                    Feedback=lambda: NS(behaviour="", plan_step=0, confidence=0.0))
    node = NS(goal_active=False)
    t, finish = [1.0], [1.45]

    def sleep(_):  # the robot's next scan arrives while the action waits
        t[0] += 0.1
        loop.on_odometry(odom_msg(t[0], 0.0))
        if t[0] > finish[0]:
            nav.state = {**nav.state, "status": "done", "subgoal": 0}
        loop.on_scan(laserscan_msg(t[0]))

    text = "steps:\n- {start: road, goal: approach_bridge, bearing_deg: 90}\n"
    handle = ros2_fakes.GoalHandle(NS(plan_yaml=text, plan_file=""))
    result = execute_plan_goal(loop, handle, goal_types, 0.1, node, sleep=sleep)
    assert handle.ended == "succeeded" and result.done and result.status == "done" and result.steps_completed == 1
    assert len(handle.feedback) >= 3 and handle.feedback[-1].behaviour == "on_bridge"
    assert loop.plan is None and not node.goal_active and len(nav.resets) == 1
    bad = ros2_fakes.GoalHandle(NS(plan_yaml="steps: 3", plan_file=""))
    result = execute_plan_goal(loop, bad, goal_types, 0.1, node, sleep=sleep)
    assert bad.ended == "aborted" and not result.done and "bad plan" in result.reason
    cancel = ros2_fakes.GoalHandle(NS(plan_yaml=text, plan_file=""), cancel_after=2)
    nav.state, finish[0] = {**nav.state, "status": "running"}, math.inf
    result = execute_plan_goal(loop, cancel, goal_types, 0.1, node, sleep=sleep)
    assert cancel.ended == "canceled" and result.status == "canceled" and loop.plan is None


def test_navigator_factory_needs_an_existing_plan(tmp_path):
    with pytest.raises(SemnavError, match="no such file"):
        make_navigator(NodeParams(plan=str(tmp_path / "none.json")))


# --- the node on stand-in rclpy, fed a recorded bag ----------------------------------------------

@pytest.fixture(scope="module")
def recorded_bag(tmp_path_factory):
    """A simulated run in a town the perception model never saw, written as a ROS 2 bag
    (sqlite3) of LaserScan at 10 Hz plus extra scans 30 ms after some (a faster scanner),
    NaN and -inf beams in some scans (REP-117), and a 3 s gap in odometry."""
    from semnav.io.simbag import write_run_bag
    from semnav.sim.collect import collect
    from semnav.world import make_town

    run = collect(make_town("suburban", 97), robots=1, steps=160, seed=4, progress=False)
    scans = run["scans"].astype(np.float64)
    rng = np.random.default_rng(1)
    scans[rng.random(scans.shape) < 0.05] = np.nan
    scans[::17, 5] = -np.inf
    time_ = run["step"].astype(np.float64) * 0.1
    pose, vel = run["pose"].astype(np.float64), run["velocity"].astype(np.float64)
    pose[60:90] = np.nan  # no odometry for 3 s
    extra = np.arange(0, len(scans), 10)
    scans = np.concatenate([scans, scans[extra]])
    time_ = np.concatenate([time_, time_[extra] + 0.03])
    pose = np.concatenate([pose, np.full((len(extra), 3), np.nan)])  # no odometry with the extra scans
    vel = np.concatenate([vel, vel[extra]])
    order = np.argsort(time_, kind="stable")
    out = tmp_path_factory.mktemp("bag") / "run"
    write_run_bag(scans[order], pose[order], vel[order], time_[order], out, "sqlite3", "laserscan", ScanSpec())
    return out


def bag_messages(path, store):
    from rosbags.highlevel import AnyReader

    with AnyReader([path], default_typestore=store) as reader:
        return [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages()]


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    from semnav.maps.plan import Plan, PlanStep, save_plan

    path = tmp_path_factory.mktemp("plan") / "plan.yaml"
    steps = [PlanStep("road", "enter_intersection", 0.0), PlanStep("enter_intersection", "in_intersection", 0.0)]
    save_plan(Plan(steps), path)
    return path


@pytest.fixture(scope="module")
def store():
    return ros2_fakes.typestore()


@pytest.mark.parametrize("mode, distro", [("diff_drive", "humble"), ("ackermann", "jazzy")])
def test_node_replays_a_bag(monkeypatch, recorded_bag, plan_file, mode, distro):
    """The real node class, the shipped models and the plan file, driven by a bag's messages,
    with the message classes of a ROS 2 distribution's definitions."""
    pytest.importorskip("semnav.nav.navigator")
    from semnav.io.ros2_node import make_node

    store = ros2_fakes.typestore(distro)
    overrides = {"plan": str(plan_file), "command_mode": mode, "ackermann_topic": "/ackermann_cmd",
                 "speed_max": 1.5, "reverse_speed_max": 0.0}
    msgs = ros2_fakes.install(monkeypatch, overrides, store)
    node = make_node()
    p = node.params
    assert node.loop.plan is not None and p.command_mode == mode
    assert {n for n in node.declared} == set(NodeParams().to_dict())
    for topic in ("/scan", "/odom"):
        assert node.subs[topic].qos.reliability == "best_effort" and node.subs[topic].qos.depth == 5
    assert node.action.name == "navigate_plan"
    stepped = []
    for topic, msg in bag_messages(recorded_bag, store):
        node.subs[topic].callback(msg)
        if topic == "/scan":
            stepped.append(msg.header.stamp)
    states = node.pubs["/semnav/state"].sent
    cmds = node.pubs["/cmd_vel"].sent
    # 160 scans at 10 Hz, 16 extra ones 30 ms after others: those are skipped.
    assert len(states) == len(cmds) == 160 == len(stepped) - 16
    State = msgs.cls("semnav_interfaces/msg/SemanticState")
    statuses = [s.status for s in states]
    assert set(statuses) <= set(STATUS.values())
    assert statuses.count(STATUS["waiting"]) >= 10  # the odometry gap (plus the first scan, before odometry)
    assert statuses.count(STATUS["running"]) >= 100
    assert all(isinstance(s, State) and s.header.frame_id == "base_link" for s in states)
    scan_stamps = {(s.sec, s.nanosec) for s in stepped}
    for s, c in zip(states, cmds):
        assert (s.header.stamp.sec, s.header.stamp.nanosec) in scan_stamps  # stamped with the scan's time
        assert c.header.stamp is s.header.stamp and c.header.frame_id == "base_link"
        values = [c.twist.linear.x, c.twist.linear.y, c.twist.linear.z, c.twist.angular.x, c.twist.angular.y,
                  c.twist.angular.z]
        assert np.isfinite(values).all()
        assert values[1:5] == [0.0, 0.0, 0.0, 0.0]  # non-holonomic: no sideways velocity, yaw rate only
        assert 0.0 <= values[0] <= p.speed_max and abs(values[5]) <= p.omega_max
        if s.status != STATUS["running"]:
            assert values == [0.0] * 6
    running = [c for s, c in zip(states, cmds) if s.status == STATUS["running"]]
    assert max(c.twist.linear.x for c in running) > 0.3  # it drives
    assert any(s.behaviour != "unknown" for s in states) and all(0 <= s.confidence <= 1 for s in states)
    if mode == "ackermann":
        drives = node.pubs["/ackermann_cmd"].sent
        assert len(drives) == len(cmds)
        for d, c in zip(drives, cmds):
            assert abs(d.drive.steering_angle) <= p.steering_max and d.drive.speed == c.twist.linear.x
            assert c.twist.angular.z == pytest.approx(d.drive.speed * math.tan(d.drive.steering_angle) / p.wheelbase)
    else:
        assert "/ackermann_cmd" not in node.pubs
    diags = node.pubs["/diagnostics"].sent
    assert 14 <= len(diags) <= 18  # one per second of scan stamps over 16 s
    values = {kv.key: kv.value for kv in diags[-1].status[0].values}
    assert {"step_latency_ms", "step_latency_median_ms", "first_step_latency_ms", "noise_share"} <= set(values)
    assert 0.0 <= float(values["noise_share"]) <= 1.0
    # Warm-up at start-up: the first real step costs about what the next ones do. Without it
    # the first step took 750-840 ms (docs/ROS2.md). One sample on a shared 2-core machine:
    # 3x the median (issue 18) plus 10 ms for a scheduler hiccup (measured: up to 4x, 7 ms).
    first, median = node.loop.first_latency, float(np.median(node.loop.latency))
    print(f"\n{mode}: first step {first * 1e3:.2f} ms, median {median * 1e3:.2f} ms "
          f"over {len(node.loop.latency)} steps")
    assert first <= 3 * median + 10e-3, f"first step {first * 1e3:.1f} ms vs median {median * 1e3:.1f} ms"


def test_node_uses_the_tf_mount_and_falls_back_to_parameters(monkeypatch, store):
    from semnav.io.ros2_node import make_node

    ros2_fakes.install(monkeypatch, {"mount_yaw": math.pi, "command_mode": "accel"}, store)
    node = make_node(FakeNavigator(), plan=TwoStepPlan())
    ranges = np.full(360, 10.0)
    ranges[176:185] = 2.0
    node.subs["/odom"].callback(odom_msg(1.0, 0.0))
    node.subs["/scan"].callback(laserscan_msg(1.0, ranges, frame="laser"))
    scan = node.loop.navigator.calls[-1][0]
    assert np.argmin(scan) == 18  # mount_yaw = pi, no TF yet: the obstacle is behind the base
    assert any("no TF" in line for level, line in node.logger.lines if level == "warning")
    q = NS(x=0.0, y=0.0, z=math.sin(math.pi / 4), w=math.cos(math.pi / 4))
    ros2_fakes.TFBuffer.transforms[("base_link", "laser")] = NS(
        transform=NS(translation=NS(x=0.2, y=0.0, z=0.3), rotation=q))
    node.subs["/scan"].callback(laserscan_msg(1.2, ranges, frame="laser"))
    assert np.argmin(node.loop.navigator.calls[-1][0]) == 9 and node.mount.source == "tf"
    accel = node.pubs["/cmd_vel"].sent[-1]
    assert type(accel).__name__ == "AccelStamped" and accel.accel.linear.y == pytest.approx(1.0)
    bad = laserscan_msg(1.4, [1.0], frame="laser")
    bad.angle_increment = 0.0  # a malformed scan: logged, and a stop goes out
    node.subs["/scan"].callback(bad)
    stop = node.pubs["/cmd_vel"].sent[-1]
    assert (stop.accel.linear.x, stop.accel.linear.y) == (0.0, 0.0)
    assert any("angle_increment" in line for level, line in node.logger.lines if level == "error")


def test_replay_bag_drives_the_loop_offline(recorded_bag):
    from semnav.io.ros2_node import replay_bag

    nav = FakeNavigator()
    loop = loop_with(nav, command_mode="holonomic")
    loop.start_plan(TwoStepPlan())
    outputs = replay_bag(recorded_bag, loop)
    assert len(outputs) == 160 and len(nav.calls) == sum(o.state["status"] == "running" for o in outputs)
    assert all(np.isfinite(o.command.values()).all() for o in outputs)
    assert all(np.isfinite(c[0]).all() for c in nav.calls)  # the bag's NaN and -inf beams were sanitised
    with pytest.raises(SemnavError, match="no topic /points"):
        replay_bag(recorded_bag, loop, lidar_topic="/points")
