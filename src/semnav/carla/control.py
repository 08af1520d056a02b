"""Steering angle and longitudinal acceleration -> CARLA `VehicleControl` inputs.

CARLA takes normalised inputs: `steer` in [-1, 1] (positive turns right: clockwise, as
its yaw), scaled by the front wheels' `max_steer_angle` in the vehicle's physics;
`throttle` and `brake` in [0, 1]; `reverse` selects the reverse gear (throttle then
drives backward). semnav's controller (`semnav.sim.car.TrackingController`) gives
a wheel angle (rad, positive left) and an acceleration along the direction of travel
(m/s^2), so:

    steer    = -angle / max_steer_angle
    throttle = hold + accel / accel_at_full_throttle   (when speeding up or holding speed)
    brake    = -accel / decel_at_full_brake            (when slowing by more than coasting does)

`hold` is the throttle that keeps a car rolling at walking pace against drag and rolling
resistance; the two full-scale figures are rough for CARLA's small cars and are config.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from semnav.errors import ConfigError


@dataclass(frozen=True)
class ControlMapConfig:
    """How a wheel angle and an acceleration become CARLA control inputs."""

    max_steer_angle: float = math.radians(70.0)  # rad, wheel angle at steer = 1 (CARLA's default front wheels)
    accel_at_full_throttle: float = 4.0  # m/s^2 a small CARLA car gains at throttle 1 and low speed
    decel_at_full_brake: float = 8.0  # m/s^2 it loses at brake 1
    hold_throttle: float = 0.25  # throttle that holds a low speed on level ground
    coast_decel: float = 0.3  # m/s^2; smaller decelerations are left to drag instead of the brake
    max_throttle: float = 0.75  # cap: the controller never floors it
    stop_speed: float = 0.05  # m/s; asked to stand still below this, hold the brake

    def __post_init__(self) -> None:
        if not 0 < self.max_steer_angle < math.pi / 2:
            raise ConfigError(f"max_steer_angle must be in (0, pi/2) rad, got {self.max_steer_angle}")
        if self.accel_at_full_throttle <= 0 or self.decel_at_full_brake <= 0:
            raise ConfigError("accel_at_full_throttle and decel_at_full_brake must be positive m/s^2")
        if not 0 <= self.hold_throttle <= self.max_throttle <= 1:
            raise ConfigError("need 0 <= hold_throttle <= max_throttle <= 1")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class ControlCommand:
    """The fields of a carla.VehicleControl."""

    throttle: float
    steer: float
    brake: float
    reverse: bool
    hand_brake: bool = False


def to_vehicle_control(steer_angle: float, accel: float, speed: float, reversing: bool,
                       cfg: ControlMapConfig = ControlMapConfig()) -> ControlCommand:
    """CARLA inputs for wheel angle `steer_angle` (rad, + left), acceleration `accel`
    (m/s^2 along the signed speed: + speeds the car up in its gear's direction),
    current signed `speed` (m/s, negative backing up) and the gear the controller wants."""
    steer = float(np.clip(-steer_angle / cfg.max_steer_angle, -1.0, 1.0))
    # In reverse the controller's acceleration is along -x; as a pedal it is the same
    # push in the direction of travel.
    push = -accel if reversing else accel
    moving = abs(speed) > cfg.stop_speed
    if moving and (speed > 0) == reversing:
        # Still rolling the other way from the gear asked for: brake to a stop first.
        return ControlCommand(0.0, steer, float(np.clip(abs(accel) / cfg.decel_at_full_brake, 0.2, 1.0)),
                              bool(reversing))
    if push >= -cfg.coast_decel:
        base = cfg.hold_throttle if (moving or push > 0) else 0.0
        throttle = float(np.clip(base + push / cfg.accel_at_full_throttle, 0.0, cfg.max_throttle))
        brake = 0.0
        if not moving and push <= 0:
            brake, throttle = 1.0, 0.0  # standing and asked to stay: hold it
    else:
        throttle = 0.0
        brake = float(np.clip(-push / cfg.decel_at_full_brake, 0.0, 1.0))
    return ControlCommand(throttle, steer, brake, bool(reversing))
