"""Offline minimum-time stop: the reference the stopping MPC is measured against.

A free-final-time optimal control problem from one state, solved by IPOPT with direct multiple
shooting: ``N`` intervals of length ``T / N``, the decision ``T`` minimised, every axis at rest
(velocity and acceleration zero) at the end. It is the NMPC's own problem, not a second model:
the dynamics are :meth:`PredictionModel.step_expression` (the same jerk-integrated chain, the
same water pendulums) and the path constraints :meth:`PathConstraints.expression` (every contact's
friction cone and tipping, the slosh bound, the workspace box and the singularity measure), hard
here (no slack), at every node after the first, with the NMPC's box limits (joints, velocity,
acceleration, jerk) and the stop's rule that no base axis reverses past rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from controller.nmpc.config import NmpcConfig
from controller.nmpc.constraints import N_SLACK, PathConstraints, state_bounds
from controller.nmpc.dynamics import ACC, ARM, NUV, PredictionModel
from controller.nmpc.stop import motion_signs, stop_bounds


@dataclass(frozen=True)
class MinTimeResult:
    """Attributes:
    time_s: the minimum stopping time, s (``nan`` when IPOPT failed).
    success: IPOPT converged.
    status: IPOPT's return status.
    """

    time_s: float
    success: bool
    status: str


def min_time_stop(model: PredictionModel, constraints: PathConstraints, config: NmpcConfig,
                  x0: np.ndarray, N: int = 20, t_guess: float = 1.0,
                  max_iter: int = 300) -> MinTimeResult:
    """The least time (s) in which every axis can come to rest from the state ``x0``.

    Args:
        model, constraints, config: the NMPC's (its dynamics, path constraints and limits).
        x0: the state (``model.nx``: pose, q, nu, acc, slosh).
        N: shooting intervals.
        t_guess: initial guess of the time, s.
        max_iter: IPOPT iterations at most.
    """
    nx = model.nx
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", 8)
    h = ca.SX.sym("h")
    F = ca.Function("mt_step", [x, u, h], [model.step_expression(x, u, h)]).expand()
    motion = model.motion(x[ARM], x[NUV], x[ACC])
    g_fn = ca.Function("mt_g", [x], [constraints.expression(x, ca.DM.zeros(N_SLACK), motion)]
                       ).expand()
    lg, ug = constraints.bounds()
    X = ca.MX.sym("X", nx, N + 1)
    U = ca.MX.sym("U", 8, N)
    T = ca.MX.sym("T")
    Xn = F.map(N)(X[:, :N], U, ca.repmat(T / N, 1, N))
    gaps = ca.vec(Xn - X[:, 1:])
    path = ca.vec(g_fn.map(N)(X[:, 1:]))
    rest = ca.vertcat(X[NUV, N], X[ACC, N])
    cons = ca.vertcat(gaps, path, rest)
    lbg = np.concatenate([np.zeros(nx * N), np.tile(lg, N), np.zeros(16)])
    ubg = np.concatenate([np.zeros(nx * N), np.tile(ug, N), np.zeros(16)])
    s = config.stop
    signs = motion_signs(x0[NUV], s.reverse_tolerance)
    xlo, xhi = stop_bounds(state_bounds(config, model.layout), signs, 0.0)
    jerk = np.asarray(config.limits.jerk, float)
    w = ca.vertcat(ca.vec(X), ca.vec(U), T)
    lbw = np.concatenate([x0, np.tile(xlo, N), np.tile(-jerk, N), [0.05]])
    ubw = np.concatenate([x0, np.tile(xhi, N), np.tile(jerk, N), [10.0]])
    # a straight-line guess: the velocities and accelerations decay to zero over t_guess
    frac = np.linspace(1.0, 0.0, N + 1)
    Xg = np.tile(x0, (N + 1, 1))
    Xg[:, NUV] *= frac[:, None]
    Xg[:, ACC] *= frac[:, None]
    wg = np.concatenate([Xg.reshape(-1), np.zeros(8 * N), [max(t_guess, 0.1)]])
    wg = np.clip(wg, lbw, ubw)
    f = T + 1e-5 * ca.sumsqr(U) / N
    nlp = {"x": w, "f": f, "g": cons}
    # L-BFGS: the exact Hessian through the kinematics of every node is what makes IPOPT slow
    opts = {"ipopt": {"print_level": 0, "max_iter": max_iter, "tol": 1e-6, "sb": "yes",
                      "hessian_approximation": "limited-memory"},
            "print_time": False}
    solver = ca.nlpsol("min_time_stop", "ipopt", nlp, opts)
    sol = solver(x0=wg, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    st = solver.stats()
    ok = bool(st.get("success", False))
    t = float(np.asarray(sol["x"])[-1, 0])
    return MinTimeResult(time_s=t if ok else float("nan"), success=ok,
                         status=str(st.get("return_status", "")))
