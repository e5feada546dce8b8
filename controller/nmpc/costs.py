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

import casadi as ca
import numpy as np

from controller.nmpc.config import NmpcConfig, node_times
from controller.nmpc.dynamics import ACC, ARM, N_RIGID, NUV, POSE
from controller.obstacles import MAX_OBSTACLES, Obstacle
from controller.payload import MAX_OBJECTS

P_REF = slice(0, 3)
P_YAW = slice(3, 5)
P_BASE = slice(5, 9)
P_QNOM = slice(9, 15)
P_W_POS, P_W_TILT, P_W_YAW, P_W_BASE, P_W_POSTURE = 15, 16, 17, 18, 19
P_W_VEL = slice(20, 28)
P_W_ACC = slice(28, 36)
P_W_JERK = slice(36, 44)
P_W_SLOSH, P_RHO, P_L2 = 44, 45, 46
P_MU = 47
#: The friction coefficient of each contact (payload order; slots beyond the payload's unused), a
#: parameter so that one compiled function serves every friction (``PUT /api/cup`` with another
#: coefficient, a slippery tray, a friction sweep) without compiling again.
P_FRICTION = slice(48, 48 + MAX_OBJECTS)
#: Obstacle slots (:data:`controller.obstacles.MAX_OBSTACLES`), :data:`OBSTACLE_STRIDE` numbers
#: each: the obstacle's geometric centre at the stage's time (m, world) and its capsule
#: ``(rho, half_height, rounding)`` (:meth:`controller.obstacles.Obstacle.capsule`), so obstacles
#: come, go and move without compiling again. An empty slot holds :data:`FAR_OBSTACLE`.
OBSTACLE_STRIDE = 6
P_OBSTACLES = slice(48 + MAX_OBJECTS, 48 + MAX_OBJECTS + OBSTACLE_STRIDE * MAX_OBSTACLES)
#: The stage's shooting interval, s (``NmpcConfig.intervals_s``; the terminal node's unused), so
#: one compiled function serves a non-uniform grid.
P_DT = P_OBSTACLES.stop
#: The reference of the generalized velocity ``(v, omega, dq)`` the velocity weights pull
#: towards (m/s, rad/s): the guidance path's base speed and yaw rate while transporting (the
#: reference's own velocity, so the base follows it in time rather than lagging and catching
#: up), zero for the arm and at rest.
P_NU_REF = slice(P_DT + 1, P_DT + 9)
#: The exact L1 penalty of the obstacle rows' slack (``P_RHO`` is the other groups').
P_RHO_OBSTACLE = P_NU_REF.stop
NP = P_RHO_OBSTACLE + 1
FAR_OBSTACLE = (1e3, 1e3, -1e3, 0.0, 0.0, 0.0)


def yaw_rotation(c: ca.SX, s: ca.SX) -> ca.SX:
    """Rotation about z from ``(cos, sin)`` of the angle."""
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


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
    slosh_scale: np.ndarray | None = None,
) -> ca.SX:
    """Stacked stage residual ``r_k`` (see the module docstring); ``slosh_scale`` multiplies
    each slosh state (default 1: ``PathConstraints.slosh_weight_scale``, the default cup's
    slosh bound over each liquid's own)."""
    xs = x[N_RIGID:]
    if slosh_scale is not None and xs.shape[0]:
        xs = xs * ca.DM(np.asarray(slosh_scale, float))
    R_ref = yaw_rotation(p[P_YAW][0], p[P_YAW][1])
    E = orientation_error(R_world_tray, R_ref)
    pose = x[POSE]
    base_err = ca.vertcat(
        pose[0] - p[P_BASE][0],
        pose[1] - p[P_BASE][1],
        ca.cos(pose[2]) - p[P_BASE][2],
        ca.sin(pose[2]) - p[P_BASE][3],
    )
    return ca.vertcat(
        p[P_W_POS] * (p_world_tray - p[P_REF]),
        p[P_W_YAW] * E[0:6],
        p[P_W_TILT] * E[6:9],
        p[P_W_BASE] * base_err,
        p[P_W_POSTURE] * (x[ARM] - p[P_QNOM]),
        p[P_W_VEL] * (x[NUV] - p[P_NU_REF]),
        p[P_W_ACC] * x[ACC],
        p[P_W_JERK] * jerk,
        p[P_W_SLOSH] * xs,
        ca.sqrt(p[P_L2]) * slack,
    )


def slack_cost(slack: ca.SX, p: ca.SX) -> ca.SX:
    """The exact L1 penalty ``rho * sum(s)`` of the (non-negative) slacks: ``p[P_RHO]`` on the
    contact, water and arm groups', ``p[P_RHO_OBSTACLE]`` on the obstacle rows'."""
    from controller.nmpc.constraints import SLACK_OBSTACLE  # constraints imports this module

    others = ca.sum1(slack) - slack[SLACK_OBSTACLE]
    return p[P_RHO] * others + p[P_RHO_OBSTACLE] * slack[SLACK_OBSTACLE]


def _velocity_weights(w, a):
    """The velocity weights (8,) or (8, n) at phase ``a`` (scalar or (n,)): ``velocity`` with
    the arm's blended to ``velocity_goal_scale`` times it, the base's to
    ``base_velocity_goal_scale`` times it."""
    a = np.asarray(a, dtype=float)
    arm = 1.0 + a * (w.velocity_goal_scale - 1.0)
    base = 1.0 + a * (w.base_velocity_goal_scale - 1.0)
    v = np.asarray(w.velocity, dtype=float).reshape((8,) + (1,) * a.ndim)
    return v * np.stack([base, base, *([arm] * 6)])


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
) -> np.ndarray:
    """One stage's parameter vector.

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
        nu_ref: reference generalized velocity (8,), m/s and rad/s (default at rest).
    """
    w = config.weights
    a = float(np.clip(phase, 0.0, 1.0))

    def blend(lo: float, hi: float) -> float:
        return (1.0 - a) * lo + a * hi

    scale = w.terminal_scale if terminal else 1.0
    p = np.zeros(NP)
    p[P_REF] = p_ref
    p[P_YAW] = (np.cos(yaw_ref), np.sin(yaw_ref))
    p[P_BASE] = (base_ref[0], base_ref[1], np.cos(base_ref[2]), np.sin(base_ref[2]))
    p[P_QNOM] = q_nominal
    p[P_W_POS] = scale * blend(w.position_transport, w.position_goal)
    p[P_W_TILT] = scale * blend(w.tilt_transport, w.tilt_goal)
    p[P_W_YAW] = scale * blend(w.yaw_transport, w.yaw_goal)
    p[P_W_BASE] = blend(w.base_transport, w.base_goal)
    p[P_W_POSTURE] = w.posture * (1.0 - a)
    if terminal:
        p[P_W_VEL] = w.terminal_rest
        p[P_W_ACC] = w.terminal_rest
    else:
        p[P_W_VEL] = _velocity_weights(w, a)
        p[P_W_ACC] = np.asarray(w.acceleration) * blend(1.0, w.smoothing_goal_scale)
    p[P_W_JERK] = np.asarray(w.jerk) * blend(1.0, w.smoothing_goal_scale)
    p[P_W_SLOSH] = blend(w.slosh, w.slosh_goal) * (3.0 if terminal else 1.0)
    p[P_RHO] = w.slack_l1
    p[P_RHO_OBSTACLE] = w.slack_l1_obstacle
    p[P_L2] = w.slack_l2
    p[P_MU] = friction_scale
    p[P_FRICTION] = _friction_slots(frictions)
    p[P_OBSTACLES] = FAR_OBSTACLE * MAX_OBSTACLES
    p[P_DT] = config.dt_s
    if nu_ref is not None and not terminal:
        p[P_NU_REF] = nu_ref
    return p


def _friction_slots(frictions: Sequence[float]) -> np.ndarray:
    mu = np.zeros(MAX_OBJECTS)
    f = np.asarray(frictions, dtype=float).reshape(-1)
    if f.size > MAX_OBJECTS:
        raise ValueError(f"at most {MAX_OBJECTS} contact friction coefficients, got {f.size}")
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
) -> np.ndarray:
    """Parameters of all N+1 nodes at once, ``(NP, N+1)`` (the last node is terminal).

    Args: as :func:`stage_params`, stacked along the first axis (``p_ref`` (N+1, 3), ``yaw_ref``
    (N+1,), ``base_ref`` (N+1, 3), ``phase`` (N+1,); ``q_nominal`` (6,) or one per node
    (N+1, 6)); ``intervals``: the N shooting intervals, s
    (default ``config.intervals_s``); ``nu_ref``: the reference generalized velocity of each
    node (N+1, 8), m/s and rad/s (default at rest; the terminal node's is rest whatever it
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
    """
    w = config.weights
    n = len(phase)
    a = np.clip(np.asarray(phase, float), 0.0, 1.0)
    P = np.zeros((NP, n))
    P[P_REF] = np.asarray(p_ref).T
    P[P_YAW] = (np.cos(yaw_ref), np.sin(yaw_ref))
    base_ref = np.asarray(base_ref)
    P[P_BASE] = (base_ref[:, 0], base_ref[:, 1], np.cos(base_ref[:, 2]), np.sin(base_ref[:, 2]))
    q_nominal = np.asarray(q_nominal, float)
    P[P_QNOM] = q_nominal.T if q_nominal.ndim == 2 else q_nominal[:, None]
    scale = np.ones(n)
    scale[-1] = w.terminal_scale
    P[P_W_POS] = scale * ((1 - a) * w.position_transport + a * w.position_goal)
    P[P_W_TILT] = scale * ((1 - a) * w.tilt_transport + a * w.tilt_goal)
    P[P_W_YAW] = scale * ((1 - a) * w.yaw_transport + a * w.yaw_goal)
    P[P_W_BASE] = (1 - a) * w.base_transport + a * w.base_goal
    P[P_W_POSTURE] = w.posture * (1 - a)
    P[P_W_VEL] = _velocity_weights(w, a)
    smoothing = (1 - a) + a * w.smoothing_goal_scale
    P[P_W_ACC] = np.asarray(w.acceleration)[:, None] * smoothing
    P[P_W_VEL, -1] = w.terminal_rest
    P[P_W_ACC, -1] = w.terminal_rest
    P[P_W_JERK] = np.asarray(w.jerk)[:, None] * smoothing
    P[P_W_SLOSH] = (1 - a) * w.slosh + a * w.slosh_goal
    P[P_W_SLOSH, -1] *= 3.0
    P[P_RHO] = w.slack_l1
    P[P_RHO_OBSTACLE] = w.slack_l1_obstacle
    P[P_L2] = w.slack_l2
    P[P_MU] = friction_scale
    P[P_FRICTION] = _friction_slots(frictions)[:, None]
    P[P_OBSTACLES] = np.asarray(FAR_OBSTACLE * MAX_OBSTACLES)[:, None]
    dts = config.intervals_s if intervals is None else np.asarray(intervals, float)
    P[P_DT, :-1] = dts
    P[P_DT, -1] = dts[-1]
    if nu_ref is not None:
        P[P_NU_REF, :-1] = np.asarray(nu_ref, float)[:-1].T
    growth = np.ones(n - 1)
    if arrival is not None:
        b = np.clip(np.asarray(arrival, float), 0.0, 1.0)[:-1]
        t = node_times(dts)[:-1]
        growth = 1.0 + w.arrival_velocity_time * b * t
        P[[P_W_POS, P_W_TILT, P_W_YAW], :-1] *= (1.0 + w.arrival_pose_time * b * t)[None, :]
    if hold > 0.0:
        growth = np.maximum(growth, 1.0 + min(hold, 1.0) * (w.hold_scale - 1.0))
    P[P_W_VEL, :-1] *= growth[None, :]
    P[STAGE_WEIGHTS, :-1] *= interval_weights(dts)[None, :]
    return P


def hold_factor(arrived: float, errors: Sequence[float], bounds: Sequence[float]) -> float:
    """How far the plan holds the robot still at its goal, in [0, 1]
    (``WeightsConfig.hold_scale``): ``arrived`` (the reference's arrival now, in [0, 1],
    :meth:`controller.nmpc.guidance.Guidance.arrival`) times the least of the closeness of each
    of ``errors`` to its bound in ``bounds`` (both ``(tray origin to goal m, tilt from level
    deg, heading error deg)``): 1 within the bound, falling linearly to 0 at twice it."""
    near = min(min(max(2.0 - e / b, 0.0), 1.0) for e, b in zip(errors, bounds, strict=True))
    return min(max(arrived, 0.0), 1.0) * near


#: The rows of the stage residual's weights, which :func:`interval_weights` scales.
STAGE_WEIGHTS = np.r_[P_W_POS:P_W_SLOSH + 1]


def interval_weights(intervals: np.ndarray) -> np.ndarray:
    """Factors (N,) on the square roots of each stage's weights: ``sqrt(dt_k / mean dt)``, so
    each stage's cost counts for the time it spans (on a uniform grid, all 1)."""
    dts = np.asarray(intervals, float)
    return np.sqrt(dts / dts.mean())


def obstacle_params(obstacles: Sequence[Obstacle], times: np.ndarray) -> np.ndarray:
    """The obstacle slots ``(OBSTACLE_STRIDE * MAX_OBSTACLES, len(times))``: each obstacle's
    predicted centre at each time (s; :meth:`Obstacle.position_at` of what the tracker reported)
    and its capsule; empty slots far away.

    Raises:
        ValueError: more than :data:`MAX_OBSTACLES` obstacles.
    """
    if len(obstacles) > MAX_OBSTACLES:
        raise ValueError(f"at most {MAX_OBSTACLES} obstacles, got {len(obstacles)}")
    times = np.asarray(times, dtype=float)
    out = np.tile(np.asarray(FAR_OBSTACLE * MAX_OBSTACLES)[:, None], (1, times.size))
    for j, ob in enumerate(obstacles):
        k = j * OBSTACLE_STRIDE
        out[k:k + 3] = (ob.positions_at(times) + ob.centre_offset).T
        out[k + 3:k + 6] = np.asarray(ob.capsule())[:, None]
    return out
