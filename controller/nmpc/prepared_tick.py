"""The NMPC tick in two phases (:class:`PreparedTick`), as acados' real-time iteration runs it.

With ``solver.rti_phases: split`` the work of a tick that needs no measurement is done after the
command is sent, while the robot moves (:meth:`PreparedTick.prepare`, called by the loop,
:meth:`sims.closed_loop.ClosedLoop.prepare`): the guidance advanced to the next tick with the
tray where the plan puts it, the stage parameters, the shifted plan, and the QP linearised there
(every stage function evaluated). The next tick then only folds the measured state into the
first stage and solves the QP (:meth:`controller.nmpc.solver.RtiSolver.feedback`): the command
goes out a QP after the measurement instead of a whole RTI step after it.

The step is the same Gauss-Newton step of the same QP, linearised at the predicted state instead
of the measured one (first order in their difference: Diehl's RTI with its preparation phase).
Where the prediction was exact the command is the joint tick's, bit for bit. A prepared QP is
used only for the tick it was made for (within half a period) and only while nothing it was made
from changed: the goal and its guidance, the frictions, the obstacles' kinds (a ball thrown, an
obstacle placed or moved), a velocity resynchronisation, a stop or a fallback; otherwise the tick
is the joint one (:attr:`controller.nmpc.info.NmpcInfo.prepared` says which it was).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from sloshless.controller.kinematics import TRAY_FRAME
from sloshless.controller.nmpc.errors import SolverFailedError


@dataclass(frozen=True)
class _Ahead:
    """A QP prepared for the tick at ``t`` (s, when its command acts) from ``key``."""

    t: float
    key: tuple


def obstacle_kinds(obstacles: tuple[Any, ...]) -> tuple:
    """What a prepared QP's obstacle rows depend on beyond each obstacle's own (deterministic)
    motion: which obstacles there are, whether each moves and is ballistic, and where a still
    one stands (m)."""
    return tuple((o.name, o.ballistic, o.velocity is None,
                  tuple(o.position) if o.velocity is None else None) for o in obstacles)


class PreparedTick:
    """Mixin of :class:`controller.nmpc.controller.NmpcController`: the preparation phase."""

    _ahead: _Ahead | None = None
    #: when the next tick's command acts (s): set by a tick that followed the plan, else None
    _t_next: float | None = None
    #: wall-clock ms of the last preparation (0 when none ran)
    _ahead_ms: float = 0.0

    def _ahead_key(self) -> tuple:
        # the guidance itself (compared by identity; held, so that no new one takes its id)
        return (self._guidance, self.friction_scale, tuple(self.frictions),
                obstacle_kinds(self.obstacles), self._reach_tolerance)

    def _predicted_next(self) -> np.ndarray:
        """The state the next tick expects to measure: the model's one period on from this
        tick's, with the command chain's velocity and acceleration (limited as sent)."""
        x = np.array(self._chain_next, dtype=float)
        L = self.layout
        x[L.nu], x[L.acc], x[L.slosh_all] = self._nu, self._acc, self._slosh
        return x

    def _tick_params(self, t: float, x0: np.ndarray) -> np.ndarray:
        """The stage parameters of the tick whose command acts at ``t`` (s) from the state
        ``x0``: the guidance moved on to ``t`` with the tray where ``x0`` puts it, and the hold
        at the goal judged there. Both phases of a tick make them so (the joint tick from the
        measured state, the preparation from the predicted one)."""
        L = self.layout
        p_tray, R_tray = self.robot.frame_pose(x0[L.pose], x0[L.arm], TRAY_FRAME)
        self._guidance.advance(t, p_tray)
        refs = self._guidance.horizon_references(self._node_times)
        return self._params(t, self._hold(p_tray, R_tray, refs.arrival[0]), refs)

    def prepare(self) -> None:
        """Prepare the next tick's QP now (module docstring); a no-op unless the controller
        runs its tick in two phases and the last tick followed the plan. Never raises: a
        preparation that fails leaves the next tick to be the joint one."""
        self._ahead = None
        self._ahead_ms = 0.0
        t = self._t_next
        if self.config.solver.rti_phases != "split" or t is None or self._guidance is None:
            return
        t0 = time.perf_counter()
        x = self._predicted_next()
        P = self._tick_params(t, x)
        try:
            self.solver.prepare(self._shifted_guess(x), P)
        except (SolverFailedError, ValueError):
            return
        self._ahead = _Ahead(t, self._ahead_key())
        self._ahead_ms = (time.perf_counter() - t0) * 1e3

    def _take_ahead(self, t: float) -> bool:
        """Whether this tick (its command acting at ``t``, s) feeds back into a prepared QP;
        a prepared QP is taken once."""
        ahead, self._ahead = self._ahead, None
        return (ahead is not None and self.solver.prepared
                and abs(t - ahead.t) <= 0.5 * self.config.control_period_s
                and ahead.key == self._ahead_key())
