import numpy as np

from semnav.nav.safety import SafetyConfig, safe_accelerations
from semnav.sensors.scan import ScanSpec
from semnav.sim.batch import BatchSim
from semnav.sim.dynamics import RobotConfig
from tests.worlds import building_field

SPEC = ScanSpec()
CFG = SafetyConfig()


def test_a_wall_ahead_caps_the_speed_at_the_braking_limit():
    """Beam 0 sees a return at r ahead of a robot moving east at 2 m/s: the next velocity
    towards it may be at most sqrt(2 b (r - radius - margin)), here 2.1 m/s."""
    scan = np.full((1, 36), 15.0)
    scan[0, 0] = CFG.radius + CFG.margin + 2.1 ** 2 / (2 * CFG.decel)
    accel = safe_accelerations(scan, np.zeros(1), np.array([[2.0, 0.0]]), np.array([[2.0, 0.5]]), SPEC, CFG)
    np.testing.assert_allclose(accel, [[1.0, 0.5]], atol=1e-9)  # (2.1 - 2.0) / dt; the side component is free
    scan[0, 0] = 0.6  # 0.1 m of clearance: brake as hard as the robot can
    accel = safe_accelerations(scan, np.zeros(1), np.array([[2.0, 0.0]]), np.array([[2.0, 0.0]]), SPEC, CFG)
    assert accel[0, 0] == -CFG.accel_max


def test_safe_commands_pass_unchanged():
    rng = np.random.default_rng(0)
    n = 64
    yaw = rng.uniform(-np.pi, np.pi, n)
    velocity = rng.uniform(-1.0, 1.0, (n, 2))
    accel = rng.uniform(-2.0, 2.0, (n, 2))
    open_ground = np.full((n, 36), 15.0)
    np.testing.assert_array_equal(safe_accelerations(open_ground, yaw, velocity, accel, SPEC, CFG), accel)
    # a wall beside the robot (beam 9, 90 deg left) does not slow travel along it
    beside = open_ground[:1].copy()
    beside[0, 9] = 1.0
    np.testing.assert_allclose(safe_accelerations(beside, np.zeros(1), np.array([[2.0, 0.0]]),
                                                  np.array([[0.0, 0.0]]), SPEC, CFG), [[0.0, 0.0]], atol=1e-12)


def test_full_throttle_at_a_building_never_touches_it():
    """Robots around a building, each pushed at 2 m/s^2 straight or obliquely at it: the
    unfiltered ones hit it, the filtered ones stop short or slide along its faces."""
    world = building_field()
    robot = RobotConfig()
    angles = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    centre = np.array([90.0, 0.0])
    start = centre + 18.0 * np.column_stack([np.cos(angles), np.sin(angles)])
    push = -2.0 * np.column_stack([np.cos(angles + 0.3), np.sin(angles + 0.3)])

    def drive(filtered: bool) -> np.ndarray:
        sim = BatchSim([world], np.zeros(len(start), dtype=np.int64), robot, SPEC)
        obs = sim.reset(start, angles + np.pi)
        hit = np.zeros(len(start), dtype=bool)
        for _ in range(150):
            accel = push.copy()
            if filtered:
                accel = safe_accelerations(obs.scan, sim.yaw, sim.vel, accel, SPEC, CFG)
            obs = sim.step(accel)
            hit |= obs.collided
        return hit

    assert drive(filtered=False).sum() >= 12
    assert not drive(filtered=True).any()


def test_a_box_footprint_extends_to_its_edges():
    """A 4 x 2 m box: 2 m ahead, 1 m to the side, and sqrt(5) to a corner (26.6 deg)."""
    from semnav.nav.safety import footprint_extent

    cfg = SafetyConfig(box=(2.0, 1.0))
    corner = np.arctan2(1.0, 2.0)
    np.testing.assert_allclose(footprint_extent(np.array([0.0, np.pi / 2, np.pi, corner, -corner]), cfg),
                               [2.0, 1.0, 2.0, np.sqrt(5.0), np.sqrt(5.0)])
    np.testing.assert_allclose(footprint_extent(np.array([0.3, 2.0]), SafetyConfig(radius=0.4)), [0.4, 0.4])
    # a return 2.5 m ahead leaves the box 0.3 m of clearance beyond its margin: a crawl only
    scan = np.full((1, 36), 15.0)
    scan[0, 0] = 2.5
    accel = safe_accelerations(scan, np.zeros(1), np.array([[1.0, 0.0]]), np.array([[0.0, 0.0]]), SPEC, cfg)
    np.testing.assert_allclose(accel[0, 0], (np.sqrt(2 * cfg.decel * 0.3) - 1.0) / cfg.dt)


def test_the_vectorised_filter_equals_the_beam_by_beam_reference():
    from semnav.nav.bench import reference_safe_acceleration

    rng = np.random.default_rng(3)
    n = 40
    scans = rng.uniform(0.2, 6.0, (n, 36))
    yaw = rng.uniform(-np.pi, np.pi, n)
    velocity = rng.uniform(-2.0, 2.0, (n, 2))
    accel = rng.uniform(-2.0, 2.0, (n, 2))
    for cfg in (CFG, SafetyConfig(box=(1.9, 0.85))):
        fast = safe_accelerations(scans, yaw, velocity, accel, SPEC, cfg)
        ref = np.stack([reference_safe_acceleration(scans[k], yaw[k], velocity[k], accel[k], SPEC, cfg)
                        for k in range(n)])
        np.testing.assert_allclose(fast, ref, atol=1e-12)
        assert np.any(fast != accel, axis=1).mean() > 0.5  # most of these commands were filtered
