"""The pybullet twin, scenario files and the headless scenario runner.

Public API (imported lazily, so ``import sims.scenario`` does not load pybullet):

- :class:`~sims.twin.Twin`, :class:`~sims.config.TwinConfig`,
  :class:`~sims.telemetry.TwinTelemetry`, :class:`~sims.telemetry.TwinMetrics`,
  :class:`~sims.telemetry.ObjectTelemetry`, :class:`~sims.telemetry.ObjectMetrics`,
  :class:`~sims.pacing.RealtimePacer`;
- the one loop: :class:`~sims.loop.Scene`, :func:`~sims.loop.build_controller`,
  :class:`~sims.loop.GoalSupervisor`, :class:`~sims.loop.ReachCriteria`;
- :class:`~sims.scenario.Scenario`, :func:`~sims.scenario.load_scenario`,
  :class:`~sims.scenario.ScenarioError`, :func:`~sims.scenario.shipped_scenarios`;
- :func:`~sims.runner.run_scenario`, :class:`~sims.runner.RunResult`,
  :class:`~sims.runner.RunTrace`, :func:`~sims.plot.plot_run`.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Twin": "sloshless.sims.twin",
    "TwinConfig": "sloshless.sims.config",
    "TwinTelemetry": "sloshless.sims.telemetry",
    "TwinMetrics": "sloshless.sims.telemetry",
    "ObjectTelemetry": "sloshless.sims.telemetry",
    "ObjectMetrics": "sloshless.sims.telemetry",
    "Scene": "sloshless.sims.loop",
    "build_controller": "sloshless.sims.loop",
    "GoalSupervisor": "sloshless.sims.loop",
    "ReachCriteria": "sloshless.sims.loop",
    "RealtimePacer": "sloshless.sims.pacing",
    "Scenario": "sloshless.sims.scenario",
    "ScenarioError": "sloshless.sims.scenario",
    "load_scenario": "sloshless.sims.scenario",
    "shipped_scenarios": "sloshless.sims.scenario",
    "run_scenario": "sloshless.sims.runner",
    "RunResult": "sloshless.sims.runner",
    "RunTrace": "sloshless.sims.runner",
    "plot_run": "sloshless.sims.plot",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
