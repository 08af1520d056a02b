"""The car's safety filter against known answers, closed loop in the 2D simulator's car: a
car driving at a wall stops short of it, a car beside a railing is not steered into it,
and where the command is safe the filter leaves it alone."""

import math

import numpy as np

from semnav.nav.safety import SafetyConfig, safe_accelerations
from semnav.sensors.scan import ScanSpec
from semnav.sim.batch import BatchSim
from semnav.sim.car import CarConfig

from worlds import building_field, straight_bridge

CAR = CarConfig()
SAFE = SafetyConfig(car=CAR)
SPEC = ScanSpec()


def drive(world, pos, yaw, speed, command, steps, filtered=True):
    """Closed loop: `command(sim)` -> (N, 2) world accelerations, filtered or not."""
    sim = BatchSim([world], np.zeros(len(pos), dtype=np.int64), car=CAR)
    step = sim.reset(np.asarray(pos, float), np.asarray(yaw, float))
    sim.launch(np.arange(len(pos)), speed)
    step = sim.sense()
    collided = np.zeros(len(pos), bool)
    track = [sim.pos.copy()]
    for _ in range(steps):
        a = command(sim)
        if filtered:
            a = safe_accelerations(step.scan, sim.yaw, sim.vel, a, SPEC, SAFE)
        step = sim.step(a)
        collided |= step.collided
        track.append(sim.pos.copy())
    return sim, collided, np.array(track)


def full_ahead(sim):
    return 2.0 * np.column_stack([np.cos(sim.yaw), np.sin(sim.yaw)])


def test_a_car_driving_at_a_wall_stops_short_of_it():
    # The building's west wall is x = 80; cars start 4-14 m from it at 1-2.5 m/s, full ahead.
    x0 = np.array([62.0, 66.0, 70.0, 74.0])
    speeds = np.array([2.5, 2.5, 2.0, 1.0])
    pos = np.column_stack([x0, [0.0, 2.0, -2.0, 0.0]])
    sim, hit, track = drive(building_field(), pos, np.zeros(4), speeds, full_ahead, 150)
    assert not hit.any()
    # Held at the wall (a car standing at the margin may inch to and fro, never into it).
    assert (np.abs(sim.fleet.speed) < 0.2).all()
    front_gap = 80.0 - (sim.pos[:, 0] + CAR.length / 2)
    assert (front_gap > 0.0).all() and (front_gap < 1.5).all(), front_gap  # stopped short, not far short
    _, hit_unfiltered, _ = drive(building_field(), pos, np.zeros(4), speeds, full_ahead, 150, filtered=False)
    assert hit_unfiltered.all(), "without the filter the same cars hit the wall"


def test_a_car_beside_a_railing_is_not_steered_into_it():
    # The deck is 5 m wide (|y| < 2.5, railings at the edges) and 30 m long; cars drive east
    # along it 0.45-0.6 m from the north railing, one asked to drift further toward it.
    world = straight_bridge()
    pos = np.array([[-14.0, 2.5 - 0.85 - 0.45], [-14.0, 2.5 - 0.85 - 0.6], [-14.0, 2.5 - 0.85 - 0.5]])

    def along_deck(sim):
        a = np.tile([1.0, 0.0], (3, 1))
        a[2, 1] = 0.6  # toward the railing
        return a
    sim, hit, track = drive(world, pos, np.zeros(3), 1.5, along_deck, 60)
    assert not hit.any()
    assert (track[:, :, 1] + CAR.width / 2 <= 2.5 - 0.1).all(), "no car's side came within 0.1 m of the railing"
    assert (sim.pos[:, 0] > -14.0 + 8.0).all(), "and they kept driving along the deck"


def test_a_safe_command_passes_unchanged_and_outputs_are_finite_and_bounded():
    rng = np.random.default_rng(0)
    n = 64
    scans = np.full((n, SPEC.n_beams), SPEC.range_max)  # open space: everything is safe
    yaw = rng.uniform(-math.pi, math.pi, n)
    vel = rng.uniform(-2, 2, (n, 2))
    accel = rng.uniform(-2, 2, (n, 2))
    np.testing.assert_array_equal(safe_accelerations(scans, yaw, vel, accel, SPEC, SAFE), accel)
    wild = rng.choice([np.nan, np.inf, -np.inf, -1.0, 0.0, 0.5, 1e9], size=(n, SPEC.n_beams))
    out = safe_accelerations(wild, yaw, vel, accel, SPEC, SAFE)
    assert np.isfinite(out).all() and (np.abs(out) <= SAFE.accel_max).all()
    broken = vel.copy()
    broken[::3] = np.nan  # a broken caller's velocity still gives a finite, bounded command
    out = safe_accelerations(wild, yaw, broken, accel, SPEC, SAFE)
    assert np.isfinite(out).all() and (np.abs(out) <= SAFE.accel_max).all()
