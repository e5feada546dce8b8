"""Where a closed-loop run's time goes: the NMPC tick and its split, and the twin's cost (what
``sloshless bench speed`` prints).

For each scenario, :func:`run_speed_bench` runs the NMPC closed-loop on the twin through the
runner's loop (:func:`sims.runner.run_scenario`, the one loop the service runs too) with a
:class:`TickClock` hook, then the same scenario with the baseline controller, whose solve is
a few microseconds, for the twin's own real-time factor. Each solver *variant* (an override of
the NMPC's ``solver`` configuration, e.g. HPIPM's options before a change) runs the same
scenarios in the same process, so before and after are measured on one machine in one sitting.

Per tick, from :class:`controller.nmpc.info.NmpcInfo`:

- ``tick_ms``: the controller's whole step (``solve_ms``, wall clock), from the measurement to
  the command;
- ``qp_ms``: HPIPM's interior-point solve;
- ``stage_ms``: evaluating the compiled stage functions at every node and loading the QP
  (``prepare_ms``); on a tick in two phases (``solver.rti_phases: split``, ``prepared``) it ran
  before the tick, in ``ahead_ms``: the whole preparation (guidance, parameters, the shift and
  the stage functions), after the last command went out;
- ``python_ms``: the rest of the step (guidance, parameters, the shift, the command chain; on a
  prepared tick the command chain alone);
- ``prepared_share``: the share of solved ticks that fed back into a prepared QP;
- ``cpu_ms``: the CPU time of the loop's thread over the step, which other work on the machine
  does not inflate the way it inflates the wall clock.

Per run, the loop's time outside the controller's step (the twin's physics at 1 kHz, its
sensors, the loop's supervision) per simulated second is ``twin_ms_per_sim_s``, and
``realtime_factor`` is simulated over wall-clock time.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sloshless.controller.kinematics import RobotModel, default_model
from sloshless.sims.loop import Scene, build_controller
from sloshless.sims.mpc_bench import pct
from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import Scenario

#: The issue's targets on the 2-core VM: NMPC tick p50 / p99 (ms) and the real-time factors.
TARGETS = {"tick_p50_ms": 1.5, "tick_p99_ms": 4.0, "realtime_factor_nmpc": 4.0,
           "realtime_factor_baseline": 10.0}


@dataclass
class TickClock:
    """Loop hook: each tick's controller figures and the loop's time outside the controller.

    ``outside_ms`` is the wall time from one tick's ``after_step`` to the next tick's hook call:
    the twin's ``apply`` and ``step`` (ten 1 kHz physics steps per 10 ms tick), its telemetry
    and state, and the runner's checks.
    """

    tick_ms: list[float] = field(default_factory=list)
    cpu_ms: list[float] = field(default_factory=list)
    qp_ms: list[float] = field(default_factory=list)
    stage_ms: list[float] = field(default_factory=list)
    python_ms: list[float] = field(default_factory=list)
    ahead_ms: list[float] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    outside_ms: list[float] = field(default_factory=list)
    _cpu0: float = 0.0
    _after: float | None = None

    def __call__(self, obs, controller, twin) -> None:
        now = time.perf_counter()
        if self._after is not None:
            self.outside_ms.append((now - self._after) * 1e3)
        self._cpu0 = time.thread_time()

    def after_step(self, obs, cmd, info) -> None:
        self.cpu_ms.append((time.thread_time() - self._cpu0) * 1e3)
        tick = float(info.solve_ms)
        self.tick_ms.append(tick)
        if getattr(info, "status", None) == "ok" and hasattr(info, "qp_ms"):
            qp, stage = float(info.qp_ms), float(info.prepare_ms)
            prepared = bool(getattr(info, "prepared", False))
            self.qp_ms.append(qp)
            self.stage_ms.append(stage)
            self.python_ms.append(max(tick - qp - (0.0 if prepared else stage), 0.0))
            if prepared:
                self.ahead_ms.append(float(info.ahead_ms))
            self.iterations.append(int(info.qp_iterations))
        self._after = time.perf_counter()


def _run(scenario: Scenario, name: str, robot: RobotModel, controller=None) -> dict[str, Any]:
    clock = TickClock()
    result = run_scenario(scenario, name, robot=robot, controller=controller, hooks=[clock])
    sim_s = max(result.sim_time_s, 1e-9)
    return {"clock": clock, "result": result,
            "realtime_factor": result.realtime_factor,
            "twin_ms_per_sim_s": float(np.sum(clock.outside_ms)) / sim_s}


def nmpc_with(scenario: Scenario, robot: RobotModel, solver: Mapping[str, Any] | None = None):
    """The scenario's NMPC (built as the runner builds it), its ``solver`` configuration
    updated with ``solver`` (a variant), the time budget off so that every tick solves.

    Raises:
        ValueError: a bad override (one line naming the field).
    """
    scene = Scene.from_scenario(scenario)
    cfg = dict(scene.config_for("nmpc") or {})
    cfg["solver"] = {**cfg.get("solver", {}), "time_budget_ms": None, **(solver or {})}
    return build_controller("nmpc", robot, scene, cfg)


def _nmpc_row(run: dict[str, Any]) -> dict[str, Any]:
    c: TickClock = run["clock"]
    r = run["result"]
    return {
        "tick_ms_p50": pct(c.tick_ms, 50), "tick_ms_p99": pct(c.tick_ms, 99),
        "tick_ms_max": max(c.tick_ms, default=0.0),
        "cpu_ms_p50": pct(c.cpu_ms, 50), "cpu_ms_p99": pct(c.cpu_ms, 99),
        "qp_ms_p50": pct(c.qp_ms, 50), "stage_ms_p50": pct(c.stage_ms, 50),
        "python_ms_p50": pct(c.python_ms, 50),
        "ahead_ms_p50": pct(c.ahead_ms, 50),
        "prepared_share": len(c.ahead_ms) / max(len(c.qp_ms), 1),
        "qp_iterations_mean": float(np.mean(c.iterations)) if c.iterations else 0.0,
        "qp_iterations_p99": pct(c.iterations, 99),
        "twin_ms_per_sim_s": run["twin_ms_per_sim_s"],
        "realtime_factor": run["realtime_factor"],
        "ticks": len(c.tick_ms),
        "all_reached": r.all_reached, "spilled": r.spilled,
        "goal_time_s": float(sum(g.time_s or 0.0 for g in r.goals)),
        "max_slosh_deg": r.max_slosh_deg, "max_cup_slip_m": r.max_cup_slip_m,
    }


def _summary(rows: list[dict[str, Any]], clocks: list[TickClock], failures: int) -> dict:
    ticks = [t for c in clocks for t in c.tick_ms]
    iters = [i for c in clocks for i in c.iterations]
    return {
        "tick_ms_p50": pct(ticks, 50), "tick_ms_p99": pct(ticks, 99),
        "tick_ms_max": max(ticks, default=0.0),
        "cpu_ms_p50": pct([t for c in clocks for t in c.cpu_ms], 50),
        "qp_ms_p50": pct([t for c in clocks for t in c.qp_ms], 50),
        "stage_ms_p50": pct([t for c in clocks for t in c.stage_ms], 50),
        "python_ms_p50": pct([t for c in clocks for t in c.python_ms], 50),
        "ahead_ms_p50": pct([t for c in clocks for t in c.ahead_ms], 50),
        "prepared_share": (sum(len(c.ahead_ms) for c in clocks)
                           / max(sum(len(c.qp_ms) for c in clocks), 1)),
        "qp_iterations_mean": float(np.mean(iters)) if iters else 0.0,
        "failures": failures,
        "realtime_factor_min": min((r["realtime_factor"] for r in rows), default=0.0),
        "all_ok": all(r["all_reached"] and not r["spilled"] for r in rows),
    }


def run_speed_bench(scenarios: Sequence[Scenario],
                    variants: Mapping[str, Mapping[str, Any]] | None = None, *,
                    baseline: bool = True, robot: RobotModel | None = None) -> dict[str, Any]:
    """Each scenario with the NMPC (the default solver, then each of ``variants``: name ->
    override of the ``solver`` configuration) and, with ``baseline``, the baseline controller;
    the figures ``sloshless bench speed`` prints (without ``machine``).

    Raises:
        ValueError: a variant's override is not a valid solver configuration.
    """
    robot = robot or default_model()
    variants = {"default": {}, **dict(variants or {})}
    out: dict[str, Any] = {"variants": {}, "targets": TARGETS}
    for vname, override in variants.items():
        rows, clocks, failures = [], [], 0
        for sc in scenarios:
            ctrl = nmpc_with(sc, robot, override)
            run = _run(sc, "nmpc", robot, ctrl)
            failures += ctrl.info.failures
            rows.append({"scenario": sc.name, **_nmpc_row(run),
                         "nx": ctrl.solver.nx, "ng": ctrl.solver.ng,
                         "solver_failures": ctrl.info.failures})
            clocks.append(run["clock"])
        out["variants"][vname] = {"solver": dict(override), "summary": _summary(rows, clocks,
                                                                                failures),
                                  "scenarios": rows}
    if baseline:
        base_rows = []
        for sc in scenarios:
            run = _run(sc, "baseline", robot)
            base_rows.append({"scenario": sc.name, "realtime_factor": run["realtime_factor"],
                              "twin_ms_per_sim_s": run["twin_ms_per_sim_s"],
                              "all_reached": run["result"].all_reached,
                              "spilled": run["result"].spilled})
        out["baseline"] = {
            "realtime_factor_min": min(r["realtime_factor"] for r in base_rows),
            "twin_ms_per_sim_s_p50": pct([r["twin_ms_per_sim_s"] for r in base_rows], 50),
            "scenarios": base_rows,
        }
    d = out["variants"]["default"]["summary"]
    met = {"tick_p50_ms": d["tick_ms_p50"] <= TARGETS["tick_p50_ms"],
           "tick_p99_ms": d["tick_ms_p99"] <= TARGETS["tick_p99_ms"],
           "realtime_factor_nmpc": d["realtime_factor_min"] >= TARGETS["realtime_factor_nmpc"]}
    if baseline:
        met["realtime_factor_baseline"] = (out["baseline"]["realtime_factor_min"]
                                           >= TARGETS["realtime_factor_baseline"])
    out["targets_met"] = met
    return out
