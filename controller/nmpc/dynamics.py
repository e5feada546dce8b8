"""The NMPC's prediction model: the base (:mod:`controller.base_motion`) and the arm's joints as a
triple integrator, and one slosh pendulum per liquid container, each driven by its own
container's motion.

State ``x`` (:class:`ModelLayout`): ``[pose (x, y, yaw), q (n_arm), nu (n_nu), acc (n_nu),
slosh (4) x n_liquids]`` where the pose is ``base_link`` in the world (m, m, rad), ``q`` the arm
joint angles (rad), ``nu = (base inputs, dq)`` the generalized velocity (the base's inputs:
``(v, omega)`` of a diff-drive base, ``(vx, vy, omega)`` in ``base_link`` axes of an omni one,
none of a fixed one; m/s, rad/s, then rad/s), ``acc`` its time derivative and ``slosh`` each
liquid's pendulum state (:mod:`controller.slosh`), in the order of
:meth:`controller.payload.Payload.liquids`. Input ``u`` (n_nu): the jerk of ``nu``. The pose
moves at :meth:`~controller.base_motion.BaseMotion.pose_rate` (a diff-drive base only along its
heading).

Discretisation over one interval ``h`` with piecewise-constant jerk: ``nu``, ``acc``, ``q`` and
``yaw`` are integrated exactly (they are polynomials of time); ``(x, y)`` and the slosh states with
RK4 substeps. The tray's drive (specific force of its origin, angular velocity and acceleration,
tray axes; the tray frame's origin is the centre of its top surface) is computed symbolically from
:meth:`RobotModel.casadi_world_fk` by the chain rule along the state; within an interval it is
interpolated quadratically between its values at ``0, h/2, h``. A container whose base is at ``r``
in the tray frame (container axes = tray axes) feels the specific force
``f_tray + alpha x r + omega x (omega x r)`` (:func:`point_specific_force`) and the tray's
``omega``, ``alpha``.

The tray's drive does not depend on the base's position or heading (gravity is along world z),
so it is computed once with the base at the origin.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from sloshless.controller import slosh
from sloshless.controller.cup import GRAVITY, CupConfig
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.nmpc.layout import (
    N_SLOSH,
    STATE,
    StateLayout,
)
from sloshless.controller.payload import Payload, as_payload

#: The state layout of a payload's liquids (:class:`controller.nmpc.layout.StateLayout`).
ModelLayout = StateLayout

# The default robot's state slices (:data:`controller.nmpc.layout.STATE`), for callers that
# index a state without a model at hand.
POSE, ARM, NUV, ACC = STATE.pose, STATE.arm, STATE.nu, STATE.acc
#: Entries of the state before the slosh states (pose, q, nu, acc).
N_RIGID = STATE.n_rigid
N_ARM, N_NU = STATE.n_arm, STATE.n_nu
NU = N_NU


def point_specific_force(f_tray, omega, alpha, r):
    """Specific force (tray axes) of a point fixed in the tray at ``r`` (tray frame, m), from that
    of the tray origin ``f_tray`` and the tray's ``omega`` (rad/s), ``alpha`` (rad/s^2)."""
    return f_tray + ca.cross(alpha, r) + ca.cross(omega, ca.cross(omega, r))


def _vee(S: ca.SX) -> ca.SX:
    return ca.vertcat(S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]) / 2


def yaw_rotation(c: ca.SX, s: ca.SX) -> ca.SX:
    """Rotation about z from ``(cos, sin)`` of the angle."""
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def tray_motion_function(robot: RobotModel) -> ca.Function:
    """``(q (6), nu (8), acc (8)) -> (p_base_tray, R_base_tray, f_tray, omega_tray, alpha_tray)``.

    ``p_base_tray`` (m) and ``R_base_tray`` are the tray pose in ``base_link``; ``f_tray`` is the
    specific force ``R_world_tray^T (a_world_tray - g_world)`` of the tray origin in tray axes
    (m/s^2; (0, 0, 9.81) at rest), ``omega_tray`` and ``alpha_tray`` the tray's angular velocity
    (rad/s) and acceleration (rad/s^2) in tray axes. Independent of the base's world pose.
    """
    pose, q, nu, p, R, s, sdot, v_w = _tray_world_velocity(robot)
    acc = ca.SX.sym("acc", nu.shape[0])
    # d(sdot)/dt along (s, nu) in direction (sdot, acc)
    z = ca.vertcat(s, nu)
    zdot = ca.vertcat(sdot, acc)
    a_w = ca.jtimes(v_w, z, zdot)
    Rdot = ca.reshape(ca.jtimes(ca.vec(R), s, sdot), 3, 3)
    omega_b = _vee(R.T @ Rdot)
    alpha_b = ca.jtimes(omega_b, z, zdot)
    f_b = R.T @ (a_w + ca.vertcat(0, 0, GRAVITY))
    outs = [p, R, f_b, omega_b, alpha_b]
    outs = ca.substitute(outs, [pose], [ca.DM.zeros(3)])
    return ca.Function(
        "tray_motion",
        [q, nu, acc],
        outs,
        ["q", "nu", "acc"],
        ["p_base_tray", "R_base_tray", "f_tray", "omega_tray", "alpha_tray"],
    )


def tray_velocity_function(robot: RobotModel) -> ca.Function:
    """``(q (6), nu (8)) -> v_tray`` (3, m/s): the tray origin's velocity in the world, in the
    axes of ``base_link`` (its norm is the tray's world speed; independent of the base's pose)."""
    pose, q, nu, *_, v_w = _tray_world_velocity(robot)
    v = ca.substitute(v_w, pose, ca.DM.zeros(3))
    return ca.Function("tray_velocity", [q, nu], [v], ["q", "nu"], ["v_tray"])


def _tray_world_velocity(robot: RobotModel) -> tuple[ca.SX, ...]:
    """Symbols ``pose`` (3), ``q`` (n_arm), ``nu`` (n_nu) and the expressions the tray's motion
    is built from: its world pose ``p``, ``R``, the configuration ``s = (pose, q)``, its rate
    ``sdot`` (the base's, :meth:`~controller.base_motion.BaseMotion.pose_rate`) and the tray
    origin's world velocity ``v_w`` (m/s)."""
    fk = robot.casadi_world_fk(TRAY_FRAME)
    base = robot.base_motion
    pose = ca.SX.sym("pose", fk.size1_in(0))
    q = ca.SX.sym("q", fk.size1_in(1))
    nu = ca.SX.sym("nu", base.n + q.shape[0])
    p, R = fk(pose, q)
    s = ca.vertcat(pose, q)
    sdot = ca.vertcat(*base.pose_rate(pose[2], nu, ca), nu[base.n:])
    return pose, q, nu, p, R, s, sdot, ca.jtimes(p, s, sdot)


def integrate_jerk(x, u, t, layout: StateLayout | None = None):
    """``(nu, acc, q, yaw)`` exactly ``t`` into an interval with the constant jerk ``u`` from
    the state ``x`` (the triple integrator; CasADi or NumPy)."""
    L = layout or STATE
    nu, acc, q, yaw = x[L.nu], x[L.acc], x[L.arm], x[L.pose][2]
    b, w = L.n_base, L.base.yaw_rate
    acc_t = acc + u * t
    nu_t = nu + acc * t + u * t**2 / 2
    q_t = q + nu[b:] * t + acc[b:] * t**2 / 2 + u[b:] * t**3 / 6
    yaw_t = yaw if w is None else yaw + nu[w] * t + acc[w] * t**2 / 2 + u[w] * t**3 / 6
    return nu_t, acc_t, q_t, yaw_t


def advance_short(x: ca.SX, u: ca.SX, tau: float, layout: StateLayout | None = None) -> ca.SX:
    """The state ``tau`` seconds into an interval (for ``tau`` much shorter than a slosh period).

    ``q``, ``nu``, ``acc`` and the heading are exact; ``(x, y)`` take a midpoint step; the slosh
    state is held. Used to constrain what the first control tick does. ``layout``: the
    state's (default :data:`~controller.nmpc.layout.STATE`'s rigid part).
    """
    L = layout or STATE
    pose, nu, acc, xs = x[L.pose], x[L.nu], x[L.acc], x[L.n_rigid:]
    b = L.n_base
    nu_mid = nu[:b] + acc[:b] * tau / 2 + u[:b] * tau**2 / 8
    w = L.base.yaw_rate
    yaw_mid = (pose[2] if w is None else
               pose[2] + nu[w] * tau / 2 + acc[w] * tau**2 / 8 + u[w] * tau**3 / 48)
    dx, dy, _ = L.base.pose_rate(yaw_mid, nu_mid, ca)
    nu_1, acc_1, q_1, yaw_1 = integrate_jerk(x, u, tau, L)
    return ca.vertcat(
        pose[0] + tau * dx,
        pose[1] + tau * dy,
        yaw_1,
        q_1,
        nu_1,
        acc_1,
        xs,
    )


def world_tray_pose(pose: ca.SX, p_base_tray: ca.SX, R_base_tray: ca.SX) -> tuple[ca.SX, ca.SX]:
    """World tray pose ``(p_world_tray, R_world_tray)`` from the base pose and the base-frame
    pose."""
    c, s = ca.cos(pose[2]), ca.sin(pose[2])
    R_wb = yaw_rotation(c, s)
    return ca.vertcat(pose[0], pose[1], 0) + R_wb @ p_base_tray, R_wb @ R_base_tray


class PredictionModel:
    """Symbolic prediction model for one robot and payload.

    Args:
        robot: the kinematic model.
        payload: the objects on the tray (a :class:`CupConfig` is a one-cup payload).
        substeps: RK4 substeps per interval.

    Attributes:
        robot: the kinematic model.
        payload: the payload.
        layout: the state layout (:class:`ModelLayout`).
        nx: state size.
        liquids: the payload's liquids (:meth:`Payload.liquids`).
        slosh_params: each liquid's water-model parameters.
        substeps: RK4 substeps per interval.
        motion: :func:`tray_motion_function` of ``robot``.
        step: ``(x (nx), u (8), h) -> x_next (nx)``, CasADi function, ``h`` in s.
    """

    def __init__(self, robot: RobotModel, payload: Payload | CupConfig, substeps: int = 4) -> None:
        self.robot = robot
        self.payload = as_payload(payload)
        self.layout = StateLayout.for_robot(robot, self.payload)
        self.nx = self.layout.nx
        self.liquids = self.payload.liquids()
        self.slosh_params = [slosh.SloshParams.from_cup(lq.cup) for lq in self.liquids]
        self.substeps = int(substeps)
        self.motion = tray_motion_function(robot)
        self.slosh_rhs = [self._build_slosh_rhs(sp, i) for i, sp in enumerate(self.slosh_params)]
        self.step = self._build_step()

    @staticmethod
    def _build_slosh_rhs(params: slosh.SloshParams, i: int) -> ca.Function:
        xs = ca.SX.sym("xs", N_SLOSH)
        f, w, a = ca.SX.sym("f", 3), ca.SX.sym("w", 3), ca.SX.sym("a", 3)
        dx = slosh.slosh_rhs(xs, f, w, a, params, lib=ca)
        return ca.Function(f"slosh_rhs_{i}", [xs, f, w, a], [ca.vertcat(*ca.vertsplit(dx))])

    def drive(self, q: ca.SX, nu: ca.SX, acc: ca.SX) -> ca.SX:
        """Stacked ``(f_tray, omega_tray, alpha_tray)`` (9) of the tray frame (tray axes)."""
        _, _, f, w, a = self.motion(q, nu, acc)
        return ca.vertcat(f, w, a)

    def liquid_drive(self, d: ca.SX, i: int) -> tuple[ca.SX, ca.SX, ca.SX]:
        """``(f, omega, alpha)`` of liquid ``i``'s container frame from the tray's drive ``d``
        (9): the specific force at its base point, the tray's rotation (tray axes)."""
        r = ca.DM(np.asarray(self.liquids[i].base, dtype=float))
        return point_specific_force(d[0:3], d[3:6], d[6:9], r), d[3:6], d[6:9]

    def slosh_rates(self, xs: ca.SX, d: ca.SX) -> ca.SX:
        """Time derivative of the stacked slosh states ``xs`` (4 n_liquids) under the tray
        drive ``d`` (9)."""
        out = []
        for i, rhs in enumerate(self.slosh_rhs):
            f, w, a = self.liquid_drive(d, i)
            out.append(rhs(xs[N_SLOSH * i : N_SLOSH * (i + 1)], f, w, a))
        return ca.vertcat(*out) if out else ca.SX(0, 1)

    def liquid_drives_function(self) -> ca.Function:
        """``(q, nu, acc) -> (D)``: every liquid's ``(f, omega, alpha)`` stacked as the columns of
        a (9, n_liquids) matrix (numeric checks)."""
        L = self.layout
        q, nu, acc = ca.SX.sym("q", L.n_arm), ca.SX.sym("nu", L.n_nu), ca.SX.sym("acc", L.n_nu)
        d = self.drive(q, nu, acc)
        cols = [ca.vertcat(*self.liquid_drive(d, i)) for i in range(len(self.liquids))]
        D = ca.horzcat(*cols) if cols else ca.SX(9, 0)
        return ca.Function("nmpc_liquid_drives", [q, nu, acc], [D], ["q", "nu", "acc"], ["D"])

    def _build_step(self) -> ca.Function:
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.layout.n_nu)
        h = ca.SX.sym("h")
        x_next = ca.cse(self.step_expression(x, u, h))  # shared subexpressions once
        return ca.Function("nmpc_step", [x, u, h], [x_next], ["x", "u", "h"], ["x_next"])

    def _at(self, x: ca.SX, u: ca.SX, t):
        """Exact nu, acc, q, yaw at time ``t`` into an interval with jerk ``u`` from ``x``."""
        return integrate_jerk(x, u, t, self.layout)

    def drive_nodes(self, x: ca.SX, u: ca.SX, h) -> ca.SX:
        """The tray's drive (9) at ``0, h/2, h`` into the interval, stacked (27): what the water
        integration of :meth:`step_expression` interpolates."""
        nu_m, acc_m, q_m, _ = self._at(x, u, h / 2)
        nu_1, acc_1, q_1, _ = self._at(x, u, h)
        L = self.layout
        return ca.vertcat(self.drive(x[L.arm], x[L.nu], x[L.acc]), self.drive(q_m, nu_m, acc_m),
                          self.drive(q_1, nu_1, acc_1))

    def step_expression(self, x: ca.SX, u: ca.SX, h, drives: ca.SX | None = None) -> ca.SX:
        """The state after an interval ``h`` with jerk ``u`` from ``x``.

        Args:
            drives: the tray's drive at ``0, h/2, h`` (27, :meth:`drive_nodes`); given as
                symbols, the water integration is expressed in them (for a chain-rule Jacobian).
        """
        pose, xs = x[self.layout.pose], x[self.layout.slosh_all]
        at = functools.partial(self._at, x, u)
        nu_1, acc_1, q_1, yaw_1 = at(h)
        if self.liquids:
            D = self.drive_nodes(x, u, h) if drives is None else drives
            d0, dm, d1 = D[0:9], D[9:18], D[18:27]

        def drive_at(t):
            s = t / h
            return d0 * (2 * s - 1) * (s - 1) + dm * 4 * s * (1 - s) + d1 * s * (2 * s - 1)

        base = self.layout.base

        def rhs(t, y):
            nu_t, _, _, yaw_t = at(t)
            dxs = self.slosh_rates(y[2:], drive_at(t)) if self.liquids else ca.SX(0, 1)
            dx, dy, _ = base.pose_rate(yaw_t, nu_t, ca)
            return ca.vertcat(dx, dy, dxs)

        y = ca.vertcat(pose[0], pose[1], xs)
        dt = h / self.substeps
        for i in range(self.substeps):
            t = i * dt
            k1 = rhs(t, y)
            k2 = rhs(t + dt / 2, y + dt / 2 * k1)
            k3 = rhs(t + dt / 2, y + dt / 2 * k2)
            k4 = rhs(t + dt, y + dt * k3)
            y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.vertcat(y[0], y[1], yaw_1, q_1, nu_1, acc_1, y[2:])

    def continuous_rhs(self) -> ca.Function:
        """``(x, u) -> dx/dt``: the continuous-time model (to check the discretisation)."""
        L = self.layout
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", L.n_nu)
        pose, q, nu, acc = x[L.pose], x[L.arm], x[L.nu], x[L.acc]
        xs = x[self.layout.slosh_all]
        dxs = self.slosh_rates(xs, self.drive(q, nu, acc)) if self.liquids else ca.SX(0, 1)
        dx = ca.vertcat(*L.base.pose_rate(pose[2], nu, ca), nu[L.n_base:], acc, u, dxs)
        return ca.Function("nmpc_rhs", [x, u], [dx], ["x", "u"], ["dx"])


def initial_state(
    base_pose: np.ndarray,
    q: np.ndarray,
    nu: np.ndarray | None = None,
    acc: np.ndarray | None = None,
    slosh_state: np.ndarray | None = None,
    n_liquids: int = 1,
) -> np.ndarray:
    """Stack a numeric state vector from its parts (missing parts are zero).

    Args:
        slosh_state: every liquid's slosh state, stacked (4 n_liquids); its size sets the number
            of liquids, else ``n_liquids`` does.
    """
    if slosh_state is not None:
        slosh_state = np.asarray(slosh_state, dtype=float).reshape(-1)
        if slosh_state.size % N_SLOSH:
            raise ValueError(f"slosh_state must have 4 entries per liquid, got {slosh_state.size}")
        n_liquids = slosh_state.size // N_SLOSH
    layout = ModelLayout(n_liquids)
    x = np.zeros(layout.nx)
    x[layout.pose] = base_pose
    x[layout.arm] = q
    if nu is not None:
        x[layout.nu] = nu
    if acc is not None:
        x[layout.acc] = acc
    if slosh_state is not None:
        x[layout.slosh_all] = slosh_state
    return x
