"""Overhead map, GeoJSON, plans, planner, A* and mission sampling."""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely
from shapely.geometry import Point

from semnav.errors import ConfigError, SemnavError, WorldFileError
from semnav.maps.costmap import astar, path_cost, reference_astar
from semnav.maps.gates import gates, is_mouth
from semnav.maps.missions import MissionConfig, drives_clear, sample_missions
from semnav.maps.overhead import OverheadMap, load_map, map_from_geojson, map_to_geojson, save_map
from semnav.maps.plan import (BEARING_RADIUS, Plan, PlanError, PlanStep, load_plan, plan_from_dict, save_plan,
                              transition_bearing)
from semnav.maps.planner import find_route, metric_path, plan_route
from semnav.sim.labeller import GroundTruthLabeller
from semnav.vocabulary import BEHAVIOUR_ID, TRANSITIONS
from semnav.world.towns import make_town
from worlds import straight_bridge


def _shoelace_centroid(poly) -> np.ndarray:
    def ring(c):
        x, y = c[:-1, 0], c[:-1, 1]
        x1, y1 = np.roll(x, -1), np.roll(y, -1)
        cross = x * y1 - x1 * y
        a = cross.sum() / 2
        return a, np.array([((x + x1) * cross).sum(), ((y + y1) * cross).sum()]) / 6
    a, m = ring(np.asarray(poly.exterior.coords))
    for r in poly.interiors:
        ah, mh = ring(np.asarray(r.coords))
        a, m = a + ah, m + mh  # interiors wind the other way, so their signed area subtracts
    return m / a


def test_segments_carry_the_labellers_behaviour(world, omap):
    labeller = GroundTruthLabeller(world)
    for s in omap.segments:
        p = s.label_point
        assert omap.segment_at(p)[0] == s.id
        heading = np.subtract(s.anchor, p) if s.directional else np.array([1.0, 0.0])
        yaw = np.arctan2(heading[1], heading[0])
        assert labeller(p[None], np.array([yaw]))[0] == BEHAVIOUR_ID[s.behaviour(heading)]


def test_centroids_are_true_area_centroids(omap):
    for s in omap.segments:
        np.testing.assert_allclose(s.centroid, _shoelace_centroid(s.geometry), atol=1e-6)


def test_adjacency_is_symmetric_and_splits_roads(omap):
    for s in omap.segments:
        for n in omap.adjacency[s.id]:
            assert s.id in omap.adjacency[n]
    roads = [s for s in omap.segments if s.kind == "road"]
    assert len(roads) > 8  # one per stretch between landmarks, not one network-wide polygon
    for deck in (s for s in omap.segments if s.kind == "bridge_deck"):
        ends = [n for n in omap.adjacency[deck.id] if omap.segments[n].kind == "bridge_end"]
        assert len(ends) == 2


def test_directional_behaviour_follows_the_route(omap):
    deck = next(s for s in omap.segments if s.kind == "bridge_deck")
    a, b = sorted(n for n in omap.adjacency[deck.id] if omap.segments[n].kind == "bridge_end")
    assert omap.resolve_behaviours([a, deck.id, b]) == ["approach_bridge", "on_bridge", "exit_bridge"]
    assert omap.resolve_behaviours([b, deck.id, a]) == ["approach_bridge", "on_bridge", "exit_bridge"]


def test_geojson_round_trip(omap, tmp_path):
    path = tmp_path / "map.geojson"
    save_map(omap, path)
    back = load_map(path)
    assert [s.kind for s in back.segments] == [s.kind for s in omap.segments]
    np.testing.assert_allclose([s.geometry.area for s in back.segments], [s.geometry.area for s in omap.segments])
    assert back.adjacency == omap.adjacency
    assert len(back.obstacles) == len(omap.obstacles) and len(back.water) == len(omap.water)


def test_hand_drawn_map_infers_anchor():
    def sq(x0, x1):
        return {"type": "Polygon", "coordinates": [[[x0, 0], [x1, 0], [x1, 5], [x0, 5], [x0, 0]]]}
    data = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": sq(0, 10), "properties": {"behaviour": "road"}},
        {"type": "Feature", "geometry": sq(10, 20), "properties": {"kind": "bridge_end"}},
        {"type": "Feature", "geometry": sq(20, 40), "properties": {"behaviour": "on_bridge", "landmark": "b"}},
    ]}
    m = map_from_geojson(data)
    assert m.segments[1].anchor == pytest.approx((30.0, 2.5))
    assert m.resolve_behaviours([0, 1, 2]) == ["road", "approach_bridge", "on_bridge"]
    data["features"][0]["properties"] = {"kind": "lake"}
    with pytest.raises(WorldFileError, match="feature 0: unknown segment kind 'lake'"):
        map_from_geojson(data)


def test_bad_map_files(tmp_path):
    p = tmp_path / "bad.geojson"
    p.write_text("{not json")
    with pytest.raises(WorldFileError, match="not valid JSON"):
        load_map(p)
    p.write_text(json.dumps({"type": "FeatureCollection", "features": []}))
    with pytest.raises(WorldFileError, match="no segment"):
        load_map(p)


def test_plan_validation_names_the_step():
    with pytest.raises(PlanError, match="step 1: approach_bridge -> exit_bridge is not a valid transition"):
        Plan([PlanStep("approach_bridge", "exit_bridge", 0.0)])
    with pytest.raises(PlanError, match="step 2: starts in road but step 1 ends in on_bridge"):
        Plan([PlanStep("approach_bridge", "on_bridge", 0.0), PlanStep("road", "open_space", 0.0)])
    with pytest.raises(PlanError, match="step 1: unknown start behaviour 'swimming'"):
        plan_from_dict({"steps": [{"start": "swimming", "goal": "road", "bearing": 0}]})
    with pytest.raises(PlanError, match="step 1: needs 'bearing'"):
        plan_from_dict({"steps": [{"start": "road", "goal": "open_space"}]})


def test_plan_files_round_trip(tmp_path):
    plan = Plan([PlanStep("approach_bridge", "on_bridge", 0.5, 2, 0), PlanStep("on_bridge", "exit_bridge", -3.0),
                 PlanStep("exit_bridge", "road", 1.0)], "town", route=[2, 0, 3, 9])
    for name in ("p.yaml", "p.json"):
        save_plan(plan, tmp_path / name)
        back = load_plan(tmp_path / name)
        assert back.behaviours == plan.behaviours and back.route == plan.route
        np.testing.assert_allclose([s.bearing for s in back.steps], [s.bearing for s in plan.steps], atol=1e-4)
    (tmp_path / "bad.yaml").write_text("steps: [ {start: road")
    with pytest.raises(PlanError, match="cannot be parsed"):
        load_plan(tmp_path / "bad.yaml")


def test_planner_route_plan_and_path(world, omap):
    roads = [s for s in omap.segments if s.kind == "road"]
    start, goal = roads[0].label_point, roads[-1].label_point
    planned = plan_route(omap, start, goal)
    plan = planned.plan
    for a, b in zip(planned.route[:-1], planned.route[1:]):
        assert b in omap.adjacency[a]
    gate_of = {(a, b): g for a, b, g in zip(planned.route[:-1], planned.route[1:], gates(omap, planned.route))}
    for s in plan.steps:
        assert (s.start, s.goal) in TRANSITIONS
        gs, gg = omap.segments[s.start_segment].geometry, omap.segments[s.goal_segment].geometry
        gate = gate_of[s.start_segment, s.goal_segment]
        disk = Point(*gate).buffer(BEARING_RADIUS)
        d = np.subtract(gg.intersection(disk).centroid.coords[0], gs.intersection(disk).centroid.coords[0])
        assert s.bearing == pytest.approx(np.arctan2(d[1], d[0]))
    path = planned.path
    assert np.linalg.norm(path[0] - start) < 1.0 and np.linalg.norm(path[-1] - goal) < 1.0
    # The reference path keeps a robot's disk off every true obstacle and out of water.
    assert world.clearance_ok(path, 0.3).all()
    with pytest.raises(ConfigError, match="outside every segment"):
        plan_route(omap, np.array([5000.0, 0.0]), goal)


def test_route_skips_no_core(omap):
    core = next(s for s in omap.segments if s.kind == "intersection_core")
    arms = [n for n in omap.adjacency[core.id] if omap.segments[n].kind == "intersection_arm"]
    route = find_route(omap, arms[0], arms[1])
    assert route == [arms[0], core.id, arms[1]]


def test_astar_matches_dijkstra_reference():
    rng = np.random.default_rng(3)
    cost = rng.uniform(1.0, 5.0, (18, 23))
    cost[rng.random(cost.shape) < 0.2] = np.inf
    cost[0, 0] = cost[-1, -1] = 1.0
    path = astar(cost, (0, 0), (17, 22))
    ref = reference_astar(cost, (0, 0), (17, 22))
    if np.isfinite(ref):
        assert path_cost(cost, path) == pytest.approx(ref)
        assert np.abs(np.diff(path, axis=0)).max() <= 1
    else:
        assert len(path) == 0
    wall = np.ones((5, 5))
    wall[:, 2] = np.inf
    assert len(astar(wall, (0, 0), (4, 4))) == 0


def test_sample_missions(world, omap):
    a = sample_missions(world, "short", 9, seed=4, omap=omap)
    b = sample_missions(world, "short", 9, seed=4, omap=omap)
    assert [m.start for m in a] == [m.start for m in b]
    assert {m.task for m in a} == {"bridge", "building", "intersection"}
    labeller = GroundTruthLabeller(world)
    for m in a:
        assert labeller(np.array([m.start[:2]]), np.array([m.start[2]]))[0] == BEHAVIOUR_ID[m.plan.behaviours[0]]
        assert len(m.landmarks) == 1
        assert omap.segment_at(np.array(m.goal))[0] == m.route[-1]
    bridge = next(m for m in a if m.task == "bridge")
    assert bridge.plan.behaviours == ["approach_bridge", "on_bridge", "exit_bridge", "road"]
    for m in sample_missions(world, "long", 6, seed=1, omap=omap):
        assert 2 <= len(m.landmarks) <= 3
    with pytest.raises(SemnavError):
        sample_missions(world, "medium", 3)


def test_metric_path_visits_route_in_order(world, omap):
    m = sample_missions(world, "short", 3, seed=0, omap=omap)[1]  # a building mission
    _, path = metric_path(omap, list(m.route), np.asarray(m.start[:2]))
    seg = omap.segment_at(path)
    order = [s for s in seg if s in m.route]
    firsts = [order.index(r) for r in m.route]
    assert firsts == sorted(firsts)
    assert shapely.Point(path[-1]).within(omap.segments[m.route[-1]].geometry)


def test_every_segment_holds_a_robot():
    # an angled deck leaves slivers of road beside it; a mission must never end in one
    for town in ("suburban", "rural"):
        m = OverheadMap.from_world(make_town(town, 0))
        for s in m.segments:
            assert s.geometry.boundary.distance(shapely.Point(s.label_point)) >= 0.9


def test_transition_bearing_is_the_centroid_bearing_for_small_segments_and_points_inward_for_rings():
    from shapely.geometry import box

    a, b = box(0, 0, 10, 4), box(10, 0, 20, 4)  # two 10 m pieces of a straight road
    assert transition_bearing(a, b, np.array([10.0, 2.0])) == pytest.approx(0.0)
    # A ring around a building inside a field: the whole centroids coincide (no bearing),
    # the gate on the ring's south side gives "north, toward the building".
    building = box(-10, -10, 10, 10)
    ring = building.buffer(10).difference(building.buffer(4))
    field = box(-60, -60, 60, 60).difference(building.buffer(10))
    assert np.allclose(ring.centroid.coords[0], field.centroid.coords[0], atol=1e-6)
    assert transition_bearing(field, ring, np.array([0.0, -20.0])) == pytest.approx(np.pi / 2, abs=1e-6)


def test_a_start_needs_a_clear_straight_drive_to_a_mouth_gate():
    """The start sampler's drive check agrees with the exact clearance of the driven line
    (shapely distance to railings, fences and water) beside a deck's end, and rejects a
    start tucked beside a railing's end."""
    bridge_world = straight_bridge()
    bridge_map = OverheadMap.from_world(bridge_world)
    end = next(s.id for s in bridge_map.segments if s.kind == "bridge_end" and s.label_point[0] < 0)
    deck = next(s.id for s in bridge_map.segments if s.kind == "bridge_deck")
    assert is_mouth(bridge_map, end, deck)
    gate = gates(bridge_map, [end, deck])[0]
    np.testing.assert_allclose(gate, [-15.0, 0.0], atol=1e-6)
    cfg = MissionConfig()
    blocked = shapely.union_all([o.geometry for o in bridge_world.obstacles]
                                + [h.geometry for h in bridge_world.hazards])
    assert drives_clear(bridge_world, np.array([-20.0, 0.0]), gate, cfg)[0]
    assert not drives_clear(bridge_world, np.array([-15.5, 3.3]), gate, cfg)[0]  # passes the railing's end 0.39 m off
    checked = 0
    for x in np.arange(-29.0, -16.0, 1.0):
        for y in np.arange(-3.25, 3.5, 0.5):
            start = np.array([x, y])
            heading = (gate - start) / np.linalg.norm(gate - start)
            driven = shapely.LineString([start, gate - cfg.start_clearance * heading])
            clearance = blocked.distance(driven)
            if abs(clearance - cfg.drive_clearance) > 0.05:
                assert drives_clear(bridge_world, start, gate, cfg)[0] == (clearance >= cfg.drive_clearance)
                checked += 1
    assert checked > 100
