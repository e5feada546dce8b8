"""The NMPC controller in closed loop on a NumPy plant: reaching, constraints, fallback, bad input.

These run the real controller (compiled stage functions, HPIPM RTI) with the default horizon; the
time budget is off (this machine is shared: a late tick is not what these tests are about) except
where a zero budget is the point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sloshless.controller import nonprehensile, slosh
from sloshless.controller.interface import Goal, RobotState
from sloshless.controller.nmpc import InfeasibleGoalError, NmpcController, SolverFailedError
from sloshless.controller.nmpc.constraints import input_bounds, state_bounds
from sloshless.controller.nmpc.dynamics import ACC, ARM, NUV

from .plant import KinematicPlant, run

NO_BUDGET = {"solver": {"time_budget_ms": None}}


@pytest.fixture(scope="module")
def ctrl(robot, cup):
    return NmpcController(robot, cup, NO_BUDGET)


@pytest.fixture()
def fresh(ctrl):
    ctrl.reset()
    ctrl.set_goal(None, None)
    return ctrl


def _goal_ahead(robot, q, dx, dy=0.0, dz=0.0):
    p, _ = robot.frame_pose([0, 0, 0], q)
    return Goal((p[0] + dx, p[1] + dy, p[2] + dz), 0.0)


@pytest.mark.slow
def test_reaches_a_nearby_goal_keeping_the_cup_and_water(fresh, robot, cup, model, home_q):
    plant = KinematicPlant(robot, cup, model, [0, 0, 0], home_q)
    goal = _goal_ahead(robot, home_q, 0.6, 0.1, -0.05)
    fresh.set_goal(goal, plant.state())
    infos = run(fresh, plant, 5.0)
    p, R = plant.tray()
    assert np.linalg.norm(p - goal.position) < 0.01
    assert np.degrees(np.arccos(np.clip(R[2, 2], -1, 1))) < 2.0  # level at the goal
    assert np.max(np.abs(plant.nu)) < 0.02  # at rest
    assert all(i.status == "ok" for i in infos)
    margins = np.array(plant.margins)
    assert margins.min() > 0.0  # no lift, no slip, no tip, all the way
    # the water within the margin the plan keeps (MarginsConfig.spill_margin_min)
    assert plant.water.min_spill_margin > fresh.config.margins.spill_margin_min
    path = infos[-1].predicted_tray_path
    assert path.shape == (fresh.N + 1, 3) and np.all(np.isfinite(path))
    assert infos[10].qp_iterations > 0 and infos[10].solve_ms > 0


def test_plan_respects_the_constraints(fresh, robot, cup, model, home_q):
    """Bounds, path constraints and the model equations hold on the plan the solver returns
    (the first plan from 1 s on whose RTI step was the full one: a damped step,
    ``SolverConfig.damped_step``, closes only that fraction of the shooting gaps, and the time-
    grown arrival weights make the plan's jerk change by more than ``full_step_max`` on many
    ticks near a goal)."""
    plant = KinematicPlant(robot, cup, model, [0, 0, 0], home_q)
    fresh.set_goal(_goal_ahead(robot, home_q, 1.5, 0.3), plant.state())
    infos = run(fresh, plant, 1.0)  # mid-acceleration
    for _ in range(100):
        if infos[-1].rti_step == 1.0:
            break
        infos += run(fresh, plant, plant.dt)
    assert infos[-1].rti_step == 1.0
    X, U = fresh.solver.layout.split(fresh._w)
    xlo, xhi = state_bounds(fresh.config, fresh.layout)
    ulo, uhi = input_bounds(fresh.config)
    tol = 1e-6
    assert np.all(X[1:] >= xlo - tol) and np.all(X[1:] <= xhi + tol)
    assert np.all(U >= ulo - tol) and np.all(U <= uhi + tol)
    assert U[:, 8:].max() < 1e-4  # no soft constraint needed its slack
    params = slosh.SloshParams.from_cup(cup)
    lim = fresh.config.limits
    for k in range(1, fresh.N):
        x = X[k]
        p_b, _, f, w, al = (np.asarray(v) for v in model.motion(x[ARM], x[NUV], x[ACC]))
        r = np.array([0, 0, cup.com_height])
        f_com = f.ravel() + np.cross(al.ravel(), r) + np.cross(w.ravel(), np.cross(w.ravel(), r))
        mu_margin = 0.5 * fresh.config.margins.friction_margin
        m = nonprehensile.contact_margins(f_com, cup, mu_margin=mu_margin)
        assert min(m) > 0
        assert slosh.spill_margin(x[fresh.layout.slosh(0)], params) > 0.3
        p_b = p_b.ravel()
        assert np.all(p_b >= np.array(lim.workspace_lower) - 1e-3)
        assert np.all(p_b <= np.array(lim.workspace_upper) + 1e-3)
        assert robot.manipulability(x[ARM]) > 0.5 * lim.manipulability_min
    # multiple shooting: the gaps are closed to first order after the step
    gaps = [
        np.abs(np.asarray(model.step(X[k], U[k, fresh.solver.inputs.jerk], h)).ravel()
               - X[k + 1]).max()
        for k, h in enumerate(fresh.config.intervals_s)
    ]
    assert max(gaps) < 1e-2


@pytest.mark.slow
def test_solver_failure_mid_run_stops_safely_and_recovers(fresh, robot, cup, model, home_q,
                                                          monkeypatch):
    plant = KinematicPlant(robot, cup, model, [0, 0, 0], home_q)
    goal = _goal_ahead(robot, home_q, 1.2)
    fresh.set_goal(goal, plant.state())
    run(fresh, plant, 1.2)
    speed_before = abs(plant.nu[0])
    assert speed_before > 0.2  # moving when the solver breaks
    real_solve, real_feedback = fresh.solver.solve, fresh.solver.feedback

    def broken(*args, **kwargs):
        raise SolverFailedError("injected", 3, 1.0)

    # the QP fails in a joint tick and in the feedback into a prepared one alike
    monkeypatch.setattr(fresh.solver, "solve", broken)
    monkeypatch.setattr(fresh.solver, "feedback", broken)
    infos = run(fresh, plant, 4.0)
    assert all(i.status == "fallback" for i in infos)
    assert "safe stop" in infos[-1].message and "injected" in infos[-1].message
    assert np.max(np.abs(plant.nu)) < 1e-6  # stopped
    cmds = np.array(plant.commands[-len(infos):])
    jerk = np.abs(np.diff(cmds, n=2, axis=0)) / plant.dt**2
    assert np.all(jerk <= np.asarray(fresh.config.limits.jerk) * 1.01 + 1e-9)
    assert np.array(plant.margins).min() > 0  # the cup stayed put while braking
    assert not plant.water.spilled
    assert infos[-1].failures >= len(infos)
    # the solver works again: the controller resumes and reaches the goal
    monkeypatch.setattr(fresh.solver, "solve", real_solve)
    monkeypatch.setattr(fresh.solver, "feedback", real_feedback)
    infos = run(fresh, plant, 6.0)
    assert infos[-1].status == "ok"
    assert np.linalg.norm(plant.tray()[0] - goal.position) < 0.02


@pytest.mark.slow
def test_zero_time_budget_falls_back(robot, cup, model, home_q):
    c = NmpcController(robot, cup, {"solver": {"time_budget_ms": 0.0}})
    plant = KinematicPlant(robot, cup, model, [0, 0, 0], home_q)
    plant.nu[0] = 0.3  # rolling
    c.set_goal(_goal_ahead(robot, home_q, 1.0), plant.state())
    infos = run(c, plant, 1.5)
    assert all(i.status == "fallback" for i in infos)
    assert "late" in infos[-1].message
    assert np.max(np.abs(plant.nu)) < 1e-6


def test_nan_state_gives_a_finite_braking_command(fresh, home_q):
    bad = RobotState(0.0, np.array([0, np.nan, 0]), np.zeros(2), home_q, np.zeros(6))
    cmd = fresh.step(bad)
    assert cmd.is_finite()
    assert fresh.info.status == "fallback" and "base_pose" in fresh.info.message


def test_bad_goal_is_rejected_and_changes_nothing(fresh, home_q):
    st = RobotState(0.0, np.zeros(3), np.zeros(2), home_q, np.zeros(6))
    with pytest.raises(InfeasibleGoalError, match="goal.position"):
        fresh.set_goal(Goal((1.0, float("inf"), 0.8), 0.0), st)
    with pytest.raises(InfeasibleGoalError, match="goal.yaw"):
        fresh.set_goal(Goal((1.0, 0.0, 0.8), float("nan")), st)
    assert fresh._goal is None
    fresh.step(st)
    assert fresh.info.status == "idle"


def test_bad_config_names_the_field(robot, cup):
    with pytest.raises(ValueError, match="dt_s"):
        NmpcController(robot, cup, {"dt_s": -1.0})
    with pytest.raises(ValueError, match="horizon_s"):
        NmpcController(robot, cup, {"horizon_s": 2.03})
    with pytest.raises(ValueError, match="grid: its intervals sum to"):
        NmpcController(robot, cup, {"grid": [[4, 0.1]], "horizon_s": 2.0})


@pytest.mark.slow
def test_waiter_payload_plans_within_every_contact_and_liquid(ctrl, robot, model, home_q):
    """Four objects (two with water, a stack) in the same process as the one-cup controller
    (each payload its own compiled library): the plan mid-acceleration keeps every contact's
    margins (the espresso on the saucer too) and both liquids' water."""
    from sloshless.controller.payload import Payload

    from .test_payload_layout import WAITER

    waiter = Payload.model_validate(WAITER)
    c = NmpcController(robot, waiter, NO_BUDGET)
    assert c.solver.nx == 33 and c.solver.ng == 21 + 4 + 4  # + the obstacle slots, the arm's
    # clearance from each of the 4 objects
    lq = waiter.liquids()[0].cup
    plant = KinematicPlant(robot, lq, model, [0, 0, 0], home_q)  # integrates the commands
    c.set_goal(_goal_ahead(robot, home_q, 1.2, 0.2), plant.state())
    infos = run(c, plant, 1.0)
    assert all(i.status == "ok" for i in infos)
    assert abs(plant.nu[0]) > 0.1  # under way
    X, U = c.solver.layout.split(c._w)
    assert U[:, 8:].max() < 1e-3
    mu_margin = 0.5 * c.config.margins.friction_margin
    params = [slosh.SloshParams.from_cup(q.cup) for q in waiter.liquids()]
    for k in range(1, c.N):
        x = X[k]
        _, _, f, w, al = (np.asarray(v).ravel() for v in c.model.motion(x[ARM], x[NUV], x[ACC]))
        for contact in waiter.contacts():
            r = np.asarray(contact.com)
            f_com = f + np.cross(al, r) + np.cross(w, np.cross(w, r))
            normal, slip, tips = nonprehensile.support_margins(
                f_com, contact, mu_margin=mu_margin, alpha_tray=al, omega_tray=w)
            assert min(normal, slip, *tips) > 0, (k, contact.name)
        for i, p in enumerate(params):
            assert slosh.spill_margin(x[c.layout.slosh(i)], p) > 0.3
    # the one-cup controller built before still solves with its own functions
    ctrl.reset()
    ctrl.set_goal(None, None)
    st = RobotState(0.0, np.zeros(3), np.zeros(2), home_q, np.zeros(6))
    ctrl.set_goal(_goal_ahead(robot, home_q, 0.3), st)
    ctrl.step(st)
    assert ctrl.info.status == "ok"


def _drive_then_stop(ctrl, robot, cup, model, home_q, stop_mpc: bool):
    plant = KinematicPlant(robot, cup, model, [0, 0, 0], home_q)
    ctrl.set_goal(_goal_ahead(robot, home_q, 1.5), plant.state())
    run(ctrl, plant, 1.0)
    v0 = plant.nu[0]
    p0 = plant.tray()[0].copy()
    if not stop_mpc:  # the fallback alone, for comparison
        ctrl._stop_mpc = lambda *args, **kwargs: None
    try:
        ctrl.emergency_stop(plant.state())
        vs, stops = [], []
        for _ in range(250):
            cmd = ctrl.step(plant.state())
            plant.apply(cmd)
            vs.append(cmd.v)
            stops.append(ctrl.info.stop)
    finally:  # the module's controller, shared (and pickled) by the tests after this one
        ctrl.__dict__.pop("_stop_mpc", None)
    rest = next(k for k, v in enumerate(vs) if abs(v) < 1e-3) * plant.dt
    return v0, rest, float(np.linalg.norm(plant.tray()[0] - p0)), np.array(vs), stops, plant


@pytest.mark.slow
def test_the_stopping_mpc_stops_sooner_than_the_braking_and_never_reverses(
        fresh, robot, cup, model, home_q):
    v0, rest, dist, vs, stops, plant = _drive_then_stop(fresh, robot, cup, model, home_q, True)
    assert v0 > 0.5 and stops[0] == "mpc" and "rest" in stops
    assert np.all(vs >= 0.0)  # never past rest
    assert np.max(np.abs(plant.nu)) < 1e-6  # and then it holds still
    assert not plant.water.spilled
    fresh.reset()
    fresh.set_goal(None, None)
    _, rest_b, dist_b, _, stops_b, _ = _drive_then_stop(fresh, robot, cup, model, home_q, False)
    assert set(stops_b) <= {"braking", "rest"}
    assert rest < rest_b and dist < dist_b


def test_every_goal_s_guidance_turns_the_tray_with_the_controller_s_postures(fresh, robot, cup,
                                                                           model, home_q):
    """The postures that turn the tray are solved once, with the controller's own workspace
    and joint rate limits, and every goal's guidance chooses from them."""
    assert [f.name for f in fresh.turn_postures] == ["shoulder", "arm"]
    plant = KinematicPlant(robot, cup, model, [0, 0, 0], home_q)
    fresh.set_goal(Goal((1.5, 1.0, 0.78), math.pi / 2), plant.state())
    g = fresh._guidance
    assert g.families is fresh.turn_postures
    assert g.postures in fresh.turn_postures and g.arm_yaw != 0.0


def test_the_hold_reads_the_trays_pose_against_the_goal_and_the_loops_tolerance(fresh, robot,
                                                                                 home_q):
    """NmpcController._hold on a direct goal (arrived: the distance phase, 1 within 5 cm): held
    at the goal, not with the tray tilted or turned 3.2 deg (degrees, heading wrapped across
    +-pi), half at 12 mm; a loop that judges at 5 mm (set_reach_tolerance) holds within 4 mm."""
    from scipy.spatial.transform import Rotation

    from sloshless.controller.interface import GoalTolerance

    p, R = robot.frame_pose([0.0, 0.0, math.pi - 0.01], home_q)
    yaw = math.atan2(R[1, 0], R[0, 0])
    goal = Goal(tuple(p), yaw)
    state = RobotState(0.0, np.array([0.0, 0.0, math.pi - 0.01]), np.zeros(2), home_q.copy(),
                       np.zeros(6))
    fresh.set_goal(goal, state)
    fresh._guidance.advance(0.0, p)
    assert fresh.hold_bounds() == pytest.approx((0.008, 1.5, 1.5))
    assert fresh._hold(p, R) == pytest.approx(1.0)
    tilt = Rotation.from_euler("x", 3.2, degrees=True).as_matrix()
    turn = Rotation.from_euler("z", 3.2, degrees=True).as_matrix()
    assert fresh._hold(p, R @ tilt) == 0.0
    assert fresh._hold(p, turn @ R) == 0.0  # the goal's heading is near pi: wrapped
    assert fresh._hold(p + np.array([0.012, 0.0, 0.0]), R) == pytest.approx(0.5)
    fresh.set_reach_tolerance(GoalTolerance(0.005, 2.0, 2.0))
    try:
        assert fresh.hold_bounds() == pytest.approx((0.004, 1.5, 1.5))
        assert fresh._hold(p + np.array([0.006, 0.0, 0.0]), R) == pytest.approx(0.5)
    finally:
        fresh.set_reach_tolerance(GoalTolerance())


def test_a_pickled_controller_commands_exactly_as_the_original(ctrl, robot, cup, model, home_q):
    """The service builds controllers in a worker process and ships them pickled: the copy
    (its SX stage functions left out, the native driver reloaded from the cache) gives the
    original's commands, bit for bit, and still rebuilds the exact NLP when asked."""
    import pickle

    ctrl.reset()
    ctrl.set_goal(None, None)
    data = pickle.dumps(ctrl)
    assert len(data) < 10e6  # without the SX stage functions (tens of MB with them)
    copy = pickle.loads(data)
    assert copy.solver.native is not None and copy.solver.native is not ctrl.solver.native
    goal = _goal_ahead(robot, home_q, 0.8, 0.2)
    commands = []
    for c in (ctrl, copy):
        plant = KinematicPlant(robot, cup, model, [0, 0, 0], home_q)
        c.set_goal(goal, plant.state())
        run(c, plant, 0.5)
        commands.append(np.array(plant.commands))
    np.testing.assert_array_equal(commands[0], commands[1])
    assert copy.solver.terms.name() == ctrl.solver.terms.name()


def test_the_stage_parameters_follow_a_friction_changed_on_the_built_controller(
        fresh, robot, cup, model, home_q):
    """The transport's stage parameters are set up once per controller (costs.HorizonParams);
    a friction factor or coefficient changed on the built controller still reaches them."""
    from sloshless.controller.nmpc.costs import P_FRICTION, P_MU

    plant = KinematicPlant(robot, cup, model, [0, 0, 0], home_q)
    fresh.set_goal(_goal_ahead(robot, home_q, 0.5), plant.state())
    scale, frictions = fresh.friction_scale, list(fresh.frictions)
    try:
        assert np.all(fresh._params(0.0)[P_MU] == scale)
        fresh.friction_scale, fresh.frictions = 0.5, [0.3]
        P = fresh._params(0.0)
        assert np.all(P[P_MU] == 0.5) and np.all(P[P_FRICTION][0] == 0.3)
    finally:
        fresh.friction_scale, fresh.frictions = scale, frictions
    assert np.all(fresh._params(0.0)[P_MU] == scale)


@pytest.mark.slow
def test_a_plan_that_broke_its_constraints_is_not_followed(fresh, robot, cup, model, home_q,
                                                           monkeypatch):
    """A failed tick after a plan whose soft constraints needed more slack than
    ``solver.follow_max_slack`` (a diverged plan) brakes at once instead of following it."""
    import dataclasses

    plant = KinematicPlant(robot, cup, model, [0, 0, 0], home_q)
    fresh.set_goal(_goal_ahead(robot, home_q, 1.2), plant.state())
    run(fresh, plant, 0.8)
    real_solve, real_feedback = fresh.solver.solve, fresh.solver.feedback
    limit = fresh.config.solver.follow_max_slack

    def slack(real):
        def wrapped(*args, **kwargs):
            w, st = real(*args, **kwargs)
            return w, dataclasses.replace(st, max_slack=limit + 1.0)
        return wrapped

    def broken(*args, **kwargs):
        raise SolverFailedError("injected", 3, 1.0)

    monkeypatch.setattr(fresh.solver, "solve", slack(real_solve))
    monkeypatch.setattr(fresh.solver, "feedback", slack(real_feedback))
    run(fresh, plant, 0.05)
    monkeypatch.setattr(fresh.solver, "solve", broken)
    monkeypatch.setattr(fresh.solver, "feedback", broken)
    (info,) = run(fresh, plant, plant.dt)
    assert info.status == "fallback" and "safe stop" in info.message
    # a plan within the bound is followed, as before
    monkeypatch.setattr(fresh.solver, "solve", real_solve)
    monkeypatch.setattr(fresh.solver, "feedback", real_feedback)
    run(fresh, plant, 0.5)
    monkeypatch.setattr(fresh.solver, "solve", broken)
    monkeypatch.setattr(fresh.solver, "feedback", broken)
    (info,) = run(fresh, plant, plant.dt)
    assert info.status == "fallback" and "following the last plan" in info.message
