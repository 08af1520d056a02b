"""A LiDAR braking-distance safety filter: a discrete-time control barrier function on
each beam, applied to the acceleration a policy asks for.

For beam i, pointing along the world-frame unit vector d_i with range r_i, the clearance
is c_i = r_i - e_i - margin, e_i being the footprint's extent along the beam: the radius
of a disk robot, or min(L / |cos a_i|, W / |sin a_i|) for a box of half-length L and
half-width W (a car), a_i the beam's angle from forward. Moving towards that return at speed v . d_i, the robot
can still stop before it if

    h_i(v) = c_i - max(0, v . d_i)^2 / (2 b) >= 0,

b being the deceleration it can count on. h_i >= 0 is the velocity half-space
v . d_i <= u_i = sqrt(2 b max(c_i, 0)). The filter takes the velocity the command
would reach at the next step, v' = v + a dt, projects it onto the beams' half-spaces
(the most violated first, a few passes: each pass is one exact projection), and returns
the acceleration that reaches the projected v'. Commands that keep every h_i >= 0 pass
unchanged, so the learned policy keeps control wherever it is safe.

A car cannot move sideways or stop in any direction, so for a car (`SafetyConfig.car`) the
filter reasons about the motions it can make instead (`car_safe_accelerations`): the
tracking controller (`semnav.sim.car`) will steer toward the commanded velocity along an
arc of known curvature, and braking from the current speed carries the car a known
distance along it. The car's box, swept along that arc over the stopping distance, must
keep `margin` from every return, or come no nearer to any than it is now (so a car that
is already close can still drive away). Commands whose sweep passes are left unchanged;
otherwise the filter takes the passing arc nearest the command, among the arcs up to the
steering limit; if none passes, it brakes along the direction of travel.

Returns that move (`MovingConfig`): a car's filter is told which returns lie where the
scan of `horizon` seconds ago saw free space (`MovingReturns`, the free-space test of
moving-object detection, from odometry alone). Its box must keep, from each of those, the
margin plus the way the return could come at it at `closing_speed` until the car has
stopped and `lookahead` beyond, or come no nearer to it than now (so that the car can
still leave an agent that nears it). Returns walking away, or that stood still, pass the
test as static, which is safe: they close no faster than a static return would.

The learned policy's own barrier (DGPPO's constraint value) is trained for the states its
training visited; this filter is the last word in the ones it did not (a behaviour read
wrongly, a plan step out of its training distribution). It sees only the scan, the yaw
and the velocity, like the rest of the navigator.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from semnav.errors import ConfigError

from semnav.sensors.scan import ScanSpec
from semnav.sim.car import CarConfig, ControllerConfig, pursuit_steer


@dataclass(frozen=True)
class MovingConfig:
    """How a car's filter tells returns that move from static ones, and what it assumes of them."""

    horizon: float = 1.0  # s between the scans compared: an agent at 0.5 m/s moves its own radius
    tolerance: float = 0.5  # m a return must lie short of the free space seen there before
    closing_speed: float = 1.5  # m/s: the fastest a moving return (a brisk walk) is taken to close
    # s it may walk on beyond the car's stop: a car at rest that crept toward an agent
    # 1.5 m away would be walked into before the next step could stop it again
    lookahead: float = 1.0

    def __post_init__(self) -> None:
        if not (self.horizon > 0 and self.tolerance >= 0 and self.closing_speed >= 0 and self.lookahead >= 0):
            raise ConfigError(f"MovingConfig needs horizon > 0 s and tolerance, closing_speed and lookahead >= 0, "
                              f"got {self.horizon} s, {self.tolerance} m, {self.closing_speed} m/s, "
                              f"{self.lookahead} s")


@dataclass(frozen=True)
class SafetyConfig:
    """The robot and margins the braking filter assumes."""

    radius: float = 0.3  # m, the robot's disk (RobotConfig.radius) ...
    box: tuple[float, float] | None = None  # m, ... or a box footprint: (half-length, half-width)
    margin: float = 0.2  # m kept between the disk and any return
    decel: float = 1.5  # m/s^2 counted on for braking (below the 2 m/s^2 per-axis limit)
    accel_max: float = 2.0  # m/s^2 per axis, the robot's clip
    passes: int = 3  # projections onto the most violated beam's half-space
    dt: float = 0.1  # s, control period
    car: CarConfig | None = None  # a car: the swept-arc filter for this car (radius, box, decel unused)
    controller: ControllerConfig = ControllerConfig()  # how the car turns commands into steering
    car_margin: float = 0.3  # m kept between the car's box and any return along its sweep
    car_decel: float = 2.0  # m/s^2 the car's speed falls at when the command asks it to stop
    car_reaction: float = 0.45  # s before braking bites (one control period + the brake lag)
    arc_headings: int = 13  # candidate commands: headings from -90 to 90 deg off the nose
    sweep_samples: int = 10  # poses along each arc where the box is checked
    moving: MovingConfig | None = None  # a car: tell moving returns apart (None: every return static)


def safe_accelerations(scans: np.ndarray, yaw: np.ndarray, velocity: np.ndarray, accel: np.ndarray,
                       spec: ScanSpec, cfg: SafetyConfig = SafetyConfig(), moving: np.ndarray | None = None,
                       aim: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """(N, 2) accelerations closest (beam by beam) to `accel` that keep every beam's
    braking barrier non-negative at the next step. `scans` (N, n_beams) sanitised ranges
    in metres, `yaw` (N,) rad, `velocity` and `accel` (N, 2) world frame. A car's filter
    only: `moving` (N, n_beams) bool, the returns `MovingReturns` found moving; `aim`, the
    tracking controllers' desired velocities (N, 2) and reverse gears (N,) before this
    command (`TrackingController.aim`; None: the desired velocity taken as the measured)."""
    if cfg.car is not None:
        return car_safe_accelerations(scans, yaw, velocity, accel, spec, cfg, moving, aim)
    scans = np.asarray(scans, dtype=np.float64)
    accel = np.asarray(accel, dtype=np.float64)
    velocity = np.asarray(velocity, dtype=np.float64)
    angles = yaw[:, None] + spec.angles[None, :]
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1)  # (N, B, 2)
    clearance = spec.sanitize(scans) - footprint_extent(spec.angles, cfg)[None, :] - cfg.margin
    limit = np.sqrt(2.0 * cfg.decel * np.maximum(clearance, 0.0))  # (N, B) m/s towards each return
    target = velocity + accel * cfg.dt
    rows = np.arange(len(target))
    changed = np.zeros(len(target), dtype=bool)
    for _ in range(cfg.passes):
        excess = np.einsum("nbk,nk->nb", directions, target) - limit
        worst = np.argmax(excess, axis=1)
        over = np.maximum(excess[rows, worst], 0.0)
        target -= over[:, None] * directions[rows, worst]
        changed |= over > 0
    filtered = np.clip((target - velocity) / cfg.dt, -cfg.accel_max, cfg.accel_max)
    return np.where(changed[:, None], filtered, accel)


def footprint_extent(angles: np.ndarray, cfg: SafetyConfig) -> np.ndarray:
    """Distance (m) from the robot's centre to the edge of its footprint along each body-frame
    angle: the disk's radius, or where the ray leaves the box."""
    if cfg.box is None:
        return np.full(len(angles), cfg.radius)
    half_length, half_width = cfg.box
    with np.errstate(divide="ignore"):
        return np.minimum(half_length / np.abs(np.cos(angles)), half_width / np.abs(np.sin(angles)))


def car_safe_accelerations(scans: np.ndarray, yaw: np.ndarray, velocity: np.ndarray, accel: np.ndarray,
                           spec: ScanSpec, cfg: SafetyConfig, moving: np.ndarray | None = None,
                           aim: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """(N, 2) world-frame accelerations for N cars (`cfg.car`): `accel` where the car's swept
    box keeps its margin (see the module docstring), else the passing arc nearest it, else
    a brake. Inputs as `safe_accelerations`. The controller integrates the commands into
    the velocity it steers toward, which can lead the measured one by a metre a second, so
    each candidate and the brake are set against its desired velocity (`aim`) where known."""
    car, ctl = cfg.car, cfg.controller
    scans = spec.sanitize(np.asarray(scans, dtype=np.float64))
    yaw = np.asarray(yaw, dtype=np.float64)
    velocity = np.asarray(velocity, dtype=np.float64)
    accel = np.asarray(accel, dtype=np.float64)
    n = len(scans)
    heading = np.column_stack([np.cos(yaw), np.sin(yaw)])
    speed = (velocity * heading).sum(axis=1)  # signed, along the nose
    if aim is None:
        base, reversing = velocity, np.zeros(n, dtype=bool)
    else:
        base, reversing = np.asarray(aim[0], dtype=np.float64), np.asarray(aim[1], dtype=bool)
    commanded = base + accel * cfg.dt
    # Candidate desired velocities: the command, then the command's speed at headings
    # across the steering range (the controller turns each into one arc).
    offsets = np.deg2rad(np.linspace(-90.0, 90.0, cfg.arc_headings))
    cruise = np.maximum(np.linalg.norm(commanded, axis=1), np.abs(speed))
    course = yaw[:, None] + offsets[None, :]
    others = cruise[:, None, None] * np.stack([np.cos(course), np.sin(course)], axis=2)
    candidates = np.concatenate([commanded[:, None, :], others], axis=1)  # (N, K, 2)
    # Only what one command can reach: the controller moves its desired velocity by at most
    # its accel_max * dt per axis a step, so a candidate beyond is checked where it would end.
    step = ctl.accel_max * cfg.dt
    candidates = base[:, None, :] + np.clip(candidates - base[:, None, :], -step, step)
    moving = np.zeros(scans.shape, dtype=bool) if moving is None else np.asarray(moving, dtype=bool)
    ok = _sweep_clear(scans, moving, speed, candidates, reversing, yaw, spec, car, ctl, cfg)  # (N, K)
    distance = np.linalg.norm(candidates - commanded[:, None, :], axis=2)
    best = np.argmin(np.where(ok, distance, np.inf), axis=1)
    rows = np.arange(n)
    chosen = (candidates[rows, best] - base) / cfg.dt
    brake = -base / cfg.dt  # a stop request: the controller brakes along the direction of travel
    out = np.where(ok[:, :1], accel, np.where(ok.any(axis=1)[:, None], chosen, brake))
    # A non-finite velocity or command (a broken caller) asks for nothing rather than NaN.
    return np.clip(np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0), -cfg.accel_max, cfg.accel_max)


def _sweep_clear(ranges: np.ndarray, moving: np.ndarray, speed: np.ndarray, desired: np.ndarray,
                 reversing: np.ndarray, yaw: np.ndarray, spec: ScanSpec, car: CarConfig, ctl: ControllerConfig,
                 cfg: SafetyConfig) -> np.ndarray:
    """(N, K) whether the box, swept over the stopping distance along the arc the controller
    takes toward each desired velocity (N, K, 2), keeps its margin from the static returns
    or closes on none of them, and keeps its margin plus the way a moving return (N, B)
    can close before the car has stopped."""
    lr = car.wheelbase / 2
    error = np.arctan2(desired[..., 1], desired[..., 0]) - yaw[:, None]
    error = (error + np.pi) % (2 * np.pi) - np.pi
    steer = pursuit_steer(error, speed[:, None], car, ctl)
    # the controller would back up (a K-turn; its gear has hysteresis: TrackingController.shift_gear) ...
    backing = np.where(reversing[:, None], np.cos(error) <= ctl.forward_above, np.cos(error) < ctl.reverse_below)
    steer = np.where(backing, -np.copysign(car.max_steer, error), steer)
    curvature = np.sin(np.arctan(0.5 * np.tan(steer))) / lr  # 1/m of the centre's path
    v = np.abs(speed)[:, None]
    stop = v * cfg.car_reaction + v ** 2 / (2 * cfg.car_decel) + 0.25
    travel = np.where(backing | (speed[:, None] < -0.05), -stop, stop)  # ... and then sweeps backward
    s = travel[..., None] * np.linspace(0.0, 1.0, cfg.sweep_samples)  # (N, K, S) arc length
    k = curvature[..., None]
    turn = k * s
    small = np.abs(k) < 1e-6
    safe_k = np.where(small, 1.0, k)
    cx = np.where(small, s, np.sin(turn) / safe_k)
    cy = np.where(small, 0.0, (1.0 - np.cos(turn)) / safe_k)
    valid = ranges < spec.range_max - 1e-6
    far = 1e6  # m: where beams with no return are put, beyond any sweep
    px = np.where(valid, ranges * np.cos(spec.angles), far)[:, None, None, :]  # (N, 1, 1, B) body frame
    py = np.where(valid, ranges * np.sin(spec.angles), far)[:, None, None, :]
    dx, dy = px - cx[..., None], py - cy[..., None]
    c, sn = np.cos(turn)[..., None], np.sin(turn)[..., None]
    along, across = c * dx + sn * dy, -sn * dx + c * dy
    gap = np.maximum(np.abs(along) - car.length / 2, np.abs(across) - car.width / 2)  # (N, K, S, B)
    mover = moving[:, None, None, :]
    static = np.where(mover, np.inf, gap).min(axis=3)  # (N, K, S) nearest static return per pose
    now = static[..., :1]
    clear = ((static >= cfg.car_margin) | (static >= now - 1e-6)).all(axis=2)
    if not moving.any():
        return clear
    stop_time = cfg.car_reaction + np.abs(speed) / cfg.car_decel  # (N,) s until the car stands
    walk = cfg.moving
    reach = np.zeros_like(stop_time) if walk is None else walk.closing_speed * (stop_time + walk.lookahead)
    nearest_mover = np.where(mover, gap, np.inf).min(axis=3)  # (N, K, S)
    keeps_away = (nearest_mover >= cfg.car_margin + reach[:, None, None]) | (nearest_mover >= nearest_mover[..., :1] - 1e-6)
    return clear & keeps_away.all(axis=2)


class MovingReturns:
    """Which returns of a robot's scans move: a return lies where the scan of `horizon`
    seconds ago (placed by odometry: velocity integrated, yaw) saw free space, at least
    `tolerance` short of both old beams around its direction, on this step and the last
    (within a beam: a return at the edge of the height band flickers in and out of one
    scan). One per robot, stepped every control period. Until `horizon` has passed there
    is nothing to compare with, and every return counts as moving: a robot started beside
    a walking agent must not drive into it."""

    def __init__(self, spec: ScanSpec, cfg: MovingConfig, dt: float) -> None:
        self.spec, self.cfg, self.dt = spec, cfg, dt
        self.lag = max(1, int(round(cfg.horizon / dt)))
        self.reset()

    def reset(self) -> None:
        self.origin = np.zeros(2)  # m, the robot's position by odometry since reset
        self.velocity: np.ndarray | None = None  # m/s at the previous step
        self.history: deque = deque(maxlen=self.lag)
        self.seen_free = np.zeros(self.spec.n_beams, dtype=bool)  # the last step's test

    def update(self, ranges: np.ndarray, valid: np.ndarray, velocity: np.ndarray, yaw: float) -> np.ndarray:
        """(n_beams,) bool: the returns of this step's contracted `ranges` (with their
        validity mask) that move. `velocity` (2,) m/s and `yaw` rad, world frame, finite."""
        spec = self.spec
        ranges = np.asarray(ranges, dtype=np.float64)
        velocity = np.asarray(velocity, dtype=np.float64)
        if self.velocity is not None:  # the trapezoid rule over the last period
            self.origin = self.origin + 0.5 * (self.velocity + velocity) * self.dt
        self.velocity = velocity.copy()
        hit = np.asarray(valid, dtype=bool) & (ranges < spec.range_max - 1e-6)
        seen_free = np.zeros(len(ranges), dtype=bool)
        if len(self.history) == self.lag:
            old_ranges, old_valid, old_origin, old_yaw = self.history[0]
            angles = yaw + spec.angles[hit]
            points = self.origin + ranges[hit, None] * np.column_stack([np.cos(angles), np.sin(angles)])
            offset = points - old_origin
            distance = np.hypot(offset[:, 0], offset[:, 1])
            bearing = (np.arctan2(offset[:, 1], offset[:, 0]) - old_yaw - spec.angle_min) % (2 * np.pi)
            below = np.floor(bearing / (2 * np.pi / spec.n_beams)).astype(np.int64) % spec.n_beams
            above = (below + 1) % spec.n_beams
            free = np.minimum(old_ranges[below], old_ranges[above]) > distance + self.cfg.tolerance
            seen_free[hit] = free & old_valid[below] & old_valid[above]
            last = self.seen_free
            moving = seen_free & (last | np.roll(last, 1) | np.roll(last, -1))
        else:
            moving = hit.copy()
        self.seen_free = seen_free
        self.history.append((ranges.copy(), np.asarray(valid, dtype=bool).copy(), self.origin.copy(), float(yaw)))
        return moving
