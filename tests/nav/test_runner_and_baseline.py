"""The mission runner (with scripted methods) and the waypoint baseline; the judge is in tests/experiments."""

from __future__ import annotations

import numpy as np
import pytest

from semnav.cli import main
from semnav.maps.distortions import parse_distortions
from semnav.maps.missions import sample_missions
from semnav.maps.overhead import OverheadMap
from semnav.nav.baseline import PurePursuitConfig, WaypointBaseline, smooth_path
from semnav.nav.method import Method, Observation, Status
from semnav.nav.mission import run_missions, success_rate
from semnav.sensors.raycast import RayCaster
from semnav.sensors.scan import ScanSpec
from semnav.sim.dynamics import RobotConfig
from semnav.world.towns import make_town



@pytest.fixture(scope="module")
def world():
    return make_town("suburban", 0)


@pytest.fixture(scope="module")
def omap(world):
    return OverheadMap.from_world(world)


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


def test_baseline_succeeds_undistorted_and_degrades(world, omap, missions):
    clean = run_missions(world, missions, WaypointBaseline, omap=omap, progress=False)
    assert success_rate(clean) == 1.0, [r.detail or r.reason for r in clean]
    for r in clean:
        assert r.events[-1][1:] == ("status", "done")
        assert np.linalg.norm(r.trajectory[-1, :2] - np.array(r.mission.goal)) < 1.0
        assert r.final_segment == r.mission.route[-1] and r.visited == len(r.mission.route) and r.label_success
    bent = run_missions(world, missions, WaypointBaseline, parse_distortions("rotation:45"), omap=omap, progress=False)
    assert success_rate(bent) <= 0.5
    assert all(r.given_plan.behaviours == r.mission.plan.behaviours for r in bent)
    # the plan given on the rotated map carries rotated bearings
    turned = [abs(np.angle(np.exp(1j * (a.bearing - b.bearing))))
              for r in bent for a, b in zip(r.given_plan.steps, r.mission.plan.steps)]
    assert max(turned) > np.deg2rad(20)


def test_distortion_is_keyed_by_mission_not_batch_position(world, omap, missions):
    d = parse_distortions("translation:5")
    whole = run_missions(world, missions[:3], WaypointBaseline, d, omap=omap, progress=False)
    alone = run_missions(world, missions[2:3], WaypointBaseline, d, omap=omap, progress=False, mission_keys=[2])
    np.testing.assert_allclose(whole[2].trajectory, alone[0].trajectory)


def test_baseline_without_path_fails_cleanly(omap, missions):
    m = missions[0]
    b = WaypointBaseline()
    b.reset(omap, m.plan, m.start[2])
    far = Observation(np.full(36, 15.0), np.zeros(2), 0.0, 0.0, np.array([5000.0, 5000.0, 0.0]))
    assert b.act(far).shape == (2,)
    with pytest.raises(ValueError, match="true pose"):
        b.act(Observation(np.full(36, 15.0), np.zeros(2), 0.0, 0.0))
    cfg = PurePursuitConfig()
    assert cfg.min_lookahead_dist <= cfg.lookahead_dist <= cfg.max_lookahead_dist


def test_smooth_path_keeps_ends_and_straight_lines():
    line = np.column_stack([np.arange(20.0), 2 * np.arange(20.0)])
    np.testing.assert_allclose(smooth_path(line, 5)[2:-2], line[2:-2])
    zig = line + np.array([[0, 0.5], [0, -0.5]] * 10)
    out = smooth_path(zig, 5)
    np.testing.assert_allclose(out[[0, -1]], zig[[0, -1]])
    assert np.abs(out[3:-3] - line[3:-3]).max() < np.abs(zig - line).max()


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
