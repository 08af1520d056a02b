"""The semantic navigator (DESIGN.md section 1; paper sections II and III-A).

Built from a perception model, the landmark transition policies and a plan. Each control
step it takes (scan, yaw, velocity), never a metric position, and returns a world-frame
acceleration and its state. It only composes its parts, each with one job and its own
config:

1. `smoothing`: the live classifier names the scan's behaviour; a temporal smoother
   steadies it (`SmoothingConfig`), and the robot's velocity is averaged into its direction
   of travel;
2. `cursor`: the plan cursor, an explicit state machine (FOLLOW -> SETTLE -> BRAKE -> DONE,
   or FAILED) that confirms plan steps from the smoothed behaviours and the scan
   (`CursorConfig`, `SettleConfig`, and `FacadeConfig` for going round a building);
3. `steering`: the bearing handed to the policy, the open way nearest the plan's bearing
   on roads and in junction cores, along the wall on building steps (`SteeringConfig`,
   `FacadeConfig`), and the facade guard;
4. the policy of the active pair's landmark (the goal's, else the start's) asked for an
   acceleration from (scan, velocity, yaw, C_t, C_s, C_g, bearing), capped by the LiDAR
   braking filter (`semnav.nav.safety`) so that the robot can always stop short of what
   the scan shows (a denser safety scan where the sensor gives one, and, for a car, the
   returns that move told apart: `semnav.nav.safety.MovingReturns`);
5. `watchdogs`: stuck (no progress for `stuck_time`) or lost (in a behaviour that is
   neither C_s, C_g nor adjacent to them for `lost_time`) fail the mission
   (`WatchdogConfig`).

The navigator sees only the learned classifier, never ground truth; the mission runner
judges it by ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from semnav.errors import ConfigError
from semnav.maps.overhead import OverheadMap
from semnav.maps.plan import Plan
from semnav.nav.cursor import CONFIRMING, CursorConfig, Phase, PlanCursor, SettleConfig
from semnav.nav.geometry import wall_beside
from semnav.nav.method import Observation, Status
from semnav.nav.safety import MovingReturns, SafetyConfig, safe_accelerations
from semnav.nav.smoothing import LabelSmoother, SmoothingConfig, TravelAverage
from semnav.nav.steering import FacadeConfig, Steering, SteeringConfig, facade_guard
from semnav.nav.watchdogs import LostWatchdog, StuckWatchdog, WatchdogConfig
from semnav.perception.labelmap import UNKNOWN
from semnav.policy.tasks import CONNECTOR_POLICY, LANDMARKS
from semnav.sensors.scan import ScanSpec
from semnav.sim.car import TrackingController
from semnav.vocabulary import BEHAVIOUR_ID, LANDMARK_OF


@dataclass(frozen=True)
class NavigatorConfig:
    """The navigator's parts' configs, and the limits on every command it gives."""

    smoothing: SmoothingConfig = SmoothingConfig()
    cursor: CursorConfig = CursorConfig()
    settle: SettleConfig = SettleConfig()
    steering: SteeringConfig = SteeringConfig()
    facade: FacadeConfig = FacadeConfig()
    watchdog: WatchdogConfig = WatchdogConfig()
    safety: SafetyConfig | None = SafetyConfig()  # LiDAR braking filter on the policy's command (None: off)
    stop_gain: float = 2.0  # 1/s, braking a = -stop_gain * v in the final region and on a fault
    max_accel: float = 2.0  # m/s^2 per axis: every command is clipped to this (the robot's limit)
    fallback_landmark: str = CONNECTOR_POLICY  # policy for pairs with no landmark (road <-> open space)

    def __post_init__(self) -> None:
        if self.stop_gain <= 0 or self.max_accel <= 0:
            raise ConfigError(f"NavigatorConfig needs stop_gain > 0 1/s and max_accel > 0 m/s^2, got "
                              f"{self.stop_gain}, {self.max_accel}")
        if self.fallback_landmark not in LANDMARKS:
            raise ConfigError(f"NavigatorConfig.fallback_landmark must be one of {LANDMARKS}, got "
                              f"{self.fallback_landmark!r}")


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
    phase: Phase = Phase.FOLLOW  # the plan cursor's phase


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
        self.classifier = classifier
        self._policies = policies
        self.config = config
        self.dt = dt
        self.spec = spec or getattr(classifier, "spec", None) or ScanSpec()
        self.labels = LabelSmoother(config.smoothing)
        self.steering = Steering(self.spec, config.steering, config.facade)
        self.plan: Plan | None = None

    @classmethod
    def from_defaults(cls, config: NavigatorConfig = NavigatorConfig()) -> "SemanticNavigator":
        """The navigator on the shipped perception model and landmark policies (loaded once
        per process and shared: they hold no per-mission state)."""
        return cls(*default_models(), config)

    # --- Method interface ----------------------------------------------------------------
    def reset(self, overhead_map: OverheadMap | None, plan: Plan, start_yaw: float = 0.0) -> None:
        cfg = self.config
        self.plan = plan
        self.labels.reset(plan.steps[0].start)
        self.cursor = PlanCursor(plan, self.spec, cfg.cursor, cfg.settle, cfg.facade, self.dt)
        self.travel = TravelAverage(cfg.smoothing.travel_time, self.dt)
        self.stuck, self.lost = StuckWatchdog(cfg.watchdog), LostWatchdog(cfg.watchdog)
        self._t = 0.0
        self._state: NavigatorState | None = None
        # rad, the way along the wall in the plan's sense on the last step the steering was
        # asked for a bearing (None: no wall to guard); the guard reads it while running.
        self._wall_tangent: float | None = None
        self._movers: MovingReturns | None = None  # made on the first step, for the safety scan's layout
        # A car's tracking controller, replayed on the commands given (`TrackingController.aim`),
        # so that the safety filter knows the velocity the car is steering toward.
        safety = cfg.safety
        self._controller = None if safety is None or safety.car is None else TrackingController(safety.car,
                                                                                               safety.controller)

    def act(self, observation: Observation) -> np.ndarray:
        accel, _ = self.step(observation.scan, observation.yaw, observation.velocity, observation.safety_scan)
        return accel

    @property
    def status(self) -> Status:
        return self.cursor.status

    @property
    def info(self) -> dict:
        s = self._state
        return {} if s is None else {"subgoal": s.subgoal, "behaviour": s.behaviour, "reason": s.reason,
                                     "phase": s.phase.value,
                                     "transitions": [(round(t, 1), b, g) for t, b, g in self.cursor.history]}

    # --- the robot-facing seam -----------------------------------------------------------
    def step(self, scan: np.ndarray, yaw: float, velocity: np.ndarray,
             safety_scan: np.ndarray | None = None) -> tuple[np.ndarray, NavigatorState]:
        """One control step: the world-frame acceleration (2,) and the navigator's state.
        `safety_scan`: a denser scan (n,) of the same sensor, beam 0 on the scan's, that
        the safety filter reads instead of `scan` (None: the filter reads `scan`).
        The command is finite and within `max_accel` for any input: a scan or safety scan
        of the wrong shape, or a non-finite yaw or velocity, is a fault (status failed, with
        the reason) and the command brakes, or is zero when the velocity itself is unknown."""
        return self._batch([self], [scan], [velocity], [yaw], [safety_scan])[0], self._state

    @staticmethod
    def act_batch(navigators: list["SemanticNavigator"], observations: list[Observation]) -> np.ndarray:
        """`act` for many navigators at once: one classifier call for all scans and one
        policy call per landmark, so a batch of missions costs little more than one."""
        return SemanticNavigator._batch(navigators, [o.scan for o in observations],
                                        [o.velocity for o in observations], [o.yaw for o in observations],
                                        [o.safety_scan for o in observations])

    @staticmethod
    def _batch(navigators, scans, velocities, yaws, safety_scans) -> np.ndarray:
        """Each scan through its navigator's scan contract (the same ranges and validity
        mask go to the cursor, the policy and the safety filter, and to the classifier with
        its own reading of the lost beams); faults set aside; then one classifier call per
        classifier and the commands."""
        n = len(navigators)
        ranges = np.zeros((n, navigators[0].spec.n_beams)) if n else np.zeros((0, 36))
        valid = np.ones(ranges.shape, dtype=bool)  # the beams with a reading (ScanSpec.contract)
        views = np.zeros_like(ranges)  # what a one-channel classifier reads: lost beams take the farther neighbour
        velocity, yaw = np.zeros((n, 2)), np.zeros(n)
        dense: list[tuple[np.ndarray, np.ndarray] | None] = [None] * n  # contracted safety scans and masks
        fault = [""] * n
        for k, nav in enumerate(navigators):
            v = np.asarray(velocities[k], dtype=np.float64).reshape(-1)
            try:
                ranges[k], valid[k] = nav.spec.contract(scans[k])
                views[k] = ranges[k] if valid[k].all() else nav.spec.contract(scans[k], fill="farther")[0]
            except ValueError:
                fault[k] = f"scan has shape {np.shape(scans[k])}; expected ({nav.spec.n_beams},)"
            if safety_scans[k] is not None:
                shape = np.shape(safety_scans[k])
                if len(shape) != 1 or shape[0] < nav.spec.n_beams:
                    fault[k] = f"safety scan has shape {shape}; expected (n,) with n >= {nav.spec.n_beams}"
                else:
                    try:
                        dense[k] = _safety_spec(nav.spec, shape[0]).contract(safety_scans[k])
                    except ValueError:
                        fault[k] = "safety scan is not a list of numbers"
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
            classifier = navigators[members[0]].classifier
            rows = members[0] if len(members) == 1 else members
            # A model that reads the validity mask is told which beams had no reading; a
            # one-channel model reads them as the farther of their neighbours (the nearer,
            # which the cursor, the policy and the safety filter take, closes the gaps
            # between fences: shipped model, 10% of beams lost, validation set C, macro
            # recall 0.68 / 0.70 / 0.66 nearer against 0.79 / 0.75 / 0.75 farther).
            if getattr(classifier, "uses_mask", False):
                pred = classifier.predict(ranges[rows], valid[rows])
            else:
                pred = classifier.predict(views[rows])
            label, conf = np.atleast_1d(pred.label), np.atleast_1d(pred.confidence)
            for j, k in enumerate(members):
                labels[k], confidence[k] = str(label[j]), float(conf[j])
        moving: list[np.ndarray | None] = [None] * n
        for k in healthy:
            moving[k] = navigators[k]._moving_returns(ranges[k], valid[k], dense[k], velocity[k], yaw[k])
        if healthy:
            accel[healthy] = SemanticNavigator._accelerations(
                [navigators[k] for k in healthy], ranges[healthy], velocity[healthy], yaw[healthy],
                [labels[k] for k in healthy], [confidence[k] for k in healthy],
                [dense[k] for k in healthy], [moving[k] for k in healthy])
        for k in range(n):
            nav = navigators[k]
            if fault[k]:
                nav._fail(fault[k])
                accel[k] = -nav.config.stop_gain * velocity[k]
            limit = nav.config.max_accel
            accel[k] = np.clip(np.nan_to_num(accel[k], nan=0.0, posinf=limit, neginf=-limit), -limit, limit)
            if nav._controller is not None:
                desired = nav._controller.aim(accel[k], velocity[k])
                if np.linalg.norm(desired) >= nav._controller.cfg.stop_speed:
                    nav._controller.shift_gear(desired, yaw[k])
        return accel

    def _fail(self, reason: str) -> None:
        """Stop for a fault the navigator cannot act through (bad odometry or scan)."""
        if self.plan is None:
            raise RuntimeError("call reset(plan) before step()")
        self.cursor.fail(reason)
        self._state = self._report(self.labels.known, UNKNOWN, 0.0, self.cursor.active_index, "")

    def _moving_returns(self, ranges: np.ndarray, valid: np.ndarray, dense: tuple[np.ndarray, np.ndarray] | None,
                        velocity: np.ndarray, yaw: float) -> np.ndarray | None:
        """The returns of the scan the safety filter reads (the safety scan, else the scan)
        that move, where the filter tells them apart (`SafetyConfig.moving`), else None."""
        safety = self.config.safety
        if safety is None or safety.moving is None:
            return None
        seen, mask = dense if dense is not None else (ranges, valid)
        if self._movers is None or self._movers.spec.n_beams != len(seen):
            self._movers = MovingReturns(_safety_spec(self.spec, len(seen)), safety.moving, self.dt)
        return self._movers.update(seen, mask, velocity, yaw)

    @staticmethod
    def _accelerations(navigators, scans, velocity, yaw, labels, confidence, dense, moving) -> np.ndarray:
        """Commands from contracted `scans` (N, n_beams) and finite velocity and yaw;
        `dense[k]`: robot k's contracted safety scan and mask, or None; `moving[k]`: which
        of the filter's returns move, or None."""
        accel = np.zeros((len(navigators), 2))
        asks: dict[int, tuple[object, list[int], list[tuple[int, int, int, float]]]] = {}
        # driven robots by (safety config, scan layout, safety scan length: 0 for none), by
        # value: each navigator of a fleet holds its own equal config, and one call serves them all
        filtered: dict[tuple[SafetyConfig, ScanSpec, int], list[int]] = {}
        for k, nav in enumerate(navigators):
            request = nav._advance(labels[k], confidence[k], velocity[k], scans[k], yaw[k])
            if request is None:
                accel[k] = -nav.config.stop_gain * velocity[k]
                continue
            policy = nav._policies[nav._state.policy]
            entry = asks.setdefault(id(policy), (policy, [], []))
            entry[1].append(k)
            entry[2].append(request)
            if nav.config.safety is not None:
                layout = 0 if dense[k] is None else len(dense[k][0])
                filtered.setdefault((nav.config.safety, nav.spec, layout), []).append(k)
        for policy, members, requests in asks.values():
            cur, start, goal, bearing = (np.array(col) for col in zip(*requests))
            accel[members] = policy.act(scans[members], velocity[members], yaw[members], cur, start, goal, bearing)
        accel = np.nan_to_num(accel, nan=0.0, posinf=0.0, neginf=0.0)  # a broken model asks for nothing
        for k, nav in enumerate(navigators):
            if nav.config.facade.guard and nav.status is Status.RUNNING and nav._wall_tangent is not None:
                turn = facade_guard(velocity[k], nav._wall_tangent, nav.config.facade.turn_accel)
                accel[k] = accel[k] if turn is None else turn
        for (_, _, layout), members in filtered.items():
            nav = navigators[members[0]]
            seen = scans[members] if layout == 0 else np.array([dense[k][0] for k in members])
            movers = None if moving[members[0]] is None else np.array([moving[k] for k in members])
            spec = nav.spec if layout == 0 else _safety_spec(nav.spec, layout)
            controllers = [navigators[k]._controller for k in members]
            aim = None if controllers[0] is None else (np.array([c.desired for c in controllers]),
                                                       np.array([c.reversing for c in controllers]))
            accel[members] = safe_accelerations(seen, yaw[members], velocity[members], accel[members], spec,
                                                nav.config.safety, movers, aim)
        return accel

    def _advance(self, label: str, confidence: float, velocity: np.ndarray, ranges: np.ndarray,
                 yaw: float) -> tuple[int, int, int, float] | None:
        """Move the parts on by one step with this step's classification and contracted
        `ranges`; returns the policy's (C_t, C_s, C_g ids, bearing), or None when the
        navigator should brake."""
        if self.plan is None:
            raise RuntimeError("call reset(plan) before step()")
        cursor, t = self.cursor, self._t
        current = self.labels.update(label)
        wall = wall_beside(ranges, self.spec, yaw, self.config.facade.wall_range)
        speed = float(np.linalg.norm(velocity))
        if cursor.phase is Phase.FOLLOW:
            self.travel.update(velocity)
        active_index, taken = cursor.step(t, current, ranges, wall, self.travel, speed)
        if CONFIRMING.intersection(taken):
            self.lost.reset()
        active = cursor.steps[active_index]
        request, policy_name = None, ""
        if cursor.phase in (Phase.FOLLOW, Phase.SETTLE):
            policy_name = LANDMARK_OF[active.goal] or LANDMARK_OF[active.start] or self.config.fallback_landmark
            bearing, self._wall_tangent = self.steering.bearing(active, cursor.facade_sense(t), ranges, yaw, wall,
                                                                self.travel)
            request = (BEHAVIOUR_ID[current], BEHAVIOUR_ID[active.start], BEHAVIOUR_ID[active.goal], bearing)
            if cursor.phase is Phase.FOLLOW:
                self._watch(current, active, speed)
        self._t += self.dt
        self._state = self._report(current, str(label), float(confidence), active_index, policy_name)
        return request if cursor.status is Status.RUNNING else None

    def _watch(self, current: str, active, speed: float) -> None:
        """Both watchdogs, every step that follows the plan; the lost one's reason wins."""
        stuck = self.stuck.update(self._t, speed, current)
        lost = self.lost.update(self._t, current, active)
        if lost or stuck:
            self.cursor.fail(lost or stuck)

    def _report(self, behaviour: str, raw: str, confidence: float, step_index: int, policy: str) -> NavigatorState:
        step = self.plan.steps[step_index]
        return NavigatorState(behaviour, raw, confidence, step_index, step.start, step.goal, float(step.bearing),
                              policy, self.status, self.cursor.reason, self.cursor.phase)


@lru_cache(maxsize=8)
def _safety_spec(spec: ScanSpec, n_beams: int) -> ScanSpec:
    """The layout of a safety scan of `n_beams` from the sensor of `spec`: beam 0 on its beam 0."""
    if n_beams == spec.n_beams:
        return spec
    return ScanSpec(n_beams=n_beams, range_max=spec.range_max, angle_min=spec.angle_min)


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
