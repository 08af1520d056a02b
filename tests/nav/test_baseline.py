"""The waypoint + pure pursuit baseline, run through the mission runner."""

from __future__ import annotations

import numpy as np
import pytest

from semnav.experiments.runner import run_missions, success_rate
from semnav.maps.distortions import parse_distortions
from semnav.maps.missions import sample_missions
from semnav.nav.baseline import PurePursuitConfig, WaypointBaseline, smooth_path
from semnav.nav.method import Observation


@pytest.fixture(scope="module")
def missions(world, omap):
    return sample_missions(world, "short", 6, seed=2, omap=omap)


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
