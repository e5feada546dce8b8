"""The time-optimal transport reference: converges, holds every constraint at the nodes, is
faster than the NMPC, and its replay on the twin reaches the goal without a spill or a slide."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from sloshless.controller.kinematics import TRAY_FRAME, default_model
from sloshless.controller.nmpc.constraints import N_SLACK, state_bounds
from sloshless.controller.nmpc.dynamics import ACC, ARM, NUV, POSE
from sloshless.controller.nmpc.time_optimal import Segment
from sloshless.controller.replay import TrajectoryReplay
from sloshless.sims import optimal_bench
from sloshless.sims.loop import Scene, build_controller
from sloshless.sims.runner import run_scenario
from sloshless.sims.scenario import load_scenario, scenarios_dir

N = 16


@pytest.fixture(scope="module")
def straight():
    return load_scenario(scenarios_dir() / "straight-2m.yaml")


@pytest.fixture(scope="module")
def reference(straight):
    """The reference of straight-2m with a short horizon, and the segment it found."""
    robot = default_model()
    found: list[Segment] = []
    real = optimal_bench.time_optimal_transport

    def keep(*args, **kwargs):
        out = real(*args, **kwargs)
        found.extend(out.segments)
        return out

    mp = pytest.MonkeyPatch()
    mp.setattr(optimal_bench, "time_optimal_transport", keep)
    try:
        r = optimal_bench.optimal_reference(straight, N, robot=robot)
    finally:
        mp.undo()
    return r, found, robot


@pytest.mark.slow
def test_the_optimum_converges_and_beats_the_nmpc(reference):
    r, segs, _ = reference
    assert r.ipopt_status == "Solve_Succeeded"
    assert len(segs) == 1 and segs[0].N == N
    assert r.nmpc_time_s is not None and r.optimal_time_s is not None
    assert r.optimal_time_s < r.nmpc_time_s
    assert r.ratio == pytest.approx(r.nmpc_time_s / r.optimal_time_s)
    # no faster than the base could cover the distance the arm cannot (at most its reach)
    assert r.optimal_time_s > 1.0


@pytest.mark.slow
def test_the_optimum_holds_every_constraint_at_the_nodes(reference, straight):
    _, (seg,), robot = reference
    ctrl = build_controller("nmpc", robot, Scene.from_scenario(straight))
    model, pc, cfg = ctrl.model, ctrl.path_constraints, ctrl.config
    X, U = seg.X, seg.U
    # the dynamics: every node is the step from the last
    for k in range(seg.N):
        nxt = np.asarray(model.step(X[k], U[k], seg.h)).ravel()
        assert np.allclose(nxt, X[k + 1], atol=1e-5), k
    x = ca.SX.sym("x", model.nx)
    g = ca.Function("g", [x], [pc.expression(x, ca.DM.zeros(N_SLACK),
                                             model.motion(x[ARM], x[NUV], x[ACC]))])
    lo, hi = pc.bounds()
    for k in range(1, seg.N + 1):
        v = np.asarray(g(X[k])).ravel()
        assert np.all(v >= lo - 1e-5) and np.all(v <= hi + 1e-5), k
    xlo, xhi = state_bounds(cfg, model.layout)
    assert np.all(X >= xlo - 1e-6) and np.all(X <= xhi + 1e-6)
    assert np.all(np.abs(U) <= np.asarray(cfg.limits.jerk) + 1e-6)
    # the end: at rest, the tray at the goal inside the runner's tolerances (by the margin), level
    assert np.allclose(X[-1, NUV], 0.0, atol=1e-6) and np.allclose(X[-1, ACC], 0.0, atol=1e-6)
    goal = straight.goals[0]
    p, R = robot.frame_pose(X[-1, POSE], X[-1, ARM], TRAY_FRAME)
    m = optimal_bench.REACH_MARGIN
    assert m < 1.0
    assert np.linalg.norm(p - np.asarray(goal.position)) <= 0.01 * m + 1e-6
    assert math.degrees(math.acos(min(R[2, 2], 1.0))) <= 2.0 * m + 1e-4
    assert abs(math.degrees(math.atan2(R[1, 0], R[0, 0]) - goal.yaw)) <= 2.0 * m + 1e-4


@pytest.mark.slow
def test_the_replay_on_the_twin_reaches_without_spilling(reference):
    r, _, _ = reference
    assert r.replay_reached is True
    assert r.replay_spilled is False and r.replay_fell is False
    assert r.replay_max_slip_m < 0.005
    assert r.replay_time_s < r.nmpc_time_s
    # counted reached at the optimum's end (not after a servo onto the goal's edge): a next
    # segment would start there, on the plan's clock, with the water where the plan has it
    assert r.replay_time_s <= r.optimal_time_s + 0.03


def test_open_loop_replay_without_a_trajectory_is_refused():
    with pytest.raises(ValueError, match="segments"):
        TrajectoryReplay(default_model(), [])


def test_moving_obstacles_are_excluded_with_the_reason():
    sc = load_scenario(scenarios_dir() / "crossing.yaml")
    reason = optimal_bench.excluded_reason(sc)
    assert reason is not None and "walker" in reason
    with pytest.raises(ValueError, match="moving obstacles"):
        optimal_bench.optimal_reference(sc, N)
    assert run_scenario  # the replay goes through the one loop (sims.runner)


@pytest.mark.slow
def test_an_omni_base_has_its_optimum_and_replay(capsys):
    """``bench optimal --robot``: the UR5e on its omnidirectional base; the optimum replayed
    with the omni base's own motion reaches the goal at the optimum's end, without a spill."""
    import json

    from sloshless.app.cli import main
    from sloshless.controller.robot_description import ROBOTS_DIR

    assert main(["bench", "optimal", "--robot", str(ROBOTS_DIR / "ridgeback-ur5e.yaml"),
                 "--scenarios", "straight-2m", "--n", str(N), "--no-progress", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["robot"] == "ridgeback-ur5e"
    (r,) = out["scenarios"]
    assert r["ipopt_status"] == "Solve_Succeeded" and r["optimal_time_s"] < r["nmpc_time_s"]
    assert r["replay_reached"] is True and r["replay_spilled"] is False
    assert r["replay_fell"] is False and r["replay_max_slip_m"] < 0.005
    assert r["replay_time_s"] <= r["optimal_time_s"] + 0.03
