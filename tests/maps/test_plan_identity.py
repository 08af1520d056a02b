"""A plan knows the map it was drawn on: its fingerprint travels in the plan file, and a
plan drawn on an edited map is refused on the stock town with one line."""

from __future__ import annotations

from dataclasses import replace

import pytest

from semnav.cli import main
from semnav.maps.overhead import OverheadMap, load_map, save_map
from semnav.maps.plan import Plan, PlanError, check_plan_on_map, load_plan, save_plan
from semnav.world.towns import make_town


@pytest.fixture(scope="module")
def stock():
    return OverheadMap.from_world(make_town("suburban", 0))


def test_fingerprint_is_content_not_name(stock, tmp_path):
    save_map(replace(stock, name="copy"), tmp_path / "m.geojson")
    again = load_map(tmp_path / "m.geojson")
    assert again.name == "copy" and again.fingerprint == stock.fingerprint
    moved = stock.transformed(lambda xy: xy + [0.5, 0.0])
    assert moved.fingerprint != stock.fingerprint
    assert OverheadMap.from_world(make_town("suburban", 1)).fingerprint != stock.fingerprint


def test_plan_records_its_map_and_refuses_another(stock, tmp_path):
    route = [55, 67, 52, 45, 32, 46]
    plan = Plan.from_route(stock, route)
    assert plan.map_hash == stock.fingerprint
    save_plan(plan, tmp_path / "p.yaml")
    loaded = load_plan(tmp_path / "p.yaml")
    assert loaded.map_hash == stock.fingerprint
    check_plan_on_map(loaded, stock)
    edited = stock.transformed(lambda xy: xy * 1.01, name="edited")
    with pytest.raises(PlanError, match=f"drawn on map suburban \\({stock.fingerprint}\\), not on map edited"):
        check_plan_on_map(loaded, edited)
    hand_written = Plan(plan.steps)  # no fingerprint: a person's plan is not refused for it
    check_plan_on_map(hand_written, edited)


def test_cli_refuses_a_plan_from_an_edited_map(stock, tmp_path, capsys):
    mp = tmp_path / "edited.geojson"
    save_map(stock.transformed(lambda xy: xy + [0.0, 0.3], name="edited"), mp)
    plan = tmp_path / "p.yaml"
    assert main(["plan", "--map", str(mp), "--start=241,-30", "--goal=250.2,-76.8", "--out", str(plan)]) == 0
    capsys.readouterr()
    assert load_plan(plan).map_hash == load_map(mp).fingerprint
    assert main(["mission", "--plan", str(plan), "--start", "241,-30,-90"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the plan was drawn on map edited" in err[0] and "Traceback" not in err[0]
