"""The per-stage CasADi functions of the NMPC's multiple-shooting NLP.

One stage ``k`` of the NLP (:mod:`controller.nmpc.solver`): the model step's gap and its Jacobian,
the path constraints and their Jacobian, the Gauss-Newton Hessian and gradient of the stage cost,
built as SX functions from the prediction model, the path constraints and the layouts they carry
(:mod:`controller.nmpc.layout`); dense blocks split the way HPIPM takes them for the native
driver. They are generated to C and cached by the solver (:mod:`controller.nmpc.codegen`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from sloshless.controller.nmpc.constraints import PathConstraints
from sloshless.controller.nmpc.costs import slack_cost, stage_residual
from sloshless.controller.nmpc.dynamics import PredictionModel, advance_short, world_tray_pose
from sloshless.controller.nmpc.layout import InputLayout


@dataclass(frozen=True)
class StageFunctions:
    """The SX functions of one stage (see :func:`build_stage_functions`)."""

    stage: ca.Function
    terminal: ca.Function
    terms: ca.Function
    qp_stage: ca.Function
    qp_terminal: ca.Function


def build_stage_functions(
    model: PredictionModel, constraints: PathConstraints, tick: float
) -> StageFunctions:
    """SX functions of one stage, the terminal node and the plain NLP terms.

    The states, inputs and parameters are laid out as ``model.layout``, an
    :class:`~controller.nmpc.layout.InputLayout` of its generalized velocity and
    ``constraints.param_layout``. The stage's shooting interval is its parameter ``p[dt]`` (s), so
    one function serves a non-uniform grid (``NmpcConfig.grid``).

    The tray pose of the cost and the path constraints of stage k are evaluated ``tick`` seconds
    into the interval (:func:`advance_short`): so stage 0, whose start is the measured state,
    constrains exactly what the next control tick commands, and the realised motion is checked at
    every tick rather than only every ``dt``.

    Returns:
        ``stage(x, u, x_next, p) -> (b, AB, g, CD, H, grad)``: the gap ``F(x, u) - x_next``, its
        Jacobian w.r.t. ``z = (x, u)``, the path constraints and their Jacobian, the Gauss-Newton
        Hessian ``J^T J`` and gradient ``J^T r + c`` of the stage cost;
        ``terminal(x, p) -> (H, grad)``;
        ``terms(x, u, x_next, p) -> (b, g, cost, cost_terminal)`` for the exact NLP;
        ``qp_stage(x, u, x_next, p) -> (A, B, b, Q, S, R, q, r, C, D, g)`` and
        ``qp_terminal(x, p) -> (Q, q)``: the same blocks dense and split the way HPIPM takes
        them (cost ``1/2 x'Qx + u'Sx + 1/2 u'Ru + q'x + r'u``), for the native driver.
    """
    L, Q = model.layout, constraints.param_layout
    ins = InputLayout(L.n_nu, constraints.slacks.n)
    NX = model.nx
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", ins.nu)
    xn = ca.SX.sym("xn", NX)
    p = ca.SX.sym("p", Q.np)
    jerk, slack = u[ins.jerk], u[ins.slack]
    dt = p[Q.dt]
    z = ca.vertcat(x, u)
    F = model.step_expression(x, jerk, dt)
    b = F - xn
    xp = advance_short(x, jerk, tick, L)
    motion = model.motion(xp[L.arm], xp[L.nu], xp[L.acc])
    p_w, R_w = world_tray_pose(xp[L.pose], motion[0], motion[1])
    r = stage_residual(x, jerk, slack, p, p_w, R_w, constraints.slosh_weight_scale, L, Q)
    Jr = ca.jacobian(r, z)
    H = Jr.T @ Jr
    grad = Jr.T @ r + ca.gradient(slack_cost(slack, p, Q, constraints.slacks), z)
    g = constraints.expression(xp, slack, motion, p[Q.mu], p[Q.friction], p[Q.obstacles])
    AB = ca.jacobian(F, z)
    CD = ca.jacobian(g, z)
    args = [x, u, p]
    if model.liquids:  # the water's drive: through the tray motion at the three drive nodes
        D_s = ca.SX.sym("D", 27)
        D_e = model.drive_nodes(x, jerk, dt)
        F_s = model.step_expression(x, jerk, dt, drives=D_s)
        AB_chain = _row_jacobian(F_s, z) + _row_jacobian(F_s, D_s) @ _row_jacobian(D_e, z)
        AB = _cheapest(args, AB, ca.substitute(AB_chain, D_s, D_e))
    # the path constraints: through the tray motion at the tick (p_base_tray, f, omega, alpha)
    M_s = ca.SX.sym("M", 12)
    M_e = ca.vertcat(motion[0], motion[2], motion[3], motion[4])
    g_s = constraints.expression(xp, slack, (M_s[0:3], motion[1], M_s[3:6], M_s[6:9],
                                             M_s[9:12]), p[Q.mu], p[Q.friction],
                                  p[Q.obstacles])
    CD_chain = _row_jacobian(g_s, z) + _row_jacobian(g_s, M_s) @ _row_jacobian(M_e, z)
    CD = _cheapest(args, CD, ca.substitute(CD_chain, M_s, M_e))
    stage = ca.Function(
        "nmpc_stage",
        [x, u, xn, p],
        [b, AB, g, CD, H, grad],
        ["x", "u", "xn", "p"],
        ["b", "AB", "g", "CD", "H", "grad"],
    )
    motion_N = model.motion(x[L.arm], x[L.nu], x[L.acc])
    p_wN, R_wN = world_tray_pose(x[L.pose], motion_N[0], motion_N[1])
    r_N = stage_residual(x, ca.DM.zeros(ins.n_jerk), ca.DM.zeros(ins.n_slack), p, p_wN, R_wN,
                         constraints.slosh_weight_scale, L, Q)
    J_N = ca.jacobian(r_N, x)
    terminal = ca.Function(
        "nmpc_terminal", [x, p], [J_N.T @ J_N, J_N.T @ r_N], ["x", "p"], ["H", "grad"]
    )
    cost = 0.5 * ca.sumsqr(r) + slack_cost(slack, p, Q, constraints.slacks)
    terms = ca.Function(
        "nmpc_terms",
        [x, u, xn, p],
        [b, g, cost, 0.5 * ca.sumsqr(r_N)],
        ["x", "u", "xn", "p"],
        ["b", "g", "cost", "cost_terminal"],
    )
    d = ca.densify
    # The solver compiles these two with ``codegen.compile_library(..., cse=True)``: ca.cse
    # merges the subexpressions the blocks share (the tray motion, its Jacobians, every
    # contact's and liquid's common terms are built more than once above), about 30 % fewer
    # operations for seven objects, the same operations on the same operands (bit-identical),
    # at the build only: the merge takes seconds, which a cached library no longer costs.
    qp_stage = ca.Function(
        "nmpc_qp_stage",
        [x, u, xn, p],
        [d(AB[:, :NX]), d(AB[:, NX:]), d(b), d(H[:NX, :NX]), d(H[NX:, :NX]),
         d(H[NX:, NX:]), d(grad[:NX]), d(grad[NX:]), d(CD[:, :NX]), d(CD[:, NX:]), d(g)],
        ["x", "u", "xn", "p"],
        ["A", "B", "b", "Q", "S", "R", "q", "r", "C", "D", "g"],
    )
    qp_terminal = ca.Function(
        "nmpc_qp_terminal", [x, p], [d(J_N.T @ J_N), d(J_N.T @ r_N)], ["x", "p"],
        ["Q", "q"]
    )
    return StageFunctions(stage, terminal, terms, qp_stage, qp_terminal)


def _row_jacobian(e: ca.SX, z: ca.SX) -> ca.SX:
    """``d e / d z`` one row at a time (each row a reverse sweep over its own graph only)."""
    rows = [ca.jacobian(e[i], z) for i in range(e.shape[0])]
    return ca.vertcat(*rows) if rows else ca.SX(0, z.shape[0])


def _cheapest(args: list[ca.SX], *candidates: ca.SX) -> ca.SX:
    """Of equal expressions (the same Jacobian formed two ways), the one with the fewest
    operations. CasADi's one-shot Jacobian of a block of rows that all depend on the tray motion
    sweeps the whole motion graph once per row or column; formed by the chain rule through the
    few motion outputs (:func:`_row_jacobian` of each factor), it grows only by the small outer
    factor as objects and liquids are added."""
    sizes = [ca.Function("nmpc_jac_size", args, [c]).n_instructions() for c in candidates]
    return candidates[int(np.argmin(sizes))]
