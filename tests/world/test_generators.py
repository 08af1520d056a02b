"""Generators that never emit invalid geometry (issue 17, point 5): the world and the
overhead map build for 100 seeds of every town and scenario without an exception."""

from __future__ import annotations

import pytest
import shapely

from semnav.maps.overhead import OverheadMap
from semnav.world.scenarios import SCENARIOS, make_scenario
from semnav.world.towns import TOWNS, make_town
from semnav.world.validate import geometry_problems, repair_world
from worlds import raw_town

SEEDS = range(100)


@pytest.mark.parametrize("town", TOWNS)
def test_every_town_seed_builds_world_and_overhead_map(town):
    failures = []
    for seed in SEEDS:
        world = make_town(town, seed)
        try:
            omap = OverheadMap.from_world(world)
        except shapely.errors.GEOSException as e:
            failures.append((seed, str(e)[:80]))
            continue
        assert omap.segments, (town, seed)
    assert not failures, f"{town}: {failures}"


@pytest.mark.parametrize("kind", SCENARIOS)
def test_every_scenario_seed_builds_world_and_overhead_map(kind):
    for seed in SEEDS:
        world = make_scenario(kind, seed)
        assert OverheadMap.from_world(world).segments, (kind, seed)


def test_a_valid_world_is_returned_untouched():
    world = raw_town("suburban", 0)
    assert not geometry_problems(world)
    assert repair_world(world) == (world, [])
    assert make_town("suburban", 0).regions == world.regions  # same numbers, not a snapped copy


def test_urban_5_is_repaired_by_a_millimetre_snap():
    """urban 5 used to end in a TopologyException in OverheadMap.from_world (issue 17)."""
    raw = raw_town("urban", 5)
    problems = geometry_problems(raw)
    assert problems and "intersection_arm" in problems[0]
    with pytest.raises(shapely.errors.GEOSException):
        OverheadMap.from_world(raw)
    fixed = make_town("urban", 5)
    assert not geometry_problems(fixed)
    assert fixed.obstacles == raw.obstacles and fixed.landmarks == raw.landmarks
    for kind in {r.kind for r in raw.regions}:  # each kind's ground moved by at most a millimetre or so
        a, b = (shapely.union_all([r.geometry for r in w.regions if r.kind == kind]) for w in (raw, fixed))
        assert a.hausdorff_distance(b) < 2e-3 and abs(a.area - b.area) < 1e-3 * a.area
    assert OverheadMap.from_world(fixed).segments
