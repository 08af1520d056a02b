"""The navigator's watchdogs: when to give a mission up (paper section III-A: the robot
reports failure rather than wander).

- stuck: slower than `stuck_speed` for `stuck_time` (no progress);
- lost: reading, for `lost_time`, a behaviour that is neither the active plan step's start
  or goal nor adjacent to either (semnav.vocabulary.are_adjacent).

Each watchdog says why it fired, or None. They run only while the robot follows the plan's
steps: settling and braking in the final region are progress by design.
"""

from __future__ import annotations

from dataclasses import dataclass

from semnav.errors import ConfigError
from semnav.maps.plan import PlanStep
from semnav.vocabulary import are_adjacent


@dataclass(frozen=True)
class WatchdogConfig:
    """When the navigator gives a mission up."""

    stuck_speed: float = 0.15  # m/s; slower than this is no progress ...
    stuck_time: float = 20.0  # s ... for this long: stuck
    lost_time: float = 60.0  # s in a behaviour unrelated to the active step before giving up (rural
    #                        roads read as a deck for over 25 s, with the robot on the right road)

    def __post_init__(self) -> None:
        for name in ("stuck_speed", "stuck_time", "lost_time"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"WatchdogConfig.{name} must be > 0, got {getattr(self, name)}")


class StuckWatchdog:
    """Fires after `stuck_time` s below `stuck_speed`."""

    def __init__(self, config: WatchdogConfig) -> None:
        self.config = config
        self.slow_since: float | None = None  # s

    def update(self, t: float, speed: float, current: str) -> str | None:
        """The reason to fail at time `t` (s) at `speed` (m/s) reading `current`, or None."""
        cfg = self.config
        if speed >= cfg.stuck_speed:
            self.slow_since = None
            return None
        self.slow_since = t if self.slow_since is None else self.slow_since
        return f"stuck for {cfg.stuck_time:.0f} s in {current}" if t - self.slow_since >= cfg.stuck_time else None


class LostWatchdog:
    """Fires after `lost_time` s reading behaviours unrelated to the active plan step;
    `reset` when the plan cursor confirms a step (the robot is where the plan says)."""

    def __init__(self, config: WatchdogConfig) -> None:
        self.config = config
        self.lost_since: float | None = None  # s

    def reset(self) -> None:
        self.lost_since = None

    def update(self, t: float, current: str, active: PlanStep) -> str | None:
        """The reason to fail at time `t` (s) reading `current` on step `active`, or None."""
        if current in (active.start, active.goal) or are_adjacent(current, active.start) \
                or are_adjacent(current, active.goal):
            self.lost_since = None
            return None
        self.lost_since = t if self.lost_since is None else self.lost_since
        if t - self.lost_since < self.config.lost_time:
            return None
        return f"lost: {current} for {self.config.lost_time:.0f} s while going {active.start} -> {active.goal}"
