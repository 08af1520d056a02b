"""A car-like robot: kinematic bicycle and the controller that makes it track the policy's
commands (issue 8, part 3; the 2D and 3D simulators' car, issue 15).

The policy was trained on a double integrator: each step it asks for a world-frame
acceleration (a_x, a_y). A car cannot move sideways, so `TrackingController` integrates
those accelerations into a desired velocity (as the double integrator would) and turns
it into a steering angle (pure pursuit toward the desired direction) and a longitudinal
acceleration (proportional on speed). A desired direction more than 120 degrees off the
nose starts a K-turn: the car backs up on opposite lock until the direction is within 90
degrees, then drives forward. The vehicle's own dynamics decide where it goes:
nothing is teleported, and a command it cannot follow is simply followed badly.

Kinematic bicycle about the centre of the car (Rajamani, Vehicle Dynamics and Control,
sec. 2.2, with the centre of mass midway between the axles):

    beta = atan(l_r / L * tan(delta))      slip angle of the centre
    x' = v cos(psi + beta),  y' = v sin(psi + beta),  psi' = v / l_r * sin(beta)

with steering angle |delta| <= max_steer, steering rate and acceleration limits and
speed in [-reverse_max, speed_max]. In 3D the chassis rests on the four wheel contact
points (`semnav.sim3d.chassis.chassis_frame`), so it pitches and rolls with the terrain.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from semnav.errors import ConfigError


@dataclass(frozen=True)
class CarConfig:
    """A small car (CARLA's smallest vehicles are about this size)."""

    wheelbase: float = 2.5  # m between the axles
    length: float = 3.8  # m, body footprint
    width: float = 1.7  # m, body footprint
    height: float = 1.5  # m, body top above the ground
    ground_clearance: float = 0.2  # m, body bottom above the ground
    track: float = 1.5  # m between left and right wheels
    max_steer: float = math.radians(35.0)  # rad, front wheel angle limit
    steer_rate: float = math.radians(90.0)  # rad/s, steering actuator limit
    speed_max: float = 2.5  # m/s forward
    reverse_max: float = 1.0  # m/s backward
    accel_max: float = 2.0  # m/s^2, throttle limit
    brake_max: float = 4.0  # m/s^2, braking limit
    dt: float = 0.1  # s, control period (10 Hz, as the LiDAR)
    substeps: int = 4  # integration steps per control period

    def __post_init__(self) -> None:
        if self.wheelbase <= 0 or self.length < self.wheelbase or self.width <= 0:
            raise ConfigError("CarConfig needs wheelbase > 0 m, length >= wheelbase and width > 0 m")
        if not 0 < self.max_steer < math.pi / 2:
            raise ConfigError(f"CarConfig.max_steer must be in (0, pi/2) rad, got {self.max_steer}")
        if self.speed_max <= 0 or self.reverse_max < 0 or self.dt <= 0 or self.substeps < 1:
            raise ConfigError("CarConfig needs speed_max > 0, reverse_max >= 0, dt > 0 and substeps >= 1")

    @property
    def min_turn_radius(self) -> float:
        """m, radius the centre turns on at full lock."""
        beta = math.atan(0.5 * math.tan(self.max_steer))
        return (self.wheelbase / 2) / math.sin(beta)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class CarState:
    """Planar state of the car's centre: position (m), body yaw (rad), signed speed along
    the direction of travel (m/s), front wheel angle (rad, positive turns left)."""

    x: float
    y: float
    yaw: float
    speed: float = 0.0
    steer: float = 0.0

    def velocity(self, cfg: CarConfig) -> np.ndarray:
        """(2,) world-frame velocity of the centre (m/s)."""
        beta = math.atan(0.5 * math.tan(self.steer))
        return self.speed * np.array([math.cos(self.yaw + beta), math.sin(self.yaw + beta)])


def step_bicycle(state: CarState, steer_cmd: float, accel_cmd: float, cfg: CarConfig) -> CarState:
    """Advance the kinematic bicycle one control period toward `steer_cmd` (rad) with
    longitudinal acceleration `accel_cmd` (m/s^2), both clipped to the car's limits."""
    x, y, yaw, v, delta = state.x, state.y, state.yaw, state.speed, state.steer
    h = cfg.dt / cfg.substeps
    target = float(np.clip(steer_cmd, -cfg.max_steer, cfg.max_steer))
    a = float(np.clip(accel_cmd, -cfg.brake_max, cfg.accel_max))
    lr = cfg.wheelbase / 2
    for _ in range(cfg.substeps):
        delta += float(np.clip(target - delta, -cfg.steer_rate * h, cfg.steer_rate * h))
        v_new = float(np.clip(v + a * h, -cfg.reverse_max, cfg.speed_max))
        if v != 0.0 and v_new * v < 0.0:
            v_new = 0.0  # braking stops the car; reversing needs a new command to start
        v = v_new
        beta = math.atan(lr / cfg.wheelbase * math.tan(delta))
        x += v * math.cos(yaw + beta) * h
        y += v * math.sin(yaw + beta) * h
        yaw += v / lr * math.sin(beta) * h
    yaw = (yaw + math.pi) % (2 * math.pi) - math.pi
    return CarState(x, y, yaw, v, delta)


@dataclass(frozen=True)
class ControllerConfig:
    """How the policy's world-frame accelerations become steering and throttle."""

    accel_max: float = 2.0  # m/s^2, clip per axis on the policy's command (as in 2D training)
    max_lead: float = 1.0  # m/s, most the desired velocity may run ahead of the measured one
    lookahead_time: float = 1.5  # s, pure pursuit lookahead = max(lookahead_min, time * |v|)
    lookahead_min: float = 2.5  # m
    speed_gain: float = 1.5  # 1/s, longitudinal acceleration per m/s of speed error when speeding up
    brake_gain: float = 3.0  # 1/s, the same when slowing down (the brakes are stronger than the throttle)
    stop_speed: float = 0.05  # m/s, desired speeds below this mean stand still
    reverse_below: float = -0.5  # cos(heading error) below which the car backs up (error > 120 deg)
    forward_above: float = 0.0  # cos(heading error) above which a reversing car drives forward again
    reverse_speed: float = 0.5  # m/s, least backing-up speed of a K-turn
    speed_limit: float | None = None  # m/s the desired velocity is held to (None: the car's top speed): the
    #                                   speed clip of the double integrator the controller emulates

    def __post_init__(self) -> None:
        if self.speed_limit is not None and not self.speed_limit > 0:
            raise ConfigError(f"ControllerConfig.speed_limit must be None or > 0 m/s, got {self.speed_limit}")

    def desired_speed_max(self, car: "CarConfig") -> float:
        """The most the desired velocity may reach: `speed_limit`, never above the car's top speed."""
        return car.speed_max if self.speed_limit is None else min(self.speed_limit, car.speed_max)


@dataclass
class TrackingController:
    """Makes a car follow the motion a double-integrator policy asks for.

    State: the desired velocity (world frame, m/s), integrated from the commands and kept
    within `max_lead` of the measured velocity (anti-windup), and the gear (forward or
    reverse, with hysteresis)."""

    car: CarConfig = field(default_factory=CarConfig)
    cfg: ControllerConfig = field(default_factory=ControllerConfig)
    desired: np.ndarray = field(default_factory=lambda: np.zeros(2))
    reversing: bool = False

    def reset(self, velocity: np.ndarray | None = None) -> None:
        self.desired = np.zeros(2) if velocity is None else np.asarray(velocity, float).copy()
        self.reversing = False

    def command(self, accel: np.ndarray, state: CarState) -> tuple[float, float]:
        """(steering angle rad, longitudinal acceleration m/s^2) for world-frame `accel`."""
        return self.track(self.aim(accel, state.velocity(self.car)), state)

    def aim(self, accel: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """The desired velocity (2,) after world-frame `accel`, the car moving at `measured`
        (2,) m/s: what `command` steers toward (a safety filter upstream replays this to
        know what its commands will make the car do)."""
        a = np.clip(np.nan_to_num(np.asarray(accel, float).reshape(2)), -self.cfg.accel_max, self.cfg.accel_max)
        desired = self.desired + a * self.car.dt
        speed = float(np.linalg.norm(desired))
        top = self.cfg.desired_speed_max(self.car)
        if speed > top:
            desired *= top / speed
        lead = desired - measured
        # Anti-windup on speeding up only: a desired velocity far below the measured one
        # is a request to brake, which the brakes can follow at once.
        if np.linalg.norm(lead) > self.cfg.max_lead and np.linalg.norm(desired) > np.linalg.norm(measured):
            desired = measured + lead * (self.cfg.max_lead / np.linalg.norm(lead))
        self.desired = desired
        return desired

    def track(self, desired: np.ndarray, state: CarState) -> tuple[float, float]:
        """Steering and acceleration that bring the car's velocity toward `desired` (2,)."""
        speed = float(np.linalg.norm(desired))
        if speed < self.cfg.stop_speed:
            return state.steer, self._longitudinal(0.0, state.speed)
        error = self.shift_gear(desired, state.yaw)
        cos_e = math.cos(error)
        lookahead = max(self.cfg.lookahead_min, self.cfg.lookahead_time * abs(state.speed))
        if self.reversing:
            # A K-turn: back up with the wheels turned the other way, which swings the
            # nose toward the desired direction, until it is within 90 degrees of it.
            steer = -math.copysign(self.car.max_steer, error)
            target = -min(self.car.reverse_max, max(self.cfg.reverse_speed, 0.5 * speed))
        else:
            steer = math.atan(2 * self.car.wheelbase * math.sin(error) / lookahead)
            # Slow down for sharp turns: the speed along the desired direction that a car
            # heading this way can deliver, but never below a crawl that lets it turn.
            target = speed * max(cos_e, 0.25)
        return float(np.clip(steer, -self.car.max_steer, self.car.max_steer)), self._longitudinal(target, state.speed)

    def shift_gear(self, desired: np.ndarray, yaw: float) -> float:
        """Forward or reverse toward `desired` (2,) m/s (a desired speed of at least
        `stop_speed`), with hysteresis, for a car heading `yaw`; returns the heading error (rad)."""
        error = math.atan2(desired[1], desired[0]) - yaw
        error = (error + math.pi) % (2 * math.pi) - math.pi
        cos_e = math.cos(error)
        if self.reversing and cos_e > self.cfg.forward_above:
            self.reversing = False
        elif not self.reversing and cos_e < self.cfg.reverse_below:
            self.reversing = True
        return error

    def _longitudinal(self, target: float, speed: float) -> float:
        """m/s^2 toward the target speed: the brake gain where that means slowing down."""
        slowing = abs(target) < abs(speed) or target * speed < 0
        return (self.cfg.brake_gain if slowing else self.cfg.speed_gain) * (target - speed)


def wheel_points(state: CarState, cfg: CarConfig) -> np.ndarray:
    """(4, 2) ground contact points: front-left, front-right, rear-left, rear-right."""
    c, s = math.cos(state.yaw), math.sin(state.yaw)
    f = np.array([c, s]) * cfg.wheelbase / 2
    left = np.array([-s, c]) * cfg.track / 2
    p = np.array([state.x, state.y])
    return np.array([p + f + left, p + f - left, p - f + left, p - f - left])


def footprint(state: CarState, cfg: CarConfig) -> np.ndarray:
    """(4, 2) corners of the body footprint, counter-clockwise from front-left."""
    c, s = math.cos(state.yaw), math.sin(state.yaw)
    f = np.array([c, s]) * cfg.length / 2
    left = np.array([-s, c]) * cfg.width / 2
    p = np.array([state.x, state.y])
    return np.array([p + f + left, p - f + left, p - f - left, p + f - left])


def body_extent(angles: np.ndarray, half_length: float, half_width: float) -> np.ndarray:
    """Distance (m) from the centre of a box of half-length and half-width to its edge along
    each body-frame angle (rad, 0 = forward)."""
    with np.errstate(divide="ignore"):
        return np.minimum(half_length / np.abs(np.cos(angles)), half_width / np.abs(np.sin(angles)))


def outline_points(cfg: CarConfig, spacing: float = 0.2) -> np.ndarray:
    """(P, 2) body-frame points round the footprint's edge, at most `spacing` m apart: a
    wall that crosses the edge passes within spacing / 2 of one of them."""
    hl, hw = cfg.length / 2, cfg.width / 2
    nx = int(np.ceil(cfg.length / spacing))
    ny = int(np.ceil(cfg.width / spacing))
    xs = np.linspace(-hl, hl, nx + 1)
    ys = np.linspace(-hw, hw, ny + 1)[1:-1]
    return np.concatenate([np.column_stack([xs, np.full_like(xs, hw)]), np.column_stack([xs, np.full_like(xs, -hw)]),
                           np.column_stack([np.full_like(ys, hl), ys]), np.column_stack([np.full_like(ys, -hl), ys])])


def pursuit_steer(error: np.ndarray, speed: np.ndarray, car: CarConfig, ctl: ControllerConfig) -> np.ndarray:
    """Wheel angle (rad, clipped to the lock) with which pure pursuit turns a car driving
    forward at `speed` (m/s) toward a direction `error` rad off its nose: the vectorised
    law of `TrackingController.track`, shared by `CarFleet` and the car's safety filter."""
    lookahead = np.maximum(ctl.lookahead_min, ctl.lookahead_time * np.abs(speed))
    return np.clip(np.arctan(2 * car.wheelbase * np.sin(error) / lookahead), -car.max_steer, car.max_steer)


class CarFleet:
    """N cars, each a kinematic bicycle driven by its own tracking controller, stepped
    together: the vectorised form of `step_bicycle` and `TrackingController` (which stay
    as the plain reference; tests hold the two to the same trajectories).

    Public arrays, one row per car: `x`, `y`, `yaw` (rad), `speed` (m/s, signed along the
    direction of travel), `steer` (rad), and the controllers' `desired` velocity (N, 2)
    and `reversing` gear."""

    def __init__(self, n: int, car: CarConfig = CarConfig(), controller: ControllerConfig = ControllerConfig()) -> None:
        self.car, self.cfg = car, controller
        self.x, self.y, self.yaw = np.zeros(n), np.zeros(n), np.zeros(n)
        self.speed, self.steer = np.zeros(n), np.zeros(n)
        self.desired = np.zeros((n, 2))
        self.reversing = np.zeros(n, dtype=bool)

    @property
    def n(self) -> int:
        return len(self.x)

    def place(self, idx: np.ndarray, pos: np.ndarray, yaw: np.ndarray, speed: np.ndarray | float = 0.0) -> None:
        """Put cars `idx` at `pos` (K, 2) heading `yaw` (K,), rolling straight ahead at `speed`."""
        self.x[idx], self.y[idx] = np.asarray(pos, float).reshape(-1, 2).T
        self.yaw[idx] = yaw
        self.speed[idx] = np.clip(speed, -self.car.reverse_max, self.car.speed_max)
        self.steer[idx] = 0.0
        self.desired[idx] = self.velocity()[idx]
        self.reversing[idx] = False

    @property
    def pos(self) -> np.ndarray:
        return np.column_stack([self.x, self.y])

    def velocity(self) -> np.ndarray:
        """(N, 2) world-frame velocity of the centres (m/s)."""
        course = self.yaw + np.arctan(0.5 * np.tan(self.steer))
        return self.speed[:, None] * np.column_stack([np.cos(course), np.sin(course)])

    def step(self, accel: np.ndarray) -> None:
        """One control period for every car toward world-frame accelerations `accel` (N, 2)."""
        steer, a_long = self._command(np.asarray(accel, float).reshape(self.n, 2))
        self._integrate(steer, a_long)

    def _command(self, accel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cfg, car = self.cfg, self.car
        a = np.clip(np.nan_to_num(accel), -cfg.accel_max, cfg.accel_max)
        measured = self.velocity()
        desired = self.desired + a * car.dt
        speed = np.linalg.norm(desired, axis=1)
        desired *= np.minimum(1.0, cfg.desired_speed_max(car) / np.maximum(speed, 1e-12))[:, None]
        lead = desired - measured
        lead_norm = np.linalg.norm(lead, axis=1)
        cap = (lead_norm > cfg.max_lead) & (np.linalg.norm(desired, axis=1) > np.linalg.norm(measured, axis=1))
        desired = np.where(cap[:, None], measured + lead * (cfg.max_lead / np.maximum(lead_norm, 1e-12))[:, None],
                           desired)
        self.desired = desired
        return self._track(desired)

    def _track(self, desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cfg, car = self.cfg, self.car
        speed = np.linalg.norm(desired, axis=1)
        standing = speed < cfg.stop_speed
        error = np.arctan2(desired[:, 1], desired[:, 0]) - self.yaw
        error = (error + np.pi) % (2 * np.pi) - np.pi
        cos_e = np.cos(error)
        switched = np.where(self.reversing, cos_e <= cfg.forward_above, cos_e < cfg.reverse_below)
        self.reversing = np.where(standing, self.reversing, switched)  # a standing car keeps its gear
        steer = np.where(self.reversing, -np.copysign(car.max_steer, error), pursuit_steer(error, self.speed, car, cfg))
        target = np.where(self.reversing, -np.minimum(car.reverse_max, np.maximum(cfg.reverse_speed, 0.5 * speed)),
                          speed * np.maximum(cos_e, 0.25))
        steer = np.where(standing, self.steer, steer)
        target = np.where(standing, 0.0, target)
        slowing = (np.abs(target) < np.abs(self.speed)) | (target * self.speed < 0)
        a_long = np.where(slowing, cfg.brake_gain, cfg.speed_gain) * (target - self.speed)
        return np.clip(steer, -car.max_steer, car.max_steer), a_long

    def _integrate(self, steer_cmd: np.ndarray, accel_cmd: np.ndarray) -> None:
        car = self.car
        h = car.dt / car.substeps
        target = np.clip(steer_cmd, -car.max_steer, car.max_steer)
        a = np.clip(accel_cmd, -car.brake_max, car.accel_max)
        lr = car.wheelbase / 2
        x, y, yaw, v, delta = self.x, self.y, self.yaw, self.speed, self.steer
        for _ in range(car.substeps):
            delta = delta + np.clip(target - delta, -car.steer_rate * h, car.steer_rate * h)
            v_new = np.clip(v + a * h, -car.reverse_max, car.speed_max)
            v = np.where((v != 0.0) & (v_new * v < 0.0), 0.0, v_new)
            beta = np.arctan(lr / car.wheelbase * np.tan(delta))
            x = x + v * np.cos(yaw + beta) * h
            y = y + v * np.sin(yaw + beta) * h
            yaw = yaw + v / lr * np.sin(beta) * h
        self.x, self.y, self.speed, self.steer = x, y, v, delta
        self.yaw = (yaw + np.pi) % (2 * np.pi) - np.pi

    def outline(self, spacing: float = 0.2) -> np.ndarray:
        """(N, P, 2) world-frame points round each car's footprint edge (see `outline_points`)."""
        body = outline_points(self.car, spacing)
        c, s = np.cos(self.yaw)[:, None], np.sin(self.yaw)[:, None]
        return np.stack([self.x[:, None] + c * body[:, 0] - s * body[:, 1],
                         self.y[:, None] + s * body[:, 0] + c * body[:, 1]], axis=2)
