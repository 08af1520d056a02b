"""What the navigator reads its inputs as, steadied over time: the behaviour it acts on
(the classifier's labels smoothed over a window, holding the last known behaviour through
"unknown") and the robot's direction of travel (its velocity, averaged).

Both are low-pass filters of one input each; the plan cursor and the steering read their
outputs, never the raw classification or velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semnav.errors import ConfigError
from semnav.perception.classifier import BehaviourSmoother
from semnav.perception.labelmap import UNKNOWN

SMOOTHING_METHODS = ("mode", "hysteresis")


@dataclass(frozen=True)
class SmoothingConfig:
    """How the classifier's labels and the robot's velocity are steadied before the navigator reads them."""

    method: str = "mode"  # "mode": the most frequent label of the window; "hysteresis": a new label
    #                      must be read `window` steps in a row (semnav.perception.classifier.BehaviourSmoother)
    window: int = 5  # steps (0.5 s at 10 Hz)
    travel_time: float = 1.0  # s, time constant of the direction-of-travel average (TravelAverage)

    def __post_init__(self) -> None:
        if self.method not in SMOOTHING_METHODS:
            raise ConfigError(f"SmoothingConfig.method must be one of {SMOOTHING_METHODS}, got {self.method!r}")
        if self.window < 1:
            raise ConfigError(f"SmoothingConfig.window must be at least 1 step, got {self.window}")
        if not self.travel_time > 0:
            raise ConfigError(f"SmoothingConfig.travel_time must be > 0 s, got {self.travel_time}")


class LabelSmoother:
    """The behaviour the navigator acts on: the smoothed label, or, while the smoother
    knows none yet or reads "unknown", the last behaviour it knew (at first, the plan's
    start)."""

    def __init__(self, config: SmoothingConfig) -> None:
        self._smoother = BehaviourSmoother(config.window, config.method)
        self.known = UNKNOWN

    def reset(self, start: str) -> None:
        self._smoother.reset()
        self.known = start

    def update(self, label: str) -> str:
        """Feed this step's classification; returns the behaviour to act on."""
        smoothed = self._smoother.update(label)
        if smoothed != UNKNOWN:
            self.known = smoothed
        return self.known


class TravelAverage:
    """The robot's velocity (m/s, world frame) averaged with time constant `time_constant`
    (s): the direction it travels in, steadier than one step's velocity. It is updated
    only while the robot follows the plan's steps (`PlanCursor` phase FOLLOW), so the
    steering of the settling phase keeps the last direction of travel."""

    def __init__(self, time_constant: float, dt: float) -> None:
        self._gain = min(1.0, dt / time_constant)
        self.velocity = np.zeros(2)

    def update(self, velocity: np.ndarray) -> None:
        self.velocity += self._gain * (velocity - self.velocity)

    def speed(self) -> float:
        """m/s, the averaged speed."""
        return float(np.linalg.norm(self.velocity))

    def heading(self) -> float:
        """rad, world frame: the direction of the averaged velocity."""
        return np.arctan2(self.velocity[1], self.velocity[0])
