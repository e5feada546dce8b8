"""The native HPIPM backend solves the QP of CasADi's hpipm plugin, and says why when it cannot run.

Both backends are built in one process (the native driver lives in its own link-map namespace).
The QPs are the RTI's own, at the iterates of a few Gauss-Newton steps from a moving start; each
native step is checked in CasADi's QP matrices (``RtiSolver.qp_data`` of the CasADi backend):
feasible, and at least as good as the plugin's step.
"""

from __future__ import annotations

import logging

import casadi as ca
import numpy as np
import pytest

from sloshless.controller.nmpc import codegen, hpipm_native
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.constraints import PathConstraints
from sloshless.controller.nmpc.costs import horizon_params
from sloshless.controller.nmpc.dynamics import initial_state
from sloshless.controller.nmpc.errors import SolverFailedError
from sloshless.controller.nmpc.solver import NU, RtiSolver

pytestmark = pytest.mark.slow


def _native_available() -> str | None:
    try:
        hpipm_native.check_cpu(hpipm_native.find_install())
    except hpipm_native.NativeUnavailableError as exc:
        return str(exc)
    return None


needs_native = pytest.mark.skipif(
    _native_available() is not None, reason=f"native HPIPM unavailable: {_native_available()}"
)

#: Converged QPs, and every step taken in full (the test compares the QP steps themselves).
CONVERGED = {"qp_max_iter": 60, "qp_mu_tol": 1e-10, "full_step_max": 1e6}


def _cfg(**solver) -> NmpcConfig:
    # a non-uniform grid like the default's: each node's interval reaches the C driver in P
    return NmpcConfig(grid=[(2, 0.05), (2, 0.1), (1, 0.2)], solver=solver)


def _problem(robot, cup, cfg, solver, home_q):
    n = solver.N + 1
    x0 = initial_state(np.zeros(3), home_q, nu=np.array([0.4, 0.2, 0.1, 0, 0.2, 0, 0, 0]))
    p_tray, _ = robot.frame_pose([0, 0, 0], home_q)
    P = horizon_params(
        cfg, np.tile(p_tray + [0.25, 0.05, -0.02], (n, 1)), np.full(n, 0.2),
        np.tile([0.1, 0.0, 0.1], (n, 1)), home_q, np.full(n, 0.5), 1.0, [cup.friction],
    )
    # the guess starts elsewhere than the measurement (as a shifted plan does): dx_0 != 0
    guess = x0 + np.linspace(-0.03, 0.03, x0.size)
    w = solver.layout.join(np.tile(guess, (n, 1)), np.zeros((solver.N, NU)))
    return x0, P, w


def _objective_and_violation(casadi_solver: RtiSolver, w, x0, P, dw) -> tuple[float, float]:
    H, g, A, lba, uba, lbx, ubx = casadi_solver.qp_data(
        w, x0, P, casadi_solver.lbw, casadi_solver.ubw
    )
    H, A = np.asarray(ca.DM(H).full()), np.asarray(ca.DM(A).full())
    g, lba, uba, lbx, ubx = (np.asarray(v).ravel() for v in (g, lba, uba, lbx, ubx))
    Ax = A @ dw
    viol = max(np.max(lba - Ax), np.max(Ax - uba), np.max(lbx - dw), np.max(dw - ubx), 0.0)
    return float(0.5 * dw @ H @ dw + g @ dw), float(viol)


@needs_native
def test_native_step_is_the_qp_solution(robot, cup, model, home_q):
    native = RtiSolver(model, PathConstraints(robot, cup, _cfg()), _cfg(**CONVERGED))
    # the reference runs the SX stage functions as they are (the same QP matrices, to rounding):
    # compiled, they are a build of their own (about 40 s on a cold cache) nothing else needs
    plugin = RtiSolver(model, PathConstraints(robot, cup, _cfg()),
                       _cfg(hpipm_backend="casadi", codegen=False, **CONVERGED))
    assert native.backend == "native-hpipm" and native.native is not None
    assert plugin.backend == "casadi-hpipm"
    x0, P, w = _problem(robot, cup, native.config, native, home_q)
    for it in range(4):  # the QPs at the first Gauss-Newton iterates
        w_n, st = native.solve(w, x0, P)
        w_c, _ = plugin.solve(w, x0, P)
        f_n, viol_n = _objective_and_violation(plugin, w, x0, P, w_n - w)
        f_c, viol_c = _objective_and_violation(plugin, w, x0, P, w_c - w)
        assert st.status == "ok" and st.qp_iterations < CONVERGED["qp_max_iter"]
        assert viol_n < 1e-7 and viol_c < 1e-7
        # the same optimum, to the interior-point tolerance (HPIPM stops at ~1e-8 residuals)
        assert f_n <= f_c + 1e-7 + 1e-4 * abs(f_c)
        # the measured state is eliminated exactly, and the first command agrees
        np.testing.assert_allclose(w_n[: len(x0)], x0, atol=1e-12)
        X_n, U_n = native.layout.split(w_n)
        _, U_c = plugin.layout.split(w_c)
        if it == 0:  # later iterates' QPs are flat along some jerks (the objectives agree to
            # 1e-5 while a jerk differs by 0.1 m/s^3), so only the first pins the command
            jerk = native.inputs.jerk
            np.testing.assert_allclose(U_n[0, jerk], U_c[0, jerk],
                                       atol=1e-4 * (1 + np.abs(U_c).max()))
        w = w_n
    assert np.isfinite(X_n).all()


@needs_native
def test_native_nan_fails_cleanly_and_recovers(robot, cup, model, home_q):
    solver = RtiSolver(model, PathConstraints(robot, cup, _cfg()), _cfg())
    x0, P, w = _problem(robot, cup, solver.config, solver, home_q)
    bad = w.copy()
    bad[3 * 29 + 5] = np.nan
    with pytest.raises(SolverFailedError):
        solver.solve(bad, x0, P)
    w_new, st = solver.solve(w, x0, P)  # the workspace is not poisoned
    assert st.status in ("ok", "max_iter") and np.isfinite(w_new).all()


def test_missing_install_is_named_and_auto_falls_back(robot, cup, model, tmp_path, monkeypatch,
                                                     caplog):
    monkeypatch.setenv(hpipm_native.ENV_DIR, str(tmp_path))
    with pytest.raises(hpipm_native.NativeUnavailableError, match=str(tmp_path)):
        RtiSolver(model, PathConstraints(robot, cup, _cfg()), _cfg(hpipm_backend="native"))
    # the fallback's CasADi stage functions stay SX (compiling them is a build of its own, about
    # 40 s on a cold cache, that nothing else needs and this test does not check)
    monkeypatch.setattr(codegen, "compile_cached", lambda fn, *a, **k: (fn, False))
    with caplog.at_level(logging.WARNING, logger="sloshless.controller.nmpc.solver"):
        solver = RtiSolver(model, PathConstraints(robot, cup, _cfg()), _cfg())
    assert solver.backend == "casadi-hpipm" and solver.native is None
    assert "native HPIPM unavailable" in caplog.text and str(tmp_path) in caplog.text


def test_find_install_names_the_missing_file(tmp_path):
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "libhpipm.so").write_bytes(b"")
    with pytest.raises(hpipm_native.NativeUnavailableError, match="libblasfeo.so"):
        hpipm_native.find_install(tmp_path)


def test_cpu_check_names_the_missing_feature(tmp_path):
    install = hpipm_native.HpipmInstall(tmp_path, tmp_path, (), ("NOSUCHFEATURE",))
    with pytest.raises(hpipm_native.NativeUnavailableError, match="lacks NOSUCHFEATURE"):
        hpipm_native.check_cpu(install)


def test_native_needs_codegen(robot, cup, model):
    with pytest.raises(hpipm_native.NativeUnavailableError, match="codegen"):
        RtiSolver(model, PathConstraints(robot, cup, _cfg()),
                  _cfg(hpipm_backend="native", codegen=False))


@needs_native
def test_hpipm_options_reach_the_interior_point_method(robot, cup, model, home_q):
    """``solver.hpipm_options`` are HPIPM's own arguments: another ``mu0`` starts the
    interior-point method elsewhere (another iteration count) and ends at the same step."""
    steps = {}
    for mu0 in (1.0, 1e3):
        cfg = _cfg(**CONVERGED, hpipm_options={"mu0": mu0})
        solver = RtiSolver(model, PathConstraints(robot, cup, cfg), cfg)
        x0, P, w = _problem(robot, cup, cfg, solver, home_q)
        w_new, st = solver.solve(w, x0, P)
        assert st.status == "ok"
        steps[mu0] = (w_new, st.qp_iterations)
    (w_a, it_a), (w_b, it_b) = steps[1.0], steps[1e3]
    assert it_a != it_b
    np.testing.assert_allclose(w_a, w_b, atol=1e-4 * (1 + np.abs(w_a).max()))


def test_unknown_hpipm_option_is_named():
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="unknown HPIPM option 'mu_zero'"):
        _cfg(hpipm_options={"mu_zero": 1.0})
    with pytest.raises(ValueError, match="unknown HPIPM option 'mu_zero'"):
        hpipm_native.NativeRti(None, "", None, "", N=1, nx=1, nu=1, ng=0, n_p=0,
                               x_bounds=(np.zeros(1),) * 2, u_bounds=(np.zeros(1),) * 2,
                               g_bounds=(np.zeros(0),) * 2, options={"mu_zero": 1.0})


@needs_native
def test_redundant_rows_are_masked_and_the_step_is_the_same(robot, cup, model, home_q):
    """With no obstacle in view, every obstacle slot's row is constant and satisfied at every
    node: ``mask_redundant_rows`` leaves them out, and the QP's solution does not move."""
    out = {}
    for mask in (False, True):
        cfg = _cfg(**CONVERGED, mask_redundant_rows=mask)
        solver = RtiSolver(model, PathConstraints(robot, cup, cfg), cfg)
        x0, P, w = _problem(robot, cup, cfg, solver, home_q)
        w_new, st = solver.solve(w, x0, P)
        assert st.status == "ok"
        out[mask] = (w_new, st.masked_rows, solver)
    (w_off, n_off, _), (w_on, n_on, solver) = out[False], out[True]
    assert n_off == 0
    assert n_on >= solver.N * solver.params.n_obstacles  # every slot at every node
    np.testing.assert_allclose(w_on, w_off, atol=1e-5 * (1 + np.abs(w_off).max()))
