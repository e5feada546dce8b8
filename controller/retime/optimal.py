"""The offline optimum along the same path, with the pendulum: the reference the retimer is
measured against (``sloshless retime --optimal``).

A direct transcription in the path parameter (the arc length ``l`` of
:class:`controller.retime.path.TrajectoryPath`, ``N`` intervals): the decision is the path speed
``l'`` at the nodes (at rest at both ends) and every liquid's pendulum state at the nodes
(:func:`controller.slosh.slosh_rhs`, the nonlinear spherical pendulum check-trajectory replays,
``lib=casadi``); each interval lasts ``2 dl / (l'_k + l'_{k+1})`` with a constant ``l''``, over
which the pendulum is integrated (RK4, ``substeps`` steps) under the interval's mean drive (the
container's specific force, angular velocity and acceleration: the affine fields of
:mod:`controller.retime.constraints`). Constraints: the contact and acceleration rows of every
node at its interval's ``l''`` (no margins, no quasi-static water rows), the joint rates, the
spill margin at every node (``spill_margin_sq``), and after the last node the free swing's peak
(its energy at rest in gravity) below the rim. The objective is the total time; IPOPT (exact
Hessian) from the TOPP-RA timing of the quasi-static rows. The contacts' slosh-bob shift is
left out (as in the rows), so the optimum is a lower bound up to that and the transcription's
error, not itself a checked trajectory.

This is not ``bench optimal``'s transcription (:mod:`controller.nmpc.min_time`): that one is in
time with the NMPC's whole-body dynamics and free placement; here the path is fixed and only its
timing is free, as TOPP-RA's.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from sloshless.controller.cup import GRAVITY
from sloshless.controller.kinematics import RobotModel, default_model
from sloshless.controller.nonprehensile import support_margins
from sloshless.controller.payload import Payload
from sloshless.controller.retime.constraints import build_rows, path_motion, point_force
from sloshless.controller.retime.path import TrajectoryPath
from sloshless.controller.slosh import SloshParams, slosh_rhs, spill_margin_sq
from sloshless.controller.trajectory_check import base_speed_limits
from sloshless.controller.trajectory_schema import TrajectoryCheckRequest


@dataclass(frozen=True)
class OptimalResult:
    """Attributes:
    duration_s: the optimal duration, s (``nan`` when IPOPT failed).
    success: IPOPT converged.
    status: IPOPT's return status.
    solve_s: wall time (building included), s.
    intervals: ``N``.
    s: the nodes (arc length).
    sd: the optimal path speed at the nodes.
    """

    duration_s: float
    success: bool
    status: str
    solve_s: float
    intervals: int
    s: np.ndarray
    sd: np.ndarray


def _interval_step(par: SloshParams, substeps: int) -> ca.Function:
    """``z_{k+1}`` of one interval: the pendulum under the interval's mean drive (RK4)."""
    z = ca.SX.sym("z", 4)
    sd0, sd1, ds = ca.SX.sym("sd0"), ca.SX.sym("sd1"), ca.SX.sym("ds")
    A0, A1, B0, B1, C0, C1, W0, W1, V0, V1 = (ca.SX.sym(n, 3) for n in
                                              ("A0", "A1", "B0", "B1", "C0", "C1", "W0", "W1",
                                               "V0", "V1"))
    x0, x1 = sd0 * sd0, sd1 * sd1
    u = (x1 - x0) / (2.0 * ds)
    dt = 2.0 * ds / (sd0 + sd1)
    f = 0.5 * (A0 + A1) * u + 0.5 * (B0 * x0 + B1 * x1) + 0.5 * (C0 + C1)
    om = 0.25 * (W0 + W1) * (sd0 + sd1)
    al = 0.5 * (W0 + W1) * u + 0.5 * (V0 * x0 + V1 * x1)
    h = dt / substeps
    out = z
    for _ in range(substeps):
        k1 = slosh_rhs(out, f, om, al, par, lib=ca)
        k2 = slosh_rhs(out + 0.5 * h * k1, f, om, al, par, lib=ca)
        k3 = slosh_rhs(out + 0.5 * h * k2, f, om, al, par, lib=ca)
        k4 = slosh_rhs(out + h * k3, f, om, al, par, lib=ca)
        out = out + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("retime_slosh_step", [z, sd0, sd1, ds, A0, A1, B0, B1, C0, C1, W0, W1,
                                             V0, V1], [out])


def optimal_along_path(request: TrajectoryCheckRequest, payload: Payload,
                       robot: RobotModel | None = None, intervals: int = 60,
                       substeps: int = 2, margin: float = 0.0, max_iter: int = 300,
                       guess: tuple[np.ndarray, np.ndarray] | None = None) -> OptimalResult:
    """The least duration of ``request``'s path for ``payload`` (module docstring).

    Args:
        request: the validated file (its path; its options' base speed limits).
        payload: the objects on the tray.
        robot: the robot model.
        intervals: ``N``.
        substeps: RK4 steps of the pendulum per interval.
        margin: spill margin kept (``1 - rise / freeboard`` at least this; 0: the rim).
        max_iter: IPOPT iterations at most.
        guess: ``(l, l')`` samples of a timing to start from (arc length, its rate), e.g. the
            retimed trajectory's; default a slow sine profile.
    """
    started = time.perf_counter()
    robot = robot or default_model()
    jt = request.joint_trajectory
    opts = request.options
    path = TrajectoryPath(jt)
    N = intervals
    s = np.linspace(0.0, path.length, N + 1)
    m = path_motion(robot, path, s)
    rows = build_rows(
        m, Payload.model_validate([{"name": "probe", "radius": 0.01, "height": 0.02,
                                    "mass": 0.01, "friction": 1.0}]),
        mu_margin=0.0, tip_keep=1.0, water_keep=1.0, fz_min=0.0,
        rate_limits=np.asarray(robot.velocity_limits), acc_limits=np.full(robot.n_arm, 10.0),
        base_limits=(*base_speed_limits(robot, opts), 20.0, 25.0),
        joint_names=list(jt.joint_names), base_cols=tuple(jt.base_column(c) for c in range(3)),
        arm_joints=robot.joint_names)
    accel = np.array([k == "accel" for k, _ in rows.kinds])
    ds = np.diff(s)
    sd = ca.SX.sym("sd", N + 1)
    x = sd * sd
    u = (x[1:] - x[:-1]) / (2.0 * ds)
    dt = 2.0 * ds / (sd[1:] + sd[:-1])
    g, lbg, ubg = [], [], []

    def add(expr, lo, hi) -> None:
        g.append(expr)
        lbg.append(np.broadcast_to(lo, (expr.shape[0],)))
        ubg.append(np.broadcast_to(hi, (expr.shape[0],)))

    R_T = np.swapaxes(m.R, 1, 2)
    w_s = np.einsum("sij,sj->si", R_T, m.w_s)  # tray axes, per s'
    w_ss = np.einsum("sij,sj->si", R_T, m.w_ss)
    for k in range(N):  # both ends of every interval at its s''
        for node in (k, k + 1):
            add(ca.DM(rows.La[node, accel]) * u[k] + ca.DM(rows.Lb[node, accel]) * x[node]
                + ca.DM(rows.Lc[node, accel]), -np.inf, 0.0)
            for ct in payload.contacts():  # support_margins itself, smooth forms
                f3 = point_force(m, ct.com)
                f = ca.vertcat(*[fi.a[node] * u[k] + fi.b[node] * x[node] + fi.c[node]
                                 for fi in f3])
                al = ca.DM(w_s[node]) * u[k] + ca.DM(w_ss[node]) * x[node]
                om = ca.DM(w_s[node]) * sd[node]
                normal, slip, tips = support_margins(f, ct, lib=ca, alpha_tray=al,
                                                     omega_tray=om, smooth=True)
                add(ca.vertcat(normal, slip, *tips), 0.0, np.inf)
    Z_all, steps = [], []
    for lq in payload.liquids():
        par = SloshParams.from_cup(lq.cup)
        fx, fy, fz = point_force(m, lq.base)
        A = np.stack([fx.a, fy.a, fz.a], axis=1)
        B = np.stack([fx.b, fy.b, fz.b], axis=1)
        C = np.stack([fx.c, fy.c, fz.c], axis=1)
        step = _interval_step(par, substeps)
        data = [ds[None, :], A[:-1].T, A[1:].T, B[:-1].T, B[1:].T, C[:-1].T, C[1:].T,
                w_s[:-1].T, w_s[1:].T, w_ss[:-1].T, w_ss[1:].T]
        steps.append((step, data, par))
        Z = ca.SX.sym(f"z_{lq.index}", 4, N + 1)
        Z_all.append(Z)
        add(Z[:, 0], 0.0, 0.0)
        nxt = step.map(N)(Z[:, :N], sd[:N].T, sd[1:].T, *[ca.DM(d) for d in data])
        add(ca.vec(nxt - Z[:, 1:]), 0.0, 0.0)
        lim = (1.0 - margin) ** 2
        for k in range(1, N + 1):
            add(spill_margin_sq(Z[:, k], par, lib=ca), 1.0 - lim, np.inf)
        # the free swing after the stop: its peak (energy in gravity) within the rim
        zN = Z[:, N]
        energy = (par.length / (2.0 * GRAVITY) * (zN[2] ** 2 * ca.cos(zN[1]) ** 2 + zN[3] ** 2)
                  + 1.0 - ca.cos(zN[0]) * ca.cos(zN[1]))
        theta = math.atan((1.0 - margin) * par.freeboard / par.radius)
        add(energy, -np.inf, 1.0 - math.cos(theta))
    w = ca.vertcat(sd, *[ca.vec(Z) for Z in Z_all])
    sd_max = np.sqrt(np.minimum(rows.x_max, 1e6))
    n_z = sum(4 * (N + 1) for _ in Z_all)
    lbw = np.concatenate([[0.0], np.full(N - 1, 1e-3), [0.0], np.full(n_z, -np.inf)])
    ubw = np.concatenate([[0.0], sd_max[1:-1], [0.0], np.full(n_z, np.inf)])
    if guess is not None:
        sd0 = np.interp(s, guess[0], guess[1])
    else:
        sd0 = np.sin(np.pi * s / path.length) * 0.1 * float(np.median(sd_max))
    sd0 = np.clip(sd0, lbw[:N + 1], ubw[:N + 1])
    zs = []
    for step, data, _par in steps:  # the water along the guess
        z = np.zeros((4, N + 1))
        for k in range(N):
            z[:, k + 1] = np.asarray(step(z[:, k], sd0[k], sd0[k + 1],
                                          *[d[:, k] for d in data])).reshape(-1)
        zs.append(z.reshape(-1, order="F"))
    w0 = np.concatenate([sd0, *zs])
    nlp = {"x": w, "f": ca.sum1(dt), "g": ca.vertcat(*g)}
    solver = ca.nlpsol("retime_optimal", "ipopt", nlp, {
        "ipopt": {"print_level": 0, "max_iter": max_iter, "tol": 1e-6, "sb": "yes",
                  "hessian_approximation": "limited-memory",
                  "limited_memory_max_history": 20},
        "print_time": False})
    sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
    st = solver.stats()
    ok = bool(st.get("success", False))
    sd_opt = np.asarray(sol["x"]).reshape(-1)[:N + 1]
    duration = float(np.sum(2.0 * ds / (sd_opt[1:] + sd_opt[:-1]))) if ok else float("nan")
    return OptimalResult(duration_s=duration, success=ok, status=str(st.get("return_status")),
                         solve_s=time.perf_counter() - started, intervals=N, s=s, sd=sd_opt)


def optimal_duration(request: TrajectoryCheckRequest, result, robot: RobotModel | None = None,
                     intervals: int = 60) -> OptimalResult:
    """The optimum along ``request``'s path for the payload ``result`` (its
    :class:`controller.retime.RetimeResult`) was retimed for, started from that timing."""
    path = TrajectoryPath(request.joint_trajectory)
    l_pts = path.length_at(result.s)
    ld = np.linalg.norm(np.array([p.velocities for p in result.request.joint_trajectory.points]),
                        axis=1)  # |q_l| = 1: the joint-space speed is the path speed
    return optimal_along_path(request, result.request.payload, robot=robot,
                              intervals=intervals, guess=(l_pts, ld))
