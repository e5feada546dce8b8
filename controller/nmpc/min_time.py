"""Offline minimum-time problems: the references the NMPC and its stop are measured against.

A free-final-time optimal control problem, solved by IPOPT with direct multiple shooting: ``N``
intervals of length ``T / N``, the decision ``T`` minimised. It is the NMPC's own problem, not a
second model: the dynamics are :meth:`PredictionModel.step_expression` (the same jerk-integrated
chain, the same water pendulums) and the path constraints :meth:`PathConstraints.expression`
(every contact's friction cone and tipping, the slosh bound, the workspace box, the singularity
measure and, where given, the obstacle rows), hard here (no slack), at every node after the
first, with the NMPC's box limits (joints, velocity, acceleration, jerk).
:func:`free_time_transcription` builds that transcription once; its users add their end
conditions:

- :func:`min_time_stop`: every axis at rest at the end (velocity and acceleration zero, or
  within a loop's rest criteria), with the stop's rule that no base axis reverses past rest (the
  stopping MPC's reference);
- the time-optimal transport reference: the tray at a goal, level and at rest (what the NMPC's
  transport is measured against).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from sloshless.controller.nmpc import codegen
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.constraints import N_SLACK, PathConstraints, state_bounds
from sloshless.controller.nmpc.dynamics import PredictionModel, tray_velocity_function
from sloshless.controller.nmpc.stop import motion_signs, stop_bounds

#: Bounds of the free final time, s.
T_MIN_S, T_MAX_S = 0.05, 10.0


@dataclass(frozen=True)
class Transcription:
    """Direct multiple shooting of one free-time interval: decision ``w = [vec(X), vec(U), T]``.

    Attributes:
        X: node states ``(nx, N + 1)`` (column ``k`` at ``k T / N``).
        U: interval jerks ``(n_nu, N)``.
        T: the interval's duration, s.
        w: the decision vector.
        g: the continuity gaps (``nx N``) then the path constraints (``ng N``, nodes 1..N).
        lbg, ubg: their bounds.
        lbw, ubw: the decision's bounds (``X[:, 0]`` fixed where a start was given).
        N: shooting intervals.
    """

    X: ca.MX
    U: ca.MX
    T: ca.MX
    w: ca.MX
    g: ca.MX
    lbg: np.ndarray
    ubg: np.ndarray
    lbw: np.ndarray
    ubw: np.ndarray
    N: int

    def guess(self, X: np.ndarray, U: np.ndarray, T: float) -> np.ndarray:
        """A decision vector from node states ``(N + 1, nx)``, jerks ``(N, n_nu)`` and ``T`` (s),
        clipped into the bounds."""
        w = np.concatenate([np.asarray(X, float).reshape(-1), np.asarray(U, float).reshape(-1),
                            [float(T)]])
        return np.clip(w, self.lbw, self.ubw)

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """``(X (N + 1, nx), U (N, n_nu), T)`` of a decision vector."""
        w = np.asarray(w, float).reshape(-1)
        nx = self.X.shape[0]
        n_x = nx * (self.N + 1)
        X = w[:n_x].reshape(self.N + 1, nx)
        n_nu = self.U.shape[0]
        U = w[n_x:n_x + n_nu * self.N].reshape(self.N, n_nu)
        return X, U, float(w[-1])


def free_time_transcription(model: PredictionModel, constraints: PathConstraints,
                            config: NmpcConfig, N: int, x0: np.ndarray | None,
                            x_bounds: tuple[np.ndarray, np.ndarray] | None = None,
                            obstacles: np.ndarray | None = None,
                            t_bounds: tuple[float, float] = (T_MIN_S, T_MAX_S),
                            name: str = "mt", compiled: bool = False) -> Transcription:
    """The shared transcription (module docstring).

    Args:
        model, constraints, config: the NMPC's (its dynamics, path constraints and limits).
        N: shooting intervals.
        x0: the start (``model.nx``), fixed; None: free within ``x_bounds`` (the caller links it).
        x_bounds: the nodes' state box (default :func:`state_bounds`).
        obstacles: obstacle slots (``P_OBSTACLES`` rows): one column (static obstacles), or
            one per node ``1..N`` (``N`` columns: where moving obstacles are at each node), or
            None.
        t_bounds: bounds of ``T``, s.
        name: prefix of the CasADi functions.
        compiled: the node functions (step, path constraints) and their Jacobians compiled to C
            (:func:`controller.nmpc.codegen.compile_cached`, ``-O0``: quick to build, cached; about
            50x faster to differentiate than CasADi's virtual machine, what a long horizon
            needs); False: expanded SX functions.
    """
    nx = model.nx
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", model.layout.n_nu)
    h = ca.SX.sym("h")
    F = ca.Function(f"{name}_step", [x, u, h], [model.step_expression(x, u, h)]).expand()
    L = model.layout
    motion = model.motion(x[L.arm], x[L.nu], x[L.acc])
    per_node = obstacles is not None and np.ndim(obstacles) == 2 and np.shape(obstacles)[1] > 1
    if per_node:
        O = np.asarray(obstacles, float)
        if O.shape[1] != N:
            raise ValueError(f"obstacles: {O.shape[1]} columns, one per node 1..{N} expected")
        if compiled:
            raise ValueError("obstacles per node: the compiled node functions take none")
        o = ca.SX.sym("o", O.shape[0])
        g_node = ca.Function(f"{name}_g", [x, o], [constraints.expression(
            x, ca.DM.zeros(N_SLACK), motion, obstacles=o)]).expand()
    obs = None if obstacles is None or per_node else \
        ca.DM(np.asarray(obstacles, float).reshape(-1))
    g_fn = None if per_node else ca.Function(f"{name}_g", [x], [constraints.expression(
        x, ca.DM.zeros(N_SLACK), motion, obstacles=obs)]).expand()
    if compiled:
        F = codegen.compile_cached(ca.Function(f"{name}_step", [x, u, h], [ca.cse(
            model.step_expression(x, u, h))]), config.solver.cache_dir, jacobian=True,
            opt_flags=(("-O0",),))[0]
        g_fn = codegen.compile_cached(ca.Function(f"{name}_g", [x], [ca.cse(g_fn(x))]),
                                      config.solver.cache_dir, jacobian=True,
                                      opt_flags=(("-O0",),))[0]
    lg, ug = constraints.bounds()
    X = ca.MX.sym("X", nx, N + 1)
    U = ca.MX.sym("U", model.layout.n_nu, N)
    T = ca.MX.sym("T")
    Xn = F.map(N)(X[:, :N], U, ca.repmat(T / N, 1, N))
    gaps = ca.vec(Xn - X[:, 1:])
    path = ca.vec(g_node.map(N)(X[:, 1:], ca.DM(O)) if per_node else g_fn.map(N)(X[:, 1:]))
    lbg = np.concatenate([np.zeros(nx * N), np.tile(lg, N)])
    ubg = np.concatenate([np.zeros(nx * N), np.tile(ug, N)])
    xlo, xhi = x_bounds if x_bounds is not None else state_bounds(config, model.layout,
                                                                     model.robot)
    jerk = np.asarray(config.limits.jerk, float)
    first_lo, first_hi = (xlo, xhi) if x0 is None else (x0, x0)
    lbw = np.concatenate([first_lo, np.tile(xlo, N), np.tile(-jerk, N), [t_bounds[0]]])
    ubw = np.concatenate([first_hi, np.tile(xhi, N), np.tile(jerk, N), [t_bounds[1]]])
    w = ca.vertcat(ca.vec(X), ca.vec(U), T)
    return Transcription(X=X, U=U, T=T, w=w, g=ca.vertcat(gaps, path), lbg=lbg, ubg=ubg,
                         lbw=lbw, ubw=ubw, N=N)


#: IPOPT's L-BFGS memory (``limited_memory_max_history``; IPOPT's default is 6). The
#: time-optimal transport of high-shelf from the NMPC's run stopped at 3000 iterations at N = 50
#: and 100 with 6 (269 s at N = 100) and converges in 50-67 iterations (5-10 s) with 20, to the
#: 1.2342 s an earlier converged run found; the other transports converge to the same optima in
#: about half the iterations, and the minimum-time stop just off rest
#: (tests/controller/nmpc/test_stop.py) takes 21 s instead of 48.
LBFGS_HISTORY = 20


def ipopt_solve(name: str, w: ca.MX, f: ca.MX, g: ca.MX, bounds: tuple[np.ndarray, ...],
                w0: np.ndarray, max_iter: int = 300, exact_hessian: bool = False,
                options: dict | None = None) -> tuple[np.ndarray, dict]:
    """Solve ``min f(w) s.t. lbg <= g(w) <= ubg, lbw <= w <= ubw`` with IPOPT from ``w0``.

    Args:
        bounds: ``(lbw, ubw, lbg, ubg)``.
        exact_hessian: False: L-BFGS keeping :data:`LBFGS_HISTORY` pairs (the exact Hessian
            through the kinematics of every node is what makes IPOPT slow on short problems).
        options: further IPOPT options.

    Returns:
        The solution and IPOPT's stats (``success``, ``return_status``, ``iter_count``).
    """
    lbw, ubw, lbg, ubg = bounds
    ipopt = {"print_level": 0, "max_iter": max_iter, "tol": 1e-6, "sb": "yes"}
    if not exact_hessian:
        ipopt["hessian_approximation"] = "limited-memory"
        ipopt["limited_memory_max_history"] = LBFGS_HISTORY
    ipopt.update(options or {})
    solver = ca.nlpsol(name, "ipopt", {"x": w, "f": f, "g": g},
                       {"ipopt": ipopt, "print_time": False})
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    return np.asarray(sol["x"]).reshape(-1), solver.stats()


@dataclass(frozen=True)
class MinTimeResult:
    """Attributes:
    time_s: the minimum stopping time, s (``nan`` when IPOPT failed).
    success: IPOPT converged.
    status: IPOPT's return status.
    X: the nodes' states ``(N+1, nx)``, ``time_s / N`` apart (None: IPOPT failed).
    U: the intervals' jerks ``(N, n_nu)``.
    """

    time_s: float
    success: bool
    status: str
    X: np.ndarray | None = None
    U: np.ndarray | None = None


def braking_guess(model: PredictionModel, x0: np.ndarray, N: int, t_guess: float,
                  jerk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A dynamically consistent initial guess ``(X (N+1, nx), U (N, n_nu))``: the model rolled out
    from ``x0`` under a jerk-limited law that brakes every axis linearly to rest at ``t_guess``
    (s). Its shooting gaps are zero, so IPOPT starts on the dynamics, not from the pose frozen
    while the velocities decay."""
    h = t_guess / N
    X = np.zeros((N + 1, len(x0)))
    U = np.zeros((N, model.layout.n_nu))
    X[0] = x0
    for k in range(N):
        nu, acc = X[k, model.layout.nu], X[k, model.layout.acc]
        left = max(t_guess - k * h, h)
        U[k] = np.clip((-nu / left - acc) / h, -jerk, jerk)
        X[k + 1] = np.asarray(model.step(X[k], U[k], h)).reshape(-1)
    return X, U


def min_time_stop(model: PredictionModel, constraints: PathConstraints, config: NmpcConfig,
                  x0: np.ndarray, N: int = 20, t_guess: float = 1.0,
                  max_iter: int = 300, rest_tol: np.ndarray | None = None,
                  tray_speed_tol: float | None = None,
                  warm: MinTimeResult | None = None) -> MinTimeResult:
    """The least time (s) in which every axis can come to rest from the state ``x0``.

    Args:
        model, constraints, config: the NMPC's (its dynamics, path constraints and limits).
        x0: the state (``model.nx``: pose, q, nu, acc, slosh).
        N: shooting intervals.
        t_guess: initial guess of the time, s.
        max_iter: IPOPT iterations at most.
        rest_tol: the end's terminal set, per axis (n_nu; m/s, rad/s): ``|nu| <= rest_tol`` with
            the acceleration free (a loop's rest criteria); None: exact rest (velocity and
            acceleration zero).
        tray_speed_tol: with ``rest_tol``, the tray's world speed at the end is below it too
            (m/s; the loop's ``rest_speed_mps``, which bounds the tray as well as the base).
        warm: a solution on the same ``N`` to start IPOPT from instead of the braking guess
            (the exact-rest optimum is feasible for every ``rest_tol``).
    """
    # the exact sign of each base axis: one within reverse_tolerance of rest but not at it was
    # pinned to exactly zero from node 1 on, which made IPOPT report the problem infeasible
    # (straight-2m, e-stop at 1 s: omega -0.015 rad/s, its acceleration away from rest)
    L = model.layout
    NUV, ACC, ARM = L.nu, L.acc, L.arm
    signs = motion_signs(x0[NUV], 0.0)
    box = stop_bounds(state_bounds(config, L, model.robot), signs, 0.0, layout=L)
    tr = free_time_transcription(model, constraints, config, N, x0, box)
    X, T = tr.X, tr.T
    if rest_tol is None:
        zeros = np.zeros(2 * L.n_nu)
        rest, r_lo, r_hi = ca.vertcat(X[NUV, N], X[ACC, N]), zeros, zeros.copy()
    else:
        tol = np.abs(np.asarray(rest_tol, float))
        rest, r_lo, r_hi = X[NUV, N], -tol, tol
        if tray_speed_tol is not None:
            v_tray = tray_velocity_function(model.robot)(X[ARM, N], X[NUV, N])
            rest = ca.vertcat(rest, ca.sumsqr(v_tray))
            r_lo = np.concatenate([r_lo, [0.0]])
            r_hi = np.concatenate([r_hi, [float(tray_speed_tol) ** 2]])
    g = ca.vertcat(tr.g, rest)
    lbg = np.concatenate([tr.lbg, r_lo])
    ubg = np.concatenate([tr.ubg, r_hi])
    if warm is not None and warm.success and warm.X is not None and len(warm.X) == N + 1:
        wg = tr.guess(warm.X, warm.U, warm.time_s)
    else:
        t0 = max(t_guess, 0.1)
        Xg, Ug = braking_guess(model, x0, N, t0, np.asarray(config.limits.jerk, float))
        wg = tr.guess(Xg, Ug, t0)
    f = T + 1e-5 * ca.sumsqr(tr.U) / N
    w, st = ipopt_solve("min_time_stop", tr.w, f, g, (tr.lbw, tr.ubw, lbg, ubg), wg,
                        max_iter=max_iter)
    ok = bool(st.get("success", False))
    status = str(st.get("return_status", ""))
    if not ok:
        return MinTimeResult(float("nan"), False, status)
    X_opt, U_opt, t = tr.split(w)
    return MinTimeResult(t, True, status, X_opt, U_opt)
