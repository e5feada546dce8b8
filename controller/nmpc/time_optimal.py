"""The time-optimal transport: the reference the NMPC's transport is measured against.

An offline free-final-time optimal control problem through a scenario's goals, solved by IPOPT
with direct multiple shooting (:func:`controller.nmpc.min_time.free_time_transcription`, the
same transcription as the minimum-time stop): the NMPC's own dynamics, contact, water, arm and
obstacle constraints (hard) and box limits, one free-time interval of ``N`` nodes per goal. The
start is fixed (the scenario's start, at rest); each goal ends as the runner counts it reached
(:class:`sims.loop.ReachCriteria`, given here as plain tolerances): the tray origin within
``position_tol_m`` of the goal, its heading within ``yaw_tol_deg``, level within
``level_tol_deg``, every axis at rest (velocity and acceleration zero, so every rate is below any
rest threshold). The base's pose at a goal is free: the optimum picks the placement. The
water's state at a goal is free too, but the slosh bound at that node holds the peak of the
sloshing that follows (the robot then at rest), so it cannot spill afterwards. The objective is
the total time, plus a tiny jerk regulariser. With several goals the whole sequence is one NLP
(the segments linked state to state), so it is the joint optimum, not a greedy chain.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from sloshless.controller.interface import Goal, GoalTolerance
from sloshless.controller.kinematics import TRAY_FRAME
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.constraints import PathConstraints
from sloshless.controller.nmpc.dynamics import PredictionModel
from sloshless.controller.nmpc.layout import STATE, StateLayout
from sloshless.controller.nmpc.min_time import Transcription, free_time_transcription, ipopt_solve


@dataclass(frozen=True)
class Segment:
    """The optimal motion to one goal.

    Attributes:
        X: node states ``(N + 1, nx)`` at ``k T / N`` (world pose, q, nu, acc, slosh).
        U: jerk of each interval ``(N, n_nu)``.
        T: duration, s.
    """

    X: np.ndarray
    U: np.ndarray
    T: float

    @property
    def N(self) -> int:  # noqa: N802 (the horizon is N everywhere)
        """Shooting intervals."""
        return self.U.shape[0]

    @property
    def h(self) -> float:
        """Interval length, s."""
        return self.T / self.N


@dataclass(frozen=True)
class TransportResult:
    """Attributes:
    segments: one per goal.
    success: IPOPT converged.
    status: IPOPT's return status.
    iterations: IPOPT iterations.
    solve_s: wall time of the solve (building the NLP included), s.
    """

    segments: tuple[Segment, ...]
    success: bool
    status: str
    iterations: int
    solve_s: float

    @property
    def time_s(self) -> float:
        """Total time through every goal, s (``nan`` when IPOPT failed)."""
        return sum(s.T for s in self.segments) if self.success else float("nan")


def resample_guess(t: np.ndarray, X: np.ndarray, N: int, jerk: np.ndarray,
                   layout: StateLayout = STATE
                   ) -> tuple[np.ndarray, np.ndarray, float]:
    """A guess of one segment from a sampled trajectory (e.g. the NMPC's own run).

    Args:
        t: sample times from the segment's start, s (increasing).
        X: the states at those times ``(len(t), nx)``.
        N: shooting intervals.
        jerk: the jerk limits (``n_nu``).
        layout: the states' layout (default: the default robot's).

    Returns:
        ``(X (N + 1, nx), U (N, n_nu), T)``: the states at ``N + 1`` even times over ``[0, t[-1]]``
        (linear interpolation), the jerk that takes each node's acceleration to the next one's
        (clipped to the limits), ``T = t[-1]``.
    """
    t = np.asarray(t, float)
    X = np.asarray(X, float)
    T = float(t[-1] - t[0])
    tn = np.linspace(t[0], t[-1], N + 1)
    Xn = np.stack([np.interp(tn, t, X[:, j]) for j in range(X.shape[1])], axis=1)
    U = np.diff(Xn[:, layout.acc], axis=0) / (T / N)
    U = np.clip(U, -np.asarray(jerk), np.asarray(jerk))
    return Xn, U, T


def _reach_rows(fk: ca.Function, x: ca.MX, goal: Goal, tol: GoalTolerance,
                L: StateLayout = STATE) -> tuple[ca.MX, np.ndarray, np.ndarray]:
    """The rows of "the tray at ``goal``, level, at rest" on the state ``x`` (laid out as
    ``L``)."""
    p, R = fk(x[L.pose], x[L.arm])
    g = np.asarray(goal.position, float)
    cg, sg = math.cos(goal.yaw), math.sin(goal.yaw)
    along = R[0, 0] * cg + R[1, 0] * sg  # the tray's x axis, in the goal's heading frame
    across = -R[0, 0] * sg + R[1, 0] * cg
    tan_yaw = math.tan(math.radians(tol.yaw_deg))
    rows = ca.vertcat(
        ca.sumsqr(p - g),                       # <= tol^2
        R[2, 2],                                # >= cos(level tol)
        along,                                  # >= 0 (facing the goal's way)
        across**2 - tan_yaw**2 * along**2,      # <= 0 (heading within the tolerance)
        x[L.nu], x[L.acc],                      # at rest
    )
    lo = np.concatenate([[-np.inf, math.cos(math.radians(tol.level_deg)), 0.0, -np.inf],
                         np.zeros(2 * L.n_nu)])
    hi = np.concatenate([[tol.position_m**2, np.inf, np.inf, 0.0], np.zeros(2 * L.n_nu)])
    return rows, lo, hi


def time_optimal_transport(model: PredictionModel, constraints: PathConstraints,
                           config: NmpcConfig, x0: np.ndarray, goals: Sequence[Goal],
                           guesses: Sequence[tuple[np.ndarray, np.ndarray, float]],
                           N: int = 400, tolerance: GoalTolerance | None = None,
                           obstacles: np.ndarray | None = None, max_iter: int = 1000,
                           exact_hessian: bool = False) -> TransportResult:
    """The least time (s) to take the tray from ``x0`` through ``goals`` (module docstring).

    Args:
        model, constraints, config: the NMPC's.
        x0: the start (``model.nx``), at rest.
        goals: the goals in order.
        guesses: one ``(X (N + 1, nx), U (N, n_nu), T)`` per goal (:func:`resample_guess`).
        N: shooting intervals per goal.
        tolerance: when a goal counts as reached (default :class:`GoalTolerance`).
        obstacles: static obstacle slots (``P_OBSTACLES`` rows, one column), or None.
        max_iter: IPOPT iterations at most.
        exact_hessian: IPOPT with the exact Hessian (default L-BFGS).

    Raises:
        ValueError: no goals, or not one guess per goal of the right shape.
    """
    import time

    t0 = time.perf_counter()
    if not goals:
        raise ValueError("goals: at least one")
    if len(guesses) != len(goals):
        raise ValueError(f"guesses: one per goal ({len(goals)}), got {len(guesses)}")
    tol = tolerance or GoalTolerance()
    fk = model.robot.casadi_world_fk(TRAY_FRAME)
    trs: list[Transcription] = []
    ws, gs, lbg, ubg, lbw, ubw, w0 = [], [], [], [], [], [], []
    f = 0
    for i, (goal, guess) in enumerate(zip(goals, guesses, strict=True)):
        Xg, Ug, Tg = guess
        n_nu = model.layout.n_nu
        if Xg.shape != (N + 1, model.nx) or Ug.shape != (N, n_nu):
            raise ValueError(f"guesses[{i}]: X must be ({N + 1}, {model.nx}) and U ({N}, {n_nu})")
        tr = free_time_transcription(model, constraints, config, N, x0 if i == 0 else None,
                                     obstacles=obstacles, name="optimal", compiled=True)
        trs.append(tr)
        ws.append(tr.w)
        gs.append(tr.g)
        lbg.append(tr.lbg)
        ubg.append(tr.ubg)
        if i > 0:  # this segment starts where the last one ended
            gs.append(tr.X[:, 0] - trs[i - 1].X[:, N])
            lbg.append(np.zeros(model.nx))
            ubg.append(np.zeros(model.nx))
        rows, lo, hi = _reach_rows(fk, tr.X[:, N], goal, tol, model.layout)
        gs.append(rows)
        lbg.append(lo)
        ubg.append(hi)
        lbw.append(tr.lbw)
        ubw.append(tr.ubw)
        Xg = np.array(Xg, float)
        if i == 0:
            Xg[0] = x0
        w0.append(tr.guess(Xg, Ug, Tg))
        f = f + tr.T + 1e-5 * ca.sumsqr(tr.U) / N
    w, st = ipopt_solve("time_optimal_transport", ca.vertcat(*ws), f, ca.vertcat(*gs),
                        (np.concatenate(lbw), np.concatenate(ubw), np.concatenate(lbg),
                         np.concatenate(ubg)), np.concatenate(w0), max_iter=max_iter,
                        exact_hessian=exact_hessian)
    segs, k = [], 0
    for tr in trs:
        n = tr.lbw.size
        X, U, T = tr.split(w[k:k + n])
        segs.append(Segment(X=X, U=U, T=T))
        k += n
    return TransportResult(segments=tuple(segs), success=bool(st.get("success", False)),
                           status=str(st.get("return_status", "")),
                           iterations=int(st.get("iter_count", 0)),
                           solve_s=time.perf_counter() - t0)
