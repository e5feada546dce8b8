"""The NMPC's stop mode: the e-stop, a cancelled goal and the stop after a failure run the
stopping MPC (:mod:`controller.nmpc.stop`: minimum time within every constraint, never past
rest) until the robot is at rest, then the landing and the hold.

A mixin of :class:`controller.nmpc.controller.NmpcController`.
"""

from __future__ import annotations

import time

import numpy as np

from sloshless.controller.angles import yaw_of
from sloshless.controller.interface import Command, RobotState
from sloshless.controller.kinematics import TRAY_FRAME
from sloshless.controller.nmpc.costs import obstacle_params
from sloshless.controller.nmpc.errors import SolverFailedError
from sloshless.controller.nmpc.stop import (
    BASE_AXES,
    motion_signs,
    no_reversal,
    stop_bounds,
    stop_node_times,
    stop_params,
)


class StopMode:
    """The stop mode of :class:`~controller.nmpc.controller.NmpcController`."""

    def emergency_stop(self, state: RobotState, nu: np.ndarray | None = None,
                       acc: np.ndarray | None = None,
                       acc_limit: np.ndarray | None = None) -> None:
        """Drop the goal and stop in minimum time within every constraint (the stopping MPC,
        :mod:`controller.nmpc.stop`), then hold; :meth:`step` does it tick by tick.

        Args:
            state: the measured state.
            nu: the velocity last commanded (n_nu; default: this controller's own command chain).
            acc: its rate of change (n_nu, per s; default: the chain's).
            acc_limit: deceleration limits of this stop (n_nu; m/s^2, rad/s^2), inside the
                configured acceleration limits (a deployment's braking limits).
        """
        self._goal, self._guidance = None, None
        if nu is not None:
            self._nu = np.where(np.isfinite(nu), np.asarray(nu, float), 0.0)
            self._acc = np.zeros(self.layout.n_nu) if acc is None else np.where(
                np.isfinite(acc), np.asarray(acc, float), 0.0)
            lim = np.asarray(self.config.limits.acceleration)
            self._acc = np.clip(self._acc, -lim, lim)
        self._begin_stop(acc_limit)

    def _begin_stop(self, acc_limit: np.ndarray | None = None) -> None:
        """Start a stop from the command chain as it is (see :func:`stop_bounds`)."""
        s = self.config.stop
        nu = self._nu if self._nu is not None else np.zeros(self.layout.n_nu)
        self._stop_signs = motion_signs(nu, s.reverse_tolerance)
        self._stop_acc_limit = None if acc_limit is None else np.asarray(acc_limit, float)
        self._stop_box = stop_bounds(self.solver.x_bounds, self._stop_signs,
                                     s.reverse_tolerance, self._stop_acc_limit, self.layout)
        self._stop_t0 = None  # the stop's first tick sets it

    def _end_stop(self) -> None:
        self._stop_signs, self._stop_box, self._stop_acc_limit = None, None, None

    def _stopped(self) -> bool:
        """The stopping MPC's part is done (the landing, :class:`SafeStop`, brings what still
        moves to rest), or no stop was planned (nothing to stop): every axis of the command
        chain below ``StopConfig.rest_speed``; or a base that was moving when the stop began
        is below it (the arm's last motion is landed: on low-friction the MPC once kept the
        arm creeping at 0.05-0.09 rad/s for seconds after the base had stopped); or the MPC
        has had ``StopConfig.mpc_time_s``."""
        if self._stop_signs is None:
            return True
        if self._stop_t0 is None:
            self._stop_t0 = self._t_now
        nu = self._nu if self._nu is not None else np.zeros(self.layout.n_nu)
        s = self.config.stop
        slow = np.abs(nu) < s.rest_speed
        base_stopped = bool(np.any(self._stop_signs != 0) and np.all(slow[list(BASE_AXES)]))
        done = (bool(np.all(slow)) or base_stopped
                or self._t_now - self._stop_t0 >= s.mpc_time_s)
        if done:
            self._w = None  # a stop plan is no warm start for what comes next
        return done

    def _stop_mpc(self, x0: np.ndarray, base: np.ndarray, q: np.ndarray, message: str,
                  t0: float, idle: bool) -> Command | None:
        """One tick of the stopping MPC; ``None`` when its solve fails (the caller brakes)."""
        tau = self.config.control_period_s
        p_tray, R = self.robot.frame_pose(base, q, TRAY_FRAME)
        P = stop_params(self.config, p_tray, yaw_of(R), base,
                        self.q_nominal, self.friction_scale, self.frictions,
                        params=self.solver.params)
        times = stop_node_times(self.config)
        if self.obstacles:  # the stop keeps its clearance too
            P[self.solver.params.obstacles] = obstacle_params(
                self.obstacles, self._t_now + self.config.control_period_s + times,
                self.solver.params, swept=True)
        try:
            w, st = self.solver.solve(self._shifted_guess(x0, times), x0, P, self._stop_box)
            elapsed = (time.perf_counter() - t0) * 1e3
            budget = self.config.solver.time_budget_ms
            if budget is not None and elapsed > budget:
                raise SolverFailedError("late", st.qp_iterations, elapsed)
        except (SolverFailedError, ValueError):
            self._w = None
            return None
        self._w, self._w_times = w, times
        X, U = self.solver.layout.split(w)
        self._advance_chain(x0, U[0, self.solver.inputs.jerk], tau)
        self._nu, self._acc = no_reversal(self._nu, self._acc, self._stop_signs)
        if not idle:
            self._fallback = True
        info = {"status": "idle" if idle else "fallback", "message": message, "stop": "mpc",
                "qp_iterations": st.qp_iterations, "qp_status": st.status,
                "prepare_ms": st.prepare_ms, "qp_ms": st.qp_ms, "max_slack": st.max_slack,
                "rti_step": st.step}
        return self._finish(t0, info, X)
