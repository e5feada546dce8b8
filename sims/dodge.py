"""Whether a thrown ball could have been dodged at all: the offline check beside the dodge rate of
``sloshless bench obstacles --warning``.

From the NMPC's model state at the ball's launch, is there a motion of the whole robot, within
its limits and with the NMPC's own constraints hard (every contact's friction cone and tipping,
the water's slosh bound, the workspace box, the singularity measure), that keeps every covering
sphere of the robot and its payload clear of the ball at every node until the ball has passed?
A fixed-time problem on the NMPC's transcription
(:func:`controller.nmpc.min_time.free_time_transcription`, the ball where it is at each node):
the least clearance over the nodes, ``c``, is maximised (the ball's rows ask for at least
``c`` instead of the NMPC's margin), by IPOPT from a braking guess. The problem is always
feasible, so IPOPT answers instead of hunting for infeasibility; a dodge was possible where the
best ``c`` is at least ``margin_m`` (0: not touching). A local optimum: a better dodge IPOPT
did not find may exist, so "impossible" is a lower bound on what could be done. The clearance
is the NMPC's smooth minimum over its spheres (a little below the true one), and the nodes are
at most ``node_s`` apart, so the ball cannot pass a sphere between two of them unseen.

Units: s, m; world frame.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from sloshless.controller.nmpc.constraints import PathConstraints
from sloshless.controller.nmpc.controller import NmpcController
from sloshless.controller.nmpc.costs import obstacle_params
from sloshless.controller.nmpc.min_time import braking_guess, free_time_transcription, ipopt_solve
from sloshless.controller.obstacles import Obstacle

#: How long after its aim time the ball is watched (it has passed the tray by then), s.
AFTER_HIT_S = 0.3
#: Largest time between two nodes, s: a ball at 7 m/s moves 0.14 m, about a covering sphere.
NODE_S = 0.02
#: The clearance sought at most, m (more says nothing more about whether a dodge exists).
CLEARANCE_SOUGHT_M = 0.2


class LaunchState:
    """Loop hook (:func:`sims.runner.run_scenario`'s ``hooks``): the NMPC's model state at the
    first tick at or after ``at_s`` (s; a ball's launch), in :attr:`x0`."""

    def __init__(self, at_s: float) -> None:
        self.at_s = float(at_s)
        self.x0: np.ndarray | None = None

    def __call__(self, obs, controller, twin) -> None:
        if self.x0 is None and obs.t >= self.at_s - 1e-9:
            self.x0 = controller.model_state(twin.state())


@dataclass(frozen=True)
class DodgeCheck:
    """Attributes:
    possible: the best dodge keeps ``margin_m`` (True) or not (False); None: IPOPT did not
        converge (``status``).
    clearance_m: the best dodge's least clearance from the ball over the nodes, m (None: not
        converged).
    status: IPOPT's return status.
    horizon_s: from the launch to the end of the watch, s.
    nodes: shooting intervals.
    solve_s: wall time, s.
    """

    possible: bool | None
    clearance_m: float | None
    status: str
    horizon_s: float
    nodes: int
    solve_s: float


def dodge_possible(ctrl: NmpcController, x0: np.ndarray, ball: Obstacle, t_hit: float,
                   margin_m: float = 0.0, node_s: float = NODE_S,
                   max_iter: int = 500) -> DodgeCheck:
    """Whether the robot, in model state ``x0`` at the ball's launch (``ball.launch_t``), could
    keep clear of ``ball`` until :data:`AFTER_HIT_S` after ``t_hit`` (s) or its landing, the
    earlier (module docstring).

    Args:
        ctrl: the NMPC (its model, payload, configuration and parameter layout).
        x0: its model state at the launch (:meth:`NmpcController.model_state`).
        ball: the thrown ball.
        t_hit: when it reaches the tray, s.
        margin_m: clearance kept from the ball, m (0: not touching).
        node_s: largest time between nodes, s.
        max_iter: IPOPT iterations at most.
    """
    started = time.perf_counter()
    t0 = float(ball.launch_t)
    horizon = max(min(t_hit + AFTER_HIT_S, ball.landing_time()) - t0, 2 * node_s)
    N = max(2, math.ceil(horizon / node_s))
    config = ctrl.config.model_copy(update={"obstacles": ctrl.config.obstacles.model_copy(
        update={"margin_m": margin_m})})
    pc = PathConstraints(ctrl.robot, ctrl.payload, config,
                         params=ctrl.path_constraints.param_layout)
    times = t0 + horizon * np.arange(1, N + 1) / N
    O = obstacle_params([ball], times, pc.param_layout)
    tr = free_time_transcription(ctrl.model, pc, config, N, np.asarray(x0, float), obstacles=O,
                                 t_bounds=(horizon, horizon), name="dodge")
    # the ball's rows (its slot: the first) at every node: at least c / row_scale, not 0
    nx, ng = ctrl.model.nx, pc.ng
    row = pc.layout.obstacles.start
    idx = nx * N + ng * np.arange(N) + row
    scale = config.obstacles.row_scale_m
    c = ca.MX.sym("c")
    lbg, ubg = tr.lbg.copy(), tr.ubg.copy()
    lbg[idx] = -np.inf
    g = ca.vertcat(tr.g, tr.g[idx.tolist()] - c / scale)
    lbg = np.concatenate([lbg, np.zeros(N)])
    ubg = np.concatenate([ubg, np.full(N, np.inf)])
    w = ca.vertcat(tr.w, c)
    jerk = np.asarray(config.limits.jerk, float)
    Xg, Ug = braking_guess(ctrl.model, np.asarray(x0, float), N, horizon, jerk)
    f = -c + 1e-6 * ca.sumsqr(tr.U) / N
    w0 = np.concatenate([tr.guess(Xg, Ug, horizon), [-1.0]])
    sol, st = ipopt_solve("dodge", w, f, g, (np.append(tr.lbw, -2.0),
                                             np.append(tr.ubw, CLEARANCE_SOUGHT_M), lbg, ubg),
                          w0, max_iter=max_iter)
    status = str(st.get("return_status", ""))
    if not st.get("success"):
        return DodgeCheck(None, None, status, horizon, N, time.perf_counter() - started)
    best = float(sol[-1])
    return DodgeCheck(best >= margin_m, best, status, horizon, N, time.perf_counter() - started)
