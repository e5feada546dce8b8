"""The NMPC's command chain: what it commanded, where that takes the robot, what it sends.

A mixin of :class:`controller.nmpc.controller.NmpcController`. The chain keeps the velocity the
controller commanded (``_nu``), the rate of the jerk-integrated profile (``_acc``) and each
liquid's water state predicted by its own model (``_slosh``); the measured pose and joints are
unwrapped against the last ones and moved on by the commands of the known latency (``_sent``);
the last plan, shifted by a tick, is the next warm start; :meth:`CommandChain._finish` sends the
command and records the tick's :class:`~controller.nmpc.controller.NmpcInfo`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from sloshless.controller.interface import Command, RobotState
from sloshless.controller.nmpc.info import NmpcInfo


def _unwrap_to(angle: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Shift the masked angles by multiples of 2 pi to be nearest to ``ref``."""
    out = angle.copy()
    k = np.round((ref - angle) / (2 * np.pi))
    out[mask] = angle[mask] + 2 * np.pi * k[mask]
    return out


class CommandChain:
    """The command chain of :class:`~controller.nmpc.controller.NmpcController` (module
    docstring)."""

    def model_state(self, state: RobotState) -> np.ndarray:
        """The prediction model's state now (``model.nx``): the measured pose and joints, the
        command chain's velocity and acceleration and each liquid's predicted water state."""
        nu = self._nu if self._nu is not None else np.zeros(self.layout.n_nu)
        return np.concatenate([np.asarray(state.base_pose, float), np.asarray(state.q, float),
                               nu, self._acc, self._slosh])

    def _unwrap(self, base: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ref_q = self._q_prev if self._q_prev is not None else self.q_nominal
        q = _unwrap_to(q, ref_q, self.robot.continuous_mask)  # continuous joints
        if self._yaw_prev is not None:  # as _unwrap_to, on the one angle
            base = base.copy()
            base[2] = base[2] + 2 * np.pi * np.round((self._yaw_prev - base[2]) / (2 * np.pi))
        self._q_prev, self._yaw_prev = q.copy(), float(base[2])
        self._last_base = base.copy()
        return base, q

    def _predict_latency(self, base: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The measured pose and joints moved on by the commands of the last ``latency_s``:
        where the robot will be when this tick's command acts (the base's pose rate at the
        midpoint yaw, joints linear)."""
        n = min(self._lat_ticks, len(self._sent))
        if n == 0:
            return base, q
        tau = self.config.control_period_s
        base, q = base.copy(), q.copy()
        motion, w = self.layout.base, self.layout.base.yaw_rate
        for nu in list(self._sent)[-n:]:
            mid = base[2] + 0.5 * nu[w] * tau if w is not None else base[2]
            dx, dy, dyaw = motion.pose_rate(mid, nu, math)
            base += np.array([dx * tau, dy * tau, dyaw * tau])
            q += nu[self.layout.n_base:] * tau
        return base, q

    def _shifted_guess(self, x0: np.ndarray, times: np.ndarray | None = None) -> np.ndarray:
        """The last plan moved on by one control period, on the grid of node ``times`` (s,
        default the transport's; the stop's for a stop): each node and each interval's jerk
        interpolated at its time plus the period, the last ones held; node 0 is ``x0``."""
        layout = self.solver.layout
        if self._w is None:
            X = np.tile(x0, (self.N + 1, 1))
            U = np.zeros((self.N, self.solver.inputs.nu))
            return layout.join(X, U)
        t = self._node_times if times is None else np.asarray(times, float)
        src = self._w_times if self._w_times is not None else t  # the plan's own grid
        X, U = layout.split(self._w)
        shift_x, shift_u = self._shifts(src, t)
        Xs = shift_x(X)
        Us = shift_u(U)
        Xs[0] = x0
        return layout.join(Xs, Us)

    def _shifts(self, src: np.ndarray, t: np.ndarray) -> tuple[_RowInterpolation, ...]:
        """The interpolations of :meth:`_shifted_guess` from a plan on the node times ``src``
        to the node times ``t`` (s) one control period on: of the nodes and of the intervals
        (kept per pair of grids: a few)."""
        key = (src.tobytes(), t.tobytes())
        cache = self._shift_cache
        out = cache.get(key)
        if out is None:
            if len(cache) >= 8:
                cache.pop(next(iter(cache)))
            tau = self.config.control_period_s
            out = cache[key] = (_RowInterpolation(src, t + tau),
                                _RowInterpolation(src[:-1], t[:-1] + tau))
        return out

    def _advance_chain(self, x0: np.ndarray, jerk: np.ndarray, tau: float) -> dict:
        #: where this period's chain started (follow_jerk redoes the period from there)
        self._chain_from = (x0, self._nu, self._acc, tau)
        nu = self._nu + self._acc * tau + 0.5 * jerk * tau * tau
        acc = self._acc + jerk * tau
        self._nu = np.clip(nu, -self._nu_max, self._nu_max)
        self._acc = np.clip(acc, -self._acc_max, self._acc_max)
        x_next = self._step_fn(x0, jerk, tau)
        self._keep_slosh(x_next)
        #: the model's state one period on (pose, joints, water: where the next tick starts)
        self._chain_next = x_next
        return {}

    def last_period(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float] | None:
        """The chain over the last step: ``(nu, acc)`` where it started, ``(nu, acc)`` where it
        ends (one per velocity input: m/s, rad/s; m/s^2, rad/s^2) and the period (s); None when
        the last step did not advance the chain (no goal, a brake)."""
        start = self._chain_from
        if start is None:
            return None
        _, nu0, acc0, tau = start
        return nu0.copy(), acc0.copy(), self._nu.copy(), self._acc.copy(), tau

    def follow_jerk(self, jerk: np.ndarray) -> bool:
        """The last period driven by ``jerk`` (one per velocity input, m/s^3, rad/s^3) instead
        of this controller's own: what was sent was another controller's (a DAgger student's,
        :mod:`sims.wholebody_distill`). The chain's velocity, acceleration and predicted water,
        the next tick's start and the command of the known latency continue from what was sent,
        so the next tick answers from the robot's state as it is. False (nothing changed) when
        the last step did not advance the chain (no goal, a brake)."""
        start = self._chain_from
        if start is None:
            return False
        x0, nu, acc, tau = start
        self._nu, self._acc = nu, acc
        self._advance_chain(x0, np.asarray(jerk, float), tau)
        if self._sent:
            self._sent[-1] = self._nu.copy()
        return True

    def _keep_slosh(self, x_next: np.ndarray) -> None:
        """Take the predicted water states of ``x_next`` (zero where not finite)."""
        xs = x_next[self.layout.slosh_all]
        self._slosh = xs if np.all(np.isfinite(xs)) else np.zeros_like(xs)

    def _finish(self, t0: float, info: dict, X: np.ndarray | None) -> Command:
        nu = self._nu if self._nu is not None else np.zeros(self.layout.n_nu)
        if not np.all(np.isfinite(nu)):  # never send garbage
            nu = np.zeros(self.layout.n_nu)
            self._nu, self._acc = nu, np.zeros(self.layout.n_nu)
        if self._sent.maxlen:
            self._sent.append(np.asarray(nu, float).copy())
        path = np.zeros((0, 3)) if X is None else self._tray_path(X)
        extra = {k: v for k, v in info.items() if k not in ("status", "message")}
        self._info = NmpcInfo(  # NmpcInfo's defaults for the statistics a tick did not give
            status=info["status"],
            solve_ms=(time.perf_counter() - t0) * 1e3,
            message=info["message"],
            predicted_tray_path=path,
            failures=self._failures,
            horizon_steps=self.N,
            dt_s=self.config.dt_s,
            qp_backend=self.solver.backend,
            **extra,
        )
        b = self.layout.n_base
        return Command.of_inputs(self.layout.base, nu[:b], nu[b:].copy())


def _interpolate_rows(A: np.ndarray, t: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rows of ``A`` (one per time of ``t``, increasing) linearly interpolated at the times
    ``s``, held at the ends."""
    return _RowInterpolation(t, s)(A)


class _RowInterpolation:
    """The linear interpolation of rows given at the times ``t`` (increasing) at the times
    ``s``, held at the ends (:func:`_interpolate_rows`), its indices and weights computed once
    for any number of arrays of rows."""

    def __init__(self, t: np.ndarray, s: np.ndarray) -> None:
        k = np.clip(np.searchsorted(t, s, side="right") - 1, 0, len(t) - 1)
        k1 = np.minimum(k + 1, len(t) - 1)
        span = t[k1] - t[k]
        f = np.where(span > 0, (s - t[k]) / np.where(span > 0, span, 1.0), 0.0)
        self.f = np.clip(f, 0.0, 1.0)[:, None]
        self.g = 1 - self.f
        self.k, self.k1 = k, k1

    def __call__(self, A: np.ndarray) -> np.ndarray:
        """The rows of ``A`` (one per time of ``t``) at the times ``s``."""
        return self.g * A[self.k] + self.f * A[self.k1]
