"""The multiple-shooting NLP of the NMPC and its real-time iteration (RTI) solver.

Decision vector ``w = [x_0, u_0, x_1, u_1, ..., x_N]`` (:class:`controller.nmpc.layout.
OcpLayout`) with ``x_k`` the state (``nx``, from the robot and payload: :class:`controller.nmpc.
layout.StateLayout`) and ``u_k`` the jerk plus the soft-constraint slacks (:class:`controller.
nmpc.layout.InputLayout`); ``ng`` path-constraint rows per stage (:class:`controller.nmpc.layout.
ConstraintLayout`). Each control tick takes ONE Gauss-Newton
SQP step from the shifted previous solution (Diehl's real-time iteration): the QP

    min  1/2 dw^T H dw + g^T dw
    s.t. x_{k+1} + dx_{k+1} = F(x_k, u_k) + A_k dx_k + B_k du_k      (gaps closed to first order)
         lg - g(z_k) <= C_k dx_k + D_k du_k <= ug - g(z_k)           (path constraints)
         lbw - w <= dw <= ubw - w,  dx_0 = x0 - x_0                   (boxes; the measured state)

with ``H = blockdiag(J_k^T J_k)`` (Gauss-Newton, ``J_k`` the residual Jacobian of stage k) is
solved by HPIPM's Riccati-based interior point method. Two backends build and solve it:

- ``native-hpipm`` (default where installed, :mod:`controller.nmpc.hpipm_native`): a C driver
  evaluates the compiled stage functions node by node and loads HPIPM's OCP QP directly (the
  measured state eliminated, infinite bound sides masked, the workspace kept), on an AVX2 build of
  HPIPM/BLASFEO; no sparse matrix is ever formed.
- ``casadi-hpipm``: the QP is assembled as sparse matrices by a CasADi function and handed to
  :func:`casadi.conic` with the stage structure (N, nx, nu, ng); CasADi's bundled BLASFEO is
  built for a generic x86-64 target, so this is ~3x slower (also ``osqp`` or ``qrqp``).

Per-stage functions (model step and its Jacobians, residuals, constraints;
:mod:`controller.nmpc.stage_functions`) are generated to C and cached (``codegen``, keyed on the
generated function: another payload is another library).

:meth:`RtiSolver.solve_ipopt` solves the same NLP to convergence with IPOPT and its exact Hessian,
the reference the benchmark compares with.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from sloshless.controller.nmpc import codegen, hpipm_native
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.constraints import PathConstraints, input_bounds, state_bounds
from sloshless.controller.nmpc.dynamics import PredictionModel
from sloshless.controller.nmpc.errors import SolverFailedError
from sloshless.controller.nmpc.layout import INPUTS, InputLayout, OcpLayout
from sloshless.controller.nmpc.stage_functions import StageFunctions, build_stage_functions

__all__ = ["NU", "OcpLayout", "RtiSolver", "RtiStats", "StageFunctions",
           "build_stage_functions"]

log = logging.getLogger(__name__)

#: Inputs per stage of the default robot (jerk + slacks; a solver's own: ``solver.inputs.nu``).
NU = INPUTS.nu


@dataclass
class RtiStats:
    """Statistics of one RTI step.

    Attributes:
        status: ``ok`` or the QP solver's return status.
        qp_iterations: interior-point iterations of the QP.
        prepare_ms: building the QP (linearisation), ms.
        qp_ms: solving the QP, ms.
        total_ms: the whole step, ms.
        max_slack: largest soft-constraint slack of the new plan.
        step: the step length taken (1: the full step; ``SolverConfig.damped_step`` where the
            step was larger than ``SolverConfig.full_step_max``).
    """

    status: str
    qp_iterations: int
    prepare_ms: float
    qp_ms: float
    total_ms: float
    max_slack: float
    step: float = 1.0
    masked_rows: int = 0


@dataclass
class _Prepared:
    """What :meth:`RtiSolver.prepare` left for :meth:`RtiSolver.feedback`."""

    w: np.ndarray
    P: np.ndarray
    x_bounds: tuple[np.ndarray, np.ndarray] | None
    native: hpipm_native.NativeRti | None
    lbw: np.ndarray
    ubw: np.ndarray
    prepare_ms: float


#: Sees each problem the solver is given: ``(w, x0, P, x_bounds)`` (:meth:`RtiSolver.observe`).
ProblemObserver = Callable[
    [np.ndarray, np.ndarray, np.ndarray, "tuple[np.ndarray, np.ndarray] | None"], None]


class RtiSolver:
    """One Gauss-Newton SQP step per call on the multiple-shooting OCP (or in two phases:
    :meth:`prepare` before the measurement, :meth:`feedback` once it is in).

    Args:
        model: the prediction model.
        constraints: the path constraints.
        config: the NMPC configuration.
    """

    def __init__(
        self, model: PredictionModel, constraints: PathConstraints, config: NmpcConfig
    ) -> None:
        self.config = config
        self._observers: list[ProblemObserver] = []
        self._prepared: _Prepared | None = None
        self.N = N = config.horizon_steps
        self.nx = model.nx
        self.ng = constraints.ng
        self.n_contacts = len(constraints.contacts)
        #: the stage input's layout (jerk, slacks) and the stage parameters'
        self.inputs = InputLayout(model.layout.n_nu, constraints.slacks.n)
        self.params = constraints.param_layout
        self.layout = OcpLayout(N, self.nx, self.inputs.nu)
        fns = build_stage_functions(model, constraints, config.control_period_s)
        #: what the SX stage functions are built from (rebuilt from it after unpickling)
        self._sources = (model, constraints, config.control_period_s)
        self._terms = fns.terms
        #: the compiled native stage libraries (``_make_native``), once built
        self._native_libs: tuple[tuple[Path, str], tuple[Path, str]] | None = None
        self.lg_row, self.ug_row = constraints.bounds()
        xlo, xhi = state_bounds(config, model.layout, model.robot)
        ulo, uhi = input_bounds(config, self.inputs)
        X_lo = np.tile(xlo, (N + 1, 1))
        X_hi = np.tile(xhi, (N + 1, 1))
        self._jerk_limit = np.asarray(config.limits.jerk, dtype=float)
        self.lbw = self.layout.join(X_lo, np.tile(ulo, (N, 1)))
        self.ubw = self.layout.join(X_hi, np.tile(uhi, (N, 1)))
        self._x_bounds, self._u_bounds = (xlo, xhi), (ulo, uhi)
        self._fns = fns
        self.native: hpipm_native.NativeRti | None = self._make_native(
            fns, (xlo, xhi), (ulo, uhi)
        )
        #: native drivers with other state bounds (the stop's), by their bounds
        self._native_by_bounds: dict[tuple, hpipm_native.NativeRti] = {}
        #: Which QP backend runs: ``native-hpipm`` (the C driver) or ``casadi-<plugin>``.
        self.backend = "native-hpipm" if self.native else f"casadi-{config.solver.qp_solver}"
        if self.native:
            self.compiled = True
            return
        stage, terminal = fns.stage, fns.terminal
        self.compiled = False
        if config.solver.codegen:
            cache = config.solver.cache_dir
            stage, c1 = codegen.compile_cached(stage, cache)
            terminal, c2 = codegen.compile_cached(terminal, cache)
            self.compiled = c1 and c2
        self.stage = stage
        self.terminal = terminal
        self._build_qp()

    @property
    def terms(self) -> ca.Function:
        """``terms(x, u, x_next, p) -> (b, g, cost, cost_terminal)`` of the exact NLP (SX)."""
        if self._terms is None:
            self._terms = self._stage_functions().terms
        return self._terms

    def _stage_functions(self) -> StageFunctions:
        """The SX stage functions (rebuilt when an unpickled solver needs them)."""
        if self._fns is None:
            self._fns = build_stage_functions(*self._sources)
        return self._fns

    def __getstate__(self) -> dict:
        """Pickled without its SX stage functions when the native driver runs (tens of MB,
        and a second of deserialising that would hold the interpreter lock): the driver needs
        only their compiled libraries, and :attr:`terms` rebuilds them when asked."""
        state = self.__dict__.copy()
        if self.native is not None:
            state["_fns"] = None
            state["_terms"] = None
        state["_observers"] = []
        state["_prepared"] = None  # a copy's native workspace is a fresh one
        return state

    def _make_native(
        self,
        fns: StageFunctions | None,
        x_bounds: tuple[np.ndarray, np.ndarray],
        u_bounds: tuple[np.ndarray, np.ndarray],
    ) -> hpipm_native.NativeRti | None:
        """The native HPIPM driver, or ``None`` where the configuration or the machine says no.

        Raises:
            hpipm_native.NativeUnavailableError: ``hpipm_backend: native`` and it cannot run.
        """
        s = self.config.solver
        if s.qp_solver != "hpipm" or s.hpipm_backend == "casadi":
            return None
        try:
            if not s.codegen:
                raise hpipm_native.NativeUnavailableError("the native backend needs codegen: true")
            if self._native_libs is None:
                fns = fns or self._stage_functions()
                libs = [codegen.compile_library(f, s.cache_dir, cse=True)
                        for f in (fns.qp_stage, fns.qp_terminal)]
                if None in libs:
                    raise hpipm_native.NativeUnavailableError(
                        "the stage functions did not compile")
                self._native_libs = ((libs[0], fns.qp_stage.name()),
                                     (libs[1], fns.qp_terminal.name()))
            (stage_lib, stage_name), (terminal_lib, terminal_name) = self._native_libs
            return hpipm_native.NativeRti(
                stage_lib, stage_name, terminal_lib, terminal_name,
                N=self.N, nx=self.nx, nu=self.inputs.nu, ng=self.ng, n_p=self.params.np,
                x_bounds=x_bounds,
                u_bounds=u_bounds,
                g_bounds=(self.lg_row, self.ug_row), mode=s.hpipm_mode, iter_max=s.qp_max_iter,
                tol_comp=s.qp_mu_tol, mask_redundant=s.mask_redundant_rows,
                options={"mu0": s.qp_mu0, **s.hpipm_options}, cache_dir=s.cache_dir,
            )
        except hpipm_native.NativeUnavailableError as exc:
            if s.hpipm_backend == "native":
                raise
            log.warning("native HPIPM unavailable (%s): using CasADi's hpipm plugin", exc)
            return None

    # ------------------------------------------------------------------ QP assembly
    def _build_qp(self) -> None:
        N, NX, NG = self.N, self.nx, self.ng
        NZ = self.layout.nz
        w = ca.MX.sym("w", self.layout.n_w)
        x0 = ca.MX.sym("x0", NX)
        P = ca.MX.sym("P", self.params.np, N + 1)
        lbw = ca.MX.sym("lbw", self.layout.n_w)
        ubw = ca.MX.sym("ubw", self.layout.n_w)
        head = ca.reshape(w[: N * NZ], NZ, N)
        X = head[:NX, :]
        U = head[NX:, :]
        xN = w[N * NZ :]
        Xn = ca.horzcat(X[:, 1:], xN)
        b, AB, g, CD, Hs, grad = self.stage.map(N)(X, U, Xn, P[:, :N])
        H_N, grad_N = self.terminal(xN, P[:, N])
        n_w = self.layout.n_w
        rows = []
        lba = []
        uba = []
        eye = -ca.MX.eye(NX)
        lg = ca.DM(self.lg_row)
        ug = ca.DM(self.ug_row)
        for k in range(N):
            c0 = k * NZ
            AB_k = AB[:, k * NZ : (k + 1) * NZ]
            rows.append(
                ca.horzcat(ca.MX(NX, c0), AB_k, eye, ca.MX(NX, n_w - c0 - NZ - NX))
            )
            lba.append(-b[:, k])
            uba.append(-b[:, k])
            CD_k = CD[:, k * NZ : (k + 1) * NZ]
            rows.append(ca.horzcat(ca.MX(NG, c0), CD_k, ca.MX(NG, n_w - c0 - NZ)))
            lba.append(lg - g[:, k])
            uba.append(ug - g[:, k])
        A = ca.vertcat(*rows)
        H = ca.diagcat(*[Hs[:, k * NZ : (k + 1) * NZ] for k in range(N)], H_N)
        gvec = ca.vertcat(ca.vec(grad), grad_N)
        lbx = ca.vertcat(x0 - w[:NX], (lbw - w)[NX:])
        ubx = ca.vertcat(x0 - w[:NX], (ubw - w)[NX:])
        self.qp_data = ca.Function(
            "nmpc_qp_data",
            [w, x0, P, lbw, ubw],
            [H, gvec, A, ca.vertcat(*lba), ca.vertcat(*uba), lbx, ubx],
            ["w", "x0", "P", "lbw", "ubw"],
            ["h", "g", "a", "lba", "uba", "lbx", "ubx"],
        )
        self.H_sp = self.qp_data.sparsity_out("h")
        self.A_sp = self.qp_data.sparsity_out("a")
        self.qp = self._make_qp_solver()

    def _make_qp_solver(self) -> ca.Function:
        s = self.config.solver
        N, NX, NG = self.N, self.nx, self.ng
        common = {"error_on_fail": False, "print_problem": False}
        if s.qp_solver == "hpipm":
            opts = {
                **common,
                "N": N,
                "nx": [NX] * (N + 1),
                "nu": [self.inputs.nu] * N + [0],
                "ng": [NG] * N + [0],
                "hpipm": {
                    "mode": s.hpipm_mode, "iter_max": s.qp_max_iter, "res_m_max": s.qp_mu_tol,
                    "mu0": s.hpipm_options.get("mu0", s.qp_mu0),
                },
            }
        elif s.qp_solver == "osqp":
            opts = {**common, "osqp": {"verbose": False, "max_iter": 4000, "eps_abs": 1e-5}}
        else:
            opts = {**common}
        return ca.conic("nmpc_qp", s.qp_solver, {"h": self.H_sp, "a": self.A_sp}, opts)

    # ------------------------------------------------------------------ RTI step
    @property
    def x_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` box of every node's state (copies; :func:`state_bounds`)."""
        return self._x_bounds[0].copy(), self._x_bounds[1].copy()

    def _bounded(self, x_bounds: tuple[np.ndarray, np.ndarray]
                 ) -> tuple[hpipm_native.NativeRti | None, np.ndarray, np.ndarray]:
        """The native driver and the ``lbw``/``ubw`` with every node's state (but the measured
        first) within ``x_bounds`` (intersected with the limits)."""
        xlo = np.maximum(np.asarray(x_bounds[0], float), self._x_bounds[0])
        xhi = np.minimum(np.asarray(x_bounds[1], float), self._x_bounds[1])
        N = self.N
        lbw = self.layout.join(np.tile(xlo, (N + 1, 1)), np.tile(self._u_bounds[0], (N, 1)))
        ubw = self.layout.join(np.tile(xhi, (N + 1, 1)), np.tile(self._u_bounds[1], (N, 1)))
        if self.native is None:
            return None, lbw, ubw
        key = (tuple(xlo), tuple(xhi))
        if key not in self._native_by_bounds:
            if len(self._native_by_bounds) >= 16:  # a few sign patterns; never grow unbounded
                self._native_by_bounds.pop(next(iter(self._native_by_bounds)))
            self._native_by_bounds[key] = self._make_native(None, (xlo, xhi), self._u_bounds)
        return self._native_by_bounds[key], lbw, ubw

    def observe(self, observer: ProblemObserver) -> Callable[[], None]:
        """Call ``observer(w, x0, P, x_bounds)`` with every problem :meth:`solve` is given,
        before it is solved (a bench samples them; one that raises fails the solve with its
        error, as a fault injection does); returns the function that stops it."""
        self._observers = [*self._observers, observer]

        def stop() -> None:
            self._observers = [o for o in self._observers if o is not observer]

        return stop

    def solve(self, w: np.ndarray, x0: np.ndarray, P: np.ndarray,
              x_bounds: tuple[np.ndarray, np.ndarray] | None = None
              ) -> tuple[np.ndarray, RtiStats]:
        """One RTI step from the guess ``w`` (already shifted) for the measured state ``x0``:
        :meth:`prepare` then :meth:`feedback`.

        Args:
            w: the linearisation point / warm start (n_w,).
            x0: the current state (nx).
            P: stage parameters (``params.np``, N+1), see :mod:`controller.nmpc.costs`.
            x_bounds: ``(lower, upper)`` (nx each) of every node's state after the first,
                tighter than the limits (the stop: no base axis past rest, the deployment's
                braking limits); the same compiled functions, another HPIPM workspace per
                bound pattern.

        Returns:
            The new plan ``w`` and the step's statistics.

        Raises:
            SolverFailedError: the QP failed or produced a non-finite step.
            ValueError: a contact's friction coefficient in ``P`` is not positive.
        """
        self.prepare(w, P, x_bounds)
        return self.feedback(x0)

    def prepare(self, w: np.ndarray, P: np.ndarray,
                x_bounds: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """The preparation phase of an RTI step (Diehl's; acados' ``rti_phase`` 1): the QP
        linearised at ``w`` with parameters ``P`` (arguments as :meth:`solve`'s), everything
        but the measured state, which :meth:`feedback` folds into the first stage. Node 0 of
        ``w`` is the state expected at the feedback; the step is exact for any other.

        Raises:
            SolverFailedError: a stage function failed (``stage_eval``; nothing is prepared).
            ValueError: a contact's friction coefficient in ``P`` is not positive.
        """
        self._prepared = None
        t0 = time.perf_counter()
        mu = P[self.params.friction][: self.n_contacts]
        if not (mu > 0.0).all():
            raise ValueError("P: every contact's friction coefficient (costs.P_FRICTION) must be "
                             f"> 0, got {mu.tolist()}")
        native, lbw, ubw = self.native, self.lbw, self.ubw
        if x_bounds is not None:
            native, lbw, ubw = self._bounded(x_bounds)
        w = np.array(w, dtype=float)
        if native is not None:
            try:
                native.prepare(w, P)
            except RuntimeError as exc:  # a stage function failed (non-finite input, ...)
                raise SolverFailedError("stage_eval", -1,
                                        (time.perf_counter() - t0) * 1e3) from exc
        self._prepared = _Prepared(w, P, x_bounds, native, lbw, ubw,
                                   (time.perf_counter() - t0) * 1e3)

    @property
    def prepared(self) -> bool:
        """Whether a :meth:`prepare` awaits its :meth:`feedback`."""
        return self._prepared is not None

    def feedback(self, x0: np.ndarray) -> tuple[np.ndarray, RtiStats]:
        """The feedback phase (acados' ``rti_phase`` 2): the measured state ``x0`` folded into
        the QP the last :meth:`prepare` made, solved; the new plan and the statistics, whose
        ``total_ms`` is this phase's alone (``prepare_ms`` is the preparation's).

        Raises:
            SolverFailedError: the QP failed or produced a non-finite step.
            RuntimeError: nothing is prepared.
        """
        pr = self._prepared
        if pr is None:
            raise RuntimeError("RtiSolver.feedback: nothing is prepared")
        w, P = pr.w, pr.P
        for observer in self._observers:
            observer(w, x0, P, pr.x_bounds)
        t0 = time.perf_counter()
        if pr.native is not None:
            try:
                step = pr.native.feedback(x0)
            except RuntimeError as exc:
                raise SolverFailedError("stage_eval", -1, (time.perf_counter() - t0) * 1e3) from exc
            dw, status, iters = step.dw, step.status, step.iterations
            prepare_ms, qp_ms, masked = step.prepare_ms, step.qp_ms, step.masked_rows
        else:
            data = self.qp_data(w, x0, P, pr.lbw, pr.ubw)
            t1 = time.perf_counter()
            sol = self.qp(h=data[0], g=data[1], a=data[2], lba=data[3], uba=data[4],
                          lbx=data[5], ubx=data[6])
            prepare_ms, qp_ms = pr.prepare_ms + (t1 - t0) * 1e3, (time.perf_counter() - t1) * 1e3
            st = self.qp.stats()
            iters = int(st.get("iter_count", -1))
            status = st.get("return_status", "")
            dw = np.asarray(sol["x"]).reshape(-1)
            masked = 0
        total_ms = (time.perf_counter() - t0) * 1e3
        ok = bool(np.isfinite(dw).all())
        if self.config.solver.qp_solver == "hpipm":
            # 0: converged; 1: iteration cap (an RTI accepts the approximate step)
            ok = ok and status in (0, 1)
            status_s = {0: "ok", 1: "max_iter", 2: "min_step", 3: "nan"}.get(status, str(status))
        else:
            ok = ok and bool(st.get("success", False))
            status_s = "ok" if ok else str(status)
        if not ok:
            raise SolverFailedError(status_s if status_s != "ok" else "nan", iters, total_ms)
        step = self.step_length(dw)
        w_new = w + step * dw
        U = self._inputs(w_new)
        stats = RtiStats(
            status=status_s,
            qp_iterations=iters,
            prepare_ms=prepare_ms,
            qp_ms=qp_ms,
            total_ms=total_ms,
            max_slack=float(np.max(U[:, self.inputs.slack])) if U.size else 0.0,
            step=step,
            masked_rows=masked,
        )
        return w_new, stats

    def step_length(self, dw: np.ndarray) -> float:
        """The fraction of the QP step ``dw`` to take: 1, or ``damped_step`` when some planned
        jerk changes by more than ``full_step_max`` of its limit (a step far from the last plan,
        where the Gauss-Newton model of the water and contact rows is poor; see
        :class:`SolverConfig`)."""
        s = self.config.solver
        dU = self._inputs(dw)
        jerk = dU[:, self.inputs.jerk]
        change = float(np.max(np.abs(jerk) / self._jerk_limit)) if dU.size else 0.0
        return 1.0 if change <= s.full_step_max else float(s.damped_step)

    def _inputs(self, w: np.ndarray) -> np.ndarray:
        """The inputs ``U (N, nu)`` of a numeric ``w`` (a view; ``layout.split``'s second)."""
        L = self.layout
        return w[: L.N * L.nz].reshape(L.N, L.nz)[:, L.nx:]

    # ------------------------------------------------------------------ reference solve
    def build_ipopt(self, options: dict | None = None, expand: bool = True) -> ca.Function:
        """The same NLP for IPOPT with the exact Hessian of the Lagrangian (for the benchmark).

        Args:
            options: extra IPOPT options.
            expand: expand the graph to SX (faster evaluation, slower to build).
        """
        N, NX = self.N, self.nx
        NZ = self.layout.nz
        w = ca.MX.sym("w", self.layout.n_w)
        P = ca.MX.sym("P", self.params.np, N + 1)
        head = ca.reshape(w[: N * NZ], NZ, N)
        X, U, xN = head[:NX, :], head[NX:, :], w[N * NZ :]
        Xn = ca.horzcat(X[:, 1:], xN)
        b, g, cost, _ = self.terms.map(N)(X, U, Xn, P[:, :N])
        _, _, _, cost_N = self.terms(xN, ca.DM.zeros(self.inputs.nu), xN, P[:, N])
        f = ca.sum2(cost) + cost_N
        cons = ca.vertcat(ca.vec(b), ca.vec(g))
        opts = {
            "ipopt": {"print_level": 0, "max_iter": 200, "tol": 1e-6, "sb": "yes"},
            "print_time": False,
            "expand": expand,
        }
        if options:
            opts["ipopt"].update(options)
        nlp = {"x": w, "p": ca.vec(P), "f": f, "g": cons}
        return ca.nlpsol("nmpc_ipopt", "ipopt", nlp, opts)

    def ipopt_bounds(self, x0: np.ndarray) -> dict:
        """Bounds of :meth:`build_ipopt`'s NLP for the initial state ``x0``."""
        N, NX = self.N, self.nx
        lbw, ubw = self.lbw.copy(), self.ubw.copy()
        lbw[:NX] = x0
        ubw[:NX] = x0
        lg = np.concatenate([np.zeros(N * NX), np.tile(self.lg_row, N)])
        ug = np.concatenate([np.zeros(N * NX), np.tile(self.ug_row, N)])
        return {"lbx": lbw, "ubx": ubw, "lbg": lg, "ubg": ug}
