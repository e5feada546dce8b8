"""The RTI's QP is the Gauss-Newton SQP step of the NLP: iterated, it converges to IPOPT's optimum.

A short horizon (N = 4) keeps IPOPT's exact-Hessian problem small; the RTI is iterated on one
fixed problem (same state, same reference) until it stops moving, then compared with IPOPT."""

from __future__ import annotations

import numpy as np
import pytest

from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.constraints import PathConstraints
from sloshless.controller.nmpc.costs import horizon_params
from sloshless.controller.nmpc.dynamics import initial_state
from sloshless.controller.nmpc.solver import NU, RtiSolver


@pytest.mark.slow
def test_iterated_rti_reaches_the_ipopt_optimum(robot, cup, model, home_q):
    # jerk weights of 0.01 with no goal-phase scaling: the lighter defaults leave the objective
    # flat enough along some jerks that IPOPT's tolerance admits a state 5 mm away
    cfg = NmpcConfig(horizon_s=0.4, solver={"qp_max_iter": 50},
                     weights={"jerk": (0.01,) * 8, "smoothing_goal_scale": 1.0})
    solver = RtiSolver(model, PathConstraints(robot, cup, cfg), cfg)
    N = solver.N
    x0 = initial_state(np.zeros(3), home_q, nu=np.array([0.3, 0.1, 0, 0, 0, 0, 0, 0]))
    p_tray, _ = robot.frame_pose([0, 0, 0], home_q)
    n = N + 1
    P = horizon_params(
        cfg, np.tile(p_tray + [0.15, 0.05, -0.02], (n, 1)), np.full(n, 0.1),
        np.tile([0.1, 0.0, 0.1], (n, 1)), home_q, np.full(n, 0.5), 1.0, [cup.friction],
    )
    w = solver.layout.join(np.tile(x0, (n, 1)), np.zeros((N, NU)))
    for _ in range(25):
        w_next, _ = solver.solve(w, x0, P)
        step = np.abs(w_next - w).max()
        w = w_next
    assert step < 1e-5  # the full-step Gauss-Newton iteration converged
    nlp = solver.build_ipopt(expand=False)
    sol = nlp(x0=w, p=P.reshape(-1, order="F"), **solver.ipopt_bounds(x0))
    assert nlp.stats()["success"]
    w_ipopt = np.asarray(sol["x"]).ravel()
    # Gauss-Newton converges to the same optimum where the residuals are small at the solution
    X, U = solver.layout.split(w)
    Xi, Ui = solver.layout.split(w_ipopt)
    assert np.abs(X - Xi).max() < 2e-3
    jerk = solver.inputs.jerk
    assert np.abs(U[:, jerk] - Ui[:, jerk]).max() < 0.05 * np.max(np.abs(Ui[:, jerk])) + 1e-3
    assert X.shape == (n, model.nx)


def test_a_step_far_from_the_last_plan_is_damped(robot, cup, model):
    """Far from the last plan (a new goal far away) the Gauss-Newton step overshoots; it is
    taken at ``damped_step`` once some planned jerk changes by more than ``full_step_max`` of its
    limit."""
    cfg = NmpcConfig(horizon_s=0.4, solver={"qp_max_iter": 50})
    solver = RtiSolver(model, PathConstraints(robot, cup, cfg), cfg)
    N, nx = solver.N, solver.nx
    U = np.zeros((N, NU))
    U[1, 3] = 0.2 * cfg.limits.jerk[3]
    X = np.full((N + 1, nx), 100.0)  # state steps do not count: only the planned jerk
    assert solver.step_length(solver.layout.join(X, U)) == 1.0
    U[2, 0] = 0.3 * cfg.limits.jerk[0]
    assert solver.step_length(solver.layout.join(X, U)) == cfg.solver.damped_step == 0.5
