"""The headless scenario runner: twin state -> controller -> twin, at the control rate.

The loop is :mod:`sims.loop`'s: the controller is built from the scene with
:func:`sims.loop.build_controller` (planning with the scenario's model payload) and every goal is
judged by :class:`sims.loop.GoalSupervisor` (what *reached* means, :class:`ReachCriteria`), as in
the service. When a goal is reached the next one is given; a goal not reached within its
``timeout`` (s from when it was given) is abandoned and the next one given. The run ends when every
goal has been dealt with (after :data:`HOLD_AFTER_S` more of holding still, so that water still
sloshing on arrival is watched too), at the scenario's ``duration``, when an object falls, or when
the base leaves the arena. ``hooks`` are called every tick before the controller steps (the fault
bench injects solver failures through one).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict
from tqdm import tqdm

from sloshless.controller.interface import Controller
from sloshless.controller.kinematics import RobotModel, default_model
from sloshless.sims.closed_loop import ClosedLoop, OneController
from sloshless.sims.goal_queue import GoalQueue, GoalRecord
from sloshless.sims.loop import (
    MPC_CONTROLLERS,
    BrakeLimits,
    ReachCriteria,
    Scene,
    TrayObservation,
    build_controller,
    observe,
)
from sloshless.sims.playback import ScenarioPlay
from sloshless.sims.scenario import Scenario, check_start_clear
from sloshless.sims.telemetry import TwinTelemetry
from sloshless.sims.twin import Twin

HOLD_AFTER_S = 1.0


class LoopHook(Protocol):
    """Called every tick before the loop ticks, with the built controller and the twin.

    A hook may also define ``bind(loop)``, called once with the run's
    :class:`sims.closed_loop.ClosedLoop` (to engage an e-stop, give goals), ``after_step(obs,
    cmd, info)``, called every tick with the command the loop gave and the controller's
    :class:`ControllerInfo`, and ``goal_event(index, goal, status, t, message)``, called when a
    goal is given (``active``) and when it ends (``reached``, ``timeout``, ``failed``,
    ``aborted``); the recorder (:class:`sims.run_recording.RunRecorder`) uses the last three.
    """

    def __call__(self, obs: TrayObservation, controller: Controller, twin: Twin) -> None: ...


def _notify(hooks: Sequence[LoopHook], method: str, *args: Any) -> None:
    for hook in hooks:
        fn = getattr(hook, method, None)
        if fn is not None:
            fn(*args)


class ObjectResult(BaseModel):
    """How one payload object fared over the run.

    Attributes:
        name: the object's name.
        spilled: its water spilled (False for objects without water).
        min_spill_margin: its lowest spill margin (1 for objects without water).
        max_slosh_deg: its largest slosh angle, deg.
        max_slip_m: its largest slide on its support, m.
        max_tilt_deg: its largest tilt on its support, deg.
        fell: it fell over or off.
    """

    model_config = ConfigDict(extra="forbid")

    name: str
    spilled: bool
    min_spill_margin: float
    max_slosh_deg: float
    max_slip_m: float
    max_tilt_deg: float
    fell: bool


class ObstacleResult(BaseModel):
    """How close one obstacle came.

    Attributes:
        name: the obstacle's name.
        min_clearance_m: smallest distance to the robot or the payload, m (<= 0: touched).
        collided: it touched the robot or the payload.
    """

    model_config = ConfigDict(extra="forbid")

    name: str
    min_clearance_m: float
    collided: bool


class GoalResult(BaseModel):
    """How one goal went.

    Attributes:
        index: goal number in the scenario (0-based).
        position: the goal, m (world).
        yaw: the goal's tray yaw, rad.
        reached: reached within its timeout.
        time_s: time from when it was given to reached (or to when it was abandoned), s;
            ``None`` if it was never given (the run stopped before).
        pos_err_m: tray position error then, m.
        yaw_err_deg: tray yaw error then, deg.
        tilt_deg: tray tilt from level then, deg.
        stalls: times it stalled and was re-planned (:class:`sims.loop.GoalSupervisor`).
        message: what the loop said when it finished (why a goal was refused or failed).
    """

    model_config = ConfigDict(extra="forbid")

    index: int
    position: tuple[float, float, float]
    yaw: float
    reached: bool
    time_s: float | None
    pos_err_m: float | None
    yaw_err_deg: float | None
    tilt_deg: float | None = None
    stalls: int = 0
    message: str = ""


class RunResult(BaseModel):
    """Metrics of one scenario run (what ``sloshless sim run --json`` prints).

    Attributes:
        scenario: scenario name.
        controller: controller name.
        goals: one entry per goal.
        all_reached: every goal reached.
        stop_reason: ``goals done``, ``duration``, ``cup fell`` (any object fell) or ``left arena``.
        spilled: water spilled at some point.
        spill_count: separate spills.
        first_spill_t: time of the first spill, s, or ``None``.
        min_spill_margin: smallest ``1 - rise / freeboard`` over every liquid.
        max_slosh_deg: largest slosh angle, deg (any liquid).
        max_wall_rise_m: largest rise of the water at the wall, m (any liquid).
        max_cup_slip_m: largest slip of any object on its support, m.
        max_cup_tilt_deg: largest tilt of any object on its support, deg.
        cup_fell: any object fell over or off.
        objects: per object, in payload order.
        max_ee_speed_mps: largest end-effector speed, m/s.
        max_ee_acc_mps2: largest end-effector acceleration, m/s^2.
        max_tray_speed_mps: largest tray speed, m/s.
        max_tray_acc_mps2: largest tray acceleration, m/s^2.
        max_tray_tilt_deg: largest tray tilt from level, deg.
        sim_time_s: simulated time, s.
        wall_time_s: wall time of the loop, s.
        realtime_factor: ``sim_time_s / wall_time_s``.
        control_steps: control periods simulated.
        solve_ms_p50: median controller time per step, ms.
        solve_ms_p99: 99th percentile of it, ms.
        solve_ms_max: largest, ms.
        stalls: goal stalls detected (and re-planned), over every goal.
        replans: goals re-planned because a static obstacle came to block the base path
            (:func:`sims.loop.feed_obstacles`; obstacles a hook puts in the twin count too).
        controller_fallbacks: steps where the controller reported ``fallback`` or ``failed``.
        is_mpc: whether ``solve_ms_*`` are an optimiser's solve times.
        collisions: contact events between any obstacle and the robot or payload.
        min_clearance_m: smallest distance between robot and payload and any obstacle, m
            (``None`` without obstacles).
        obstacles: per obstacle, in scenario order.
    """

    model_config = ConfigDict(extra="forbid")

    scenario: str
    controller: str
    goals: list[GoalResult]
    all_reached: bool
    stop_reason: str
    spilled: bool
    spill_count: int
    first_spill_t: float | None
    min_spill_margin: float
    max_slosh_deg: float
    max_wall_rise_m: float
    max_cup_slip_m: float
    max_cup_tilt_deg: float
    cup_fell: bool
    objects: list[ObjectResult]
    max_ee_speed_mps: float
    max_ee_acc_mps2: float
    max_tray_speed_mps: float
    max_tray_acc_mps2: float
    max_tray_tilt_deg: float
    sim_time_s: float
    wall_time_s: float
    realtime_factor: float
    control_steps: int
    solve_ms_p50: float
    solve_ms_p99: float
    solve_ms_max: float
    stalls: int = 0
    replans: int = 0
    controller_fallbacks: int
    is_mpc: bool
    collisions: int = 0
    min_clearance_m: float | None = None
    obstacles: list[ObstacleResult] = []


@dataclass
class RunTrace:
    """Time series of a run at the control rate, for plots (world frame, SI units).

    Attributes:
        t: time, s.
        p_tray: tray origin positions (N, 3), m.
        p_base: base positions (N, 2), m.
        tray_speed: m/s.
        tray_acc: m/s^2.
        slosh_deg: deg.
        spill_margin: 1 calm, <= 0 spilled.
        cup_slip: m.
        goals: the goal positions (G, 3), m.
        reached_t: time each reached goal was reached, s.
    """

    t: list[float] = field(default_factory=list)
    p_tray: list[np.ndarray] = field(default_factory=list)
    p_base: list[np.ndarray] = field(default_factory=list)
    tray_speed: list[float] = field(default_factory=list)
    tray_acc: list[float] = field(default_factory=list)
    slosh_deg: list[float] = field(default_factory=list)
    spill_margin: list[float] = field(default_factory=list)
    cup_slip: list[float] = field(default_factory=list)
    goals: list[tuple[float, float, float]] = field(default_factory=list)
    reached_t: list[float] = field(default_factory=list)

    def record(self, tel: TwinTelemetry) -> None:
        """Append one snapshot."""
        self.t.append(tel.t)
        self.p_tray.append(tel.p_world_tray.copy())
        self.p_base.append(np.array([tel.base_x, tel.base_y]))
        self.tray_speed.append(tel.tray_speed_mps)
        self.tray_acc.append(tel.tray_acc_mps2)
        self.slosh_deg.append(tel.slosh_deg)
        self.spill_margin.append(tel.spill_margin)
        self.cup_slip.append(tel.cup_slip_m)


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else 0.0


def run_scenario(scenario: Scenario, controller_name: str | None = None, *,
                 robot: RobotModel | None = None, controller: Controller | None = None,
                 progress: bool = False, trace: RunTrace | None = None,
                 criteria: ReachCriteria | None = None,
                 hooks: Sequence[LoopHook] = (), brake: BrakeLimits | None = None) -> RunResult:
    """Run ``scenario`` closed-loop on the twin, as fast as it computes.

    Args:
        scenario: the scenario.
        controller_name: overrides ``scenario.controller``.
        robot: the robot model (default: the shipped robot).
        controller: an already-built controller to use instead of making one by name.
        progress: show a tqdm progress bar on stderr.
        trace: filled with the run's time series when given.
        criteria: when a goal is reached (default :class:`ReachCriteria`).
        hooks: called every tick before the loop ticks (:class:`LoopHook`).
        brake: the e-stop's braking decelerations (:class:`sims.closed_loop.ClosedLoop`).

    Returns:
        The run's metrics.

    Raises:
        ValueError: an unknown controller name or a bad ``controller_config`` (the message
            starts ``controller 'name':``), or a start the twin refuses, e.g. a payload that does
            not fit on the tray (``scenario 'name':``).
        ImportError: the controller's module is not available.
    """
    robot = robot or default_model()
    try:
        q0 = scenario.robot.q_for(robot.lower, robot.upper, robot.home)
        if scenario.obstacles and robot is not default_model():
            check_start_clear(scenario.obstacles, scenario.robot, scenario.payload, robot)
    except ValueError as exc:
        raise ValueError(f"scenario {scenario.name!r}: robot: {exc}") from None
    name = controller_name or scenario.controller
    scene = Scene.from_scenario(scenario)
    ctrl = controller or build_controller(name, robot, scene)
    goals = scenario.goals
    if trace is not None:
        trace.goals = [g.position for g in goals]
    index: dict[str, int] = {}

    def goal_changed(rec: GoalRecord) -> None:
        i = index.get(rec.id)
        if i is None or rec.status == "pending":
            return
        status = "timeout" if rec.reason == "timeout" else rec.status
        t = rec.started_t if rec.status == "active" else rec.finished_t
        if rec.status == "reached" and trace is not None:
            trace.reached_t.append(t)
        _notify(hooks, "goal_event", i, goals[i], status, t,
                "" if rec.status == "active" else rec.message)

    queue = GoalQueue(history=len(goals), listener=goal_changed)
    play = ScenarioPlay(scenario, name)
    dt = scenario.twin.control_dt
    loop = ClosedLoop(robot, scene, OneController(name, ctrl), queue, criteria=criteria,
                      control_dt=dt, brake=brake)
    _notify(hooks, "bind", loop)
    solve_ms: list[float] = []
    stop_reason = "duration"
    base = scenario.robot.base
    try:
        twin = Twin(robot, scene.payload, scenario.twin, scene.obstacles)
    except ValueError as exc:
        raise ValueError(f"scenario {scenario.name!r}: {exc}") from None
    try:
        try:
            twin.reset((base.x, base.y, base.yaw), q0)
        except ValueError as exc:
            raise ValueError(f"scenario {scenario.name!r}: robot: {exc}") from None
        n_steps = int(math.ceil(scenario.duration / dt - 1e-9))
        ids = [rec.id for rec in play.queue_goals(queue, twin.state().t)]  # in scenario order
        index.update((gid, i) for i, gid in enumerate(ids))
        done_t = None
        bar = tqdm(total=round(scenario.duration, 2), unit="sim s", file=sys.stderr,
                   disable=not progress, leave=False, bar_format="{l_bar}{bar}| {n:.1f}/{total} "
                   "sim s [{elapsed}<{remaining}]")
        wall0 = time.perf_counter()
        steps = 0
        for _ in range(n_steps):
            tel = twin.telemetry()
            state = twin.state()
            obs = observe(robot, state)
            if trace is not None:
                trace.record(tel)
            if done_t is not None and tel.t - done_t >= HOLD_AFTER_S - 1e-9:
                stop_reason = "goals done"
                break
            if any(o.fell for o in tel.objects):
                stop_reason = "cup fell"
                break
            if not scenario.arena.contains(tel.base_x, tel.base_y):
                stop_reason = "left arena"
                break
            for hook in hooks:
                hook(obs, ctrl, twin)
            if twin.obstacles != loop.scene.obstacles:  # a hook put obstacles in or took some
                loop.set_obstacles(twin.obstacles)
            play.before_tick(loop, state.t)
            cmd = loop.tick(state)
            if done_t is None and not queue.has_unfinished() and (
                    not loop.estopped or loop.braked.is_set()):
                done_t = state.t  # every goal dealt with (after an e-stop: once at rest)
            info = loop.info
            _notify(hooks, "after_step", obs, cmd, info)
            solve_ms.append(float(info.solve_ms))
            twin.apply(cmd)
            twin.step()
            loop.prepare()
            steps += 1
            bar.update(dt)
        else:  # ran to the duration: the state after the last step is not recorded yet
            tel = twin.telemetry()
            if trace is not None:
                trace.record(tel)
        wall = time.perf_counter() - wall0
        bar.close()
        obs = observe(robot, twin.state())
        results = [_goal_result(i, g, queue.get(gid), loop, obs)
                   for i, (g, gid) in enumerate(zip(goals, ids, strict=True))]
        m = twin.metrics()
    finally:
        twin.close()
    sim_time = tel.t
    objects = [ObjectResult(name=o.name, spilled=o.spilled, min_spill_margin=o.min_spill_margin,
                            max_slosh_deg=o.max_slosh_deg, max_slip_m=o.max_slip_m,
                            max_tilt_deg=o.max_tilt_deg, fell=o.fell) for o in m.objects]
    return RunResult(
        scenario=scenario.name, controller=name, goals=results,
        all_reached=all(r.reached for r in results), stop_reason=stop_reason,
        spilled=m.spilled, spill_count=m.spill_count, first_spill_t=m.first_spill_t,
        min_spill_margin=m.min_spill_margin, max_slosh_deg=m.max_slosh_deg,
        max_wall_rise_m=m.max_wall_rise_m, max_cup_slip_m=m.max_cup_slip_m,
        max_cup_tilt_deg=m.max_cup_tilt_deg, cup_fell=m.cup_fell, objects=objects,
        max_ee_speed_mps=m.max_ee_speed_mps, max_ee_acc_mps2=m.max_ee_acc_mps2,
        max_tray_speed_mps=m.max_tray_speed_mps, max_tray_acc_mps2=m.max_tray_acc_mps2,
        max_tray_tilt_deg=m.max_tray_tilt_deg, sim_time_s=sim_time, wall_time_s=wall,
        realtime_factor=sim_time / wall if wall > 0 else math.inf, control_steps=steps,
        solve_ms_p50=_percentile(solve_ms, 50), solve_ms_p99=_percentile(solve_ms, 99),
        solve_ms_max=max(solve_ms, default=0.0), stalls=loop.stalls, replans=loop.replans,
        controller_fallbacks=loop.fallbacks,
        is_mpc=name in MPC_CONTROLLERS, collisions=m.collisions,
        min_clearance_m=m.min_clearance_m,
        obstacles=[ObstacleResult(name=o.name, min_clearance_m=o.min_clearance_m,
                                  collided=o.collided) for o in m.obstacles],
    )


def _goal_result(index: int, spec, rec: GoalRecord, loop: ClosedLoop,
                 obs: TrayObservation) -> GoalResult:
    """How goal ``index`` went: its last check (the verdict's, or where the run left it)."""
    check = loop.checks.get(rec.id)
    if rec.status == "active":  # the run ended on it: judged where the robot is now
        check = loop.supervisor.check(obs)
    if check is None:  # never given (or refused before its first check)
        return GoalResult(index=index, position=spec.position, yaw=spec.yaw, reached=False,
                          time_s=None, pos_err_m=None, yaw_err_deg=None, tilt_deg=None,
                          message=rec.message)
    return GoalResult(index=index, position=spec.position, yaw=spec.yaw,
                      reached=rec.status == "reached", time_s=check.elapsed_s,
                      pos_err_m=check.pos_err_m, yaw_err_deg=check.yaw_err_deg,
                      tilt_deg=check.tilt_deg, stalls=check.stalls, message=rec.message)


def result_json(result: RunResult, **dump: Any) -> str:
    """The result as strict JSON (non-finite numbers, e.g. an infinite wall rise once the
    surface has passed vertical, as ``null``)."""
    return result.model_dump_json(**dump)
