"""Run records (issue 19, point 6): every table and mission output holds the configs its
methods were actually built with, the shipped models' fingerprints and the library
versions; read back from the JSON each command writes."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

import semnav
from semnav.cli import main
from semnav.experiments import reproduce
from semnav.experiments.methods import CAR_SETTLE_OPEN, method_configs, method_factory, navigator_config
from semnav.experiments.records import run_record
from semnav.experiments.reproduce import ReproduceConfig, reproduce_table
from semnav.experiments.runner import RunConfig
from semnav.maps.costmap import CostmapConfig
from semnav.maps.missions import MissionConfig
from semnav.nav.baseline import PurePursuitConfig, WaypointBaseline
from semnav.nav.navigator import NavigatorConfig
from semnav.sim.car import CarConfig

MODELS = Path(semnav.__file__).parent / "models"


def _as_json(config) -> dict:
    return json.loads(json.dumps(asdict(config), default=float))


def _check_models_and_libraries(record: dict) -> None:
    """Each shipped model named by the hash of its manifest as it is on disk; numpy's version."""
    sha = hashlib.sha256((MODELS / "perception" / "manifest.json").read_bytes()).hexdigest()[:12]
    assert record["models"]["perception"]["manifest_sha256"] == sha
    assert {"policy/bridge", "policy_car/bridge"} <= set(record["models"])
    assert record["libraries"]["numpy"] == np.__version__ and record["libraries"]["semnav"] == semnav.__version__


def test_every_method_is_built_with_the_config_its_record_names():
    """The record is read from the functions the makers use, not from the defaults."""
    assert method_factory("semantic", "disk")().config == navigator_config("disk") == NavigatorConfig()
    car = navigator_config("car")
    assert car != NavigatorConfig()
    for name in ("semantic", "semantic-car"):
        assert method_factory(name, "car")().config == car
    baseline = WaypointBaseline()
    configs = method_configs("car")
    assert (baseline.cfg, baseline.costmap) == (configs["baseline"], configs["costmap"])


def test_the_car_record_holds_the_car_navigator_its_safety_filter_and_settle():
    record = run_record("car")
    nav = record["configs"]["navigator"]
    assert nav == _as_json(navigator_config("car"))
    assert nav["settle"]["duration_open"] == CAR_SETTLE_OPEN != NavigatorConfig().settle.duration_open
    assert nav["safety"]["car"] == _as_json(CarConfig()) and nav["safety"]["dt"] == CarConfig().dt
    assert set(record["methods"]) == {"semantic", "semantic-car", "baseline"}
    assert set(record["configs"]["run"]) == {"distortion", "judge"}  # robot and sensor: the Sim3DConfig
    _check_models_and_libraries(record)


def test_mission_json_holds_the_run_record(tmp_path):
    out = tmp_path / "mission.json"
    assert main(["mission", "--task", "bridge", "--method", "baseline", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    run = data["run"]
    assert run["configs"]["navigator"] == _as_json(NavigatorConfig())
    assert run["configs"]["baseline"] == _as_json(PurePursuitConfig())
    assert run["configs"]["costmap"] == _as_json(CostmapConfig())
    assert run["configs"]["run"] == _as_json(RunConfig()) and run["configs"]["missions"] == _as_json(MissionConfig())
    assert run["robot"] == "disk" and run["methods"]["baseline"] == "semnav.nav.baseline:WaypointBaseline"
    _check_models_and_libraries(run)
    [result] = data["results"]
    assert result["method"] == "baseline" and len(result["trajectory"]) > 10
    assert data["command"].startswith("semnav ")


def test_missions_json_holds_the_run_record(tmp_path):
    prefix = tmp_path / "m"
    assert main(["missions", "--trials", "1", "--kind", "short", "--out", str(prefix)]) == 0
    meta = json.loads((tmp_path / "m.json").read_text())["meta"]
    assert meta["run"]["configs"]["navigator"] == _as_json(NavigatorConfig())
    assert meta["run"]["configs"]["run"]["judge"] == _as_json(RunConfig().judge)
    _check_models_and_libraries(meta["run"])


def test_a_table_records_its_reproduce_config(tmp_path, monkeypatch):
    """The table's JSON holds the ReproduceConfig it was run with beside the methods' configs
    (the sweep is replaced by failed trials: only what is written is tested here)."""

    def failed(trials, *args, **kwargs):
        return {t.key: {"success": False, "reason": "timeout", "task": "bridge"} for t in trials}

    monkeypatch.setattr(reproduce, "run_sweep", failed)
    cfg = ReproduceConfig(trials=2, seed=5, workers=1, methods=("baseline",))
    reproduce_table("table2", cfg, tmp_path, progress=False)
    data = json.loads((tmp_path / "table2.json").read_text())
    assert data["rows"][0]["cells"]["baseline/short"]["n"] == 2
    configs = data["run"]["configs"]
    assert configs["reproduce"] == {**_as_json(cfg), "methods": ["baseline"]}
    assert configs["navigator"] == _as_json(NavigatorConfig()) and configs["run"] == _as_json(RunConfig())
    _check_models_and_libraries(data["run"])


def test_a_record_for_an_unknown_robot_is_refused():
    from semnav.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown robot 'boat'"):
        run_record("boat")
