"""sims.mpc_bench's pieces without a run: the step log, the problem log, the even sample."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from sloshless.controller.nmpc.solver import RtiSolver
from sloshless.sims.mpc_bench import ProblemLog, StepLog, sample_evenly


class _Solver:
    """An RTI solver's observers (RtiSolver's own ``observe``) around a trivial solve."""

    observe = RtiSolver.observe

    def __init__(self) -> None:
        self._observers = []

    def solve(self, w, x0, P, x_bounds=None):
        for observer in self._observers:
            observer(w, x0, P, x_bounds)
        return w + 1.0, "stats"


def test_problem_log_keeps_every_nth_problem_and_detaches() -> None:
    solver = _Solver()
    log = ProblemLog(SimpleNamespace(solver=solver), every=2)
    w = np.zeros(3)
    outs = [solver.solve(w + k, np.full(2, k), np.full((2, 2), k)) for k in range(5)]
    assert [o[1] for o in outs] == ["stats"] * 5 and np.array_equal(outs[4][0], w + 5.0)
    assert [float(x0[0]) for _, x0, _ in log.problems] == [1.0, 3.0]  # the 2nd and 4th
    assert solver.solve(w, w, w, (w, w))[1] == "stats"  # a bounded (stop) solve passes through
    log.detach()
    assert solver._observers == []
    solver.solve(w, w, w)
    assert log.n == 6  # not observed any more


def test_step_log_reads_the_tick_from_info() -> None:
    log = StepLog()
    ok = SimpleNamespace(status="ok", solve_ms=3.0, qp_ms=1.0, prepare_ms=0.5, qp_iterations=7)
    fell_back = SimpleNamespace(status="fallback", solve_ms=2.0, qp_ms=0.0, prepare_ms=0.0,
                                qp_iterations=0)
    for info in (ok, fell_back):
        log(None, None, None)
        log.after_step(None, None, info)
    assert log.solve_ms == [3.0, 2.0] and len(log.cpu_ms) == 2 and min(log.cpu_ms) >= 0.0
    assert log.qp_ms == [1.0] and log.prepare_ms == [0.5] and log.qp_iterations == [7]


def test_sample_evenly_spreads_over_the_pool() -> None:
    pool = list(range(10))
    assert sample_evenly(pool, 3) == [0, 4, 9]  # linspace 0, 4.5, 9 rounded half to even
    assert sample_evenly(pool, 20) == pool
    assert sample_evenly(pool, 0) == [] and sample_evenly([], 5) == []
