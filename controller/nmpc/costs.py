"""The least-squares cost of the NMPC (seed eq. 5) and its SO(3) orientation error (eq. 6).

Every term is a weighted residual, so the Gauss-Newton Hessian ``J^T J`` is exact for the cost's
curvature in the residuals and always positive semi-definite. Stage ``k`` costs
``||r_k(x_k, u_k; p_k)||^2 + c^T s_k`` (``s_k`` the soft-constraint slacks, ``c`` their exact L1
penalty); the terminal node costs ``||r_N(x_N; p_N)||^2``.

Residuals, all in world axes unless stated:

- ``w_pos (p_world_tray - p_ref)`` (3), m;
- the orientation error ``E = vec(I - R_world_tray^T R_ref)`` (9, column-major): its third
  column ``e_z - R^T e_z`` measures only the tray's tilt away from level (``R_ref`` is a pure yaw),
  weighted by ``w_tilt``; its first two columns also see the heading, weighted by ``w_yaw``.
  ``||E||^2 = 2 (3 - tr(R^T R_ref))`` is zero exactly at the goal orientation;
- ``w_base`` times the base pose against the guidance (x, y and heading as (cos, sin));
- ``w_posture (q - q_nominal)``; ``w_vel (nu - nu_ref)`` (the base's reference speed and yaw
  rate along the guidance path, zero for the arm and at rest); acceleration, jerk and
  slosh-state regularisation (every liquid's).

Stage parameters ``p`` (:data:`NP` numbers) carry the moving reference and the weights, so one
compiled function serves every phase of a motion and every weight setting; ``p[P_MU]`` scales the
friction coefficient of every contact (1.0: the payload's own), so the same compiled function
also serves robust (< 1) or worst-case studies.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import casadi as ca
import numpy as np

from sloshless.controller.nmpc.config import NmpcConfig, node_times
from sloshless.controller.nmpc.dynamics import yaw_rotation
from sloshless.controller.nmpc.layout import FAR_OBSTACLE as FAR_OBSTACLE  # re-exported
from sloshless.controller.nmpc.layout import (
    OBSTACLE_STRIDE,
    PARAMS,
    SLACKS,
    STATE,
    ParamLayout,
    SlackGroups,
    StateLayout,
)
from sloshless.controller.obstacles import Obstacle

# The default robot's parameter slices (:data:`controller.nmpc.layout.PARAMS`; a model's own:
# ``NmpcLayout.params``). ``P_MU`` scales the friction coefficient of every contact;
# ``P_FRICTION`` holds each contact's (payload order), so that one compiled function serves every
# friction (``PUT /api/cup`` with another coefficient, a slippery tray, a friction sweep);
# ``P_OBSTACLES`` the obstacle slots (``OBSTACLE_STRIDE`` numbers each, an empty one
# ``FAR_OBSTACLE``), so obstacles come, go and move without compiling again; ``P_DT`` the stage's
# shooting interval (s), so one compiled function serves a non-uniform grid; ``P_NU_REF`` the
# reference of the generalized velocity the velocity weights pull towards (the guidance path's
# base speed and yaw rate while transporting, so the base follows it in time rather than lagging
# and catching up; zero for the arm and at rest); ``P_RHO_OBSTACLE`` the exact L1 penalty of the
# obstacle rows' slack (``P_RHO`` is the other groups').
P_REF, P_YAW, P_BASE, P_QNOM = PARAMS.ref, PARAMS.yaw, PARAMS.base, PARAMS.qnom
P_W_POS, P_W_TILT, P_W_YAW = PARAMS.w_pos, PARAMS.w_tilt, PARAMS.w_yaw
P_W_BASE, P_W_POSTURE = PARAMS.w_base, PARAMS.w_posture
P_W_VEL, P_W_ACC, P_W_JERK = PARAMS.w_vel, PARAMS.w_acc, PARAMS.w_jerk
P_W_SLOSH, P_RHO, P_L2, P_MU = PARAMS.w_slosh, PARAMS.rho, PARAMS.l2, PARAMS.mu
P_FRICTION, P_OBSTACLES, P_DT = PARAMS.friction, PARAMS.obstacles, PARAMS.dt
P_NU_REF, P_RHO_OBSTACLE = PARAMS.nu_ref, PARAMS.rho_obstacle
NP = PARAMS.np
#: The rows of the stage residual's weights, which :func:`interval_weights` scales.
STAGE_WEIGHTS = PARAMS.stage_weights


def orientation_error(R_world_tray, R_ref, lib=ca):
    """The 9-vector ``vec(I - R^T R_ref)`` (column-major) of eq. (6).

    Works with CasADi (``lib=casadi``) and NumPy (``lib=numpy``) matrices.
    """
    if lib is np:
        M = np.eye(3) - np.asarray(R_world_tray).T @ np.asarray(R_ref)
        return M.reshape(-1, order="F")
    return ca.vec(ca.DM.eye(3) - R_world_tray.T @ R_ref)


def stage_residual(
    x: ca.SX, jerk: ca.SX, slack: ca.SX, p: ca.SX, p_world_tray: ca.SX, R_world_tray: ca.SX,
    slosh_scale: np.ndarray | None = None, state: StateLayout = STATE,
    params: ParamLayout = PARAMS,
) -> ca.SX:
    """Stacked stage residual ``r_k`` (see the module docstring); ``slosh_scale`` multiplies
    each slosh state (default 1: ``PathConstraints.slosh_weight_scale``, the default cup's
    slosh bound over each liquid's own); ``state``, ``params``: the layouts of ``x`` and ``p``
    (:class:`controller.nmpc.layout.NmpcLayout`)."""
    L, Q = state, params
    xs = x[L.n_rigid:]
    if slosh_scale is not None and xs.shape[0]:
        xs = xs * ca.DM(np.asarray(slosh_scale, float))
    R_ref = yaw_rotation(p[Q.yaw][0], p[Q.yaw][1])
    E = orientation_error(R_world_tray, R_ref)
    pose = x[L.pose]
    base_err = ca.vertcat(
        pose[0] - p[Q.base][0],
        pose[1] - p[Q.base][1],
        ca.cos(pose[2]) - p[Q.base][2],
        ca.sin(pose[2]) - p[Q.base][3],
    )
    return ca.vertcat(
        p[Q.w_pos] * (p_world_tray - p[Q.ref]),
        p[Q.w_yaw] * E[0:6],
        p[Q.w_tilt] * E[6:9],
        p[Q.w_base] * base_err,
        p[Q.w_posture] * (x[L.arm] - p[Q.qnom]),
        p[Q.w_vel] * (x[L.nu] - p[Q.nu_ref]),
        p[Q.w_acc] * x[L.acc],
        p[Q.w_jerk] * jerk,
        p[Q.w_slosh] * xs,
        ca.sqrt(p[Q.l2]) * slack,
    )


def slack_cost(slack: ca.SX, p: ca.SX, params: ParamLayout = PARAMS,
               slacks: SlackGroups = SLACKS) -> ca.SX:
    """The exact L1 penalty ``rho * sum(s)`` of the (non-negative) slacks: ``p[rho]`` on the
    contact, water and arm groups', ``p[rho_obstacle]`` on the obstacle rows'."""
    others = ca.sum1(slack) - slack[slacks.obstacle]
    return p[params.rho] * others + p[params.rho_obstacle] * slack[slacks.obstacle]


def _velocity_weights(w, a, n_arm: int):
    """The velocity weights (n_nu,) or (n_nu, n) at phase ``a`` (scalar or (n,)): ``velocity``
    with the arm's ``n_arm`` blended to ``velocity_goal_scale`` times it, the base's inputs' to
    ``base_velocity_goal_scale`` times it."""
    a = np.asarray(a, dtype=float)
    arm = 1.0 + a * (w.velocity_goal_scale - 1.0)
    base = 1.0 + a * (w.base_velocity_goal_scale - 1.0)
    n_nu = len(w.velocity)
    v = np.asarray(w.velocity, dtype=float).reshape((n_nu,) + (1,) * a.ndim)
    return v * np.stack([*([base] * (n_nu - n_arm)), *([arm] * n_arm)])


def stage_params(
    config: NmpcConfig,
    p_ref: np.ndarray,
    yaw_ref: float,
    base_ref: np.ndarray,
    q_nominal: np.ndarray,
    phase: float,
    terminal: bool = False,
    friction_scale: float = 1.0,
    frictions: Sequence[float] = (),
    nu_ref: np.ndarray | None = None,
    params: ParamLayout = PARAMS,
) -> np.ndarray:
    """One stage's parameter vector (laid out as ``params``).

    Args:
        config: the NMPC configuration (weights).
        p_ref: reference tray position in the world, m.
        yaw_ref: reference tray heading about world z, rad (the tray level).
        base_ref: reference base pose ``(x, y, yaw)``, m, m, rad.
        q_nominal: preferred arm posture, rad.
        phase: 0 while transporting, 1 at the goal (weights blend linearly).
        terminal: scale for the terminal node (``S = terminal_scale * Q``, ending at rest).
        friction_scale: factor on every contact's friction coefficient (1.0: the payload's).
        frictions: each contact's friction coefficient (``Payload.contacts()`` order).
        nu_ref: reference generalized velocity (n_nu,), m/s and rad/s (default at rest).
    """
    w, Q = config.weights, params
    a = float(np.clip(phase, 0.0, 1.0))

    def blend(lo: float, hi: float) -> float:
        return (1.0 - a) * lo + a * hi

    scale = w.terminal_scale if terminal else 1.0
    p = np.zeros(Q.np)
    p[Q.ref] = p_ref
    p[Q.yaw] = (np.cos(yaw_ref), np.sin(yaw_ref))
    p[Q.base] = (base_ref[0], base_ref[1], np.cos(base_ref[2]), np.sin(base_ref[2]))
    p[Q.qnom] = q_nominal
    p[Q.w_pos] = scale * blend(w.position_transport, w.position_goal)
    p[Q.w_tilt] = scale * blend(w.tilt_transport, w.tilt_goal)
    p[Q.w_yaw] = scale * blend(w.yaw_transport, w.yaw_goal)
    p[Q.w_base] = blend(w.base_transport, w.base_goal)
    p[Q.w_posture] = w.posture * (1.0 - a)
    if terminal:
        p[Q.w_vel] = w.terminal_rest
        p[Q.w_acc] = w.terminal_rest
    else:
        p[Q.w_vel] = _velocity_weights(w, a, Q.n_arm)
        p[Q.w_acc] = np.asarray(w.acceleration) * blend(1.0, w.smoothing_goal_scale)
    p[Q.w_jerk] = np.asarray(w.jerk) * blend(1.0, w.smoothing_goal_scale)
    p[Q.w_slosh] = blend(w.slosh, w.slosh_goal) * (3.0 if terminal else 1.0)
    p[Q.rho] = w.slack_l1
    p[Q.rho_obstacle] = w.slack_l1_obstacle
    p[Q.l2] = w.slack_l2
    p[Q.mu] = friction_scale
    p[Q.friction] = _friction_slots(frictions, Q.n_objects)
    p[Q.obstacles] = Q.far_obstacles
    p[Q.dt] = config.dt_s
    if nu_ref is not None and not terminal:
        p[Q.nu_ref] = nu_ref
    return p


def _friction_slots(frictions: Sequence[float], n_slots: int) -> np.ndarray:
    mu = np.zeros(n_slots)
    f = np.asarray(frictions, dtype=float).reshape(-1)
    if f.size > n_slots:
        raise ValueError(f"at most {n_slots} contact friction coefficients, got {f.size}")
    mu[: f.size] = f
    return mu


def horizon_params(
    config: NmpcConfig,
    p_ref: np.ndarray,
    yaw_ref: np.ndarray,
    base_ref: np.ndarray,
    q_nominal: np.ndarray,
    phase: np.ndarray,
    friction_scale: float = 1.0,
    frictions: Sequence[float] = (),
    intervals: np.ndarray | None = None,
    nu_ref: np.ndarray | None = None,
    arrival: np.ndarray | None = None,
    hold: float = 0.0,
    params: ParamLayout = PARAMS,
) -> np.ndarray:
    """Parameters of all N+1 nodes at once, ``(params.np, N+1)`` (the last node is terminal).

    Args: as :func:`stage_params`, stacked along the first axis (``p_ref`` (N+1, 3), ``yaw_ref``
    (N+1,), ``base_ref`` (N+1, 3), ``phase`` (N+1,); ``q_nominal`` (6,) or one per node
    (N+1, 6)); ``intervals``: the N shooting intervals, s
    (default ``config.intervals_s``); ``nu_ref``: the reference generalized velocity of each
    node (N+1, n_nu), m/s and rad/s (default at rest; the terminal node's is rest whatever it
    says: the horizon ends at rest); ``arrival``: how far each node's reference has arrived
    (N+1,) in [0, 1] (:meth:`controller.nmpc.guidance.Guidance.arrival`; default 0): there the
    stage's velocity weights grow by ``1 + weights.arrival_velocity_time * b_k t_k`` and its
    position, tilt and heading weights by ``1 + weights.arrival_pose_time * b_k t_k`` (``t_k``
    the node's time from now, s): a surrogate of coming to rest at the goal in least time,
    as the stop's time-grown weights (:mod:`controller.nmpc.stop`); ``hold``: how far the plan
    holds the robot still at its goal (:func:`hold_factor`, in [0, 1]): each stage's velocity
    weights at least ``1 + hold (weights.hold_scale - 1)`` times their value (the largest of
    that and the arrival's growth, not their product: a product of 300 and 121 left HPIPM's
    step too inexact, and the held robot drifted 10 mm off the goal in 7 s).

    A controller that builds them every tick keeps a :class:`HorizonParams` instead (the same
    numbers, with what does not change from tick to tick computed once).
    """
    return HorizonParams(config, friction_scale, frictions, intervals, params)(
        p_ref, yaw_ref, base_ref, q_nominal, phase, nu_ref=nu_ref, arrival=arrival, hold=hold)


class HorizonParams:
    """:func:`horizon_params` for one configuration, grid, friction and parameter layout, for
    a caller that builds them every tick: the rows that never change (slack penalties, friction,
    empty obstacle slots, intervals) are laid out once, the grid's node times and interval
    weights computed once, and the weight rows (``w_pos`` through ``w_slosh``, which depend on
    the phase, the arrival and the hold alone) kept from the last call while those stay the
    same (all of a transport but its end). The numbers are :func:`horizon_params`'s, bit for bit
    (the same operations in the same order).

    Args: as :func:`horizon_params` (``intervals``: the N shooting intervals, s, default
    ``config.intervals_s``).

    Raises:
        ValueError: more contact friction coefficients than the layout's slots.
    """

    def __init__(self, config: NmpcConfig, friction_scale: float = 1.0,
                 frictions: Sequence[float] = (), intervals: np.ndarray | None = None,
                 params: ParamLayout = PARAMS) -> None:
        w, Q = config.weights, params
        self.weights, self.params = w, Q
        #: what it was built for: the friction factor and coefficients
        self.friction_scale, self.frictions = friction_scale, tuple(frictions)
        dts = config.intervals_s if intervals is None else np.asarray(intervals, float)
        self.n = n = dts.size + 1
        P = np.zeros((Q.np, n))
        P[Q.rho] = w.slack_l1
        P[Q.rho_obstacle] = w.slack_l1_obstacle
        P[Q.l2] = w.slack_l2
        P[Q.mu] = friction_scale
        P[Q.friction] = _friction_slots(frictions, Q.n_objects)[:, None]
        P[Q.obstacles] = np.asarray(Q.far_obstacles)[:, None]
        P[Q.dt, :-1] = dts
        P[Q.dt, -1] = dts[-1]
        self._template = P
        self._scale = np.ones(n)
        self._scale[-1] = w.terminal_scale
        self._t = node_times(dts)[:-1]
        self._interval_weights = interval_weights(dts)[None, :]
        self._w_rows = slice(Q.w_pos, Q.w_slosh + 1)  # Q.stage_weights, as a slice
        o = Q.w_pos
        self._rows = _WeightRows(
            slice(Q.w_pos - o, Q.w_yaw - o + 1), Q.w_base - o, Q.w_posture - o,
            slice(Q.w_vel.start - o, Q.w_vel.stop - o), slice(Q.w_acc.start - o, Q.w_acc.stop - o),
            slice(Q.w_acc.start - o, Q.w_jerk.stop - o), Q.w_slosh - o)
        if not (Q.w_tilt == Q.w_pos + 1 and Q.w_yaw == Q.w_tilt + 1
                and Q.w_jerk.start == Q.w_acc.stop):
            raise ValueError("HorizonParams: the layout's weight rows are not in their order")
        # the blends (1 - a) lo + a hi of w_pos, w_tilt, w_yaw, w_base and w_slosh
        self._lo = np.array([w.position_transport, w.tilt_transport, w.yaw_transport,
                             w.base_transport, w.slosh], float)[:, None]
        self._hi = np.array([w.position_goal, w.tilt_goal, w.yaw_goal, w.base_goal,
                             w.slosh_goal], float)[:, None]
        n_base = Q.n_nu - Q.n_arm
        self._velocity = np.asarray(w.velocity, dtype=float)[:, None]
        self._goal_scale = np.array([w.base_velocity_goal_scale - 1.0] * n_base
                                    + [w.velocity_goal_scale - 1.0] * Q.n_arm)[:, None]
        self._smooth = np.concatenate([np.asarray(w.acceleration, float),
                                       np.asarray(w.jerk, float)])[:, None]
        self._last: tuple | None = None  # (key, weight rows) of the last call

    def __call__(self, p_ref: np.ndarray, yaw_ref: np.ndarray, base_ref: np.ndarray,
                 q_nominal: np.ndarray, phase: np.ndarray, nu_ref: np.ndarray | None = None,
                 arrival: np.ndarray | None = None, hold: float = 0.0) -> np.ndarray:
        """The parameters ``(params.np, N+1)`` (arguments: :func:`horizon_params`'s).

        Raises:
            ValueError: ``phase`` not of N+1 nodes.
        """
        Q = self.params
        a = np.clip(np.asarray(phase, float), 0.0, 1.0)
        if a.shape != (self.n,):
            raise ValueError(f"phase of shape {a.shape}, expected ({self.n},)")
        P = self._template.copy()
        P[Q.ref] = np.asarray(p_ref).T
        P[Q.yaw] = (np.cos(yaw_ref), np.sin(yaw_ref))
        base_ref = np.asarray(base_ref)
        P[Q.base] = (base_ref[:, 0], base_ref[:, 1], np.cos(base_ref[:, 2]),
                     np.sin(base_ref[:, 2]))
        q_nominal = np.asarray(q_nominal, float)
        P[Q.qnom] = q_nominal.T if q_nominal.ndim == 2 else q_nominal[:, None]
        if nu_ref is not None:
            P[Q.nu_ref, :-1] = np.asarray(nu_ref, float)[:-1].T
        b = None if arrival is None else np.clip(np.asarray(arrival, float), 0.0, 1.0)[:-1]
        hold = float(hold)
        key = (a.tobytes(), None if b is None else b.tobytes(), hold)
        if self._last is not None and self._last[0] == key:
            P[self._w_rows] = self._last[1]
        else:
            self._weight_rows(P, a, b, hold)
            self._last = (key, P[self._w_rows].copy())
        return P

    def _weight_rows(self, P: np.ndarray, a: np.ndarray, b: np.ndarray | None,
                     hold: float) -> None:
        """Fill the weight rows of ``P`` for the clipped phase ``a``, the clipped arrival ``b``
        of the stages (or None) and ``hold``: :func:`stage_params`'s blends, stacked (each
        element the same operations as row by row)."""
        w, W, r = self.weights, P[self._w_rows], self._rows
        one_a = 1 - a
        blends = one_a * self._lo + a * self._hi  # pos, tilt, yaw, base, slosh
        W[r.pose] = self._scale * blends[:3]
        W[r.base] = blends[3]
        W[r.posture] = w.posture * one_a
        W[r.vel] = self._velocity * (1.0 + a * self._goal_scale)
        W[r.smooth] = self._smooth * (one_a + a * w.smoothing_goal_scale)
        W[r.vel, -1] = w.terminal_rest
        W[r.acc, -1] = w.terminal_rest
        W[r.slosh] = blends[4]
        W[r.slosh, -1] *= 3.0
        growth = np.ones(self.n - 1)
        if b is not None:
            t = self._t
            growth = 1.0 + w.arrival_velocity_time * b * t
            W[r.pose, :-1] *= (1.0 + w.arrival_pose_time * b * t)[None, :]
        if hold > 0.0:
            growth = np.maximum(growth, 1.0 + min(hold, 1.0) * (w.hold_scale - 1.0))
        W[r.vel, :-1] *= growth[None, :]
        W[:, :-1] *= self._interval_weights


class _WeightRows(NamedTuple):
    """The weight rows ``w_pos`` through ``w_slosh`` as slices of their block."""

    pose: slice  # w_pos, w_tilt, w_yaw
    base: int
    posture: int
    vel: slice
    acc: slice
    smooth: slice  # w_acc and w_jerk
    slosh: int


def hold_factor(arrived: float, errors: Sequence[float], bounds: Sequence[float]) -> float:
    """How far the plan holds the robot still at its goal, in [0, 1]
    (``WeightsConfig.hold_scale``): ``arrived`` (the reference's arrival now, in [0, 1],
    :meth:`controller.nmpc.guidance.Guidance.arrival`) times the least of the closeness of each
    of ``errors`` to its bound in ``bounds`` (both ``(tray origin to goal m, tilt from level
    deg, heading error deg)``): 1 within the bound, falling linearly to 0 at twice it."""
    near = min(min(max(2.0 - e / b, 0.0), 1.0) for e, b in zip(errors, bounds, strict=True))
    return min(max(arrived, 0.0), 1.0) * near


def interval_weights(intervals: np.ndarray) -> np.ndarray:
    """Factors (N,) on the square roots of each stage's weights: ``sqrt(dt_k / mean dt)``, so
    each stage's cost counts for the time it spans (on a uniform grid, all 1)."""
    dts = np.asarray(intervals, float)
    return np.sqrt(dts / dts.mean())


def obstacle_params(obstacles: Sequence[Obstacle], times: np.ndarray,
                    params: ParamLayout = PARAMS, swept: bool = False) -> np.ndarray:
    """The obstacle slots ``(OBSTACLE_STRIDE * params.n_obstacles, len(times))``: each obstacle's
    predicted centre at each time (s; :meth:`Obstacle.position_at` of what the tracker reported)
    and its capsule; empty slots far away. With ``swept``, a ball in flight's slot holds it over
    the whole interval to the next time (:meth:`Obstacle.swept_capsules`). (A controller that
    builds them every tick keeps an :class:`ObstacleParams`.)

    Raises:
        ValueError: more than ``params.n_obstacles`` obstacles.
    """
    return ObstacleParams(params, swept)(obstacles, times)


class ObstacleParams:
    """:func:`obstacle_params` for a caller that builds them every tick: the slot of a static
    obstacle (no velocity: the same at every time) is kept by what it is (shape, size, position),
    so the obstacles a tracker reports anew every tick are laid out once. The same numbers as
    :func:`obstacle_params`, bit for bit.

    Args:
        params: the parameter layout.
        swept: a ball in flight's slot at each time holds it over the interval to the next
            (:meth:`Obstacle.swept_capsules`: what the NMPC plans with, so that a fast ball
            cannot pass between two nodes); else where it is at that time.
    """

    #: static obstacles' slots kept at most (the oldest dropped first)
    MAX_KEPT = 64

    def __init__(self, params: ParamLayout = PARAMS, swept: bool = False) -> None:
        self.params = params
        self.swept = swept
        self._far = np.asarray(params.far_obstacles)[:, None]
        self._static: dict[tuple, np.ndarray] = {}

    def __call__(self, obstacles: Sequence[Obstacle], times: np.ndarray) -> np.ndarray:
        """The obstacle slots at ``times`` (s).

        Raises:
            ValueError: more than ``params.n_obstacles`` obstacles.
        """
        Q = self.params
        if len(obstacles) > Q.n_obstacles:
            raise ValueError(f"at most {Q.n_obstacles} obstacles, got {len(obstacles)}")
        times = np.asarray(times, dtype=float)
        out = np.tile(self._far, (1, times.size))
        for j, ob in enumerate(obstacles):
            k = j * OBSTACLE_STRIDE
            if ob.velocity is None:
                key = (ob.shape, ob.radius, ob.height, ob.size, ob.position, times.size)
                slot = self._static.get(key)
                if slot is None:
                    slot = self._slot(ob, times)
                    if len(self._static) >= self.MAX_KEPT:
                        self._static.pop(next(iter(self._static)))
                    self._static[key] = slot
                out[k:k + OBSTACLE_STRIDE] = slot
            else:
                out[k:k + OBSTACLE_STRIDE] = self._slot(ob, times)
        return out

    def _slot(self, ob: Obstacle, times: np.ndarray) -> np.ndarray:
        """One obstacle's slot ``(OBSTACLE_STRIDE, len(times))``."""
        slot = np.tile(self._far[:OBSTACLE_STRIDE], (1, times.size))
        if self.swept and ob.ballistic:
            centres, capsules = ob.swept_capsules(times)
            slot[:3], slot[3:6] = centres.T, capsules.T
            return slot
        slot[:3] = (ob.positions_at(times) + ob.centre_offset).T
        slot[3:6] = np.asarray(ob.capsule())[:, None]
        return slot
