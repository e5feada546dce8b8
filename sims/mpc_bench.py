"""The NMPC's solve times in closed loop on the twin, and the IPOPT reference solve on a sample of
its ticks (what ``sloshless bench mpc`` prints).

:func:`run_mpc_bench` runs each scenario with the NMPC (:func:`nmpc_for`, built as the runner and
the service build it) through the runner's loop (:func:`sims.runner.run_scenario`). A loop hook,
:class:`StepLog`, keeps every tick's figures: the controller's whole step (``info.solve_ms``), the
CPU time of the loop's thread over the tick's step (which a machine shared with other work does
not inflate the way it inflates the wall clock) and, on the ticks that solved, the RTI step's
statistics (QP and preparation time, QP iterations) from :class:`NmpcInfo`.

:class:`ProblemLog` keeps every :data:`RECORD_EVERY`-th OCP the controller's RTI solver is given
(the shifted guess ``w``, the state ``x0``, the stage parameters ``P``); :func:`ipopt_reference`
re-solves an even sample of them to convergence with IPOPT and the exact Hessian (CasADi's SX
virtual machine, not compiled), and the same RTI step evaluated the same way (like for like), and
reports how far the RTI's first jerk is from IPOPT's optimum. :class:`ProblemLog` observes the
solver of the one controller it is attached to (:meth:`RtiSolver.observe`), for that run only.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sloshless.controller.kinematics import RobotModel, default_model
from sloshless.sims.loop import Scene, TrayObservation, build_controller
from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import Scenario

#: Every how many solves a problem is kept as a candidate for the IPOPT comparison.
RECORD_EVERY = 25


def nmpc_for(scenario: Scenario, robot: RobotModel, qp_backend: str | None = None):
    """The NMPC for ``scenario``, built as the runner and the service build it; ``qp_backend``
    (``auto``, ``native``, ``casadi``) overrides its ``solver.hpipm_backend``.

    Raises:
        NativeUnavailableError: ``native`` asked for and not available.
    """
    scene = Scene.from_scenario(scenario)
    cfg = dict(scene.config_for("nmpc") or {})
    if qp_backend:
        cfg["solver"] = {**cfg.get("solver", {}), "hpipm_backend": qp_backend}
    return build_controller("nmpc", robot, scene, cfg)


@dataclass
class StepLog:
    """Loop hook: every tick's step time (``info.solve_ms``, ms) and the CPU time of the loop's
    thread from the hook to the step's end (ms); on the ticks that solved (status ``ok``) the RTI
    step's ``qp_ms``, ``prepare_ms`` and ``qp_iterations``."""

    solve_ms: list[float] = field(default_factory=list)
    cpu_ms: list[float] = field(default_factory=list)
    qp_ms: list[float] = field(default_factory=list)
    prepare_ms: list[float] = field(default_factory=list)
    qp_iterations: list[int] = field(default_factory=list)
    _t0: float = 0.0

    def __call__(self, obs: TrayObservation, controller, twin) -> None:
        self._t0 = time.thread_time()

    def after_step(self, obs: TrayObservation, cmd, info) -> None:
        self.cpu_ms.append((time.thread_time() - self._t0) * 1e3)
        self.solve_ms.append(float(info.solve_ms))
        if info.status == "ok":
            self.qp_ms.append(float(info.qp_ms))
            self.prepare_ms.append(float(info.prepare_ms))
            self.qp_iterations.append(int(info.qp_iterations))


class ProblemLog:
    """Every ``every``-th OCP ``controller``'s RTI solver is given, as ``(w, x0, P)`` copies
    (module docstring: attached to the solver until :meth:`detach`)."""

    def __init__(self, controller, every: int = RECORD_EVERY) -> None:
        self.every, self.n = max(1, every), 0
        self.problems: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._stop = controller.solver.observe(self._record)

    def _record(self, w, x0, P, x_bounds) -> None:
        self.n += 1
        if self.n % self.every == 0:
            self.problems.append((np.array(w), np.array(x0), np.array(P)))

    def detach(self) -> None:
        """Stop recording."""
        self._stop()


@dataclass
class IpoptReference:
    """The IPOPT reference on the sampled problems (lists, one entry per problem).

    Attributes:
        ipopt_ms: IPOPT's solve to convergence, ms.
        iterations: its iterations.
        converged: how many converged.
        rti_uncompiled_ms: the same RTI step on the uncompiled functions, ms.
        first_jerk_gap: max |RTI first jerk - IPOPT's| per problem.
    """

    ipopt_ms: list[float] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    converged: int = 0
    rti_uncompiled_ms: list[float] = field(default_factory=list)
    first_jerk_gap: list[float] = field(default_factory=list)


def sample_evenly(pool: Sequence, n: int) -> list:
    """``n`` items of ``pool`` spread evenly over it (all of it when it has fewer; none for 0)."""
    if not pool or n <= 0:
        return []
    idx = np.unique(np.linspace(0, len(pool) - 1, min(n, len(pool))).round())
    return [pool[int(i)] for i in idx]


def ipopt_reference(samples: Sequence[tuple[Any, tuple[np.ndarray, np.ndarray, np.ndarray]]]
                    ) -> IpoptReference:
    """Each ``(controller, (w, x0, P))`` of ``samples`` solved by IPOPT with the exact Hessian
    (the controller's NLP, :meth:`RtiSolver.build_ipopt`, uncompiled and on CasADi's HPIPM, one
    per payload and config) from ``w`` with node 0 at ``x0``, and the same RTI step uncompiled."""
    from sloshless.controller.nmpc.solver import RtiSolver

    ref = IpoptReference()
    nlps: dict[str, Any] = {}  # one IPOPT problem per (payload, config)
    for c, (w, x0, P) in samples:
        key = c.payload.model_dump_json() + c.config.model_dump_json()
        if key not in nlps:
            vm = RtiSolver(c.model, c.path_constraints,
                           c.config.model_copy(update={"solver": c.config.solver.model_copy(
                               update={"codegen": False, "hpipm_backend": "casadi"})}))
            nlps[key] = (vm.build_ipopt(), vm)
        nlp, vm = nlps[key]
        b = vm.ipopt_bounds(x0)
        w_init = w.copy()
        w_init[: x0.size] = x0
        t0 = time.perf_counter()
        sol = nlp(x0=w_init, p=P.reshape(-1, order="F"), **b)
        ref.ipopt_ms.append((time.perf_counter() - t0) * 1e3)
        st = nlp.stats()
        ref.iterations.append(int(st.get("iter_count", 0)))
        ref.converged += bool(st.get("success", False))
        w_rti, st_vm = vm.solve(w, x0, P)  # the same RTI step, uncompiled (like for like)
        ref.rti_uncompiled_ms.append(st_vm.total_ms)
        j_ipopt = np.asarray(sol["x"]).ravel()[x0.size : x0.size + 8]
        ref.first_jerk_gap.append(float(np.abs(w_rti[x0.size : x0.size + 8] - j_ipopt).max()))
    return ref


def pct(values, q) -> float:
    """The ``q``-th percentile of ``values`` (0 for none)."""
    return float(np.percentile(values, q)) if len(values) else 0.0


def transport_ok(d: dict) -> bool:
    """A run's metrics (:class:`RunResult` as JSON): every goal reached, no spill, nothing fell,
    the cup slid at most 5 mm."""
    return bool(d["all_reached"] and not d["spilled"] and not d["cup_fell"]
                and d["max_cup_slip_m"] <= 0.005)


def run_mpc_bench(scenarios: Sequence[Scenario], ipopt_samples: int = 12, *,
                  qp_backend: str | None = None, robot: RobotModel | None = None,
                  progress: bool = False) -> dict[str, Any]:
    """Each scenario with the NMPC on the twin, then the IPOPT reference on ``ipopt_samples``
    ticks spread evenly over every run's recorded problems (0: none); the figures ``sloshless
    bench mpc`` prints (without ``machine``).

    Raises:
        NativeUnavailableError: ``qp_backend`` ``native`` and not available.
    """
    robot = robot or default_model()
    per, solve_ms, cpu_ms, pool, failures, ctrl = [], [], [], [], 0, None
    for sc in scenarios:
        ctrl = nmpc_for(sc, robot, qp_backend)
        steps = StepLog()
        problems = ProblemLog(ctrl, RECORD_EVERY) if ipopt_samples else None
        try:
            result = run_scenario(sc, "nmpc", robot=robot, controller=ctrl, progress=progress,
                                  hooks=[steps])
        finally:
            if problems is not None:
                problems.detach()
        solve_ms.extend(steps.solve_ms)
        cpu_ms.extend(steps.cpu_ms)
        failures += ctrl.info.failures
        if problems is not None:
            pool.extend((ctrl, p) for p in problems.problems)
        d = result.model_dump(mode="json")
        d.update({"n_objects": len(ctrl.payload.objects),
                  "n_liquids": len(ctrl.payload.liquids()),
                  "nx": ctrl.solver.nx, "ng": ctrl.solver.ng,
                  "solve_ms_p50": pct(steps.solve_ms, 50), "solve_ms_p99": pct(steps.solve_ms, 99),
                  "cpu_ms_p50": pct(steps.cpu_ms, 50), "cpu_ms_p99": pct(steps.cpu_ms, 99),
                  "qp_ms_p50": pct(steps.qp_ms, 50), "prepare_ms_p50": pct(steps.prepare_ms, 50),
                  "qp_iterations_mean": float(np.mean(steps.qp_iterations))
                  if steps.qp_iterations else 0.0,
                  "solver_failures": ctrl.info.failures})
        per.append(d)
    ref = ipopt_reference(sample_evenly(pool, ipopt_samples))
    p50 = pct(solve_ms, 50)
    ip50 = pct(ref.ipopt_ms, 50) if ref.ipopt_ms else None
    return {
        "solve_ms_p50": p50,
        "solve_ms_p99": pct(solve_ms, 99),
        "solve_ms_max": max(solve_ms, default=0.0),
        "cpu_ms_p50": pct(cpu_ms, 50),
        "cpu_ms_p99": pct(cpu_ms, 99),
        "horizon_steps": ctrl.N if ctrl else None,
        "dt_s": ctrl.config.dt_s if ctrl else None,
        "horizon_s": ctrl.config.horizon_s if ctrl else None,
        "intervals_s": ctrl.config.intervals_s.tolist() if ctrl else None,
        "qp_solver": ctrl.config.solver.qp_solver if ctrl else None,
        "qp_backend": ctrl.solver.backend if ctrl else None,
        "compiled": bool(ctrl and ctrl.solver.compiled),
        "control_ticks": len(solve_ms),
        "ipopt_ms_p50": ip50,
        "ipopt_samples": len(ref.ipopt_ms),
        "ipopt_iterations_mean": float(np.mean(ref.iterations)) if ref.iterations else None,
        "ipopt_converged": ref.converged,
        "speedup_vs_ipopt": (ip50 / p50) if (ip50 and p50) else None,
        "rti_uncompiled_ms_p50": pct(ref.rti_uncompiled_ms, 50)
        if ref.rti_uncompiled_ms else None,
        "rti_vs_ipopt_first_jerk_max": max(ref.first_jerk_gap) if ref.first_jerk_gap else None,
        "failures": failures,
        "scenarios_ok": sum(transport_ok(d) for d in per),
        "scenarios": per,
    }
