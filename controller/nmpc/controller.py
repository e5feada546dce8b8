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

import time
from collections import deque

import casadi as ca
import numpy as np

from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command, Goal, GoalTolerance, RobotState
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.nmpc import codegen
from sloshless.controller.nmpc.arm_turn import turn_postures
from sloshless.controller.nmpc.buffered import BufferedFunction
from sloshless.controller.nmpc.command_chain import CommandChain
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.constraints import PathConstraints
from sloshless.controller.nmpc.costs import HorizonParams, ObstacleParams
from sloshless.controller.nmpc.dynamics import PredictionModel
from sloshless.controller.nmpc.errors import SolverFailedError
from sloshless.controller.nmpc.estop import StopMode
from sloshless.controller.nmpc.fallback import SolverFallback
from sloshless.controller.nmpc.goal_tracking import GoalTracking
from sloshless.controller.nmpc.guidance import GoalPlanner, Guidance
from sloshless.controller.nmpc.hold import GoalHold
from sloshless.controller.nmpc.info import NmpcInfo
from sloshless.controller.nmpc.prepared_tick import PreparedTick
from sloshless.controller.nmpc.safe_stop import SafeStop
from sloshless.controller.nmpc.solver import RtiSolver
from sloshless.controller.obstacles import Obstacle
from sloshless.controller.payload import Payload, as_payload
from sloshless.controller.validation import finite_vector

__all__ = ["NmpcController", "NmpcInfo"]


def _worst_case(payload: Payload, fill_m: float) -> Payload:
    """``payload`` with every liquid ``fill_m`` (m) fuller, at most 2 mm below its rim."""
    if fill_m <= 0:
        return payload
    objs = tuple(o.model_copy(update={"fill_height": min(o.fill_height + fill_m,
                                                         o.height_m - 0.002)})
                 if o.liquid else o for o in payload.objects)
    return Payload(objects=objs)


class NmpcController(CommandChain, GoalTracking, GoalHold, SolverFallback, StopMode,
                     PreparedTick):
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
        config = config.for_robot(robot.description)  # sized for this robot's arm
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
        #: the transport's node times from now (s, 0 first; read-only)
        self._node_times = config.node_times_s
        self._node_times.flags.writeable = False
        #: the transport's stage parameters of a tick (costs.horizon_params, kept set up)
        self._horizon_params = HorizonParams(config, self.friction_scale, self.frictions,
                                             params=self.solver.params)
        #: the obstacle slots of a tick (costs.obstacle_params, the static ones kept)
        self._obstacle_params = ObstacleParams(self.solver.params, swept=True)
        #: the velocity and acceleration limits (n_nu each; m/s, rad/s; m/s^2, rad/s^2)
        self._nu_max = np.asarray(config.limits.velocity, float)
        self._acc_max = np.asarray(config.limits.acceleration, float)
        #: the shifts of a plan from one grid to another (CommandChain._shifts), by the grids
        self._shift_cache: dict = {}
        step_fn = self.model.step
        if config.solver.codegen:
            step_fn, _ = codegen.compile_cached(self.model.step, config.solver.cache_dir)
        #: ``(x, jerk, h) -> x_next``: the model's step (compiled), called through its buffers
        self._step_fn = BufferedFunction(step_fn)
        #: the nominal posture: the robot file's home
        self.q_nominal = np.array(robot.home, dtype=float)
        gc, lim = self.guidance_config, config.limits
        #: the postures that may turn the tray (controller.nmpc.arm_turn), solved once here
        self.turn_postures = turn_postures(
            robot, self.q_nominal, gc.shoulder_turn, gc.shoulder_rate, gc.arm_turn,
            gc.arm_turn_rate, (lim.workspace_lower, lim.workspace_upper),
            lim.velocity[self.layout.n_base:])
        #: plans goals (the guidance: placement, arm turn, base path; ``set_goal``)
        self.planner = GoalPlanner(robot, self.q_nominal, self.guidance_config, config.obstacles,
                                   self.turn_postures, config.limits.manipulability_min)
        fk = robot.casadi_world_fk(TRAY_FRAME)
        X = ca.SX.sym("X", self.model.nx, self.N + 1)
        pos = fk.map(self.N + 1)(X[self.layout.pose, :], X[self.layout.arm, :])[0]
        tray_path = ca.Function("nmpc_tray_path", [X], [pos.T])
        if config.solver.codegen:
            tray_path, _ = codegen.compile_cached(tray_path, config.solver.cache_dir)
        #: the plan's states ``(N+1, nx)`` -> the tray's positions ``(N+1, 3)`` (m, world)
        self._tray_path = BufferedFunction(tray_path)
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
        self._acc = np.zeros(self.layout.n_nu)
        self._slosh = np.zeros(self.layout.slosh_all.stop - self.layout.slosh_all.start)
        self._q_prev: np.ndarray | None = None
        self._yaw_prev: float | None = None
        self._last_base = np.zeros(3)
        self._t_prev: float | None = None
        self._fails_in_row = 0
        self._chain_from = None
        #: the largest slack the last accepted plan needed (SolverConfig.follow_max_slack)
        self._plan_slack = 0.0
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

    def step(self, state: RobotState) -> Command:
        """The command for the next control period. Never raises for a bad solve: falls back."""
        t0 = time.perf_counter()
        tau = self.config.control_period_s
        self._chain_from = None  # set where this tick advances the chain (follow_jerk)
        try:
            base = finite_vector(state.base_pose, 3, "state.base_pose")
            q = finite_vector(state.q, self.layout.n_arm, "state.q")
            nu_meas = np.concatenate(
                [finite_vector(state.base_twist, self.layout.n_base, "state.base_twist"),
                 finite_vector(state.dq, self.layout.n_arm, "state.dq")]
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
        ahead = self._take_ahead(t)
        self._t_next = None
        if gap > self.config.solver.resync_velocity:
            self._nu, self._acc = nu_meas.copy(), np.zeros(self.layout.n_nu)
            ahead = False
        x0 = np.concatenate([base, q, self._nu, self._acc, self._slosh])
        if self._guidance is None:
            return self._brake(base, q, "no goal: holding", t0, idle=True, x0=x0)
        try:
            if ahead:
                w, st = self.solver.feedback(x0)
            else:
                P = self._tick_params(t, x0)
                w, st = self.solver.solve(self._shifted_guess(x0), x0, P)
            elapsed = (time.perf_counter() - t0) * 1e3
            budget = self.config.solver.time_budget_ms
            if budget is not None and elapsed > budget:
                raise SolverFailedError("late", st.qp_iterations, elapsed)
        except SolverFailedError as exc:
            return self._on_failure(exc, base, q, x0, t0)
        self._w, self._w_times = w, self._node_times
        self._plan_slack = st.max_slack
        self._fails_in_row = 0
        self._fallback = False
        self._end_stop()
        X, U = self.solver.layout.split(w)
        jerk = U[0, self.solver.inputs.jerk]
        info = self._advance_chain(x0, jerk, tau)
        self._t_next = t + tau
        info.update(
            status="ok",
            message="",
            qp_iterations=st.qp_iterations,
            qp_status=st.status,
            prepare_ms=st.prepare_ms,
            qp_ms=st.qp_ms,
            max_slack=st.max_slack,
            rti_step=st.step,
            prepared=bool(ahead),
            ahead_ms=self._ahead_ms if ahead else 0.0,
        )
        return self._finish(t0, info, X)
