"""The vectorised car (CarFleet) against the plain reference (step_bicycle +
TrackingController), and the braking it can deliver."""

import math

import numpy as np

from semnav.sim.car import (CarConfig, CarFleet, CarState, TrackingController, body_extent, outline_points,
                            step_bicycle)


def test_fleet_follows_the_reference_car_step_for_step():
    rng = np.random.default_rng(3)
    n, steps = 12, 150
    fleet = CarFleet(n)
    starts = rng.uniform(-5, 5, (n, 2))
    yaws = rng.uniform(-math.pi, math.pi, n)
    speeds = rng.uniform(0.0, 2.0, n)
    fleet.place(np.arange(n), starts, yaws, speeds)
    cars = [CarState(*starts[i], yaws[i], speeds[i]) for i in range(n)]
    controllers = [TrackingController() for _ in range(n)]
    for c, car in zip(controllers, cars):
        c.reset(car.velocity(CarConfig()))
    # Commands that turn hard, brake, reverse (K-turns) and stand still.
    commands = rng.uniform(-2.5, 2.5, (steps, n, 2))
    commands[90:100] = 0.0
    reversed_once = False
    for k in range(steps):
        for i in range(n):
            steer, a = controllers[i].command(commands[k, i], cars[i])
            cars[i] = step_bicycle(cars[i], steer, a, CarConfig())
        fleet.step(commands[k])
        ref = np.array([[c.x, c.y, c.yaw, c.speed, c.steer] for c in cars])
        got = np.column_stack([fleet.x, fleet.y, fleet.yaw, fleet.speed, fleet.steer])
        np.testing.assert_allclose(got, ref, atol=1e-9, err_msg=f"step {k}")
        assert list(fleet.reversing) == [c.reversing for c in controllers]
        reversed_once |= bool(fleet.reversing.any())
    assert reversed_once  # the K-turn branch was exercised


def test_a_stop_request_brakes_at_the_brake_gain_not_the_throttle_gain():
    fleet = CarFleet(1)
    fleet.place(np.array([0]), np.zeros((1, 2)), np.zeros(1), 2.5)
    path = 0.0
    for _ in range(60):
        x0 = fleet.x[0]
        fleet.step(-np.clip(fleet.desired / fleet.car.dt, -2.0, 2.0))  # bring the desired velocity to 0
        path += fleet.x[0] - x0
    assert abs(fleet.speed[0]) < 0.05
    # Desired speed falls 0.2 m/s per step; braking follows it within brake_gain, so the car
    # stops in about v^2 / (2 * 2 m/s^2) plus the lag, well under the 1.7 m of a 1.5/s throttle gain.
    assert path < 2.5 ** 2 / (2 * 2.0) + 2.5 / 3.0


def test_box_extent_and_outline_are_the_footprint():
    cfg = CarConfig()
    angles = np.array([0.0, math.pi / 2, math.pi, -math.pi / 2, math.atan2(cfg.width, cfg.length)])
    ext = body_extent(angles, cfg.length / 2, cfg.width / 2)
    np.testing.assert_allclose(ext[:4], [1.9, 0.85, 1.9, 0.85])
    np.testing.assert_allclose(ext[4], math.hypot(1.9, 0.85))
    pts = outline_points(cfg, spacing=0.2)
    on_edge = np.isclose(np.abs(pts[:, 0]), 1.9) | np.isclose(np.abs(pts[:, 1]), 0.85)
    assert on_edge.all()
    # No gap along the edge wider than the spacing.
    for side in (pts[np.isclose(pts[:, 1], 0.85), 0], pts[np.isclose(pts[:, 0], 1.9), 1]):
        assert np.diff(np.sort(side)).max() <= 0.2 + 1e-9


def test_the_controllers_speed_limit_holds_the_car_at_it():
    """Full ahead for 8 s: with `speed_limit` 2.0 the car (top speed 2.5) settles at 2.0 m/s
    and never passes it, the fleet as the reference controller; without, it reaches 2.5."""
    import pytest

    from semnav.errors import ConfigError
    from semnav.sim.car import ControllerConfig

    limited = ControllerConfig(speed_limit=2.0)
    fleet, free = CarFleet(1, controller=limited), CarFleet(1)
    ref, car = TrackingController(cfg=limited), CarState(0.0, 0.0, 0.3)
    for f in (fleet, free):
        f.place(np.array([0]), np.zeros((1, 2)), np.array([0.3]), 0.0)
    ahead = 2.0 * np.array([[math.cos(0.3), math.sin(0.3)]])
    speeds = []
    for _ in range(80):
        fleet.step(ahead)
        free.step(ahead)
        steer, a = ref.command(ahead[0], car)
        car = step_bicycle(car, steer, a, CarConfig())
        speeds.append(fleet.speed[0])
        assert fleet.speed[0] == pytest.approx(car.speed, abs=1e-9)
    assert max(speeds) <= 2.0 + 1e-9 and speeds[-1] > 1.98
    assert free.speed[0] > 2.45
    with pytest.raises(ConfigError):
        ControllerConfig(speed_limit=0.0)
