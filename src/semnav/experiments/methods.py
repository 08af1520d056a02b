"""The one registry of navigation methods (issue 19, point 2): which method drives which
simulated robot, and how each is made.

`METHODS[name][robot]` is a "module:callable" that takes no arguments and returns a fresh
`semnav.nav.method.Method` for one mission; `robot` is "disk" (the 2D point robot of the
tables) or "car" (the kinematic bicycle with a 3D LiDAR of the transfer, and CARLA's
car). The registry sits above the methods it names, so that no method imports it.

- `semantic`: the semantic navigator. On the disk: the shipped perception model and the
  disk's policies with the disk's braking barrier. On the car: the same models, with the
  car's swept-arc safety filter and a shorter settle (what wins in 3D, docs/RESULTS.md).
- `semantic-car`: the car only; the navigator on the car's own policies (fine-tuned for
  the car in the 2D simulator, `semnav/models/policy_car/`).
- `baseline`: waypoints + pure pursuit on the true pose (Nav2's regulated pure pursuit).

`method_configs(robot)` holds the configs the methods are built with on that robot (the
car's makers build from it; tests check every maker's method against it), which every
table and mission output records (`semnav.experiments.records.run_record`).
"""

from __future__ import annotations

import importlib
from functools import lru_cache
from typing import TYPE_CHECKING, Any, Callable

from semnav.errors import ConfigError
from semnav.nav.method import Method
from semnav.nav.safety import MovingConfig, SafetyConfig
from semnav.sim.car import CarConfig

if TYPE_CHECKING:
    from semnav.nav.navigator import NavigatorConfig

ROBOTS = ("disk", "car")
METHODS: dict[str, dict[str, str]] = {
    "semantic": {"disk": "semnav.nav.navigator:default_navigator",
                 "car": "semnav.experiments.methods:semantic_car_navigator"},
    "semantic-car": {"car": "semnav.experiments.methods:semantic_navigator_on_car_policies"},
    "baseline": {"disk": "semnav.nav.baseline:WaypointBaseline", "car": "semnav.nav.baseline:WaypointBaseline"},
}
CAR_SETTLE_OPEN = 2.0  # s the car drives on into a final road or open space (the disk: 4 s)


def method_names(robot: str = "disk") -> list[str]:
    """The methods that can drive `robot`."""
    _check_robot(robot)
    return [name for name, makers in METHODS.items() if robot in makers]


def method_factory(name: str, robot: str = "disk") -> Callable[[], Method]:
    """The no-argument constructor of method `name` for `robot` (see METHODS)."""
    _check_robot(robot)
    if name not in METHODS or robot not in METHODS[name]:
        raise ConfigError(f"unknown method {name!r} for the {robot}; expected one of {', '.join(method_names(robot))}")
    module, attr = METHODS[name][robot].split(":")
    return getattr(importlib.import_module(module), attr)


def _check_robot(robot: str) -> None:
    if robot not in ROBOTS:
        raise ConfigError(f"unknown robot {robot!r}; expected one of {', '.join(ROBOTS)}")


@lru_cache(maxsize=2)
def semantic_models(agent: str = "disk"):
    """(classifier, policies, fingerprint) with the policies trained for `agent` ("disk"
    or "car"), loaded once per process, and which model files they were."""
    from semnav.artifacts import shipped_models
    from semnav.nav.navigator import default_models
    from semnav.policy.inference import TransitionPolicy

    fingerprint = shipped_models()  # read beside the loading: the files may be replaced later
    classifier, policies = default_models()
    if agent == "car":
        policies = {lm: TransitionPolicy.load_default(lm, agent="car") for lm in policies}
    return classifier, policies, fingerprint


def navigator_config(robot: str = "disk") -> NavigatorConfig:
    """The config the semantic navigator is built with on `robot`: on the disk the
    navigator's defaults (`nav.navigator.default_navigator`), on the car the car's
    safety filter and settle (both of the car's entries, `semantic` and `semantic-car`)."""
    from semnav.nav.cursor import SettleConfig
    from semnav.nav.navigator import NavigatorConfig

    _check_robot(robot)
    if robot == "disk":
        return NavigatorConfig()
    # The car is faster than the disk and brakes through its controller, so the disk's 4 s
    # of settling carried it past short final roads into the next junction; chosen on the
    # validation missions (urban, mission seed 1: 8/10 short against 5/10 at 4 s).
    return NavigatorConfig(safety=car_safety(CarConfig()), settle=SettleConfig(duration_open=CAR_SETTLE_OPEN))


def method_configs(robot: str = "disk") -> dict[str, Any]:
    """The config dataclasses the methods of METHODS are built with on `robot`: the semantic
    navigator's (`navigator`) and the baseline's (`baseline`: pure pursuit, `costmap`: its
    planner's costmap, both WaypointBaseline's defaults)."""
    from semnav.maps.costmap import CostmapConfig
    from semnav.nav.baseline import PurePursuitConfig

    return {"navigator": navigator_config(robot), "baseline": PurePursuitConfig(), "costmap": CostmapConfig()}


def car_safety(car: CarConfig) -> SafetyConfig:
    """The navigator's safety filter for a car: the swept-arc filter of `semnav.nav.safety`
    for its box, steering and controller, at its control period."""
    return SafetyConfig(car=car, dt=car.dt, moving=MovingConfig())


def semantic_car_navigator() -> Method:
    """The semantic navigator for the car: the disk robot's policies, with the car's
    swept-arc safety filter."""
    return _car_navigator("disk")


def semantic_navigator_on_car_policies() -> Method:
    """The semantic navigator for the car on the car's own policies (fine-tuned for the
    car in 2D), with the car's swept-arc safety filter."""
    return _car_navigator("car")


def _car_navigator(policies: str) -> Method:
    from semnav.nav.navigator import SemanticNavigator

    classifier, trained, _ = semantic_models(policies)
    return SemanticNavigator(classifier, trained, navigator_config("car"))
