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
    "Twin": "sims.twin",
    "TwinConfig": "sims.config",
    "TwinTelemetry": "sims.telemetry",
    "TwinMetrics": "sims.telemetry",
    "ObjectTelemetry": "sims.telemetry",
    "ObjectMetrics": "sims.telemetry",
    "Scene": "sims.loop",
    "build_controller": "sims.loop",
    "GoalSupervisor": "sims.loop",
    "ReachCriteria": "sims.loop",
    "RealtimePacer": "sims.pacing",
    "Scenario": "sims.scenario",
    "ScenarioError": "sims.scenario",
    "load_scenario": "sims.scenario",
    "shipped_scenarios": "sims.scenario",
    "run_scenario": "sims.runner",
    "RunResult": "sims.runner",
    "RunTrace": "sims.runner",
    "plot_run": "sims.plot",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'sims' has no attribute {name!r}")
