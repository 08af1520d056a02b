"""No input turns into a non-finite or unbounded command (issue 17): random scans with NaN,
infinities, negative and huge ranges, wrong lengths, and non-finite yaw or velocity, on the
shipped models; and closed loop, NaN beams and dropouts cost no missions."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semnav.maps.missions import sample_missions
from semnav.maps.overhead import OverheadMap
from semnav.nav.method import Observation, Status
from semnav.experiments.runner import run_missions
from semnav.nav.navigator import NavigatorConfig, SemanticNavigator, default_models
from semnav.world.towns import make_town

WEIRD = st.sampled_from([np.nan, np.inf, -np.inf, -1.0, -1e308, 1e308, 0.0, 1e-9, 15.0, 16.0])
RANGE = st.one_of(st.floats(0.0, 15.0), WEIRD, st.floats(allow_nan=True, allow_infinity=True))
ANY = st.floats(allow_nan=True, allow_infinity=True)


@pytest.fixture(scope="module")
def mission():
    world = make_town("suburban", 0)
    return sample_missions(world, "short", 1, seed=3, omap=OverheadMap.from_world(world))[0]


def _fresh(mission) -> SemanticNavigator:
    nav = SemanticNavigator.from_defaults()
    nav.reset(None, mission.plan, mission.start[2])
    return nav


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(scan=st.lists(RANGE, min_size=36, max_size=36), yaw=st.one_of(st.floats(-10, 10), ANY),
       velocity=st.tuples(st.one_of(st.floats(-3, 3), ANY), st.one_of(st.floats(-3, 3), ANY)),
       steps=st.integers(1, 3))
def test_any_scan_yaw_and_velocity_give_a_finite_bounded_command(mission, scan, yaw, velocity, steps):
    nav = _fresh(mission)
    for _ in range(steps):
        accel, state = nav.step(np.array(scan), yaw, np.array(velocity))
        assert accel.shape == (2,) and np.isfinite(accel).all()
        assert np.abs(accel).max() <= nav.config.max_accel
    if not (np.isfinite(yaw) and np.isfinite(velocity).all()):
        assert state.status is Status.FAILED and "odometry fault" in state.reason


@pytest.mark.parametrize("scan", [np.full(35, 5.0), np.full((2, 36), 5.0), np.array(3.0), np.zeros(0)])
def test_a_scan_of_the_wrong_shape_is_a_fault_that_brakes(mission, scan):
    nav = _fresh(mission)
    accel, state = nav.step(scan, 0.0, np.array([1.0, 0.0]))
    assert state.status is Status.FAILED and "scan has shape" in state.reason
    np.testing.assert_allclose(accel, [-nav.config.stop_gain, 0.0])


def test_a_broken_policy_asks_for_nothing(mission):
    class NaNPolicy:
        def act(self, scan, *args):
            return np.full((len(scan), 2), np.nan)

    nav = SemanticNavigator(SemanticNavigator.from_defaults().classifier, {k: NaNPolicy() for k in
                                                                           ("bridge", "building", "intersection")})
    nav.reset(None, mission.plan, 0.0)
    accel, _ = nav.step(np.full(36, 1.0), 0.0, np.array([1.0, 0.0]))
    assert np.isfinite(accel).all()


class _Recording:
    """The shipped classifier, recording what the navigator hands it; `uses_mask` as given."""

    def __init__(self, inner, uses_mask: bool):
        self.inner, self.uses_mask, self.calls = inner, uses_mask, []

    def predict(self, scans, valid=None):
        self.calls.append((np.array(scans), None if valid is None else np.array(valid)))
        return self.inner.predict(scans)


@pytest.mark.parametrize("uses_mask", [True, False])
def test_a_mask_model_is_told_which_beams_had_no_reading(mission, uses_mask):
    """NaN and -inf beams are filled by the scan contract for every consumer; a classifier
    that reads the validity mask also gets the mask (those beams False), a one-channel one
    the filled ranges alone (issue 16: no unseen beam is read as free space)."""
    classifier, policies = default_models()
    clf = _Recording(classifier, uses_mask)
    nav = SemanticNavigator(clf, policies)
    nav.reset(None, mission.plan, 0.0)
    scan = np.full(36, 6.0)
    scan[[3, 4, 20]] = [np.nan, -np.inf, np.nan]
    nav.step(scan, 0.0, np.array([1.0, 0.0]))
    (ranges, valid), = clf.calls
    assert np.isfinite(ranges).all() and ranges[3] == ranges[4] == ranges[20] == 6.0
    if uses_mask:
        assert list(np.flatnonzero(~valid)) == [3, 4, 20]
    else:
        assert valid is None


class _Corrupted:
    """The semantic navigator seeing a driver's faults: one NaN beam in `nan_scans` of the
    scans, and every beam lost (NaN, no reading) with probability `dropout`."""

    name = "semantic"
    uses_true_pose = False

    def __init__(self, seed: int, nan_scans: float = 0.05, dropout: float = 0.10):
        self.nav = SemanticNavigator.from_defaults()
        self.rng = np.random.default_rng(seed)
        self.nan_scans, self.dropout = nan_scans, dropout

    def reset(self, overhead_map, plan, start_yaw):
        self.nav.reset(overhead_map, plan, start_yaw)

    def act(self, o: Observation) -> np.ndarray:
        scan = np.asarray(o.scan, dtype=np.float64).copy()
        scan[self.rng.random(scan.shape) < self.dropout] = np.nan
        if self.rng.random() < self.nan_scans:
            scan[self.rng.integers(len(scan))] = np.nan
        accel = self.nav.act(Observation(scan, o.velocity, o.yaw, o.t))
        assert np.isfinite(accel).all()
        return accel

    @property
    def status(self):
        return self.nav.status

    @property
    def info(self):
        return self.nav.info


def test_nan_beams_and_dropouts_cost_few_missions():
    """30 short missions, clean and with one NaN beam in 5% of scans and 10% of beams lost:
    every command and pose stays finite, and success drops by at most 0.05 per task
    (issue 17's bound; bridges lost 0.20 while the classifier read a lost beam as the
    nearer neighbour, docs/RESULTS.md)."""
    world = make_town("suburban", 0)
    omap = OverheadMap.from_world(world)
    missions = sample_missions(world, "short", 30, seed=5, omap=omap)
    clean = run_missions(world, missions, SemanticNavigator.from_defaults, omap=omap, progress=False)
    seeds = iter(range(100))
    faulty = run_missions(world, missions, lambda: _Corrupted(next(seeds)), omap=omap, progress=False)
    for task in ("bridge", "building", "intersection"):
        ok = [np.mean([r.success for r in runs if r.mission.task == task]) for runs in (clean, faulty)]
        assert ok[1] >= ok[0] - 0.05 - 1e-9, (task, ok)
    assert all(np.isfinite(r.trajectory).all() for r in faulty)
