"""The plan cursor: where the robot is in its plan, as one explicit phase and the index of
the step it follows, moved only by named transitions (paper section III-A: the subgoal
(C_s, C_g) advances when the robot is in C_g).

    FOLLOW --ADVANCE / SKIP / FACADE_BEYOND_CORNER (the last step)--> SETTLE
    FOLLOW --ADVANCE / SKIP / FACADE_BEYOND_CORNER / UNDO_BEND / CORNER_BEHIND / BACKTRACK--> FOLLOW
    FOLLOW --FINAL_FACADE--> SETTLE
    FOLLOW --PASSED_FINAL_UNNAMED / ROUNDED_TOO_FAR--> BRAKE
    SETTLE --SETTLE_END / ROUNDED_TOO_FAR--> BRAKE
    BRAKE  --STOPPED--> DONE
    FOLLOW / SETTLE / BRAKE --FAIL--> FAILED

FOLLOW, one rule each (the module functions below, each testable alone):

- the step reached (`reached_step`) is the active one when the smoothed behaviour is its
  goal C_g, or one of the next `skip_ahead` when the classifier missed a short
  `skippable` region in between (SKIP); it counts once read for `confirm_steps` steps,
  not sooner than `min_dwell` after the previous transition (every region is metres
  across, so faster sequences are flicker at a border);
- for the entries of a bridge or an intersection (`heading_gated`), only while the robot
  travels within `heading_tolerance` of the step's bearing (`heading_agrees`): the plan's
  one metric hint rules out a road bend read as a junction arm, or the way back read as
  the next landmark;
- a corner read again less than `return_dwell` after the robot rounded it onto a facade is
  that corner, not the plan's next one (`returned_too_soon`);
- a crossing whose core never showed `junction_arms` open directions in the scan was a
  road bend read as a junction: the cursor goes back to the junction's entry (UNDO_BEND,
  `bend_entry`);
- round a building the plan names a facade: the first facade read whose way along the
  wall matches the bearing beyond the corner is the facade beyond it, two steps on
  (`facade_steps_ahead`); the robot first goes back to the plan's first facade for up to
  `backtrack_time` (BACKTRACK, the steering's sense reversed), then goes on from where it
  is (FACADE_BEYOND_CORNER). A quarter turn round from the first facade puts the plan's
  corner behind, whatever the labels flicker (CORNER_BEHIND, then FINAL_FACADE once
  along_building is read), and more than `max_rounding` is a corner the plan does not
  name: the robot stops (ROUNDED_TOO_FAR);
- on the final step, `beyond_time` of reading a region beyond the final one
  (`beyond_final`) means the final region was passed unnamed (PASSED_FINAL_UNNAMED).

SETTLE: once the plan's final behaviour is confirmed, the robot drives on for up to
`SettleConfig.duration` (`duration_open` into road or open space, whose edges the
classifier names a few metres early) unless it reads the next region for `beyond_steps`
or, along a final facade, the scan shows it level with the wall's middle (SETTLE_END).
BRAKE: the navigator brakes; below `done_speed` it is DONE.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from semnav.errors import ConfigError
from semnav.maps.plan import Plan, PlanStep
from semnav.nav.geometry import Wall, open_directions, past_facade_middle, wrap
from semnav.nav.method import Status
from semnav.nav.smoothing import TravelAverage
from semnav.nav.steering import BUILDING_BEHAVIOURS, FACADE_GOALS, FacadeConfig
from semnav.sensors.scan import ScanSpec
from semnav.vocabulary import (ALONG_BUILDING, APPROACH_BRIDGE, AROUND_BUILDING, BEHAVIOURS, CONNECTORS,
                               ENTER_INTERSECTION, EXIT_INTERSECTION, IN_INTERSECTION, LANDMARK_OF, ROAD, TRANSITIONS)

CROSSING_GOALS = (IN_INTERSECTION, EXIT_INTERSECTION)  # step goals while a robot crosses a junction's core


@dataclass(frozen=True)
class CursorConfig:
    """When the plan cursor counts a plan step as done."""

    confirm_steps: int = 3  # smoothed steps in C_g before the step counts as reached
    min_dwell: float = 2.5  # s after a transition before the next step can be confirmed
    return_dwell: float = 2.0  # s a region must have been read before a return to the one read just before
    #                        it counts (a rounded corner seen again from the next facade; 0: off) ...
    return_gated: tuple[str, ...] = (AROUND_BUILDING,)  # ... for a return to one of these
    skip_ahead: int = 2  # later plan steps whose goal also counts (a missed short region) ...
    skippable: tuple[str, ...] = (ROAD,)  # ... when the regions skipped are these
    heading_tolerance: float | None = np.deg2rad(60.0)  # rad; entering a gated behaviour counts only while
    #                        the robot travels within this of the step's bearing (None: off) ...
    heading_gated: tuple[str, ...] = (APPROACH_BRIDGE, ENTER_INTERSECTION, IN_INTERSECTION)
    heading_min_speed: float = 0.15  # m/s; slower (averaged) has no direction of travel: a gated entry waits
    junction_arms: int = 3  # open directions a junction's core shows (counted while the robot reads
    #                        in_intersection); a crossing that showed fewer was a road bend, undone (0: off)
    arm_range: float | None = None  # m; a beam this long looks down an arm (None: no return at all, within
    #                        1% of the scan's range_max; a bend's end wall, metres off, is not an arm)
    beyond_time: float | None = 6.0  # s of reading a region beyond the final one, on the final step, that
    #                        end the plan: the final region was passed unnamed (None: never)

    def __post_init__(self) -> None:
        for name in ("return_gated", "skippable", "heading_gated"):
            unknown = set(getattr(self, name)) - set(BEHAVIOURS)
            if unknown:
                raise ConfigError(f"CursorConfig.{name} names unknown behaviours {sorted(unknown)}")
        if self.confirm_steps < 1 or self.skip_ahead < 0 or self.junction_arms < 0:
            raise ConfigError("CursorConfig needs confirm_steps >= 1, skip_ahead >= 0 and junction_arms >= 0, got "
                              f"{self.confirm_steps}, {self.skip_ahead}, {self.junction_arms}")
        if self.min_dwell < 0 or self.return_dwell < 0 or self.heading_min_speed < 0:
            raise ConfigError("CursorConfig needs min_dwell >= 0 s, return_dwell >= 0 s and heading_min_speed >= 0 "
                              f"m/s, got {self.min_dwell}, {self.return_dwell}, {self.heading_min_speed}")
        if self.heading_tolerance is not None and not 0 < self.heading_tolerance <= np.pi:
            raise ConfigError(f"CursorConfig.heading_tolerance must be in (0, pi] rad or None, got "
                              f"{self.heading_tolerance}")
        for name in ("arm_range", "beyond_time"):
            value = getattr(self, name)
            if value is not None and value <= 0:
                raise ConfigError(f"CursorConfig.{name} must be > 0 or None, got {value}")


@dataclass(frozen=True)
class SettleConfig:
    """How the robot ends its plan in the final region."""

    duration: float = 4.0  # s the last policy keeps driving after the final behaviour is confirmed ...
    duration_open: float = 4.0  # s ... when that behaviour is road or open space (large, fuzzy edges)
    beyond_steps: int = 8  # smoothed steps in a region beyond the final one that end settling
    done_speed: float = 0.05  # m/s below which a braking robot has stopped

    def __post_init__(self) -> None:
        if self.duration < 0 or self.duration_open < 0:
            raise ConfigError(f"SettleConfig durations must be >= 0 s, got {self.duration}, {self.duration_open}")
        if self.beyond_steps < 1 or self.done_speed <= 0:
            raise ConfigError("SettleConfig needs beyond_steps >= 1 and done_speed > 0 m/s, got "
                              f"{self.beyond_steps}, {self.done_speed}")


class Phase(str, Enum):
    """The plan cursor's phase: one field, moved only by a `Transition`."""

    FOLLOW = "follow"  # confirming the plan's steps one by one
    SETTLE = "settle"  # the final behaviour is confirmed: the last policy drives on a little
    BRAKE = "brake"  # stopping in the final region
    DONE = "done"  # stopped in the final region
    FAILED = "failed"  # given up: a watchdog fired, or a fault the navigator cannot act through


class Transition(str, Enum):
    """The named moves of the plan cursor (the module docstring draws them)."""

    ADVANCE = "advance"  # the active step's goal confirmed: on to the next step
    SKIP = "skip"  # a later step's goal confirmed past a missed short region
    FACADE_BEYOND_CORNER = "facade beyond corner"  # the facade confirmed is the one beyond the plan's corner
    UNDO_BEND = "undo bend"  # the crossing just confirmed was a road bend: back to the junction's entry
    BACKTRACK = "backtrack"  # met the building beyond its first facade: the cursor waits, the robot goes back
    CORNER_BEHIND = "corner behind"  # a quarter turn round past the first facade: on the final step
    FINAL_FACADE = "final facade"  # ... and reading along_building there: the final facade is reached
    PASSED_FINAL_UNNAMED = "passed final unnamed"  # read beyond the final region for beyond_time
    ROUNDED_TOO_FAR = "rounded too far"  # round a corner the plan does not name: stop here
    SETTLE_END = "settle end"  # settling is over: brake
    STOPPED = "stopped"  # braked below done_speed
    FAIL = "fail"  # a watchdog or a fault


CONFIRMING = frozenset({Transition.ADVANCE, Transition.SKIP, Transition.FACADE_BEYOND_CORNER, Transition.UNDO_BEND})
"""Transitions that confirm a plan step from the scan: the robot is where the plan says."""

STATUS_OF_PHASE = {Phase.FOLLOW: Status.RUNNING, Phase.SETTLE: Status.RUNNING, Phase.BRAKE: Status.RUNNING,
                   Phase.DONE: Status.DONE, Phase.FAILED: Status.FAILED}


# --- the rules, one function each ------------------------------------------------------------
def reached_step(steps: list[PlanStep], position: int, current: str, config: CursorConfig) -> int | None:
    """The plan step whose goal the robot is in: the active one (`position`), or one of the
    next `skip_ahead` when the classifier missed a short `skippable` region in between (the
    few metres of road between one landmark's exit and the next one's approach). Never
    while still in the active start. Intersection cores are not skippable: a road L-bend
    read as an arm and then an exit would otherwise count as a crossing. Nor are building
    regions: a robot that rounds a corner before it has been along the facade has not
    done what the plan said, and must go back along it."""
    if current == steps[position].goal:
        return position
    if current == steps[position].start:
        return None
    for k in range(position + 1, min(position + 1 + config.skip_ahead, len(steps))):
        if steps[k - 1].goal not in config.skippable:
            return None
        if current == steps[k].goal:
            return k
    return None


def heading_agrees(step: PlanStep, travel: TravelAverage, config: CursorConfig) -> bool:
    """False when `step` enters a gated behaviour while the robot travels away from its
    bearing (a road L-bend read as an intersection arm, or the way back to a bridge), or
    does not travel at all (a start at the edge of a core, read as inside it)."""
    if config.heading_tolerance is None or step.goal not in config.heading_gated:
        return True
    if travel.speed() < config.heading_min_speed:
        return False  # no direction of travel yet: the start of a mission, or held up
    return abs(wrap(travel.heading() - step.bearing)) <= config.heading_tolerance


def behaviour_runs(history: list[tuple[float, str, int]]) -> list[tuple[float, str]]:
    """(start time s, behaviour) of each run of one smoothed behaviour in a cursor history
    of (t, behaviour, position) changes, oldest first (the history also records the
    cursor's moves within a run)."""
    return [(t, b) for k, (t, b, _) in enumerate(history) if k == 0 or history[k - 1][1] != b]


def returned_too_soon(runs: list[tuple[float, str]], current: str, config: CursorConfig) -> bool:
    """Whether `current` is the behaviour read just before the run that preceded it, and
    that run lasted less than `return_dwell`: the robot is still beside the region it
    left (a corner it has just rounded, seen again from the facade beyond it)."""
    if not config.return_dwell or current not in config.return_gated:
        return False
    if len(runs) < 3 or runs[-1][1] != current or runs[-3][1] != current:
        return False
    return runs[-1][0] - runs[-2][0] < config.return_dwell


def bend_entry(steps: list[PlanStep], reached: int, arms: int, config: CursorConfig) -> int | None:
    """The plan step to go back to when the crossing just confirmed (`reached` leaves an
    intersection core) never showed `junction_arms` open directions (`arms`, the most seen):
    a road bend, whose two legs the classifier can read as an intersection's arms. The
    cursor returns to the step that enters the intersection, and the robot drives on along
    the road. None: no bend to undo."""
    if not config.junction_arms or steps[reached].goal != EXIT_INTERSECTION or arms >= config.junction_arms:
        return None
    entries = [k for k in range(reached + 1) if steps[k].goal == ENTER_INTERSECTION]
    return entries[-1] if entries else None


def facade_steps_ahead(steps: list[PlanStep], senses: list[int], reached: int, wall: Wall | None,
                       config: FacadeConfig) -> int:
    """Plan steps to skip when the facade just reached (`reached` enters along_building
    before the plan's corner) is already the one beyond the corner: a robot that met the
    building at that corner rounds it before it reads the first facade. The way along a
    wall in the plan's sense points toward the corner on the first facade and away from it
    on the next, so when the wall beside the robot runs nearer the bearing of the step
    after the corner (around -> along) than of the step to it (along -> around), it is 2
    steps ahead; else 0."""
    sense = senses[reached]
    if not config.identify or not sense or reached + 2 >= len(steps) or steps[reached].goal != ALONG_BUILDING:
        return 0
    to_corner, beyond = steps[reached + 1], steps[reached + 2]
    if (to_corner.goal, beyond.goal) != (AROUND_BUILDING, ALONG_BUILDING) or wall is None:
        return 0
    way = wall.way_along(sense)
    return 2 if abs(wrap(way - beyond.bearing)) < abs(wrap(way - to_corner.bearing)) else 0


def beyond_final(final: PlanStep, behaviour: str) -> bool:
    """Whether `behaviour` can follow the plan's `final` step's goal as the next region (the
    next landmark's entry): not the final step's start, nor anything of its landmark."""
    return ((final.goal, behaviour) in TRANSITIONS and behaviour != final.start
            and LANDMARK_OF[behaviour] != LANDMARK_OF[final.start])


def settle_duration(final: PlanStep, config: SettleConfig) -> float:
    """s to settle into the final region: longer into road and open space, whose edges the
    classifier names a few metres early."""
    return config.duration_open if final.goal in CONNECTORS else config.duration


def rounding_senses(plan: Plan) -> list[int]:
    """For each plan step, +1 when the building it goes round is rounded counter-clockwise
    (the building on the robot's left), -1 clockwise, 0 on steps of no building or of one
    whose corner the plan does not round. The sense is the sign of the turn from the
    bearing toward the corner (along -> around) to the bearing along the facade beyond it
    (around -> along): rotation, scale, translation and moderate skew of the map keep that
    sign, so it survives the distortions that the bearings suffer."""
    steps = plan.steps
    senses = [0] * len(steps)
    for p in range(len(steps) - 1):
        a, b = steps[p], steps[p + 1]
        if (a.start, a.goal, b.goal) != (ALONG_BUILDING, AROUND_BUILDING, ALONG_BUILDING):
            continue
        sense = 1 if float(wrap(b.bearing - a.bearing)) > 0 else -1
        first, last = p, p + 1  # spread over the whole visit of this building
        while first > 0 and steps[first - 1].goal in BUILDING_BEHAVIOURS:
            first -= 1
        while last + 1 < len(steps) and steps[last + 1].start in BUILDING_BEHAVIOURS \
                and steps[last + 1].goal in FACADE_GOALS:
            last += 1
        for k in range(first, last + 1):
            senses[k] = sense
    return senses


# --- the cursor ------------------------------------------------------------------------------
@dataclass
class _Confirmation:
    """The plan step whose goal is being read, and for how many smoothed steps."""

    step: int | None = None
    count: int = 0


@dataclass
class PlanCursor:
    """Where the robot is in `plan`: `phase` and `position`, the index of the step it
    follows (len(plan.steps) once every step is done), changed only by the transitions of
    `step` (once per control step) and `fail`."""

    plan: Plan
    spec: ScanSpec
    config: CursorConfig
    settle_config: SettleConfig
    facade: FacadeConfig
    dt: float  # s, control period
    phase: Phase = Phase.FOLLOW
    position: int = 0
    reason: str = ""  # why DONE or FAILED
    advanced_at: float = 0.0  # s, when the cursor last moved to another step
    beyond: int = 0  # consecutive steps read in a behaviour past the plan's final one
    arms: int = 0  # most open directions seen while reading in_intersection during a crossing
    facade_ref: float | None = None  # rad, the way along the plan's first facade of this building, in its sense
    back_since: float | None = None  # s, since when the robot goes back to the plan's first facade
    history: list[tuple[float, str, int]] = field(default_factory=list)  # (t s, behaviour, position) on changes
    _confirming: _Confirmation = field(default_factory=_Confirmation, init=False, repr=False)

    def __post_init__(self) -> None:
        self.senses = rounding_senses(self.plan)

    # --- what the navigator reads ----------------------------------------------------------------
    @property
    def steps(self) -> list[PlanStep]:
        return self.plan.steps

    @property
    def final(self) -> PlanStep:
        return self.plan.steps[-1]

    @property
    def active_index(self) -> int:
        """The step whose policy drives: the one followed, the final one after it."""
        return min(self.position, len(self.steps) - 1)

    @property
    def status(self) -> Status:
        return STATUS_OF_PHASE[self.phase]

    def facade_sense(self, t: float) -> int:
        """The sense (+1 counter-clockwise, -1 clockwise, 0: none) in which the steering
        goes round the building of the active step at time `t` (s): the plan's, reversed
        while the robot goes back to the plan's first facade (for `backtrack_time` at most:
        a timed-out backtrack goes on in the plan's sense, also before the next step is
        confirmed)."""
        return self.senses[self.active_index] * (-1 if self._going_back(t) else 1)

    # --- one control step ------------------------------------------------------------------------
    def step(self, t: float, current: str, ranges: np.ndarray, wall: Wall | None, travel: TravelAverage,
             speed: float) -> tuple[int, list[Transition]]:
        """Move on with the behaviour `current` read at time `t` (s), the contracted
        `ranges`, the wall beside the robot, its direction of travel and its `speed` (m/s).
        Returns the index of the step whose policy drives this control step, and the
        transitions taken (in order; none most steps)."""
        self.beyond = self.beyond + 1 if beyond_final(self.final, current) else 0
        taken = [self._follow(t, current, ranges, wall, travel)]
        # This control step drives the step followed so far: the building rules move the
        # cursor for the steps after it (their jump is read off the wall, not confirmed).
        active = self.active_index
        taken += [self._round_building(t, current, wall), self._settle(t, ranges), self._stop_if_slow(speed)]
        if not self.history or self.history[-1][1:] != (current, self.position):
            self.history.append((t, current, self.position))
        return active, [move for move in taken if move is not None]

    def fail(self, reason: str) -> Transition | None:
        """Give up, from any phase that is still running."""
        if self.status is not Status.RUNNING:
            return None
        self.phase, self.reason = Phase.FAILED, reason
        return Transition.FAIL

    # --- the transitions, in the order `step` tries them ---------------------------------------
    def _follow(self, t: float, current: str, ranges: np.ndarray, wall: Wall | None,
                travel: TravelAverage) -> Transition | None:
        """FOLLOW: confirm the step reached, or find the final region passed unnamed."""
        if self.phase is not Phase.FOLLOW:
            return None
        reached = reached_step(self.steps, self.position, current, self.config)
        c = self._confirming
        c.count = c.count + 1 if reached is not None and reached == c.step else int(reached is not None)
        c.step = reached
        self._count_arms(current, ranges)
        if reached is not None and self._confirmed(t, reached, current, travel):
            ahead = facade_steps_ahead(self.steps, self.senses, reached, wall, self.facade)
            if ahead and self._backtracking(t):
                self._confirming = _Confirmation()  # not the plan's first facade: go back to it
                return Transition.BACKTRACK
            return self._advance_to(t, reached, ahead, wall)
        if self._passed_final_unnamed(t, current):
            self.position, self.phase, self.advanced_at = len(self.steps), Phase.BRAKE, t
            return Transition.PASSED_FINAL_UNNAMED
        return None

    def _round_building(self, t: float, current: str, wall: Wall | None) -> Transition | None:
        """FOLLOW or SETTLE on a plan that ends on a rounded facade: how far the robot has
        been carried round the building past the plan's first facade (in the plan's sense,
        read from the way along the wall beside it; one corner is a quarter turn). Past
        `rounded_corner` the plan's corner is behind, whatever the labels flicker; past
        `max_rounding` the robot is rounding a corner the plan does not name, and stops on
        the facade it is on."""
        rounded = self._rounding(wall)
        if rounded is None:
            return None
        last = len(self.steps) - 1
        if rounded > self.facade.max_rounding:
            self.position, self.phase = len(self.steps), Phase.BRAKE
            return Transition.ROUNDED_TOO_FAR
        if rounded < self.facade.rounded_corner:
            return None
        if self.position < last:
            self.position, self.advanced_at = last, t
            return Transition.CORNER_BEHIND
        if self.position == last and current == ALONG_BUILDING:
            self.position, self.phase, self.advanced_at = len(self.steps), Phase.SETTLE, t
            return Transition.FINAL_FACADE
        return None

    def _settle(self, t: float, ranges: np.ndarray) -> Transition | None:
        """SETTLE: brake once settled long enough, once the next region is read for
        `beyond_steps`, or, along a final facade, level with the wall's middle."""
        if self.phase is not Phase.SETTLE:
            return None
        if t - self.advanced_at < settle_duration(self.final, self.settle_config) \
                and self.beyond < self.settle_config.beyond_steps and not self._at_final_facade_middle(ranges):
            return None
        self.phase = Phase.BRAKE
        return Transition.SETTLE_END

    def _stop_if_slow(self, speed: float) -> Transition | None:
        """BRAKE: done once slower than `done_speed` (m/s)."""
        if self.phase is not Phase.BRAKE or speed >= self.settle_config.done_speed:
            return None
        self.phase, self.reason = Phase.DONE, f"reached {self.final.goal}"
        return Transition.STOPPED

    def _count_arms(self, current: str, ranges: np.ndarray) -> None:
        """While crossing a core, the most open directions the scan showed."""
        if self.steps[self.position].goal in CROSSING_GOALS and current == IN_INTERSECTION:
            reach = 0.99 * self.spec.range_max if self.config.arm_range is None else self.config.arm_range
            self.arms = max(self.arms, open_directions(ranges >= reach))

    def _confirmed(self, t: float, reached: int, current: str, travel: TravelAverage) -> bool:
        cfg = self.config
        dwelt = t - self.advanced_at >= cfg.min_dwell or self.position == 0
        return (self._confirming.count >= cfg.confirm_steps and dwelt
                and heading_agrees(self.steps[reached], travel, cfg)
                and not returned_too_soon(behaviour_runs(self.history), current, cfg))

    def _backtracking(self, t: float) -> bool:
        """Whether to go back to the plan's first facade (the robot met the building at the
        corner beyond it and reads the next facade first): round the corner the other way
        until the first facade is read, then the guard turns the robot round. After
        `backtrack_time` without finding it, the robot goes on from the facade it is on."""
        if self.facade.backtrack_time is None:
            return False
        self.back_since = t if self.back_since is None else self.back_since
        return t - self.back_since < self.facade.backtrack_time

    def _going_back(self, t: float) -> bool:
        return self.back_since is not None and t - self.back_since < self.facade.backtrack_time

    def _advance_to(self, t: float, reached: int, ahead: int, wall: Wall | None) -> Transition:
        """Move past the confirmed step `reached` (and `ahead` more), or back to a bend's
        entry; SETTLE after the final step."""
        back = bend_entry(self.steps, reached, self.arms, self.config)
        transition = (Transition.UNDO_BEND if back is not None else Transition.FACADE_BEYOND_CORNER if ahead
                      else Transition.SKIP if reached > self.position else Transition.ADVANCE)
        self.position = (reached + 1 if back is None else back) + ahead
        self._note_first_facade(reached, ahead, wall)
        self.back_since = None
        if self.position >= len(self.steps):
            self.phase = Phase.SETTLE
        self.advanced_at = t
        self._confirming = _Confirmation()
        if self.position >= len(self.steps) or self.steps[self.position].goal not in CROSSING_GOALS:
            self.arms = 0
        return transition

    def _note_first_facade(self, reached: int, ahead: int, wall: Wall | None) -> None:
        """On first confirming a facade of a building the plan rounds, remember the way
        along the plan's first facade (a quarter turn back when the robot is already on the
        one beyond the corner); forget it on leaving the building's steps."""
        sense = self.senses[self.active_index]
        if not sense:
            self.facade_ref = None
            return
        if self.facade_ref is None and self.steps[reached].goal == ALONG_BUILDING and wall is not None:
            self.facade_ref = wall.way_along(sense) - sense * (np.pi / 2) * (ahead == 2)

    def _passed_final_unnamed(self, t: float, current: str) -> bool:
        """Whether, on the final step, the robot has read a region beyond the final one for
        `beyond_time` (since the step began): it drove into the final region, the only way
        there, and on, while the classifier never named it."""
        cfg = self.config
        if cfg.beyond_time is None or self.position != len(self.steps) - 1 or not beyond_final(self.final, current):
            return False
        steps_on_final = round((t - self.advanced_at) / self.dt)
        return min(self.beyond, steps_on_final) * self.dt >= cfg.beyond_time

    def _rounding(self, wall: Wall | None) -> float | None:
        """rad round the final building past the plan's first facade, or None: rounding
        rules off, a plan that does not end on a rounded facade, the first facade not known
        yet, no wall near, or a phase past settling."""
        sense = self.senses[-1]
        if self.facade.max_rounding is None or not sense or self.final.goal != ALONG_BUILDING \
                or self.facade_ref is None or self.phase not in (Phase.FOLLOW, Phase.SETTLE) or wall is None:
            return None
        return float(wrap(wall.way_along(sense) - self.facade_ref)) * sense

    def _at_final_facade_middle(self, ranges: np.ndarray) -> bool:
        return (self.facade.middle and self.final.goal == ALONG_BUILDING
                and past_facade_middle(ranges, self.spec, min_ahead=self.facade.middle_min_ahead))
