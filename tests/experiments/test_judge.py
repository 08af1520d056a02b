"""The place judge against known answers on hand-drawn maps: the named facade and arm
succeed, the opposite facade, the wrong arm, a skipped corner and a long detour fail,
and a brief excursion over a border does not."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import box

from semnav.experiments.judge import JudgeConfig, judge, segments_along
from semnav.maps.overhead import OverheadMap, Segment
from semnav.vocabulary import BEHAVIOUR_ID


def _building_map() -> tuple[OverheadMap, dict[str, int]]:
    """A 10 m square building at (0..10, 0..10): 3 m facade strips, 3 m corner squares,
    a ring out to 8 m, a field south of it and a road south of the field."""
    parts = {
        "side_s": ("building_side", box(0, -3, 10, 0)), "side_e": ("building_side", box(10, 0, 13, 10)),
        "side_n": ("building_side", box(0, 10, 10, 13)), "side_w": ("building_side", box(-3, 0, 0, 10)),
        "corner_se": ("building_corner", box(10, -3, 13, 0)), "corner_ne": ("building_corner", box(10, 10, 13, 13)),
        "corner_nw": ("building_corner", box(-3, 10, 0, 13)), "corner_sw": ("building_corner", box(-3, -3, 0, 0)),
        "ring": ("building_ring", box(-8, -8, 18, 18).difference(box(-3, -3, 13, 13))),
        "field": ("open_space", box(-8, -20, 18, -8)),
        "road": ("road", box(-8, -26, 18, -20)),
    }
    ids = {name: i for i, name in enumerate(parts)}
    segs = [Segment(i, kind, geom, "building-0" if kind.startswith("building") else name)
            for i, (name, (kind, geom)) in enumerate(parts.items())]
    return OverheadMap("one-building", segs), ids


def _junction_map() -> tuple[OverheadMap, dict[str, int]]:
    """A crossroads: a 10 m core at the origin, 10 m arms and roads beyond each."""
    parts = {"core": ("intersection_core", box(-5, -5, 5, 5))}
    for name, (x0, y0, x1, y1) in {"s": (-5, -15, 5, -5), "n": (-5, 5, 5, 15),
                                   "e": (5, -5, 15, 5), "w": (-15, -5, -5, 5)}.items():
        parts[f"arm_{name}"] = ("intersection_arm", box(x0, y0, x1, y1))
    for name, (x0, y0, x1, y1) in {"s": (-5, -35, 5, -15), "n": (-5, 15, 5, 35),
                                   "e": (15, -5, 35, 5), "w": (-35, -5, -15, 5)}.items():
        parts[f"road_{name}"] = ("road", box(x0, y0, x1, y1))
    ids = {name: i for i, name in enumerate(parts)}
    segs = [Segment(i, kind, geom, "junction-0" if kind.startswith("intersection") else name,
                    (0.0, 0.0) if kind == "intersection_arm" else None)
            for i, (name, (kind, geom)) in enumerate(parts.items())]
    return OverheadMap("crossroads", segs), ids


def _path(*corners, step: float = 0.2) -> np.ndarray:
    """Positions every `step` metres along the polyline through `corners`."""
    pts = [np.asarray(corners[0], float)]
    for a, b in zip(corners[:-1], corners[1:]):
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        pts.extend(a + (b - a) * t for t in np.arange(1, n + 1) / n)
    return np.array(pts)


def _labels(omap: OverheadMap, route: list[int], xy: np.ndarray) -> np.ndarray:
    """The ground-truth behaviour of each position, travelling along the route."""
    seg = segments_along(omap, xy)
    names = dict(zip(route, omap.resolve_behaviours(route)))
    return np.array([BEHAVIOUR_ID[names.get(int(s)) or omap.segments[int(s)].behaviour(np.array([1.0, 0.0]))]
                     for s in seg])


BUILDING = ["road", "field", "ring", "side_s", "corner_se", "side_e"]
BUILDING_PLAN = ["road", "open_space", "past_building", "along_building", "around_building", "along_building"]
NAMED_FACADE = [(5, -23), (5, -1.5), (11.5, -1.5), (11.5, 5)]


def _judge_building(xy, final_speed=0.0, **flags):
    omap, ids = _building_map()
    route = [ids[n] for n in BUILDING]
    return judge(omap, route, BUILDING_PLAN, xy, final_speed, _labels(omap, route, xy),
                 flags.get("collided", False), flags.get("hazard", False), flags.get("failed", False),
                 flags.get("timed_out", False)), ids


def test_the_named_facade_succeeds():
    v, ids = _judge_building(_path(*NAMED_FACADE))
    assert v.success and v.reason == "success"
    assert v.visited == len(BUILDING) and v.final_segment == ids["side_e"] and v.label_success


def test_the_next_facade_round_fails_although_its_labels_pass():
    """Round two corners: along, around, along again, as the plan's labels say, but at the
    north facade. The label measure passes it; the place judge names where it ended."""
    v, ids = _judge_building(_path(*NAMED_FACADE, (11.5, 11.5), (5, 11.5)))
    assert v.label_success  # the old measure is fooled
    assert not v.success and v.reason == "wrong_region"
    assert v.final_segment == ids["side_n"] and f"segment {ids['side_n']} (building_side" in v.detail


def test_the_wrong_corner_fails():
    v, ids = _judge_building(_path((5, -23), (5, -1.5), (-1.5, -1.5), (-1.5, 5)))
    assert v.reason == "wrong_region" and v.final_segment == ids["side_w"]


def test_a_corner_skipped_through_the_ring_fails():
    """Along the south facade, out into the ring, round outside the corner and onto the
    east facade: it ends in the right place but never rounded the named corner."""
    v, ids = _judge_building(_path((5, -23), (5, -1.5), (8, -1.5), (8, -5.5), (15.5, -5.5), (15.5, 5), (11.5, 5)))
    assert v.final_segment == ids["side_e"]
    assert v.reason == "skipped_region" and f"segment {ids['corner_se']}" in v.detail


def test_stopping_a_region_short_and_not_stopping():
    v, _ = _judge_building(_path(*NAMED_FACADE[:3]))
    assert v.reason == "stopped_short"
    assert _judge_building(_path(*NAMED_FACADE), final_speed=0.6)[0].reason == "not_stopped"


def test_what_ended_the_mission_comes_first():
    xy = _path(*NAMED_FACADE)
    assert _judge_building(xy, collided=True, hazard=True)[0].reason == "collision"
    assert _judge_building(xy, hazard=True)[0].reason == "hazard"
    assert _judge_building(xy, failed=True)[0].reason == "method_failed"
    assert _judge_building(xy, timed_out=True)[0].reason == "timeout"


CROSSING = ["arm_s", "core", "arm_n", "road_n"]
CROSSING_PLAN = ["enter_intersection", "in_intersection", "exit_intersection", "road"]


def _judge_crossing(xy, cfg=JudgeConfig()):
    omap, ids = _junction_map()
    route = [ids[n] for n in CROSSING]
    return judge(omap, route, CROSSING_PLAN, xy, 0.0, _labels(omap, route, xy), False, False, False, False,
                 cfg), ids


def test_the_named_arm_succeeds_and_another_arm_fails():
    v, ids = _judge_crossing(_path((0, -12), (0, 25)))
    assert v.success and v.visited == 4 and v.final_segment == ids["road_n"]
    wrong, ids = _judge_crossing(_path((0, -12), (0, 0), (25, 0)))
    assert wrong.label_success  # enter, in, exit, road: every label, by the east arm
    assert wrong.reason == "wrong_region" and wrong.final_segment == ids["road_e"]


@pytest.mark.parametrize("depth, ok", [(0.8, True), (2.9, True), (4.0, False), (8.0, False)])
def test_a_brief_excursion_is_allowed_a_detour_is_not(depth, ok):
    """Swerving `depth` metres into the east arm while crossing the core: within the
    judge's 3 m it is a border cut, beyond it a detour down the wrong arm."""
    v, ids = _judge_crossing(_path((0, -12), (0, -1), (5 + depth, 0), (0, 1), (0, 25)))
    assert v.success is ok
    if not ok:
        assert v.reason == "off_route" and f"{depth:.1f} m into segment {ids['arm_e']}" in v.detail


def test_the_tolerances_are_the_stated_ones():
    xy = _path((0, -12), (0, -1), (7, 0), (0, 1), (0, 25))  # 2 m into the east arm
    assert _judge_crossing(xy)[0].success
    assert _judge_crossing(xy, JudgeConfig(excursion_depth=1.5))[0].reason == "off_route"


def test_a_later_region_entered_early_then_the_route_in_order_succeeds():
    """Met at the corner: into the corner and a metre onto the east facade, back round the
    corner along the south facade, then round again to the east facade. The route is a
    subsequence of what it entered: it went along the south facade, round the corner and
    along the east one, and stopped there."""
    v, ids = _judge_building(_path((11.5, -23), (11.5, -8.5), (11.5, -1.5), (11.5, 1.0), (11.5, -1.5), (5, -1.5),
                                   (11.5, -1.5), (11.5, 5)))
    assert v.success, v
    early = _path((11.5, -23), (11.5, -8.5), (11.5, -1.5), (11.5, 5))  # straight to the east facade
    assert _judge_building(early)[0].reason == "skipped_region"
