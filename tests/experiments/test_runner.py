"""The one mission runner (`semnav.experiments.runner`) over its fleets, with scripted
methods; the registry of methods; `semnav mission`. The judge is tested in test_judge.py."""

from __future__ import annotations

import numpy as np
import pytest

from semnav.cli import main
from semnav.errors import ConfigError
from semnav.experiments.methods import METHODS, ROBOTS, method_factory, method_names
from semnav.experiments.runner import run_missions
from semnav.maps.distortions import parse_distortions
from semnav.maps.missions import sample_missions
from semnav.nav.baseline import WaypointBaseline
from semnav.nav.method import Method, Observation, Status
from semnav.sensors.raycast import RayCaster
from semnav.sensors.scan import ScanSpec
from semnav.sim.batch import BatchSim
from semnav.sim.car import CarConfig
from semnav.sim.dynamics import RobotConfig
from semnav.sim.fleet import Fleet


@pytest.fixture(scope="module")
def missions(world, omap):
    return sample_missions(world, "short", 6, seed=2, omap=omap)


class _Straight:
    """Accelerates along its start yaw forever and reads only what a semantic method may."""

    name = "straight"
    uses_true_pose = False

    def reset(self, overhead_map, plan, start_yaw):
        self.yaw0 = start_yaw
        self.saw_pose = False

    def act(self, observation: Observation) -> np.ndarray:
        self.saw_pose |= observation.pose is not None
        assert observation.scan.shape == (36,)
        return 2.0 * np.array([np.cos(self.yaw0), np.sin(self.yaw0)])

    status = Status.RUNNING
    info: dict = {}


class _Liar(_Straight):
    """Claims to be done at once, wherever it is."""

    name = "liar"
    status = Status.DONE


def test_runner_judges_scripted_methods(world, omap, missions):
    assert isinstance(_Straight(), Method)
    made = []

    def straight():
        made.append(_Straight())
        return made[-1]

    res = run_missions(world, missions, straight, omap=omap, progress=False)
    assert not any(m.saw_pose for m in made)  # the runner hides the true pose
    caster = RayCaster(world.segments, ScanSpec(), bounds=world.bounds)
    for r in res:
        assert r.reason in ("collision", "hazard", "timeout") and not r.success
        last = r.trajectory[-1:, :2].astype(float)
        if r.reason == "collision":
            # the recorded end pose is where the robot's disk touches a wall
            assert caster.min_distance(last)[0] < RobotConfig().radius
        if r.reason == "hazard":
            assert world.in_hazard(last, RobotConfig().radius)[0]
    assert any(r.reason == "collision" for r in res)
    lies = run_missions(world, missions, _Liar, omap=omap, progress=False)
    # said done at the start: still in the route's first region
    assert all(r.reason == "stopped_short" and r.duration == 0.0 and r.visited == 1 for r in lies)

def test_distortion_is_keyed_by_mission_not_batch_position(world, omap, missions):
    d = parse_distortions("translation:5")
    whole = run_missions(world, missions[:3], WaypointBaseline, d, omap=omap, progress=False)
    alone = run_missions(world, missions[2:3], WaypointBaseline, d, omap=omap, progress=False, mission_keys=[2])
    np.testing.assert_allclose(whole[2].trajectory, alone[0].trajectory)

def test_cli_mission_and_bad_input(tmp_path, capsys):
    fig = tmp_path / "fig.png"
    assert main(["mission", "--task", "intersection", "--out", str(fig)]) == 0
    assert fig.read_bytes()[:4] == b"\x89PNG"
    assert "baseline: success" in capsys.readouterr().out
    assert main(["mission", "--distortion", "scale:9"]) == 2
    assert "scale amount 9 is outside" in capsys.readouterr().err
    mp, plan = tmp_path / "m.geojson", tmp_path / "p.yaml"
    assert main(["map", "build", "--town", "suburban", "--out", str(mp)]) == 0
    assert main(["plan", "--map", str(mp), "--start=-999,0", "--goal=0,0", "--out", str(plan)]) == 2
    assert "outside every segment" in capsys.readouterr().err
    plan.write_text("steps:\n- {start: approach_bridge, goal: exit_bridge, bearing: 0}\n")
    assert main(["mission", "--plan", str(plan), "--start", "0,0,0"]) == 2
    assert "step 1: approach_bridge -> exit_bridge is not a valid transition" in capsys.readouterr().err
    mp.write_text('{"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": null}]}')
    assert main(["plan", "--map", str(mp), "--start=0,0", "--goal=1,1", "--out", str(plan)]) == 2
    assert "feature 0" in capsys.readouterr().err


@pytest.mark.parametrize("car", [None, CarConfig()])
def test_the_2d_simulator_is_a_fleet_that_holds_finished_robots_still(world, car):
    fleet = BatchSim([world], np.zeros(3, dtype=np.int64), car=car)
    assert isinstance(fleet, Fleet)
    poses = np.array([[-40.0, 0.5, 0.0], [-20.0, -1.0, 0.0], [0.0, 0.0, 1.5]])
    frame = fleet.start(poses)
    np.testing.assert_array_equal(frame.pose, poses)
    moving = np.array([True, False, True])
    for _ in range(20):
        frame = fleet.advance(np.tile([1.0, 0.0], (3, 1)), moving)
    np.testing.assert_array_equal(frame.pose[1], poses[1])  # held where its mission ended
    assert np.all(frame.velocity[1] == 0.0)
    assert np.linalg.norm(frame.pose[0, :2] - poses[0, :2]) > 0.5 and frame.scan.shape == (3, 36)


def test_one_registry_names_each_method_for_each_robot():
    assert set(method_names("disk")) == {"semantic", "baseline"}
    assert set(method_names("car")) == {"semantic", "semantic-car", "baseline"}
    for name, makers in METHODS.items():
        assert set(makers) <= set(ROBOTS)
        for robot in makers:
            assert callable(method_factory(name, robot))
    assert method_factory("baseline", "car") is WaypointBaseline
    with pytest.raises(ConfigError, match="semantic-car"):
        method_factory("semantic-car", "disk")  # the car's policies do not drive the disk
    with pytest.raises(ConfigError, match="robot"):
        method_factory("semantic", "boat")
