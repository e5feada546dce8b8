"""The NMPC's fallback: after a failed solve the last plan is followed for a few ticks, then the
safe stop (:class:`controller.nmpc.safe_stop.SafeStop`, jerk-limited braking within every
contact's limits) brakes and holds until the solver works again. A last plan that needed more
slack than ``solver.follow_max_slack`` (it broke its own constraints) is not followed: the safe
stop brakes at once.

A mixin of :class:`controller.nmpc.controller.NmpcController`.
"""

from __future__ import annotations

import numpy as np

from sloshless.controller.interface import Command
from sloshless.controller.nmpc.errors import SolverFailedError
from sloshless.controller.nmpc.stop import no_reversal


class SolverFallback:
    """The fallback to the safe stop of :class:`~controller.nmpc.controller.NmpcController`."""

    def _on_failure(
        self, exc: SolverFailedError, base: np.ndarray, q: np.ndarray, x0: np.ndarray, t0: float
    ) -> Command:
        self._failures += 1
        self._fails_in_row += 1
        msg = f"solver failed ({exc.status}, {exc.iterations} QP iterations, {exc.solve_ms:.1f} ms)"
        if (
            not self._fallback
            and self._w is not None
            and self._fails_in_row < self._follow_ticks
            and self._plan_slack <= self.config.solver.follow_max_slack
        ):
            # follow the last good plan for a moment
            self._w, self._w_times = self._shifted_guess(x0), self.config.node_times_s
            X, U = self.solver.layout.split(self._w)
            self._advance_chain(x0, U[0, self.solver.inputs.jerk], self.config.control_period_s)
            info = {"status": "fallback", "message": msg + ": following the last plan"}
            return self._finish(t0, info, X)
        if self._stop_signs is None:
            self._begin_stop()
        return self._brake(base, q, msg + ": safe stop", t0, x0=x0)

    def _brake(
        self,
        base: np.ndarray | None,
        q: np.ndarray | None,
        message: str,
        t0: float,
        idle: bool = False,
        x0: np.ndarray | None = None,
    ) -> Command:
        tau = self.config.control_period_s
        nu = self._nu if self._nu is not None else np.zeros(self.layout.n_nu)
        if x0 is not None and base is not None and q is not None and not self._stopped():
            out = self._stop_mpc(x0, base, q, message, t0, idle)
            if out is not None:
                return out
        stop = "rest" if self._stopped() else "braking"
        if base is None or q is None:
            base = np.zeros(3) if self._yaw_prev is None else np.array([0, 0, self._yaw_prev])
            q = self._q_prev if self._q_prev is not None else self.q_nominal
        # braking levels the tray: that grows its budget; after a failed solve (not idle) the
        # hold levels it too (a level tray is the rest pose with the most margin, and nothing
        # asked for a minimum-time stop); after an e-stop or a cancel (idle) the landing and
        # the hold level it only where the tilt would not hold at rest (the stop leaves it
        # tilted, and an e-stopped robot should not move on)
        level = (not idle or stop == "braking"
                 or self.safe_stop.needs_leveling(base, q))
        nu_next, acc_next, jerk = self.safe_stop.step(base, q, nu, self._acc, tau, level=level)
        if x0 is not None:
            x_next = np.asarray(self._step_fn(x0, jerk, tau)).reshape(-1)
            self._keep_slosh(x_next)
        if self._stop_signs is not None and stop == "rest":  # landing: never past rest
            nu_next, acc_next = no_reversal(nu_next, acc_next, self._stop_signs)
        self._nu, self._acc = nu_next, acc_next
        if idle:
            self._fallback = False
            status = "idle"
        else:
            self._fallback = True
            status = "fallback"
        info = {"status": status, "message": message, "stop": stop}
        return self._finish(t0, info, None)
