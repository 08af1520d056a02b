"""The car's filter among moving agents, against known answers: the free-space test finds
an agent walking at the car and not a wall the car drives at; a car at rest does not
start toward an agent that nears it, yet may leave it; the brake is set against the
velocity the controller steers toward; and closed loop in the 2D simulator, a car driving
at an agent walking toward it stops without closing on it, which without the test it does."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semnav.errors import ConfigError
from semnav.nav.safety import MovingConfig, MovingReturns, SafetyConfig, safe_accelerations
from semnav.sensors.scan import ScanSpec
from semnav.sim.batch import BatchSim
from semnav.sim.car import CarConfig
from semnav.world.clutter import STANDSTILL_SPEED, DynamicAgents

from worlds import straight_bridge

CAR = CarConfig()
SPEC = ScanSpec(n_beams=180)  # the 3D car's safety scan: 2 deg bins
MOVING = MovingConfig()
SAFE = SafetyConfig(car=CAR, dt=CAR.dt, moving=MOVING)


def disk_scan(x: float, y: float, radius: float, spec: ScanSpec = SPEC) -> np.ndarray:
    """Ranges from a robot at the origin facing +x to a disk at (x, y), else range_max."""
    angles = spec.angles
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    along = d @ np.array([x, y])
    miss = along ** 2 - (x * x + y * y - radius * radius)
    ranges = np.where((miss >= 0) & (along > 0), along - np.sqrt(np.maximum(miss, 0.0)), spec.range_max)
    return ranges


def wall_scan(distance: float, spec: ScanSpec = SPEC) -> np.ndarray:
    """Ranges to an endless wall x = distance ahead of a robot at the origin facing +x."""
    c = np.cos(spec.angles)
    return np.where(c > 1e-6, np.minimum(distance / np.maximum(c, 1e-6), spec.range_max), spec.range_max)


def feed(tracker: MovingReturns, scans, velocity) -> list[np.ndarray]:
    valid = np.ones(SPEC.n_beams, dtype=bool)
    return [tracker.update(s, valid, np.asarray(velocity, float), 0.0) for s in scans]


def test_an_agent_walking_at_the_robot_moves_and_a_wall_it_drives_at_does_not():
    steps = 15
    # The robot stands; an agent walks from 8 m toward it at 1 m/s.
    agent = [disk_scan(8.0 - 0.1 * k, 0.0, 0.4) for k in range(steps)]
    flags = feed(MovingReturns(SPEC, MOVING, 0.1), agent, [0.0, 0.0])
    assert flags[-1].any() and np.all(np.abs(np.rad2deg(SPEC.angles[flags[-1]] + np.pi) % 360 - 180) < 10)
    # The robot drives at 2 m/s toward a wall 12 m ahead: its returns come nearer, none moves.
    wall = [wall_scan(12.0 - 0.2 * k) for k in range(steps)]
    flags = feed(MovingReturns(SPEC, MOVING, 0.1), wall, [2.0, 0.0])
    assert not np.any(flags[10:])
    # The same wall, the odometry ignored (the robot taken to stand): the wall reads as moving.
    flags = feed(MovingReturns(SPEC, MOVING, 0.1), wall, [0.0, 0.0])
    assert np.any(flags[-1])


def test_until_the_horizon_has_passed_every_return_counts_as_moving():
    tracker = MovingReturns(SPEC, MOVING, 0.1)
    still = [wall_scan(6.0)] * 12
    flags = feed(tracker, still, [0.0, 0.0])
    hits = wall_scan(6.0) < SPEC.range_max
    assert all(np.array_equal(f, hits) for f in flags[:tracker.lag])
    assert not flags[-1].any()  # a wall that stood still for a second is static


def test_a_return_that_flickers_for_one_step_is_not_a_mover():
    tracker = MovingReturns(SPEC, MOVING, 0.1)
    empty = np.full(SPEC.n_beams, SPEC.range_max)
    post = disk_scan(4.0, 0.0, 0.2)
    flags = feed(tracker, [empty] * 12 + [post, empty, post, empty], [0.0, 0.0])
    assert not any(f.any() for f in flags[12:])
    flags = feed(tracker, [post, post], [0.0, 0.0])  # seen on two steps running: it moved in
    assert flags[-1].any()


def test_a_car_at_rest_does_not_start_toward_an_agent_that_nears_it_but_may_back_away():
    scan = disk_scan(4.0, 0.0, 0.4)[None, :]
    mover = scan < SPEC.range_max
    ahead, back = np.array([[2.0, 0.0]]), np.array([[-2.0, 0.0]])
    at_rest = (np.zeros(1), np.zeros((1, 2)))
    filtered = safe_accelerations(scan, *at_rest, ahead, SPEC, SAFE, mover)
    assert np.allclose(filtered, 0.0), "no passing arc: the car stays where it is"
    # The same return, static: 4 m ahead is room enough to start.
    np.testing.assert_array_equal(safe_accelerations(scan, *at_rest, ahead, SPEC, SAFE, np.zeros_like(mover)), ahead)
    # Backing away from the agent comes no nearer to it: allowed.
    reversing = (np.array([[-0.6, 0.0]]), np.array([True]))
    np.testing.assert_array_equal(safe_accelerations(scan, *at_rest, back, SPEC, SAFE, mover, reversing), back)


def test_the_brake_is_set_against_the_velocity_the_controller_steers_toward():
    scan = wall_scan(2.3)[None, :]  # 0.4 m ahead of the bumper
    yaw, velocity = np.zeros(1), np.array([[0.1, 0.0]])
    leading = (np.array([[1.0, 0.0]]), np.array([False]))  # the controller's desired leads the car
    out = safe_accelerations(scan, yaw, velocity, np.array([[2.0, 0.0]]), SPEC, SAFE, None, leading)
    assert out[0] == pytest.approx([-SAFE.accel_max, 0.0]), "braking the desired 1 m/s (clipped)"
    measured = safe_accelerations(scan, yaw, velocity, np.array([[2.0, 0.0]]), SPEC, SAFE)
    assert measured[0] == pytest.approx([-1.0, 0.0]), "without it, only the measured 0.1 m/s is braked"


def test_moving_config_rejects_nonsense():
    for bad in ({"horizon": 0.0}, {"tolerance": -1.0}, {"closing_speed": -0.5}, {"lookahead": -1.0}):
        with pytest.raises(ConfigError):
            MovingConfig(**bad)


def agent_toward(x0: float, x1: float, speed: float) -> DynamicAgents:
    """One agent of radius 0.4 walking from (x0, 0) toward (x1, 0) and back."""
    return DynamicAgents(paths=(np.array([[x0, 0.0], [x1, 0.0]]),), speeds=np.array([speed]),
                         radii=np.array([0.4]), phases=np.array([0.0]))


def drive_at_agent(moving: MovingConfig | None) -> tuple[bool, float]:
    """A car at 2 m/s, full ahead, onto the 5 m deck of `straight_bridge`, an agent walking
    toward it along the deck's middle from 25 m at 1.2 m/s (the scripted agents never
    yield; the railings leave no room to pass it); the filter reads a 180-bin
    scan of the 2D world. Driven until the agent is 0.5 m into the car's box; returns
    (the car's collision counted, its speed then)."""
    agents = agent_toward(12.0, -40.0, 1.2)
    sim = BatchSim([straight_bridge()], np.zeros(1, dtype=np.int64), spec=SPEC, dynamic=[agents], car=CAR)
    sim.reset(np.array([[-13.0, 0.0]]), np.zeros(1))
    sim.launch(np.arange(1), 2.0)
    step = sim.sense()
    cfg = SafetyConfig(car=CAR, dt=CAR.dt, moving=moving)
    tracker = MovingReturns(SPEC, moving or MOVING, CAR.dt)
    for _ in range(150):
        flags = tracker.update(step.scan[0], np.ones(SPEC.n_beams, dtype=bool), sim.vel[0], sim.yaw[0])
        ahead = 2.0 * np.column_stack([np.cos(sim.yaw), np.sin(sim.yaw)])
        aim = (sim.fleet.desired.copy(), sim.fleet.reversing.copy())
        a = safe_accelerations(step.scan, sim.yaw, sim.vel, ahead, SPEC, cfg,
                               flags[None, :] if moving is not None else None, aim)
        step = sim.step(a)
        agent_x, _, radius = agents.disks(sim.t)[0]
        if step.collided[0] or agent_x - radius < sim.pos[0, 0] + CAR.length / 2 - 0.5:  # 0.5 m in
            return bool(step.collided[0]), float(np.linalg.norm(sim.vel[0]))
    raise AssertionError("the agent never reached the car")


def test_closed_loop_a_car_meeting_an_agent_stands_when_the_agent_reaches_it():
    collided, speed = drive_at_agent(MOVING)
    assert not collided and speed < STANDSTILL_SPEED, (collided, speed)
    collided, speed = drive_at_agent(None)
    assert collided and speed > 0.5, "with every return taken as static the same car drives into the agent"



@pytest.fixture(scope="module")
def car_mission():
    from semnav.maps.missions import sample_missions
    from semnav.maps.overhead import OverheadMap
    from semnav.world.towns import make_town

    world = make_town("suburban", 0)
    return sample_missions(world, "short", 1, seed=3, omap=OverheadMap.from_world(world))[0]


WEIRD = st.sampled_from([np.nan, np.inf, -np.inf, -1.0, 1e308, 0.0, 15.0, 16.0])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(dense=st.lists(st.one_of(st.floats(0.0, 15.0), WEIRD), min_size=0, max_size=200),
       speed=st.floats(-1.0, 2.5), steps=st.integers(1, 12))
def test_any_safety_scan_gives_a_finite_bounded_command_and_a_wrong_shape_is_a_fault(car_mission, dense, speed,
                                                                                   steps):
    from semnav.experiments.methods import method_factory
    from semnav.nav.method import Status

    nav = method_factory("semantic", "car")()
    nav.reset(None, car_mission.plan, car_mission.start[2])
    scan = np.full(36, 8.0)
    yaw = float(car_mission.start[2])
    velocity = speed * np.array([np.cos(yaw), np.sin(yaw)])
    for _ in range(steps):
        accel, _ = nav.step(scan, yaw, velocity, np.array(dense))
        assert np.isfinite(accel).all() and np.abs(accel).max() <= nav.config.max_accel
    if len(dense) < 36:
        assert nav.status is Status.FAILED and "safety scan" in nav.info["reason"]
