"""The stopping MPC: a time-optimal, spill-free stop on the NMPC's own RTI machinery.

An emergency stop is an MPC with a stop objective (as in "Emergency Stopping for
Liquid-manipulating Robots", arXiv 2604.16667): the same multiple-shooting OCP, compiled stage
functions and RTI solver as the transport (:class:`controller.nmpc.solver.RtiSolver`), with
only the stage parameters changed (:func:`stop_params`, no second compile):

- the cost is the sum of squared generalized velocities over the horizon, node ``k``'s weight
  grown by ``1 + time_weight t_k`` (``StopConfig.velocity``, ``StopConfig.time_weight``), plus
  the usual acceleration and jerk terms, and rest at the horizon's end. Least when every axis
  brakes as hard as the constraints allow, and motion left late costs more than motion now: a
  surrogate of minimum time (a flat quadratic's pull vanishes with the speed and leaves a slow
  tail);
- every constraint of the transport holds: each contact's friction cone and tipping, the water's
  slosh bound, the joint, velocity, acceleration and jerk limits. The tray's tilt and the water
  are not weighted (``StopConfig.tilt``, ``StopConfig.slosh``: 0), so the plan tilts the tray
  against the deceleration where that lets it brake harder (as a waiter does) and does not
  spend time levelling it or damping the water: it comes to rest as tilted as the constraints
  allow, and the landing levels it only where that tilt would not hold at rest
  (:meth:`controller.nmpc.safe_stop.SafeStop.needs_leveling`);
- no base axis reverses past rest: the velocity box of the base's ``v`` and ``omega`` at every
  node is cut at zero on the side away from the current motion (``StopConfig.reverse_tolerance``
  keeps the QP feasible) and the command itself never crosses zero (:func:`stop_bounds`,
  :func:`no_reversal`).

When the stop's solve fails, :class:`controller.nmpc.safe_stop.SafeStop` (proportional braking
within the contacts' budget) takes over: the fallback.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sloshless.controller.nmpc.config import NmpcConfig, node_times
from sloshless.controller.nmpc.costs import horizon_params
from sloshless.controller.nmpc.layout import PARAMS, STATE, ParamLayout, StateLayout

#: The base's axes (v, omega) in the generalized velocity: never reversed past rest.
BASE_AXES = (0, 1)


def stop_params(
    config: NmpcConfig,
    p_world_tray: np.ndarray,
    yaw: float,
    base_pose: np.ndarray,
    q_nominal: np.ndarray,
    friction_scale: float = 1.0,
    frictions: Sequence[float] = (),
    params: ParamLayout = PARAMS,
) -> np.ndarray:
    """Stage parameters ``(params.np, N+1)`` of the stop objective (see the module docstring).

    Args:
        config: the NMPC configuration (``config.stop`` weights).
        p_world_tray: the tray's position now, m (world; weighted zero).
        yaw: the tray's heading now, rad (weighted zero; the tilt reference is level).
        base_pose: the base pose now (weighted zero).
        q_nominal: the nominal arm posture (weighted zero).
        friction_scale, frictions: as :func:`controller.nmpc.costs.horizon_params`.
        params: the stage parameters' layout (the solver's; default: the default robot's).
    """
    n = config.horizon_steps + 1
    P = horizon_params(config, np.tile(np.asarray(p_world_tray, float), (n, 1)),
                       np.full(n, float(yaw)), np.tile(np.asarray(base_pose, float), (n, 1)),
                       q_nominal, np.zeros(n), friction_scale, frictions,
                       stop_intervals(config), params=params)
    s, Q = config.stop, params
    P[[Q.w_pos, Q.w_yaw, Q.w_base, Q.w_posture]] = 0.0
    P[Q.w_tilt] = s.tilt
    P[Q.w_tilt, -1] = s.tilt_terminal
    t = stop_node_times(config)
    P[Q.w_vel] = np.asarray(s.velocity)[:, None] * (1.0 + s.time_weight * t)[None, :]
    P[Q.w_vel, -1] = s.rest_terminal
    P[Q.w_slosh] = s.slosh
    P[Q.w_acc, -1] = s.rest_terminal
    P[[Q.rho, Q.l2]] *= s.slack_scale
    return P


def stop_intervals(config: NmpcConfig) -> np.ndarray:
    """The stop's N shooting intervals, s: uniform ``stop.dt_s`` on the NMPC's N nodes
    (``bench estop`` measured its weights and interval on it)."""
    return np.full(config.horizon_steps, config.stop.dt_s)


def stop_node_times(config: NmpcConfig) -> np.ndarray:
    """The stop's N+1 node times from now, s (on :func:`stop_intervals`)."""
    return node_times(stop_intervals(config))


def motion_signs(nu: np.ndarray, tol: float) -> np.ndarray:
    """Sign (+1, -1, 0) of each base axis's motion when the stop starts (0: within ``tol``)."""
    nu = np.asarray(nu, float)
    out = np.zeros(len(BASE_AXES))
    for k, i in enumerate(BASE_AXES):
        out[k] = 0.0 if abs(nu[i]) <= tol else np.sign(nu[i])
    return out


def stop_bounds(x_bounds: tuple[np.ndarray, np.ndarray], signs: np.ndarray, tol: float,
                acc_limit: np.ndarray | None = None, layout: StateLayout = STATE
                ) -> tuple[np.ndarray, np.ndarray]:
    """The nodes' state box of a stop: each base axis cut at ``-tol`` (moving forwards), ``+tol``
    (backwards) or both (still); every axis's acceleration within ``acc_limit`` (``n_nu``, where
    given: a deployment's braking limits). ``layout``: the state's (default: the default
    robot's)."""
    lo, hi = x_bounds[0].copy(), x_bounds[1].copy()
    NUV, ACC = layout.nu, layout.acc
    for k, i in enumerate(BASE_AXES):
        j = NUV.start + i
        if signs[k] >= 0:
            lo[j] = -tol
        if signs[k] <= 0:
            hi[j] = tol
    if acc_limit is not None:
        a = np.asarray(acc_limit, float)
        lo[ACC] = np.maximum(lo[ACC], -a)
        hi[ACC] = np.minimum(hi[ACC], a)
    return lo, hi


def no_reversal(nu: np.ndarray, acc: np.ndarray, signs: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """``(nu, acc)`` with every base axis that would cross rest (or leave it, for an axis at
    rest when the stop started) held at rest."""
    nu, acc = np.asarray(nu, float).copy(), np.asarray(acc, float).copy()
    for k, i in enumerate(BASE_AXES):
        if nu[i] * signs[k] < 0.0 or signs[k] == 0.0:
            nu[i], acc[i] = 0.0, 0.0
    return nu, acc
