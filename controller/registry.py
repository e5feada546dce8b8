"""Controllers by name. Imports are lazy so that a missing optional extra (``rl``) only matters
when that controller is asked for."""

from __future__ import annotations

import importlib
from typing import Any

from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Controller
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.payload import Payload, as_payload

#: name -> "module:Class"; each class is constructed as ``Cls(robot, payload, config=None)``.
CONTROLLERS: dict[str, str] = {
    "nmpc": "sloshless.controller.nmpc:NmpcController",
    "baseline": "sloshless.controller.baseline:BaselineController",
    "rl": "sloshless.controller.rl.policy:RlController",
    "rl-water": "sloshless.controller.rl.water_controller:WaterRlController",
    "rl-wholebody": "sloshless.controller.rl.wholebody_controller:WholeBodyRlController",
}


class UnknownControllerError(ValueError):
    """Raised for a controller name that is not in :data:`CONTROLLERS`."""


def make_controller(
    name: str, robot: RobotModel, payload: Payload | CupConfig, config: Any | None = None
) -> Controller:
    """Construct the controller called ``name`` for ``payload`` (what it plans with: the model
    payload, friction coefficients the contacts'; a :class:`CupConfig` is converted with
    :meth:`Payload.from_cup`).

    Raises:
        UnknownControllerError: no controller of that name.
        TypeError: ``payload`` is neither a Payload nor a CupConfig.
    """
    if name not in CONTROLLERS:
        choices = ", ".join(sorted(CONTROLLERS))
        raise UnknownControllerError(f"unknown controller {name!r}; choose one of: {choices}")
    payload = as_payload(payload)
    module, cls = CONTROLLERS[name].split(":")
    return getattr(importlib.import_module(module), cls)(robot, payload, config)
