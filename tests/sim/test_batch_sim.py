import numpy as np
import pytest

from semnav.sim.batch import BatchSim
from semnav.sim.dynamics import RobotConfig, step_double_integrator
from semnav.world.builder import RoadGraph, RoadSpec, build_world

from worlds import cross_intersection, straight_bridge


def test_constant_acceleration_matches_closed_form():
    cfg = RobotConfig(speed_max=100.0)
    pos, vel, yaw = np.zeros((1, 2)), np.zeros((1, 2)), np.zeros(1)
    a = np.array([[1.0, 0.5]])
    k = 20
    for _ in range(k):
        pos, vel, yaw = step_double_integrator(pos, vel, yaw, a, cfg)
    # Semi-implicit Euler: v_k = a k dt, x_k = a dt^2 k (k + 1) / 2.
    np.testing.assert_allclose(vel[0], a[0] * k * cfg.dt)
    np.testing.assert_allclose(pos[0], a[0] * cfg.dt**2 * k * (k + 1) / 2)
    assert yaw[0] == pytest.approx(np.arctan2(0.5, 1.0))


def test_limits_clip_acceleration_and_speed():
    cfg = RobotConfig()
    pos, vel, yaw = np.zeros((1, 2)), np.zeros((1, 2)), np.zeros(1)
    pos, vel, yaw = step_double_integrator(pos, vel, yaw, np.array([[50.0, -50.0]]), cfg)
    np.testing.assert_allclose(vel[0], [cfg.accel_max * cfg.dt, -cfg.accel_max * cfg.dt])
    for _ in range(100):
        pos, vel, yaw = step_double_integrator(pos, vel, yaw, np.array([[2.0, 2.0]]), cfg)
    assert np.linalg.norm(vel[0]) == pytest.approx(cfg.speed_max)


def test_heading_is_held_when_standing_still():
    cfg = RobotConfig()
    _, _, yaw = step_double_integrator(np.zeros((1, 2)), np.zeros((1, 2)), np.array([1.234]), np.zeros((1, 2)), cfg)
    assert yaw[0] == 1.234


def test_driving_into_a_fence_collides_at_the_radius():
    graph = RoadGraph(nodes=[(0.0, 0.0), (40.0, 0.0)])
    graph.roads = [RoadSpec(0, 1, 8.0)]
    world = build_world(graph, "corridor", 0, np.random.default_rng(0))  # fences at y = +-4
    sim = BatchSim([world], np.zeros(1, dtype=np.int64))
    sim.reset(np.array([[20.0, 0.0]]), np.array([np.pi / 2]), vel=np.array([[0.0, 1.0]]))
    first = None
    for t in range(80):
        step = sim.step(np.zeros((1, 2)))
        if step.collided[0]:
            first = sim.pos[0, 1]
            break
    assert first is not None
    assert 4.0 - 0.3 - 0.11 < first < 4.0 - 0.3 + 1e-9  # within one step (0.1 m) of touching


def test_driving_off_the_deck_end_into_water_is_a_hazard():
    world = straight_bridge()
    sim = BatchSim([world], np.zeros(1, dtype=np.int64))
    # From the bank beside the road's edge, north of the deck, head east into the river.
    sim.reset(np.array([[-16.5, 3.2]]), np.array([0.0]), vel=np.array([[1.0, 0.0]]))
    hit = [sim.step(np.zeros((1, 2))).in_hazard[0] for _ in range(30)]
    assert any(hit)


def test_batch_over_worlds_equals_separate_simulators():
    worlds = [straight_bridge(), cross_intersection()]
    rng = np.random.default_rng(0)
    pos = np.array([[-30.0, 0.0], [-20.0, 1.0], [20.0, 0.0], [0.0, -30.0]])
    world_of = np.array([0, 0, 1, 1])
    yaw = rng.uniform(-np.pi, np.pi, 4)
    batch = BatchSim(worlds, world_of)
    batch.reset(pos, yaw)
    singles = [BatchSim([worlds[w]], np.zeros(1, dtype=np.int64)) for w in world_of]
    for k, s in enumerate(singles):
        s.reset(pos[k:k + 1], yaw[k:k + 1])
    for _ in range(15):
        a = rng.uniform(-2, 2, (4, 2))
        out = batch.step(a)
        for k, s in enumerate(singles):
            one = s.step(a[k:k + 1])
            np.testing.assert_array_equal(out.scan[k], one.scan[0])
            assert out.behaviour[k] == one.behaviour[0]
            assert out.collided[k] == one.collided[0]


def test_dynamic_agents_are_seen_and_collided_with():
    from semnav.world.clutter import DynamicAgents

    world = cross_intersection()
    agents = DynamicAgents(paths=(np.array([[30.0, 0.0], [10.0, 0.0]]),), speeds=np.array([1.0]),
                           radii=np.array([0.5]), phases=np.array([0.0]))
    sim = BatchSim([world], np.zeros(1, dtype=np.int64), dynamic=[agents])
    step = sim.reset(np.array([[25.0, 0.0]]), np.array([0.0]))
    assert step.scan[0, 0] == pytest.approx(30.0 - 25.0 - 0.5)
    # A contact with the agent is the robot's collision when it begins while the robot
    # closes on the agent (the agents never yield: standing, or backing away, the robot
    # is walked into), once: the agent then walks on through it.
    for velocity, counted in [([0.5, 0.0], True), ([0.0, 0.0], False), ([-0.5, 0.0], False)]:
        sim.reset(np.array([[25.0, 0.0]]), np.array([0.0]))
        sim.pos[0], sim.vel[0] = [29.7, 0.0], velocity
        assert sim.sense().collided[0] == counted
        assert not sim.sense().collided[0], "an ongoing contact is not a new collision"
    sim.reset(np.array([[25.0, 0.0]]), np.array([0.0]))
    sim.pos[0] = [29.7, 0.0]
    sim.sense()  # walked into while standing ...
    sim.vel[0] = [0.5, 0.0]
    assert not sim.sense().collided[0]  # ... then moving on inside the agent: the same contact
