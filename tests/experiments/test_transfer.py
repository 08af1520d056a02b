"""The 3D transfer runner (issue 8, part 4): a mission judged in 3D, and the tables."""

import csv
import json

import numpy as np
import pytest

pytest.importorskip("embreex", reason="the 3D simulator needs the sim3d extra (embreex)")

from semnav.maps.missions import MissionConfig, sample_missions  # noqa: E402
from semnav.maps.overhead import OverheadMap  # noqa: E402
from semnav.nav.method import Status  # noqa: E402
from semnav.sim3d.lidar import LidarConfig  # noqa: E402
from semnav.sim3d.sim import Sim3D, Sim3DConfig  # noqa: E402
from semnav.maps.distortions import TABLE1_CONDITIONS  # noqa: E402
from semnav.experiments.transfer import (CAR_START_CLEARANCE, car_given, car_missions, condition_world,  # noqa: E402
                                         run_mission_3d, run_missions_3d, run_transfer)
from semnav.nav.baseline import WaypointBaseline  # noqa: E402
from semnav.experiments.methods import CAR_SETTLE_OPEN  # noqa: E402
from semnav.sim.car import CarConfig  # noqa: E402
from semnav.world.scenarios import make_scenario  # noqa: E402

# The baseline does not read the scan: a coarse LiDAR keeps these runs short.
COARSE = Sim3DConfig(lidar=LidarConfig(h_resolution=6.0))


class _Ram:
    """Floors it in the start direction and never stops."""

    name = "ram"
    uses_true_pose = False
    status = Status.RUNNING
    info: dict = {}

    def reset(self, overhead_map, plan, start_yaw):
        self.dir = np.array([np.cos(start_yaw), np.sin(start_yaw)])

    def act(self, observation):
        return 2.0 * self.dir


class _GiveUp:
    name = "giveup"
    uses_true_pose = False
    status = Status.FAILED
    info: dict = {}

    def reset(self, overhead_map, plan, start_yaw):
        pass

    def act(self, observation):
        return np.zeros(2)


class _Swerve:
    """Drives off along a curve that depends on the scan, then declares itself done."""

    name = "swerve"
    uses_true_pose = False

    def reset(self, overhead_map, plan, start_yaw):
        self.k, self.status, self.info = 0, Status.RUNNING, {}

    def act(self, observation):
        self.k += 1
        if self.k >= 40:
            self.status = Status.DONE
        left = observation.scan[9] - observation.scan[27]  # toward the more open side
        return np.array([np.cos(observation.yaw), np.sin(observation.yaw)]) + 0.3 * np.sign(left) * np.array(
            [-np.sin(observation.yaw), np.cos(observation.yaw)])


def _give_up():
    return _GiveUp()


@pytest.fixture(scope="module")
def bridge_case():
    world = make_scenario("bridge", 3)
    omap = OverheadMap.from_world(world)
    mission = sample_missions(world, "short", 1, seed=0, cfg=MissionConfig(start_clearance=CAR_START_CLEARANCE),
                              omap=omap)[0]
    return Sim3D(world, COARSE), omap, mission


def test_car_crosses_a_bridge_with_the_baseline(bridge_case):
    """The waypoint baseline on the true map drives the car over the bridge: every plan
    behaviour in order, no collision, no water, judged by ground truth."""
    sim, omap, mission = bridge_case
    r = run_mission_3d(sim, omap, mission, WaypointBaseline(), omap, mission.plan, distortion="none")
    assert r["success"], r
    assert r["visited"] == r["route_length"] == 4 and r["distortion"] == "none"
    assert r["final_segment"] == mission.route[-1] and r["label_success"]


def test_driving_blind_ends_in_a_collision(bridge_case):
    sim, omap, mission = bridge_case
    r = run_mission_3d(sim, omap, mission, _Ram(), omap, mission.plan)
    assert not r["success"] and r["reason"] in ("collision", "hazard")
    assert r["duration_s"] < mission.time_limit


def test_lockstep_batch_equals_one_by_one(bridge_case):
    """Cars run together share the scene but nothing else: each result is the one it gets alone."""
    sim, omap, mission = bridge_case
    world = sim.world
    missions = sample_missions(world, "short", 2, seed=1, cfg=MissionConfig(start_clearance=CAR_START_CLEARANCE),
                               omap=omap)
    given = [(omap, m.plan) for m in missions]
    together = run_missions_3d(sim, omap, missions, [_Swerve(), _Swerve()], given, [0, 1])
    alone = [run_missions_3d(sim, omap, [m], [_Swerve()], [g], [seed])[0] for m, g, seed in zip(missions, given, (0, 1))]
    assert together == alone
    assert all(r["path_m"] > 3.0 and r["duration_s"] == pytest.approx(3.9) for r in together)


def test_conditions():
    world, omap, dynamic = condition_world("dynamic")
    assert dynamic is not None and sum(o.kind == "clutter" for o in world.obstacles) > 50
    clean, _, none = condition_world("rural")
    assert none is None and clean.name == "rural"


def test_run_transfer_writes_tables(tmp_path):
    tables = run_transfer({"giveup": _give_up}, tables=("table3",), trials=1, seed=0, workers=1, out=tmp_path,
                          cfg=COARSE, progress=False)
    rows = tables["table3"]
    assert [r["condition"] for r in rows] == ["original", "static", "dynamic"]
    for row in rows:
        for key in ("giveup/short", "giveup/long"):
            cell = row["cells"][key]
            assert cell["n"] == 1 and cell["success"] == 0.0 and cell["reasons"] == {"method_failed": 1}
    md = (tmp_path / "transfer_table3.md").read_text()
    assert "| original |" in md and "giveup/short" in md
    with open(tmp_path / "transfer_table3.csv") as f:
        assert len(list(csv.reader(f))) == 4
    data = json.loads((tmp_path / "transfer_table3.json").read_text())
    assert data["trials"] == 1 and data["rows"][0]["cells"]["giveup/short"]["n"] == 1
    run = data["run"]  # the record: the car's navigator as built, the car's missions, the 3D simulator
    assert run["robot"] == "car" and run["configs"]["navigator"]["settle"]["duration_open"] == CAR_SETTLE_OPEN
    assert run["configs"]["navigator"]["safety"]["car"]["wheelbase"] == CarConfig().wheelbase
    assert run["configs"]["missions"]["start_clearance"] == CAR_START_CLEARANCE
    assert data["config"] == json.loads(json.dumps(COARSE.to_dict()))  # the Sim3DConfig: scene, car, lidar, ...
    assert "policy_car/bridge" in run["models"] and "numpy" in run["libraries"]
    assert len(list((tmp_path / "trials").glob("*.json"))) == 6  # resumable: one file per trial


def _two_bridge_missions(bridge_case):
    """(coarse 3D simulator, true map, two short missions, their given maps and plans)."""
    _, omap, _ = bridge_case
    world = make_scenario("bridge", 3)
    sim = Sim3D(world, Sim3DConfig(lidar=LidarConfig(h_resolution=2.0)))
    missions = sample_missions(world, "short", 2, seed=4, cfg=MissionConfig(start_clearance=CAR_START_CLEARANCE),
                               omap=omap)
    return sim, omap, missions, [(omap, m.plan) for m in missions]


def test_batched_stepping_leaves_trial_outcomes_unchanged(bridge_case, monkeypatch):
    """Two short missions with the semantic navigator (it reads the scan): the cars stepped
    together (all rays in one Embree call) give the very trials the one-car reference
    path (`Sim3D.step`, car by car) gives."""
    import semnav.sim3d.sim as sim3d_sim
    from semnav.nav.navigator import SemanticNavigator

    sim, omap, missions, given = _two_bridge_missions(bridge_case)

    def run():
        methods = [SemanticNavigator.from_defaults() for _ in missions]
        return run_missions_3d(sim, omap, missions, methods, given, [0, 1])

    batched = run()
    monkeypatch.setattr(sim3d_sim, "step_many", lambda sims, accels, sense=None: [s.step(a) for s, a in zip(sims, accels)])
    reference = run()
    assert batched == reference
    assert all(r["path_m"] > 5.0 for r in batched)


def test_the_baseline_drives_the_same_without_its_lidar_simulated(bridge_case, monkeypatch):
    """The waypoint baseline declares `uses_scan = False`, so the 3D runner does not cast
    its rays; its trials are the very trials of a run that simulates its LiDAR."""
    import semnav.sim3d.sim as sim3d_sim
    sim, omap, missions, given = _two_bridge_missions(bridge_case)
    assert WaypointBaseline.uses_scan is False
    unsensed = run_missions_3d(sim, omap, missions, [WaypointBaseline() for _ in missions], given, [0, 1])
    sensed_steps = []

    def sensing(sims, accels, sense=None):
        steps = [s.step(a) for s, a in zip(sims, accels)]
        sensed_steps.extend(steps)
        return steps

    monkeypatch.setattr(sim3d_sim, "step_many", sensing)
    sensed = run_missions_3d(sim, omap, missions, [WaypointBaseline() for _ in missions], given, [0, 1])
    assert sensed == unsensed and all(r["path_m"] > 5.0 for r in sensed)
    assert all(np.isfinite(st.scan).all() for st in sensed_steps)  # the reference did cast its rays


def test_table1_in_3d_runs_the_twelve_distortions_and_shares_the_skew30_missions(tmp_path):
    tables = run_transfer({"giveup": _give_up}, tables=("table1", "table3"), trials=1, seed=0, workers=1,
                          out=tmp_path, cfg=COARSE, progress=False)
    assert [r["condition"] for r in tables["table1"]] == [d.name for d in TABLE1_CONDITIONS]
    # 12 distortions in suburban + static and dynamic clutter at skew:30, 2 plans each;
    # suburban at skew:30 is a cell of both tables (and of Table II), run once.
    assert len(list((tmp_path / "trials").glob("*.json"))) == (12 + 2) * 2
    row = {r["condition"]: r for r in tables["table1"]}["skew:30"]
    assert row["cells"] == {r["condition"]: r for r in tables["table3"]}["original"]["cells"]
    data = json.loads((tmp_path / "transfer_table1.json").read_text())
    assert data["rows"][0]["cells"]["giveup/short"]["reasons"] == {"method_failed": 1}
    assert "Table I (map distortions, suburban)" in (tmp_path / "transfer_table1.md").read_text()


def test_each_row_draws_its_own_distortion_of_the_given_map():
    _, omap, _ = condition_world("suburban")
    mission = car_missions("suburban", "short", 0, 1)[0]
    maps = {d: car_given(omap, mission, 0, 0, d)[0] for d in ("rotation:45", "skew:30", "none")}
    centre = {d: np.mean([s.centroid for s in m.segments], axis=0) for d, m in maps.items()}
    true = np.mean([s.centroid for s in omap.segments], axis=0)
    assert np.allclose(centre["none"], true)
    assert not np.allclose(centre["rotation:45"], centre["skew:30"])


def test_kept_tracks_are_the_judged_run(bridge_case):
    sim, omap, mission = bridge_case
    plain = run_missions_3d(sim, omap, [mission], [_Swerve()], [(omap, mission.plan)], [0])[0]
    kept = run_missions_3d(sim, omap, [mission], [_Swerve()], [(omap, mission.plan)], [0], keep_tracks=True)[0]
    assert {k: v for k, v in kept.items() if k not in ("trajectory", "behaviours", "method_info")} == plain
    steps = round(kept["duration_s"] / 0.1) + 1
    assert kept["trajectory"].shape == (steps, 2) and kept["behaviours"].shape == (steps,)
    assert np.hypot(*np.diff(kept["trajectory"], axis=0).T).sum() == pytest.approx(plain["path_m"], abs=0.1)
