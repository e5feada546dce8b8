"""``NmpcController``: the whole-body NMPC as a :class:`controller.interface.Controller`.

Each :meth:`NmpcController.step` (one control tick, 100 Hz by default) builds the current state
``x0 = [base pose, q, nu, acc, slosh of every liquid]`` from the measurement (pose and joints)
and the command chain it keeps itself (the velocity it commanded, the acceleration of the
jerk-integrated profile and each liquid's water state predicted by its own model), shifts the
previous plan by one tick as the warm start, takes one real-time-iteration SQP step
(:class:`RtiSolver`) and sends the velocity the plan reaches at the end of the tick. When the
solve fails, is non-finite or exceeds the time budget, the previous plan is followed for a few
ticks and then the safe stop (jerk-limited braking within every contact's limits) takes over
until the solver works again; ``info`` says so.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass

import casadi as ca
import numpy as np

from controller.angles import tilt_of, yaw_of
from controller.cup import CupConfig
from controller.interface import Command, ControllerInfo, Goal, GoalTolerance, RobotState
from controller.kinematics import TRAY_FRAME, RobotModel
from controller.kinova_j2n6s300 import ARM_CHAIN, HOME_Q
from controller.nmpc import codegen
from controller.nmpc.arm_turn import turn_postures
from controller.nmpc.config import NmpcConfig
from controller.nmpc.constraints import PathConstraints
from controller.nmpc.costs import P_OBSTACLES, hold_factor, horizon_params, obstacle_params
from controller.nmpc.dynamics import PredictionModel
from controller.nmpc.errors import InfeasibleGoalError, SolverFailedError
from controller.nmpc.guidance import Guidance
from controller.nmpc.safe_stop import SafeStop
from controller.nmpc.solver import NU, RtiSolver
from controller.nmpc.stop import (
    BASE_AXES,
    motion_signs,
    no_reversal,
    stop_bounds,
    stop_node_times,
    stop_params,
)
from controller.obstacles import MAX_OBSTACLES, Obstacle
from controller.payload import Payload, as_payload
from controller.validation import finite_vector

_CONTINUOUS = np.array([j.kind == "continuous" for j in ARM_CHAIN[:6]])


@dataclass
class NmpcInfo(ControllerInfo):
    """:class:`ControllerInfo` plus the NMPC's solve statistics.

    Attributes:
        qp_iterations: interior-point iterations of the last QP.
        qp_status: the QP solver's status of the last tick.
        prepare_ms: building the QP, ms.
        qp_ms: solving the QP, ms.
        max_slack: largest soft-constraint slack in the plan (0: all constraints hold).
        failures: solver failures since the controller was built.
        horizon_steps: N.
        dt_s: shooting interval, s.
        qp_backend: the QP backend (``native-hpipm`` or ``casadi-<plugin>``).
        rti_step: the step length of the last RTI step (1 full, < 1 damped).
        stop: how it is stopping: ``mpc`` (the stopping MPC, :mod:`controller.nmpc.stop`),
            ``braking`` (its fallback, :class:`SafeStop`), ``rest`` (stopped, holding) or ``""``
            (not stopping).
    """

    qp_iterations: int = 0
    qp_status: str = ""
    prepare_ms: float = 0.0
    qp_ms: float = 0.0
    max_slack: float = 0.0
    failures: int = 0
    horizon_steps: int = 0
    dt_s: float = 0.0
    qp_backend: str = ""
    rti_step: float = 1.0
    stop: str = ""


def _worst_case(payload: Payload, fill_m: float) -> Payload:
    """``payload`` with every liquid ``fill_m`` (m) fuller, at most 2 mm below its rim."""
    if fill_m <= 0:
        return payload
    objs = tuple(o.model_copy(update={"fill_height": min(o.fill_height + fill_m,
                                                         o.height_m - 0.002)})
                 if o.liquid else o for o in payload.objects)
    return Payload(objects=objs)


def _unwrap_to(angle: np.ndarray, ref: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Shift the masked angles by multiples of 2 pi to be nearest to ``ref``."""
    out = angle.copy()
    k = np.round((ref - angle) / (2 * np.pi))
    out[mask] = angle[mask] + 2 * np.pi * k[mask]
    return out


class NmpcController:
    """Whole-body NMPC carrying objects standing free on the tray (cups of water, stacks).

    Args:
        robot: the robot's kinematics.
        payload: the objects on the tray as the controller models them (their friction
            coefficients are the contacts': ``Scenario.model_payload()``); a :class:`CupConfig`
            is a one-cup payload at the tray origin.
        config: an :class:`NmpcConfig`, a dict of its fields, or ``None`` for the defaults.

    Raises:
        TypeError: ``payload`` or ``config`` of the wrong type.
        ValueError: an invalid config (the message names the field).
    """

    name = "nmpc"

    def __init__(
        self, robot: RobotModel, payload: Payload | CupConfig,
        config: NmpcConfig | dict | None = None,
    ) -> None:
        if config is None:
            config = NmpcConfig()
        elif isinstance(config, dict):
            config = NmpcConfig.model_validate(config)
        elif not isinstance(config, NmpcConfig):
            raise TypeError(f"config must be an NmpcConfig or a dict, got {type(config).__name__}")
        self.robot = robot
        #: the payload as modelled; :attr:`payload` is what the NMPC plans with (the robust
        #: mode's worst case of it)
        self.model_payload = as_payload(payload)
        self.payload = _worst_case(self.model_payload, config.robust.fill_m)
        self.config = config
        #: when the loop counts a goal reached (set_reach_tolerance; its default until told)
        self._reach_tolerance = GoalTolerance()
        self.N = config.horizon_steps
        self.model = PredictionModel(robot, self.payload, config.substeps)
        self.layout = self.model.layout
        self.path_constraints = PathConstraints(robot, self.payload, config)
        self.solver = RtiSolver(self.model, self.path_constraints, config)
        self.safe_stop = SafeStop(robot, self.payload, config)
        # how many failed ticks in a row follow the last plan before the safe stop brakes
        follow = config.solver.max_consecutive_failures
        self._follow_ticks = follow if follow is not None else max(
            1, int((config.horizon_s - config.dt_s) / config.control_period_s + 1e-9)
        )
        #: the guidance's settings for this payload (GuidanceConfig.liquid_scaling)
        self.guidance_config = config.guidance.for_liquid(self.path_constraints.liquid_bound_ratio)
        #: factor on every contact's friction coefficient (the stage parameter P_MU)
        self.friction_scale = 1.0 - config.robust.friction
        #: each contact's friction coefficient (stage parameters P_FRICTION)
        self.frictions = [c.friction for c in self.payload.contacts()]
        self._step_fn = self.model.step
        if config.solver.codegen:
            self._step_fn, _ = codegen.compile_cached(self.model.step, config.solver.cache_dir)
        self.q_nominal = np.array(HOME_Q, dtype=float)
        gc, lim = self.guidance_config, config.limits
        #: the postures that may turn the tray (controller.nmpc.arm_turn), solved once here
        self.turn_postures = turn_postures(
            robot, self.q_nominal, gc.shoulder_turn, gc.shoulder_rate, gc.arm_turn,
            gc.arm_turn_rate, (lim.workspace_lower, lim.workspace_upper), lim.velocity[2:])
        fk = robot.casadi_world_fk(TRAY_FRAME)
        X = ca.SX.sym("X", self.model.nx, self.N + 1)
        pos = fk.map(self.N + 1)(X[0:3, :], X[3:9, :])[0]
        self._tray_path = ca.Function("nmpc_tray_path", [X], [pos.T])
        if config.solver.codegen:
            self._tray_path, _ = codegen.compile_cached(self._tray_path, config.solver.cache_dir)
        self._goal: Goal | None = None
        self._guidance: Guidance | None = None
        #: the obstacles as last observed (``set_obstacles``)
        self.obstacles: tuple[Obstacle, ...] = ()
        self._info = NmpcInfo(horizon_steps=self.N, dt_s=config.dt_s,
                              qp_backend=self.solver.backend)
        self.reset()

    # ------------------------------------------------------------------ protocol
    @property
    def info(self) -> NmpcInfo:
        """Status of the last step (see :class:`NmpcInfo`)."""
        return self._info

    def reset(self) -> None:
        """Forget the plan and the command chain (the next step starts from the measurement)."""
        self._w: np.ndarray | None = None
        self._w_times: np.ndarray | None = None  # node times (s) of the plan ``_w``
        self._nu: np.ndarray | None = None
        self._acc = np.zeros(8)
        self._slosh = np.zeros(self.layout.slosh_all.stop - self.layout.slosh_all.start)
        self._q_prev: np.ndarray | None = None
        self._yaw_prev: float | None = None
        self._last_base = np.zeros(3)
        self._t_prev: float | None = None
        self._fails_in_row = 0
        self._failures = 0
        self._fallback = False
        #: ticks of the known latency
        self._lat_ticks = int(round(self.config.latency_s / self.config.control_period_s))
        #: the velocities commanded over the last ``latency_s`` and the one before (oldest
        #: first): what the measured velocity is compared with
        self._sent: deque[np.ndarray] = deque(maxlen=self._lat_ticks + 1 if self._lat_ticks
                                              else 0)
        self._t_now = 0.0
        self._stop_signs: np.ndarray | None = None
        self._stop_box: tuple[np.ndarray, np.ndarray] | None = None
        self._stop_acc_limit: np.ndarray | None = None
        self._stop_t0: float | None = None  # when the stop began (its first tick), s

    def set_obstacles(self, obstacles: tuple[Obstacle, ...] | list[Obstacle]) -> None:
        """The obstacles as a tracker sees them now (:meth:`Obstacle.observed`): each is
        predicted over the horizon by :meth:`Obstacle.position_at`. With more than
        :data:`MAX_OBSTACLES`, the nearest to the base are avoided. The base path of the current
        goal is planned around the static ones when the goal is set, and again when a static
        one comes to block it (:meth:`path_blocked`)."""
        obstacles = tuple(obstacles)
        if len(obstacles) > MAX_OBSTACLES:
            base = np.zeros(3) if self._yaw_prev is None else self._last_base
            obstacles = tuple(sorted(
                obstacles, key=lambda o: float(np.hypot(*(o.position_at(0.0)[:2] - base[:2]))))
                [:MAX_OBSTACLES])
        self.obstacles = obstacles

    def path_blocked(self) -> bool:
        """Whether a static obstacle the current goal's base path was not planned round (added
        or moved since) now lies across the rest of it (:meth:`Guidance.blocked`): the loop
        then re-plans the goal (``sims.loop.feed_obstacles`` → :meth:`replan`)."""
        return self._guidance is not None and self._guidance.blocked(self.obstacles)

    def set_goal(self, goal: Goal | None, state: RobotState) -> None:
        """Track ``goal`` from ``state``; ``None`` brakes to a stop and holds.

        Raises:
            InfeasibleGoalError: the goal's position or yaw is not finite (nothing changes).
        """
        if goal is None:  # stop (the stopping MPC) and hold; the plan stays as its warm start
            self._goal, self._guidance = None, None
            self._begin_stop()
            return
        try:
            p = finite_vector(goal.position, 3, "goal.position")
            if not math.isfinite(float(goal.yaw)):
                raise ValueError("goal.yaw must be finite")
            base = finite_vector(state.base_pose, 3, "state.base_pose")
            q = finite_vector(state.q, 6, "state.q")
        except (TypeError, ValueError) as exc:
            raise InfeasibleGoalError(str(exc)) from None
        p_tray, _ = self.robot.frame_pose(base, q, TRAY_FRAME)
        static = [o for o in self.obstacles if not o.moving]
        self._guidance = Guidance(
            self.robot, Goal(tuple(p), float(goal.yaw)), base, p_tray, self.q_nominal,
            self.guidance_config, obstacles=static, obstacle_config=self.config.obstacles,
            base_speed=float(state.base_twist[0]) if np.isfinite(state.base_twist[0]) else 0.0,
            postures=self.turn_postures, q_start=q,
        )
        self._goal = goal  # the current plan stays as the warm start: it is dynamically consistent
        self._end_stop()

    def emergency_stop(self, state: RobotState, nu: np.ndarray | None = None,
                       acc: np.ndarray | None = None,
                       acc_limit: np.ndarray | None = None) -> None:
        """Drop the goal and stop in minimum time within every constraint (the stopping MPC,
        :mod:`controller.nmpc.stop`), then hold; :meth:`step` does it tick by tick.

        Args:
            state: the measured state.
            nu: the velocity last commanded (8; default: this controller's own command chain).
            acc: its rate of change (8, per s; default: the chain's).
            acc_limit: deceleration limits of this stop (8; m/s^2, rad/s^2), inside the
                configured acceleration limits (a deployment's braking limits).
        """
        self._goal, self._guidance = None, None
        if nu is not None:
            self._nu = np.where(np.isfinite(nu), np.asarray(nu, float), 0.0)
            self._acc = np.zeros(8) if acc is None else np.where(
                np.isfinite(acc), np.asarray(acc, float), 0.0)
            lim = np.asarray(self.config.limits.acceleration)
            self._acc = np.clip(self._acc, -lim, lim)
        self._begin_stop(acc_limit)

    def model_state(self, state: RobotState) -> np.ndarray:
        """The prediction model's state now (``model.nx``): the measured pose and joints, the
        command chain's velocity and acceleration and each liquid's predicted water state."""
        nu = self._nu if self._nu is not None else np.zeros(8)
        return np.concatenate([np.asarray(state.base_pose, float), np.asarray(state.q, float),
                               nu, self._acc, self._slosh])

    def _begin_stop(self, acc_limit: np.ndarray | None = None) -> None:
        """Start a stop from the command chain as it is (see :func:`stop_bounds`)."""
        s = self.config.stop
        nu = self._nu if self._nu is not None else np.zeros(8)
        self._stop_signs = motion_signs(nu, s.reverse_tolerance)
        self._stop_acc_limit = None if acc_limit is None else np.asarray(acc_limit, float)
        self._stop_box = stop_bounds(self.solver.x_bounds, self._stop_signs,
                                     s.reverse_tolerance, self._stop_acc_limit)
        self._stop_t0 = None  # the stop's first tick sets it

    def _end_stop(self) -> None:
        self._stop_signs, self._stop_box, self._stop_acc_limit = None, None, None

    def replan(self, goal: Goal, state: RobotState, keep_plan: bool = False) -> None:
        """Re-plan ``goal`` from ``state``: a new placement and guidance from where the robot
        is now. After a stall (:class:`sims.loop.GoalSupervisor`) the plan starts afresh from
        the measurement (the old plan, the local minimum it settled in, is dropped); with
        ``keep_plan`` (a static obstacle came to block the base path, :meth:`path_blocked`,
        while the robot moves) the current plan stays as the warm start, as for a new goal.

        Raises:
            InfeasibleGoalError: as :meth:`set_goal`.
        """
        self.set_goal(goal, state)
        if not keep_plan:
            self._w = None

    def step(self, state: RobotState) -> Command:
        """The command for the next control period. Never raises for a bad solve: falls back."""
        t0 = time.perf_counter()
        tau = self.config.control_period_s
        try:
            base = finite_vector(state.base_pose, 3, "state.base_pose")
            q = finite_vector(state.q, 6, "state.q")
            nu_meas = np.concatenate(
                [finite_vector(state.base_twist, 2, "state.base_twist"),
                 finite_vector(state.dq, 6, "state.dq")]
            )
            t = float(state.t)
            self._t_now = t
        except (TypeError, ValueError) as exc:
            return self._brake(None, None, f"bad state: {exc}", t0)
        base, q = self._unwrap(base, q)
        base, q = self._predict_latency(base, q)
        t += min(self._lat_ticks, len(self._sent)) * tau  # when this tick's command acts
        # the measured velocity is the one commanded latency_s (and a tick) ago
        ref_nu = self._sent[0] if len(self._sent) == self._lat_ticks + 1 else self._nu
        gap = np.inf if self._nu is None else np.max(np.abs(ref_nu - nu_meas))
        if gap > self.config.solver.resync_velocity:
            self._nu, self._acc = nu_meas.copy(), np.zeros(8)
        x0 = np.concatenate([base, q, self._nu, self._acc, self._slosh])
        if self._guidance is None:
            return self._brake(base, q, "no goal: holding", t0, idle=True, x0=x0)
        p_tray, R_tray = self.robot.frame_pose(base, q, TRAY_FRAME)
        self._guidance.advance(t, p_tray)
        P = self._params(t, self._hold(p_tray, R_tray))
        w_guess = self._shifted_guess(x0)
        try:
            w, st = self.solver.solve(w_guess, x0, P)
            elapsed = (time.perf_counter() - t0) * 1e3
            budget = self.config.solver.time_budget_ms
            if budget is not None and elapsed > budget:
                raise SolverFailedError("late", st.qp_iterations, elapsed)
        except SolverFailedError as exc:
            return self._on_failure(exc, base, q, x0, t0)
        self._w, self._w_times = w, self.config.node_times_s
        self._fails_in_row = 0
        self._fallback = False
        self._end_stop()
        X, U = self.solver.layout.split(w)
        jerk = U[0, :8]
        info = self._advance_chain(x0, jerk, tau)
        info.update(
            status="ok",
            message="",
            qp_iterations=st.qp_iterations,
            qp_status=st.status,
            prepare_ms=st.prepare_ms,
            qp_ms=st.qp_ms,
            max_slack=st.max_slack,
            rti_step=st.step,
        )
        return self._finish(t0, info, X)

    # ------------------------------------------------------------------ internals
    def _unwrap(self, base: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ref_q = self._q_prev if self._q_prev is not None else self.q_nominal
        q = _unwrap_to(q, ref_q, _CONTINUOUS)
        if self._yaw_prev is not None:
            base = base.copy()
            base[2] = _unwrap_to(base[2:3], np.array([self._yaw_prev]), np.array([True]))[0]
        self._q_prev, self._yaw_prev = q.copy(), float(base[2])
        self._last_base = base.copy()
        return base, q

    def _predict_latency(self, base: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The measured pose and joints moved on by the commands of the last ``latency_s``:
        where the robot will be when this tick's command acts (unicycle at the midpoint yaw,
        joints linear)."""
        n = min(self._lat_ticks, len(self._sent))
        if n == 0:
            return base, q
        tau = self.config.control_period_s
        base, q = base.copy(), q.copy()
        for nu in list(self._sent)[-n:]:
            mid = base[2] + 0.5 * nu[1] * tau
            base += np.array([nu[0] * math.cos(mid) * tau, nu[0] * math.sin(mid) * tau,
                              nu[1] * tau])
            q += nu[2:] * tau
        return base, q

    def _params(self, t: float, hold: float = 0.0) -> np.ndarray:
        times = self.config.node_times_s
        p, yaw, base, phase = self._guidance.horizon_arrays(times)
        nu_ref = np.zeros((times.size, 8))  # (v, omega, dq): the arm's at rest
        nu_ref[:, :2] = self._guidance.base_velocities(times)
        P = horizon_params(self.config, p, yaw, base, self._guidance.posture(times), phase,
                           self.friction_scale, self.frictions, nu_ref=nu_ref,
                           arrival=self._guidance.arrival(times), hold=hold)
        if self.obstacles:  # stage k constrains the motion one tick into its interval
            P[P_OBSTACLES] = obstacle_params(
                self.obstacles, t + self.config.control_period_s + times)
        return P

    def set_reach_tolerance(self, tolerance: GoalTolerance) -> None:
        """When the loop counts a goal reached (its :class:`sims.loop.ReachCriteria`): the
        hold's bounds are kept within ``weights.hold_tolerance_fraction`` of these
        (:meth:`hold_bounds`), so a tighter tolerance is not held outside."""
        self._reach_tolerance = tolerance

    def hold_bounds(self) -> tuple[float, float, float]:
        """The hold's bounds ``(m, tilt deg, heading deg)``: ``weights.hold_radius_m``,
        ``hold_tilt_deg`` and ``hold_yaw_deg``, each at most ``hold_tolerance_fraction`` of the
        loop's tolerance (:meth:`set_reach_tolerance`; the default 1 cm, 2 deg, 2 deg leaves
        8 mm, 1.5 deg, 1.5 deg as they are)."""
        w, tol = self.config.weights, self._reach_tolerance
        f = w.hold_tolerance_fraction
        return (min(w.hold_radius_m, f * tol.position_m), min(w.hold_tilt_deg, f * tol.level_deg),
                min(w.hold_yaw_deg, f * tol.yaw_deg))

    def _hold(self, p_tray: np.ndarray, R_tray: np.ndarray) -> float:
        """How far the plan holds the robot still at the goal now
        (:func:`controller.nmpc.costs.hold_factor`): the tray at ``p_tray`` (m) and ``R_tray``
        (world; the measured pose predicted over the known latency, as the guidance sees it)."""
        if self.config.weights.hold_scale == 1.0:
            return 0.0
        g = self._guidance
        pos_err, yaw_err = g.goal.errors(p_tray, yaw_of(R_tray))
        return hold_factor(float(g.arrival(np.zeros(1))[0]),
                           (pos_err, math.degrees(tilt_of(R_tray)), yaw_err), self.hold_bounds())

    def _shifted_guess(self, x0: np.ndarray, times: np.ndarray | None = None) -> np.ndarray:
        """The last plan moved on by one control period, on the grid of node ``times`` (s,
        default the transport's; the stop's for a stop): each node and each interval's jerk
        interpolated at its time plus the period, the last ones held; node 0 is ``x0``."""
        layout = self.solver.layout
        if self._w is None:
            X = np.tile(x0, (self.N + 1, 1))
            U = np.zeros((self.N, NU))
            return layout.join(X, U)
        t = self.config.node_times_s if times is None else np.asarray(times, float)
        src = self._w_times if self._w_times is not None else t  # the plan's own grid
        X, U = layout.split(self._w)
        Xs = _interpolate_rows(X, src, t + self.config.control_period_s)
        Us = _interpolate_rows(U, src[:-1], t[:-1] + self.config.control_period_s)
        Xs[0] = x0
        return layout.join(Xs, Us)

    def _advance_chain(self, x0: np.ndarray, jerk: np.ndarray, tau: float) -> dict:
        lim = self.config.limits
        nu = self._nu + self._acc * tau + 0.5 * jerk * tau * tau
        acc = self._acc + jerk * tau
        self._nu = np.clip(nu, -np.asarray(lim.velocity), np.asarray(lim.velocity))
        self._acc = np.clip(acc, -np.asarray(lim.acceleration), np.asarray(lim.acceleration))
        x_next = np.asarray(self._step_fn(x0, jerk, tau)).reshape(-1)
        self._keep_slosh(x_next)
        return {}

    def _keep_slosh(self, x_next: np.ndarray) -> None:
        """Take the predicted water states of ``x_next`` (zero where not finite)."""
        xs = x_next[self.layout.slosh_all]
        self._slosh = xs if np.all(np.isfinite(xs)) else np.zeros_like(xs)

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
        ):
            # follow the last good plan for a moment
            self._w, self._w_times = self._shifted_guess(x0), self.config.node_times_s
            X, U = self.solver.layout.split(self._w)
            self._advance_chain(x0, U[0, :8], self.config.control_period_s)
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
        nu = self._nu if self._nu is not None else np.zeros(8)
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
        nu = self._nu if self._nu is not None else np.zeros(8)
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
                        self.q_nominal, self.friction_scale, self.frictions)
        times = stop_node_times(self.config)
        if self.obstacles:  # the stop keeps its clearance too
            P[P_OBSTACLES] = obstacle_params(
                self.obstacles, self._t_now + self.config.control_period_s + times)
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
        self._advance_chain(x0, U[0, :8], tau)
        self._nu, self._acc = no_reversal(self._nu, self._acc, self._stop_signs)
        if not idle:
            self._fallback = True
        info = {"status": "idle" if idle else "fallback", "message": message, "stop": "mpc",
                "qp_iterations": st.qp_iterations, "qp_status": st.status,
                "prepare_ms": st.prepare_ms, "qp_ms": st.qp_ms, "max_slack": st.max_slack,
                "rti_step": st.step}
        return self._finish(t0, info, X)

    def _finish(self, t0: float, info: dict, X: np.ndarray | None) -> Command:
        nu = self._nu if self._nu is not None else np.zeros(8)
        if not np.all(np.isfinite(nu)):  # never send garbage
            nu = np.zeros(8)
            self._nu, self._acc = nu, np.zeros(8)
        if self._sent.maxlen:
            self._sent.append(np.asarray(nu, float).copy())
        path = np.zeros((0, 3))
        if X is not None:
            path = np.asarray(self._tray_path(X.T)).reshape(-1, 3)
        base_info = {
            "qp_iterations": 0, "qp_status": "", "prepare_ms": 0.0, "qp_ms": 0.0, "max_slack": 0.0,
            "rti_step": 1.0, "stop": "",
        }
        base_info.update({k: v for k, v in info.items() if k not in ("status", "message")})
        self._info = NmpcInfo(
            status=info["status"],
            solve_ms=(time.perf_counter() - t0) * 1e3,
            message=info["message"],
            predicted_tray_path=path,
            failures=self._failures,
            horizon_steps=self.N,
            dt_s=self.config.dt_s,
            qp_backend=self.solver.backend,
            **base_info,
        )
        return Command(float(nu[0]), float(nu[1]), nu[2:].copy())


def _interpolate_rows(A: np.ndarray, t: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rows of ``A`` (one per time of ``t``, increasing) linearly interpolated at the times
    ``s``, held at the ends."""
    k = np.clip(np.searchsorted(t, s, side="right") - 1, 0, len(t) - 1)
    k1 = np.minimum(k + 1, len(t) - 1)
    span = t[k1] - t[k]
    f = np.where(span > 0, (s - t[k]) / np.where(span > 0, span, 1.0), 0.0)
    f = np.clip(f, 0.0, 1.0)[:, None]
    return (1 - f) * A[k] + f * A[k1]
