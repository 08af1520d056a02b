"""The semantic navigator (DESIGN.md section 1; paper sections II and III-A).

Built from a perception model, the landmark transition policies and a plan. Each control
step it takes (scan, yaw, velocity), never a metric position, and returns a world-frame
acceleration and its state:

1. the live classifier names the scan's behaviour; a temporal smoother steadies it;
2. the plan cursor advances from subgoal (C_s, C_g) to the next when the smoothed
   behaviour has been C_g for `confirm_steps` steps (or the goal of one of the next
   `skip_ahead` steps, when the classifier missed a short region in between), not
   sooner than `min_dwell` after the previous advance, and, for the entries of a bridge
   or an intersection (`heading_gated`), only while the robot travels within
   `heading_tolerance` of the step's bearing: the plan's one metric hint rules out a
   road bend read as a junction arm, or the way back read as the next landmark. A
   crossing whose core never showed `junction_arms` open directions in the scan was a
   road bend read as a junction, and the cursor goes back to the junction's entry. A
   corner read again less than `return_dwell` after the robot rounded it onto a facade
   is that corner, not the plan's next one;
3. the policy of the active pair's landmark (the goal's, else the start's) is asked for an
   acceleration from (scan, velocity, yaw, C_t, C_s, C_g, bearing), and a LiDAR
   braking filter (`semnav.nav.safety`) caps it so that the robot can always stop
   short of what the scan shows. On road steps and in a junction's core (`steer_from`)
   the bearing handed over is the open way ahead nearest the plan's bearing (`steer`):
   centroid bearings can point across a road that bends on its way to the next landmark,
   and a rotated map's bearing between two of a core's arms;
   Round a building the plan names a facade, not a label: the sense in which its
   bearings turn round the corner (`rounding_senses`: clockwise or not) survives every
   map distortion, so on building steps the policy is handed the way along the wall
   beside the robot in that sense (`facade_sense`), and a robot travelling along it the
   other way is turned round (`facade_guard`; the learned policy follows its momentum
   more than its bearing). The way along the wall also says which facade it is on: the
   first one read whose way matches the bearing beyond the corner is that facade (the
   robot met the building at the corner, `facade_identify`); a quarter turn round from
   the first facade puts the plan's corner behind, whatever the labels flicker, and more
   than `max_rounding` means a corner the plan does not name: the robot stops;
4. once the plan's final behaviour is confirmed, it drives on for up to `settle_time`
   (`settle_time_open` into road or open space, whose edges the classifier names a few
   metres early) unless it sees the next region already or, along a final facade, the
   scan shows it level with the wall's middle; then it brakes to a stop and reports done.
   Time spent reading the region beyond the final one just before (a road read as the
   next bridge's approach) counts as settling (`settle_credit`), and `beyond_time` of it
   on the final step ends the plan: the final region was passed unnamed. It reports
   failed when stuck (no progress for `stuck_time`) or lost (in a behaviour that is
   neither C_s, C_g nor adjacent to them for `lost_time`).

The navigator sees only the learned classifier, never ground truth; the mission runner
judges it by ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from semnav.maps.overhead import OverheadMap
from semnav.maps.plan import Plan
from semnav.nav.method import Observation, Status
from semnav.nav.safety import SafetyConfig, safe_accelerations
from semnav.sensors.scan import ScanSpec
from semnav.policy.tasks import CONNECTOR_POLICY, LANDMARKS
from semnav.vocabulary import BEHAVIOUR_ID, CONNECTORS, LANDMARK_OF, TRANSITIONS, are_adjacent

UNKNOWN = "unknown"


@dataclass(frozen=True)
class NavigatorConfig:
    """How the navigator turns classifications into plan progress."""

    smoothing: str = "mode"  # temporal smoothing of labels: "mode" or "hysteresis"
    smoothing_window: int = 5  # steps (0.5 s at 10 Hz)
    confirm_steps: int = 3  # smoothed steps in C_g before the subgoal counts as reached
    min_dwell: float = 2.5  # s after a subgoal is confirmed before the next can be: every region
    #                        is metres across, so faster sequences are flicker at a border
    return_dwell: float = 2.0  # s a region must have been read before a return to the one read just
    #                        before it counts (a rounded corner seen again from the next facade; 0: off) ...
    return_gated: tuple[str, ...] = ("around_building",)  # ... for a return to one of these
    skip_ahead: int = 2  # later plan steps whose goal also counts (a missed short region) ...
    skippable: tuple[str, ...] = ("road",)  # ... when the regions skipped are these
    settle_time: float = 4.0  # s the last policy keeps driving after the final behaviour is confirmed ...
    settle_time_open: float = 4.0  # s ... when that behaviour is road or open space (large, fuzzy edges)
    settle_exit_steps: int = 8  # smoothed steps in a region beyond the final one that end settling
    settle_credit: bool = True  # time spent reading a region beyond the final one just before the
    #                        final one was named counts as settling (a road read as the next bridge's
    #                        approach until near its end)
    beyond_time: float | None = 6.0  # s of reading a region beyond the final one, on the final step,
    #                        that end the plan: the final region was passed unnamed (None: never)
    facade_min_ahead: float = 3.0  # m of wall still ahead for the facade-middle stop: closer to its end
    #                        is the end of a facade the cursor reached early, not a middle to stop at
    facade_middle: bool = True  # along a final facade, settling also ends level with the middle of
    #                        the wall the scan shows beside the robot (short facades end in a corner)
    stop_gain: float = 2.0  # 1/s, braking a = -stop_gain * v once settled in the final behaviour
    done_speed: float = 0.05  # m/s below which a braking robot has stopped
    stuck_speed: float = 0.15  # m/s; slower than this for stuck_time is no progress
    stuck_time: float = 20.0  # s
    lost_time: float = 60.0  # s in a behaviour unrelated to the active pair before giving up (rural
    #                        roads read as a deck for over 25 s, with the robot on the right road)
    fallback_landmark: str = CONNECTOR_POLICY  # policy for pairs with no landmark (road <-> open space)
    heading_tolerance: float | None = np.deg2rad(60.0)  # rad; entering a gated behaviour counts only
    #                        while the robot travels within this of the step's bearing (None: off)
    heading_gated: tuple[str, ...] = ("approach_bridge", "enter_intersection", "in_intersection")
    heading_time: float = 1.0  # s, time constant of the travel-direction average
    max_accel: float = 2.0  # m/s^2 per axis: every command is clipped to this (the robot's limit)
    safety: SafetyConfig | None = SafetyConfig()  # LiDAR braking filter on the policy's command (None: off)
    open_range: float = 12.0  # m; on steered steps, a beam at least this long sees an open way
    steer: bool = True  # on steered steps, hand the policy the open way nearest the bearing
    steer_from: tuple[str, ...] = ("road", "in_intersection")  # steered: the steps starting in these
    steer_turn: float = np.deg2rad(100.0)  # rad; open beams further than this from the travel direction
    #                        are the way back, never taken
    junction_arms: int = 3  # open directions a junction's core shows (counted while the robot reads
    #                        in_intersection); a crossing that showed fewer was a road bend, undone (0: off)
    arm_range: float | None = None  # m; a beam this long looks down an arm (None: no return at all,
    #                        within 1% of the scan's range_max; a bend's end wall, metres off, is not an arm)
    facade_sense: bool = True  # on building steps, steer along the wall beside the robot in the sense
    #                        (clockwise or not) in which the plan's bearings turn round the corner
    facade_range: float = 6.0  # m; a return this close on a building step is the wall to follow
    facade_standoff: float = 2.0  # m from the wall the steering holds (the middle of a facade's 4 m band)
    facade_gain: float = np.deg2rad(20.0)  # rad per metre off the standoff, turned toward or away from the wall
    facade_guard: bool = True  # ... and a robot travelling along that wall against the sense is turned
    #                        round (accelerated at turn_accel along the wall) whatever the policy asks
    turn_accel: float = 2.0  # m/s^2
    max_rounding: float | None = np.deg2rad(135.0)  # rad round a final building past its first facade
    #                        (one corner: a quarter turn) beyond which the robot stops (None: no rounding rules)
    rounded_corner: float = np.deg2rad(60.0)  # rad round past the first facade that put the plan's corner behind
    backtrack_time: float | None = 15.0  # s a robot that met the building beyond the plan's first facade
    #                        spends going back to it before it goes on from where it is (None: never back)
    facade_identify: bool = True  # a facade reached before the plan's corner whose way along matches the
    #                        bearing beyond that corner is the facade beyond it (the robot met the
    #                        building at that corner)


@dataclass
class NavigatorState:
    """What the navigator reports each step."""

    behaviour: str  # smoothed behaviour the navigator acts on
    raw_behaviour: str  # this step's classification
    confidence: float
    subgoal: int  # index of the active plan step
    start: str  # C_s of the active step
    goal: str  # C_g of the active step
    bearing: float  # rad, world frame
    policy: str  # landmark policy in use
    status: Status
    reason: str = ""


@dataclass
class _Counters:
    in_goal: int = 0
    reaching: int | None = None  # the plan step whose goal is being confirmed
    advanced_at: float = 0.0  # s, when the plan cursor last advanced
    settled: bool = False  # the final behaviour's settling is over: brake from now on
    settled_before: float = 0.0  # s of settling already done before the final behaviour was named
    beyond: int = 0  # consecutive steps in a behaviour past the plan's final one
    slow_since: float | None = None
    travel: np.ndarray = field(default_factory=lambda: np.zeros(2))  # m/s, averaged velocity
    lost_since: float | None = None
    arms: int = 0  # most open directions seen while reading in_intersection during a crossing
    facade_ref: float | None = None  # rad, the way along the plan's first facade of this building, in its sense
    back_since: float | None = None  # s, since when the robot goes back to the plan's first facade
    history: list[tuple[float, str, int]] = field(default_factory=list)  # (t, smoothed, subgoal) on changes


class SemanticNavigator:
    """Plan execution from behaviours: `reset(plan)`, then `step(scan, yaw, velocity)`.

    It also implements the mission runner's Method interface (`reset(map, plan, yaw)`,
    `act(observation)`, `status`, `info`)."""

    name = "semantic"
    uses_true_pose = False

    def __init__(self, classifier, policies, config: NavigatorConfig = NavigatorConfig(), dt: float = 0.1,
                 spec: ScanSpec | None = None) -> None:
        """`classifier`: has `predict(scan) -> Prediction(label, confidence, ...)`.
        `policies`: a mapping landmark -> policy with `act(scan, velocity, yaw, current,
        start, goal, bearing) -> (N, 2)`. `spec`: the scans' layout, for the safety filter
        (default: the classifier's `spec`, else the default ScanSpec)."""
        from semnav.perception.classifier import BehaviourSmoother

        self.classifier = classifier
        self._policies = policies
        self.config = config
        self.dt = dt
        self.spec = spec or getattr(classifier, "spec", None) or ScanSpec()
        self.smoother = BehaviourSmoother(config.smoothing_window, config.smoothing)
        self.plan: Plan | None = None

    @classmethod
    def from_defaults(cls, config: NavigatorConfig = NavigatorConfig()) -> "SemanticNavigator":
        """The navigator on the shipped perception model and landmark policies (loaded once
        per process and shared: they hold no per-mission state)."""
        return cls(*default_models(), config)

    # --- Method interface ----------------------------------------------------------------
    def reset(self, overhead_map: OverheadMap | None, plan: Plan, start_yaw: float = 0.0) -> None:
        self.plan = plan
        self.smoother.reset()
        self._subgoal = 0
        self._known = plan.steps[0].start
        self._status = Status.RUNNING
        self._reason = ""
        self._t = 0.0
        self._c = _Counters()
        self._state: NavigatorState | None = None
        self._senses = rounding_senses(plan)
        self._wall_tangent: float | None = None  # rad, the way along the wall in the plan's sense, this step

    def act(self, observation: Observation) -> np.ndarray:
        accel, _ = self.step(observation.scan, observation.yaw, observation.velocity)
        return accel

    @property
    def status(self) -> Status:
        return self._status

    @property
    def info(self) -> dict:
        s = self._state
        return {} if s is None else {"subgoal": s.subgoal, "behaviour": s.behaviour, "reason": s.reason,
                                     "transitions": [(round(t, 1), b, g) for t, b, g in self._c.history]}

    # --- the robot-facing seam -----------------------------------------------------------
    def step(self, scan: np.ndarray, yaw: float, velocity: np.ndarray) -> tuple[np.ndarray, NavigatorState]:
        """One control step: the world-frame acceleration (2,) and the navigator's state.
        The command is finite and within `max_accel` for any input: a scan of the wrong
        length, or a non-finite yaw or velocity, is a fault (status failed, with the
        reason) and the command brakes, or is zero when the velocity itself is unknown."""
        return self._batch([self], [scan], [velocity], [yaw])[0], self._state

    @staticmethod
    def act_batch(navigators: list["SemanticNavigator"], observations: list[Observation]) -> np.ndarray:
        """`act` for many navigators at once: one classifier call for all scans and one
        policy call per landmark, so a batch of missions costs little more than one."""
        return SemanticNavigator._batch(navigators, [o.scan for o in observations],
                                        [o.velocity for o in observations], [o.yaw for o in observations])

    @staticmethod
    def _batch(navigators, scans, velocities, yaws) -> np.ndarray:
        """Each scan through its navigator's scan contract once (the same ranges go to the
        classifier, the cursor, the policy and the safety filter); faults set aside; then
        one classifier call per classifier and the commands."""
        n = len(navigators)
        ranges = np.zeros((n, navigators[0].spec.n_beams)) if n else np.zeros((0, 36))
        velocity, yaw = np.zeros((n, 2)), np.zeros(n)
        fault = [""] * n
        for k, nav in enumerate(navigators):
            v = np.asarray(velocities[k], dtype=np.float64).reshape(-1)
            try:
                ranges[k] = nav.spec.contract(scans[k])[0]
            except ValueError:
                fault[k] = f"scan has shape {np.shape(scans[k])}; expected ({nav.spec.n_beams},)"
            if v.shape != (2,) or not np.isfinite(v).all():
                fault[k] = "odometry fault: the velocity is not two finite numbers"
            elif not np.isfinite(yaw_k := float(np.asarray(yaws[k], dtype=np.float64).reshape(-1)[0])):
                fault[k] = "odometry fault: the yaw is not finite"
            else:
                velocity[k], yaw[k] = v, yaw_k
        healthy = [k for k in range(n) if not fault[k]]
        accel = np.zeros((n, 2))
        by_classifier: dict[int, list[int]] = {}
        for k in healthy:
            by_classifier.setdefault(id(navigators[k].classifier), []).append(k)
        labels, confidence = {}, {}
        for members in by_classifier.values():
            scans_in = ranges[members[0]] if len(members) == 1 else ranges[members]
            pred = navigators[members[0]].classifier.predict(scans_in)
            label, conf = np.atleast_1d(pred.label), np.atleast_1d(pred.confidence)
            for j, k in enumerate(members):
                labels[k], confidence[k] = str(label[j]), float(conf[j])
        if healthy:
            accel[healthy] = SemanticNavigator._accelerations(
                [navigators[k] for k in healthy], ranges[healthy], velocity[healthy], yaw[healthy],
                [labels[k] for k in healthy], [confidence[k] for k in healthy])
        for k in range(n):
            nav = navigators[k]
            if fault[k]:
                nav._fail(fault[k])
                accel[k] = -nav.config.stop_gain * velocity[k]
            limit = nav.config.max_accel
            accel[k] = np.clip(np.nan_to_num(accel[k], nan=0.0, posinf=limit, neginf=-limit), -limit, limit)
        return accel

    def _fail(self, reason: str) -> None:
        """Stop for a fault the navigator cannot act through (bad odometry or scan)."""
        if self.plan is None:
            raise RuntimeError("call reset(plan) before step()")
        if self._status is Status.RUNNING:
            self._status, self._reason = Status.FAILED, reason
        step = self.plan.steps[min(self._subgoal, len(self.plan.steps) - 1)]
        self._state = NavigatorState(self._known, UNKNOWN, 0.0, min(self._subgoal, len(self.plan.steps) - 1),
                                     step.start, step.goal, float(step.bearing), "", self._status, self._reason)

    @staticmethod
    def _accelerations(navigators, scans, velocity, yaw, labels, confidence) -> np.ndarray:
        """Commands from contracted `scans` (N, n_beams) and finite velocity and yaw."""
        accel = np.zeros((len(navigators), 2))
        asks: dict[int, tuple[object, list[int], list[tuple[int, int, int, float]]]] = {}
        filtered: dict[tuple[int, int], list[int]] = {}  # driven robots by (safety config, scan layout)
        for k, nav in enumerate(navigators):
            request = nav._advance(labels[k], confidence[k], velocity[k], scans[k], yaw[k])
            if request is None:
                accel[k] = -nav.config.stop_gain * velocity[k]
                continue
            policy = nav._policy(nav._state.policy)
            entry = asks.setdefault(id(policy), (policy, [], []))
            entry[1].append(k)
            entry[2].append(request)
            if nav.config.safety is not None:
                filtered.setdefault((id(nav.config.safety), id(nav.spec)), []).append(k)
        for policy, members, requests in asks.values():
            cur, start, goal, bearing = (np.array(col) for col in zip(*requests))
            accel[members] = policy.act(scans[members], velocity[members], yaw[members], cur, start, goal, bearing)
        accel = np.nan_to_num(accel, nan=0.0, posinf=0.0, neginf=0.0)  # a broken model asks for nothing
        for k, nav in enumerate(navigators):
            if nav.config.facade_guard and nav._status is Status.RUNNING and nav._wall_tangent is not None:
                way = np.array([np.cos(nav._wall_tangent), np.sin(nav._wall_tangent)])
                if float(velocity[k] @ way) < 0.0:
                    accel[k] = nav.config.turn_accel * way
        for members in filtered.values():
            nav = navigators[members[0]]
            accel[members] = safe_accelerations(scans[members], yaw[members], velocity[members], accel[members],
                                                nav.spec, nav.config.safety)
        return accel

    def _advance(self, label: str, confidence: float, velocity: np.ndarray, ranges: np.ndarray,
                 yaw: float) -> tuple[int, int, int, float] | None:
        """Update the plan cursor and watchdogs with this step's classification and sanitised
        `ranges`; returns the policy's (C_t, C_s, C_g ids, bearing), or None when the
        navigator should brake."""
        if self.plan is None:
            raise RuntimeError("call reset(plan) before step()")
        cfg = self.config
        smoothed = self.smoother.update(label)
        if smoothed != UNKNOWN:
            self._known = smoothed
        current = self._known
        steps = self.plan.steps
        self._c.beyond = self._c.beyond + 1 if self._beyond_final(current) else 0

        if self._status is Status.RUNNING and self._subgoal < len(steps):
            reached = self._reached(current)
            if reached is not None and reached == self._c.reaching:
                self._c.in_goal += 1
            else:
                self._c.reaching, self._c.in_goal = reached, int(reached is not None)
            dwelt = self._t - self._c.advanced_at >= cfg.min_dwell or self._subgoal == 0
            self._c.travel += min(1.0, self.dt / cfg.heading_time) * (velocity - self._c.travel)
            if steps[self._subgoal].goal in _CROSSING and current == "in_intersection":
                reach = 0.99 * self.spec.range_max if cfg.arm_range is None else cfg.arm_range
                arms = open_directions(ranges >= reach)
                self._c.arms = max(self._c.arms, arms)
            if reached is not None and self._c.in_goal >= cfg.confirm_steps and dwelt \
                    and self._heading_agrees(steps[reached]) and not self._back_too_soon(current):
                ahead = self._facade_ahead(reached, ranges, yaw)
                if ahead and self._backtracking():
                    self._c.reaching, self._c.in_goal = None, 0  # not the plan's first facade: go back to it
                else:
                    self._advance_to(reached, ahead, ranges, yaw)
            elif self._passed_final_unnamed(current):
                self._subgoal, self._c.settled = len(steps), True
                self._c.advanced_at = self._t

        step_index = min(self._subgoal, len(steps) - 1)
        active = steps[step_index]
        speed = float(np.linalg.norm(velocity))
        request, policy_name = None, ""
        # Settling ends early once the classifier sees a behaviour that can follow the final
        # one (the next landmark's entry) for confirm_steps; a flicker, one back to the
        # previous behaviour or its landmark (an approach_bridge read in a bridge's exit
        # road), or one that cannot follow it (an exit_intersection read there) does not.
        final = steps[-1]
        rounded = self._rounding(ranges, yaw)
        if rounded is not None and self._status is Status.RUNNING:
            if rounded > cfg.max_rounding:
                self._subgoal, self._c.settled = len(steps), True
            elif rounded >= cfg.rounded_corner and self._subgoal < len(steps) - 1:
                self._subgoal, self._c.advanced_at = len(steps) - 1, self._t  # the plan's corner is behind
            elif rounded >= cfg.rounded_corner and self._subgoal == len(steps) - 1 and current == "along_building":
                self._subgoal, self._c.advanced_at = len(steps), self._t  # along the facade beyond it
        settle_time = self._settle_time()
        settled_for = self._t - self._c.advanced_at + self._c.settled_before
        settling = (self._subgoal >= len(steps) and settled_for < settle_time
                    and self._c.beyond < cfg.settle_exit_steps and not self._c.settled
                    and not (cfg.facade_middle and final.goal == "along_building"
                             and past_facade_middle(ranges, self.spec, min_ahead=cfg.facade_min_ahead)))
        self._c.settled |= self._subgoal >= len(steps) and not settling
        if self._subgoal >= len(steps) and not settling:
            if speed < cfg.done_speed and self._status is Status.RUNNING:
                self._status, self._reason = Status.DONE, f"reached {steps[-1].goal}"
        elif self._status is Status.RUNNING:
            policy_name = self._landmark(active.start, active.goal)
            request = (BEHAVIOUR_ID[current], BEHAVIOUR_ID[active.start], BEHAVIOUR_ID[active.goal],
                       self._steered(active, ranges, yaw))
            if not settling:
                self._watchdogs(current, active, speed)

        if not self._c.history or self._c.history[-1][1:] != (current, self._subgoal):
            self._c.history.append((self._t, current, self._subgoal))
        self._t += self.dt
        self._state = NavigatorState(current, str(label), float(confidence), step_index, active.start,
                                     active.goal, float(active.bearing), policy_name, self._status, self._reason)
        return request if self._status is Status.RUNNING else None

    # --- helpers ---------------------------------------------------------------------------
    def _reached(self, current: str) -> int | None:
        """The plan step whose goal the robot is in: the active one, or one of the next
        `skip_ahead` when the classifier missed a short `skippable` region in between (the
        few metres of road between one landmark's exit and the next one's approach).
        Never while still in the active start. Intersection cores are not skippable: a
        road L-bend read as an arm and then an exit would otherwise count as a crossing.
        Nor are building regions: a robot that rounds a corner before it has been along
        the facade has not done what the plan said, and must go back along it."""
        steps, p = self.plan.steps, self._subgoal
        if current == steps[p].goal:
            return p
        if current == steps[p].start:
            return None
        for k in range(p + 1, min(p + 1 + self.config.skip_ahead, len(steps))):
            if steps[k - 1].goal not in self.config.skippable:
                return None
            if current == steps[k].goal:
                return k
        return None

    def _back_too_soon(self, current: str) -> bool:
        """Whether `current` is the behaviour read just before the run that preceded it, and
        that run lasted less than `return_dwell`: the robot is still beside the region it
        left (a corner it has just rounded, seen again from the facade beyond it)."""
        if not self.config.return_dwell or current not in self.config.return_gated:
            return False
        runs = self._runs()
        if len(runs) < 3 or runs[-1][1] != current or runs[-3][1] != current:
            return False
        return runs[-1][0] - runs[-2][0] < self.config.return_dwell

    def _passed_final_unnamed(self, current: str) -> bool:
        """Whether, on the final step, the robot has read a region beyond the final one for
        `beyond_time` (since the step began): it drove into the final region, the only way
        there, and on, while the classifier never named it."""
        cfg = self.config
        if cfg.beyond_time is None or self._subgoal != len(self.plan.steps) - 1 or not self._beyond_final(current):
            return False
        steps_on_final = round((self._t - self._c.advanced_at) / self.dt)
        return min(self._c.beyond, steps_on_final) * self.dt >= cfg.beyond_time

    def _settle_time(self) -> float:
        final = self.plan.steps[-1].goal
        return self.config.settle_time_open if final in CONNECTORS else self.config.settle_time

    def _beyond_final(self, behaviour: str) -> bool:
        """Whether `behaviour` can follow the plan's final one as the next region (the next
        landmark's entry): not the final step's start, nor anything of its landmark."""
        final = self.plan.steps[-1]
        return ((final.goal, behaviour) in TRANSITIONS and behaviour != final.start
                and LANDMARK_OF[behaviour] != LANDMARK_OF[final.start])

    def _time_beyond_before_final(self) -> float:
        """Seconds the smoothed behaviour read a region beyond the final one, without a
        break, just before this run of the final one: a road read as the next bridge's
        approach until near its end. That driving was in the final region or past it."""
        runs = self._runs()
        final_from = runs.pop()[0] if runs and runs[-1][1] == self.plan.steps[-1].goal else self._t
        beyond_from = final_from
        while runs and self._beyond_final(runs[-1][1]):
            beyond_from = runs.pop()[0]
        return final_from - beyond_from

    def _runs(self) -> list[tuple[float, str]]:
        """(start time s, behaviour) of each run of one smoothed behaviour so far, oldest
        first (the history also records plan advances within a run)."""
        history = self._c.history
        return [(t, b) for k, (t, b, _) in enumerate(history) if k == 0 or history[k - 1][1] != b]

    def _bend_undone(self, reached: int) -> int | None:
        """The plan step to go back to when the crossing just completed (`reached` leaves an
        intersection core) never showed `junction_arms` open directions: a road bend, whose
        two legs the classifier can read as an intersection's arms. The cursor returns to
        the step that enters the intersection, and the robot drives on along the road."""
        steps, cfg = self.plan.steps, self.config
        if not cfg.junction_arms or steps[reached].goal != "exit_intersection" or self._c.arms >= cfg.junction_arms:
            return None
        entries = [k for k in range(reached + 1) if steps[k].goal == "enter_intersection"]
        return entries[-1] if entries else None

    def _advance_to(self, reached: int, ahead: int, ranges: np.ndarray, yaw: float) -> None:
        """Move the cursor past the confirmed step `reached` (and `ahead` more)."""
        steps, cfg = self.plan.steps, self.config
        back = self._bend_undone(reached)
        self._subgoal = (reached + 1 if back is None else back) + ahead
        self._note_first_facade(reached, ahead, ranges, yaw)
        self._c.back_since = None
        if self._subgoal >= len(steps) and cfg.settle_credit:
            self._c.settled_before = min(self._time_beyond_before_final(), self._t - self._c.advanced_at)
        self._c.advanced_at = self._t
        self._c.reaching, self._c.in_goal = None, 0
        self._c.lost_since = None
        if self._subgoal >= len(steps) or steps[self._subgoal].goal not in _CROSSING:
            self._c.arms = 0

    def _backtracking(self) -> bool:
        """Whether to go back to the plan's first facade (the robot met the building at the
        corner beyond it and reads the next facade first): round the corner the other way
        until the first facade is read, then the guard turns the robot round. After
        `backtrack_time` without finding it, the robot goes on from the facade it is on."""
        cfg, c = self.config, self._c
        if cfg.backtrack_time is None:
            return False
        c.back_since = self._t if c.back_since is None else c.back_since
        return self._t - c.back_since < cfg.backtrack_time

    def _facade_ahead(self, reached: int, ranges: np.ndarray, yaw: float) -> int:
        """Plan steps to skip when the facade just reached (`reached` enters along_building
        before the plan's corner) is already the one beyond the corner: a robot that met
        the building at that corner rounds it before it reads the first facade. The way
        along a wall in the plan's sense points toward the corner on the first facade and
        away from it on the next, so when the wall beside the robot runs nearer the bearing
        of the step after the corner (around -> along) than of the step to it (along ->
        around), it is 2 steps ahead; else 0."""
        steps, cfg = self.plan.steps, self.config
        sense = self._senses[reached]
        if not cfg.facade_identify or not sense or reached + 2 >= len(steps) or steps[reached].goal != "along_building":
            return 0
        to_corner, beyond = steps[reached + 1], steps[reached + 2]
        wall = nearest_wall(ranges, self.spec, cfg.facade_range)
        if (to_corner.goal, beyond.goal) != ("around_building", "along_building") or wall is None:
            return 0
        way = yaw + self.spec.angles[wall[0]] - sense * np.pi / 2
        return 2 if abs(_wrap(way - beyond.bearing)) < abs(_wrap(way - to_corner.bearing)) else 0

    def _way_along_wall(self, ranges: np.ndarray, yaw: float, sense: int) -> float | None:
        """rad, world frame: the way along the wall nearest the robot in `sense`, or None."""
        wall = nearest_wall(ranges, self.spec, self.config.facade_range)
        return None if wall is None else float(yaw + self.spec.angles[wall[0]] - sense * np.pi / 2)

    def _note_first_facade(self, reached: int, ahead: int, ranges: np.ndarray, yaw: float) -> None:
        """On first confirming a facade of a building the plan rounds, remember the way
        along the plan's first facade (a quarter turn back when the robot is already on the
        one beyond the corner); forget it on leaving the building's steps."""
        sense = self._senses[min(self._subgoal, len(self._senses) - 1)]
        if not sense:
            self._c.facade_ref = None
            return
        if self._c.facade_ref is None and self.plan.steps[reached].goal == "along_building":
            way = self._way_along_wall(ranges, yaw, sense)
            if way is not None:
                self._c.facade_ref = way - sense * (np.pi / 2) * (ahead == 2)

    def _rounding(self, ranges: np.ndarray, yaw: float) -> float | None:
        """rad the robot has been carried round a building the plan ends at, past the plan's
        first facade (in the plan's sense; one corner is a quarter turn), read from the way
        along the wall beside it; None when the plan does not end on a rounded facade, the
        first facade is not known yet, no wall is near or the robot has settled. Along the
        final facade it reads a quarter turn: the final step is done (whatever the labels
        flicker at the corner); past `max_rounding` the robot is rounding a corner the plan
        does not name, and stops on the facade it is on."""
        cfg, steps = self.config, self.plan.steps
        sense = self._senses[-1]
        if cfg.max_rounding is None or not sense or steps[-1].goal != "along_building" \
                or self._c.facade_ref is None or self._c.settled:
            return None
        way = self._way_along_wall(ranges, yaw, sense)
        return None if way is None else float(_wrap(way - self._c.facade_ref)) * sense

    def _heading_agrees(self, step) -> bool:
        """False when `step` enters a gated behaviour while the robot travels away from its
        bearing (a road L-bend read as an intersection arm, or the way back to a bridge), or
        does not travel at all (a start at the edge of a core, read as inside it)."""
        cfg = self.config
        if cfg.heading_tolerance is None or step.goal not in cfg.heading_gated:
            return True
        if float(np.linalg.norm(self._c.travel)) < cfg.stuck_speed:
            return False  # no direction of travel yet: the start of a mission, or held up
        heading = np.arctan2(self._c.travel[1], self._c.travel[0])
        return abs(_wrap(heading - step.bearing)) <= cfg.heading_tolerance

    def _steered(self, step, ranges: np.ndarray, yaw: float) -> float:
        """The bearing handed to the policy for `step`. On a step that starts in one of
        `steer_from` it is the open beam (one that reads at least `open_range`) closest to the
        plan's bearing, among those within `steer_turn` of the direction of travel: the road
        leads to the next landmark, and centroid bearings can point across it (a road that
        bends on the way) or back along it, where the policy alone turned round; in a
        junction's core, a bearing between two arms (a rotated map) sent the policy down the
        wrong one. No open beam, no travel yet, or any other step: the plan's bearing."""
        cfg, bearing = self.config, float(step.bearing)
        self._wall_tangent = None
        sense = self._senses[min(self._subgoal, len(self._senses) - 1)] * (-1 if self._c.back_since is not None else 1)
        if cfg.facade_sense and sense and step.goal in _FACADE and step.start in _AT_BUILDING:
            return self._along_wall(ranges, yaw, bearing, sense)
        moving = float(np.linalg.norm(self._c.travel)) >= cfg.stuck_speed
        if not cfg.steer or step.start not in cfg.steer_from or not moving:
            return bearing
        heading = np.arctan2(self._c.travel[1], self._c.travel[0])
        beams = yaw + self.spec.angles
        open_road = (np.abs(_wrap(beams - heading)) <= cfg.steer_turn) & (ranges >= cfg.open_range)
        if not open_road.any():
            return bearing
        candidates = beams[open_road]
        return float(_wrap(candidates[np.argmax(np.cos(candidates - bearing))]))

    def _along_wall(self, ranges: np.ndarray, yaw: float, bearing: float, sense: int) -> float:
        """The bearing along the wall nearest the robot, in the plan's `sense` round the
        building (+1 counter-clockwise, the building on the left), turned toward the wall
        when farther than `facade_standoff` and away when closer. No wall within
        `facade_range`: the plan's bearing."""
        cfg = self.config
        wall = nearest_wall(ranges, self.spec, cfg.facade_range)
        if wall is None:
            return bearing
        k, distance = wall
        to_wall = yaw + self.spec.angles[k]
        offset = np.clip(cfg.facade_gain * (distance - cfg.facade_standoff), -np.pi / 4, np.pi / 4)
        self._wall_tangent = float(_wrap(to_wall - sense * np.pi / 2))
        return float(_wrap(to_wall - sense * (np.pi / 2 - offset)))

    def _landmark(self, start: str, goal: str) -> str:
        return LANDMARK_OF[goal] or LANDMARK_OF[start] or self.config.fallback_landmark

    def _policy(self, landmark: str):
        return self._policies[landmark]

    def _watchdogs(self, current: str, active, speed: float) -> None:
        cfg, c, t = self.config, self._c, self._t
        if speed < cfg.stuck_speed:
            c.slow_since = t if c.slow_since is None else c.slow_since
            if t - c.slow_since >= cfg.stuck_time:
                self._status, self._reason = Status.FAILED, f"stuck for {cfg.stuck_time:.0f} s in {current}"
        else:
            c.slow_since = None
        related = current in (active.start, active.goal) or are_adjacent(current, active.start) \
            or are_adjacent(current, active.goal)
        if related:
            c.lost_since = None
        else:
            c.lost_since = t if c.lost_since is None else c.lost_since
            if t - c.lost_since >= cfg.lost_time:
                self._status, self._reason = Status.FAILED, (
                    f"lost: {current} for {cfg.lost_time:.0f} s while going {active.start} -> {active.goal}")


_CROSSING = ("in_intersection", "exit_intersection")  # step goals while a robot crosses a core
_FACADE = ("along_building", "around_building")  # step goals while a robot goes round a building
_AT_BUILDING = ("past_building", "along_building", "around_building")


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
        if (a.start, a.goal, b.goal) != ("along_building", "around_building", "along_building"):
            continue
        sense = 1 if float(_wrap(b.bearing - a.bearing)) > 0 else -1
        first, last = p, p + 1  # spread over the whole visit of this building
        while first > 0 and steps[first - 1].goal in _AT_BUILDING:
            first -= 1
        while last + 1 < len(steps) and steps[last + 1].start in _AT_BUILDING and steps[last + 1].goal in _FACADE:
            last += 1
        for k in range(first, last + 1):
            senses[k] = sense
    return senses


def _wrap(angle):
    """Angles (rad) wrapped into (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(angle)))


def nearest_wall(ranges: np.ndarray, spec: ScanSpec, max_range: float) -> tuple[int, float] | None:
    """(beam, range) of the nearest return closer than `max_range`, or None: beside a
    straight wall, the foot of the perpendicular to it."""
    hit = ranges < min(max_range, 0.99 * spec.range_max)
    if not hit.any():
        return None
    k = int(np.flatnonzero(hit)[np.argmin(ranges[hit])])
    return k, float(ranges[k])


def open_directions(open_beams: np.ndarray, min_beams: int = 2) -> int:
    """How many separate directions a scan sees open: the circular runs of at least
    `min_beams` True in a (n_beams,) mask of long returns (a single beam is a glimpse
    through a gap in a fence). Inside a fenced road 2 (ahead and behind), at a T junction
    3, at a crossroads 4; also 2 at a road's bend."""
    open_beams = np.asarray(open_beams, dtype=bool)
    if open_beams.all():
        return 1
    starts = np.flatnonzero(open_beams & ~np.roll(open_beams, 1))
    if len(starts) == 0:
        return 0
    closed = np.flatnonzero(~open_beams)
    ends = closed[np.searchsorted(closed, starts) % len(closed)]  # first closed beam after each start
    return int(np.sum((ends - starts) % len(open_beams) >= min_beams))


def past_facade_middle(scan: np.ndarray, spec: ScanSpec, max_offset: float = 6.0, band: float = 0.75,
                       min_extent: float = 4.0, min_ahead: float = 3.0) -> bool:
    """True when the robot is level with or past the middle of the wall beside it. The
    nearest return within 60 deg of either side (and `max_offset`) is the foot of the
    perpendicular to a straight wall, whatever the robot's heading; the returns within
    `band` of the line through it, perpendicular to that beam, are the wall. Past the
    middle: they reach no further ahead along it than behind. False when no wall at
    least `min_extent` long is beside the robot (a corner's point is none), and when the
    wall ends less than `min_ahead` ahead: a robot that close to a corner is at the end
    of a facade (the plan's cursor ran ahead on a flicker), not at the middle of one."""
    ranges = spec.sanitize(scan)
    angles = _wrap(spec.angles)
    hit = ranges < 0.99 * spec.range_max
    side = hit & (np.abs(np.abs(angles) - np.pi / 2) <= np.deg2rad(60.0)) & (ranges <= max_offset)
    if not side.any():
        return False
    foot = int(np.flatnonzero(side)[np.argmin(ranges[side])])
    normal = np.array([np.cos(angles[foot]), np.sin(angles[foot])])
    along = np.array([normal[1], -normal[0]]) * np.sign(normal[1])  # the wall's direction, forward-pointing
    points = ranges[:, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    wall = hit & (np.abs(points @ normal - ranges[foot]) <= band)
    s = points[wall] @ along
    if s.max() - s.min() < min_extent or s.max() < min_ahead:
        return False  # no wall, or one that ends beside the robot: not where to stop
    return float(s.max()) <= float(-s.min())


@lru_cache(maxsize=1)
def default_models():
    """(classifier, {landmark: policy}): the shipped perception model and disk policies."""
    import torch

    from semnav.perception.classifier import default_classifier
    from semnav.policy.inference import TransitionPolicy

    # A navigator runs one robot, or a few tens in a mission batch: torch's intra-op
    # thread pool gains nothing there, and its spinning workers starved the ray caster
    # (5 us -> 33 ms per call) and the policy itself (9 -> 140 ms per step, 25 robots) on
    # a 2-core machine.
    torch.set_num_threads(1)

    return default_classifier(), {lm: TransitionPolicy.load_default(lm) for lm in LANDMARKS}


def default_navigator() -> SemanticNavigator:
    """A fresh navigator on the shipped models: the mission runner's `semantic` method."""
    return SemanticNavigator.from_defaults()
