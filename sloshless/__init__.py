"""sloshless: carry free-standing objects and cups of water with a mobile manipulator, fast,
without spilling, sliding or tipping.

The Python API is this module's ``__all__``: load a scene, build a controller, run a scenario on
the pybullet twin, check or retime a trajectory, start the service. The names are imported on
first use, so ``import sloshless`` stays light (no pybullet, CasADi or FastAPI until asked for).

>>> import sloshless
>>> scenario = sloshless.load_scenario(sloshless.scenarios_dir() / "waiter.yaml")
>>> result = sloshless.run_scenario(scenario, "nmpc")   # the same closed loop as `sim run`
>>> result.goals[0].reached, result.spilled

The rest of the code lives in three subpackages, the design's layers: ``sloshless.controller``
(robot models, water, payload, the NMPC, trajectories; depends on nothing else here),
``sloshless.sims`` (the twin, scenarios, the one closed loop, benches, sweeps) and
``sloshless.app`` (the service and the command line).
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

try:
    __version__ = version("sloshless")
except PackageNotFoundError:  # run from a checkout that is not installed
    __version__ = "0+unknown"

#: Each public name and the module that defines it.
_EXPORTS: dict[str, str] = {
    # scenes: scenario files, payloads, what the controllers plan with
    "Scenario": "sloshless.sims.scenario",
    "ScenarioError": "sloshless.sims.scenario",
    "load_scenario": "sloshless.sims.scenario",
    "load_payload": "sloshless.sims.scenario",
    "scenarios_dir": "sloshless.sims.scenario",
    "shipped_scenarios": "sloshless.sims.scenario",
    "Scene": "sloshless.sims.loop",
    "Payload": "sloshless.controller.payload",
    "CupConfig": "sloshless.controller.cup",
    # the robot, from its description file
    "RobotModel": "sloshless.controller.kinematics",
    "RobotDescription": "sloshless.controller.robot_description",
    "load_robot_description": "sloshless.controller.robot_description",
    # controllers
    "CONTROLLERS": "sloshless.controller.registry",
    "build_controller": "sloshless.sims.loop",
    # runs on the twin
    "run_scenario": "sloshless.sims.runner",
    "RunResult": "sloshless.sims.runner",
    "RunTrace": "sloshless.sims.runner",
    "plot_run": "sloshless.sims.plot",
    # trajectories: check one, retime it
    "load_trajectory": "sloshless.controller.trajectory_check",
    "check_trajectory": "sloshless.controller.trajectory_check",
    "CheckResult": "sloshless.controller.trajectory_check",
    "retime": "sloshless.controller.retime.retimer",
    "RetimeOptions": "sloshless.controller.retime.retimer",
    "RetimeResult": "sloshless.controller.retime.retimer",
    # the service
    "Settings": "sloshless.app.settings",
    "load_settings": "sloshless.app.settings",
    "create_app": "sloshless.app.main",
    "serve": "sloshless.app.commands.serve",
}

__all__ = [
    "__version__",
    "CONTROLLERS",
    "CheckResult",
    "CupConfig",
    "Payload",
    "RetimeOptions",
    "RetimeResult",
    "RobotDescription",
    "RobotModel",
    "RunResult",
    "RunTrace",
    "Scenario",
    "ScenarioError",
    "Scene",
    "Settings",
    "build_controller",
    "check_trajectory",
    "create_app",
    "load_payload",
    "load_robot_description",
    "load_scenario",
    "load_settings",
    "load_trajectory",
    "plot_run",
    "retime",
    "run_scenario",
    "scenarios_dir",
    "serve",
    "shipped_scenarios",
]

if TYPE_CHECKING:  # for type checkers and editors; at run time __getattr__ imports on use
    from sloshless.app.commands.serve import serve
    from sloshless.app.main import create_app
    from sloshless.app.settings import Settings, load_settings
    from sloshless.controller.cup import CupConfig
    from sloshless.controller.kinematics import RobotModel
    from sloshless.controller.payload import Payload
    from sloshless.controller.registry import CONTROLLERS
    from sloshless.controller.retime.retimer import RetimeOptions, RetimeResult, retime
    from sloshless.controller.robot_description import RobotDescription, load_robot_description
    from sloshless.controller.trajectory_check import (
        CheckResult,
        check_trajectory,
        load_trajectory,
    )
    from sloshless.sims.loop import Scene, build_controller
    from sloshless.sims.plot import plot_run
    from sloshless.sims.runner import RunResult, RunTrace, run_scenario
    from sloshless.sims.scenario import (
        Scenario,
        ScenarioError,
        load_payload,
        load_scenario,
        scenarios_dir,
        shipped_scenarios,
    )


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value  # once
        return value
    raise AttributeError(f"module 'sloshless' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
