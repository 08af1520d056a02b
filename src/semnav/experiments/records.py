"""Run records: what a table or mission output was made with (issue 19, point 6): every
config dataclass of the runner, the methods as they are built for the robot (the disk's or
the car's navigator, the baseline and its costmap), the judge and the mission sampler, and
the run's own (a table's ReproduceConfig); a short hash of each shipped model's manifest;
the library versions. `semnav reproduce` tables and the transfer's hold it under "run",
`semnav missions --out` under "meta.run", `semnav mission --json` under "run"."""

from __future__ import annotations

import json
from dataclasses import asdict, is_dataclass
from typing import Any

from semnav.artifacts import library_versions, shipped_models


def run_record(robot: str = "disk", **configs: Any) -> dict:
    """What a table or mission output was made with, JSON-ready: `configs`, every config
    dataclass of the run (the runner's `run`: robot, sensor, distortion and judge; the
    methods' as they are built on `robot`, `semnav.experiments.methods.method_configs`;
    the mission sampler's `missions`; and any given as keywords, which add to these or
    replace them, e.g. a table's `reproduce=ReproduceConfig(...)` or the car's missions);
    `methods`, the maker of each method on `robot`; `models`, a short hash of each shipped
    model's manifest; `libraries`, the library versions.

    `robot`: "disk" (the 2D tables and missions) or "car" (the 3D transfer, whose robot and
    sensor are its Sim3DConfig: its `run` holds only the distortion and the judge)."""
    from semnav.experiments.methods import METHODS, method_configs
    from semnav.experiments.runner import RunConfig
    from semnav.maps.missions import MissionConfig

    run = RunConfig()
    recorded: dict[str, Any] = {
        "run": run if robot == "disk" else {"distortion": run.distortion, "judge": run.judge},
        **method_configs(robot), "missions": MissionConfig(), **configs}
    return {"robot": robot, "configs": _jsonable(recorded),
            "methods": {name: makers[robot] for name, makers in METHODS.items() if robot in makers},
            "models": shipped_models(), "libraries": library_versions()}


def _jsonable(value: Any) -> Any:
    """Dataclasses (nested ones too) as dicts, tuples as lists, numpy scalars as numbers."""
    if is_dataclass(value) and not isinstance(value, type):
        value = asdict(value)
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return json.loads(json.dumps(value, default=float))
