import json

import numpy as np
import pytest

from semnav.errors import ConfigError, WorldFileError
from semnav.sim.labeller import GroundTruthLabeller
from semnav.world import SCENARIOS, TOWNS, make_scenario, make_town
from semnav.world.clutter import make_dynamic_agents, with_static_clutter
from semnav.world.geojson import load_world, save_world, world_from_geojson, world_to_geojson


def _fingerprint(world):
    return world.segments.round(9).tobytes(), sorted(r.kind for r in world.regions)


@pytest.mark.parametrize("name", TOWNS)
def test_towns_are_seeded_and_have_every_landmark(name):
    a, b, c = make_town(name, 5), make_town(name, 5), make_town(name, 6)
    assert _fingerprint(a) == _fingerprint(b)
    assert _fingerprint(a) != _fingerprint(c)
    kinds = {m.kind for m in a.landmarks}
    assert kinds == {"bridge", "building", "intersection"}
    assert a.hazards and all(h.kind == "water" for h in a.hazards)
    # Roads are connected ground: the walkable area is one piece.
    assert a.walkable.geom_type == "Polygon"


@pytest.mark.parametrize("kind", SCENARIOS)
def test_scenarios_vary_in_size_and_orientation(kind):
    worlds = [make_scenario(kind, s) for s in range(6)]
    areas = {round(sum(r.geometry.area for r in w.regions if r.kind not in ("road", "open_space")), 1)
             for w in worlds}
    assert len(areas) == 6
    assert any(m.kind == kind for m in worlds[0].landmarks)
    assert _fingerprint(make_scenario(kind, 3)) == _fingerprint(worlds[3])


def test_unknown_names_are_config_errors():
    with pytest.raises(ConfigError, match="unknown town"):
        make_town("atlantis")
    with pytest.raises(ConfigError, match="unknown scenario"):
        make_scenario("tunnel", 0)


def test_geojson_round_trip_keeps_geometry_and_labels(tmp_path):
    world = with_static_clutter(make_town("rural", 1), 20, seed=1)
    path = tmp_path / "rural.geojson"
    save_world(world, path)
    back = load_world(path)
    np.testing.assert_allclose(back.segments, world.segments)
    rng = np.random.default_rng(0)
    xy = rng.uniform(world.bounds[:2], world.bounds[2:], size=(3000, 2))
    heading = rng.uniform(-np.pi, np.pi, 3000)
    np.testing.assert_array_equal(GroundTruthLabeller(world)(xy, heading), GroundTruthLabeller(back)(xy, heading))
    assert len(back.fields) == len(world.fields)
    assert sum(o.kind == "clutter" for o in back.obstacles) == 20


def test_broken_geojson_names_the_feature(tmp_path):
    data = world_to_geojson(make_scenario("bridge", 0))
    bad = json.loads(json.dumps(data))
    bad["features"][3]["properties"]["kind"] = "lava"
    with pytest.raises(WorldFileError, match="feature 3.*unknown kind 'lava'"):
        world_from_geojson(bad)
    arm = next(i for i, f in enumerate(data["features"]) if f["properties"].get("kind") == "bridge_end")
    bad = json.loads(json.dumps(data))
    del bad["features"][arm]["properties"]["anchor"]
    with pytest.raises(WorldFileError, match=f"feature {arm}.*anchor"):
        world_from_geojson(bad)
    path = tmp_path / "x.geojson"
    path.write_text("{not json")
    with pytest.raises(WorldFileError, match="not valid JSON"):
        load_world(path)


def test_static_clutter_keeps_roads_passable():
    world = make_town("suburban", 0)
    cluttered = with_static_clutter(world, 40, seed=2)
    boxes = [o.geometry for o in cluttered.obstacles if o.kind == "clutter"]
    assert len(boxes) == 40
    for line in world.routes:
        assert min(line.distance(b) for b in boxes) > 1.3  # a 0.3 m robot fits past on the centre line


def test_dynamic_agents_stay_on_their_paths():
    agents = make_dynamic_agents(make_town("suburban", 0), 5, seed=0)
    for t in (0.0, 7.3, 100.0):
        d = agents.disks(t)
        for (x, y, _), path in zip(d, agents.paths):
            seg_d = [abs((b - a)[0] * (a[1] - y) - (b - a)[1] * (a[0] - x)) / np.linalg.norm(b - a)
                     for a, b in zip(path[:-1], path[1:])]
            assert min(seg_d) < 1e-6


@pytest.mark.parametrize("kind", SCENARIOS)
def test_scenario_geometry_is_valid_for_set_operations(kind):
    for seed in range(40):
        world = make_scenario(kind, seed)
        assert world.walkable.is_valid
        for r in world.regions:
            assert r.geometry.geom_type == "Polygon" and r.geometry.is_valid, (seed, r.kind)
