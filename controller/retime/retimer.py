"""Retime a trajectory file: the same path, as fast as the robot and every contact allow, the
water kept in.

1. The path is the file's own spline, by its arc length ``s`` in joint space
   (:mod:`controller.retime.path`); a path outside the joint limits is refused.
2. TOPP-RA (``toppra``, reachability analysis, the Seidel LP solver, the interpolation
   discretisation) on the quasi-static rows (:mod:`controller.retime.constraints`: lift, slip,
   tip of every contact, the quasi-static water of every liquid, joint and base accelerations;
   the rates as bounds on ``s'^2``) with margins: the time-optimal ``s'(s)`` on a grid through
   every waypoint, rest to rest.
3. The water surrogate (:mod:`controller.retime.surrogate`: each liquid's first mode, linear,
   microseconds) along that timing; where its margin falls below the target (``margin`` plus
   a learnt offset, the surrogate being optimistic at large swings), that liquid's water
   budget is lowered (to what the timing used, times a factor from the margin) over the slosh
   period before the first crossing, and 2 repeats (``local_rounds`` at most).
3b. Then one water allowance for every liquid all along the path (the contacts' budgets as
   they are): the largest the surrogate passes, by a proportional step on the rise it sees
   inside a bracket (:func:`_global_water`, a few rounds; one where the water does not bind).
   The faster of the two timings the surrogate passes goes on (the local one is faster where a
   short stretch alone needs slowing; the single one where the local tightening, which only
   ever lowers, went on lowering).
4. When the surrogate passes: the new trajectory (the grid points with positions ``q(s_i)``,
   velocities ``q_s s'`` and accelerations ``q_s s'' + q_ss s'^2``, ``s''`` the mean of the two
   intervals' constant ones; check-trajectory interpolates them with quintics) and its verdict
   (:func:`controller.trajectory_check.check_trajectory`: the nonlinear pendulum of every liquid,
   the contacts with the slosh bobs' shift, the limits). Passing: done. Else the surrogate's
   offset for a spilling liquid is raised to what the verdict showed, the budgets are lowered
   around each violation (spill: that liquid's; slip, tip, lift: the contacts'; a rate limit
   between the grid points: the rate bound there) and 2-4 repeat (3b below the last allowance,
   with the raised offset), up to ``max_iterations``. TOPP-RA runs in C
   (:mod:`controller.retime.native_topp`), about a millisecond a round at 200 points.

:func:`uniform_scaling` is what a careful user does by hand: the least uniform time scale of the
original timing that passes (bisection).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
import toppra
from pydantic import Field

from sloshless.controller.cup import CupConfig
from sloshless.controller.kinematics import RobotModel, default_model
from sloshless.controller.payload import Payload, PayloadError, as_payload
from sloshless.controller.retime import native_topp
from sloshless.controller.retime.constraints import U_BOUND, RowsConstraint, build_rows, path_motion
from sloshless.controller.retime.path import RetimeError, TrajectoryPath, check_joint_limits, grid
from sloshless.controller.retime.surrogate import WaterSurrogate
from sloshless.controller.slosh import SloshParams
from sloshless.controller.trajectory_check import base_speed_limits, check_trajectory
from sloshless.controller.trajectory_schema import (
    CheckOptions,
    CheckResult,
    JointTrajectory,
    TrajectoryCheckRequest,
    TrajectoryPoint,
)
from sloshless.controller.validation import StrictModel

#: Violations the budgets can answer (the others are the path's own: joint limits, sideways
#: base motion).
_TIGHTENED = ("spill", "slip", "tip", "lift")
#: The surrogate's offset at most (its target margin beyond it is out of reach).
MAX_OFFSET = 0.5


class RetimeOptions(StrictModel):
    """Margins and effort of the retimer."""

    grid_points: int = Field(0, ge=0, le=5000, description="grid intervals; 0: the file's "
                             "points (at least 100, at most 1000), every waypoint added")
    mu_margin: float = Field(0.1, ge=0.0, lt=1.0, description="fraction of every friction "
                             "coefficient held back in the quasi-static rows")
    tip_keep: float = Field(0.85, gt=0.0, le=1.0, description="fraction of every footprint the "
                            "centre of pressure stays in")
    water_keep: float = Field(0.7, gt=0.0, le=3.0, description="fraction of every freeboard the "
                              "quasi-static water surface may rise (the pendulum overshoots up "
                              "to twice its static tilt)")
    fz_min: float = Field(1.0, ge=0.0, description="least normal specific force, m/s^2")
    rate_keep: float = Field(0.97, gt=0.0, le=1.0, description="fraction of every joint rate "
                             "and base speed limit used")
    arm_acceleration: float = Field(10.0, gt=0.0, description="arm joint acceleration limit, "
                                    "rad/s^2")
    base_acceleration: float = Field(20.0, gt=0.0, description="base forward acceleration "
                                     "limit, m/s^2 (the twin's actuators, sims/config.py)")
    base_yaw_acceleration: float = Field(25.0, gt=0.0, description="base yaw acceleration "
                                         "limit, rad/s^2 (the twin's actuators)")
    shrink: float = Field(0.85, gt=0.0, lt=1.0, description="factor on the budgets where the "
                          "verdict finds a violation, per round")
    shrink_window: float = Field(1.0, gt=0.0, le=5.0, description="budgets lowered over this "
                                 "many slosh periods before a spill")
    margin: float = Field(0.02, ge=0.0, lt=1.0, description="spill margin the surrogate must "
                          "keep beyond its offset")
    surrogate_offset: float = Field(0.1, ge=0.0, lt=1.0, description="first guess of how much "
                                    "the linear surrogate over-estimates the margin (raised to "
                                    "what each verdict shows)")
    max_iterations: int = Field(80, ge=1, le=500, description="TOPP-RA rounds at most")
    water_max: float = Field(3.0, gt=0.0, le=10.0, description="the greatest single water "
                             "allowance tried (times water_keep's budget, all along the path)")
    local_rounds: int = Field(20, ge=1, le=500, description="rounds of local tightening "
                              "before the single water allowance is tried")
    global_steps: int = Field(6, ge=0, le=30, description="rounds at most on the single "
                              "water allowance (0: the local tightening alone)")


@dataclass(frozen=True)
class RetimeResult:
    """Attributes:
    request: the retimed file (trajectory, the payload it was retimed for, the options).
    verdict: check-trajectory's verdict on it.
    original: the verdict on the input.
    duration_s: the new duration, s.
    original_duration_s: the input's, s.
    iterations: TOPP-RA rounds.
    checks: check-trajectory verdicts among them (the others ended at the water surrogate).
    solve_ms: wall time of the retiming, the last (passing) check left out, ms.
    check_ms: wall time of that last check, ms.
    s: the input's time (the curve's parameter, s) at each new point.
    solve_cpu_ms: this process's CPU time of the retiming (as ``solve_ms``), ms: what
        ``solve_ms`` is on an idle core.
    method: ``"topp-ra"``, or ``"uniform scaling"`` where :func:`prefer_uniform` found the
        original timing, uniformly slowed down, faster.
    retimed_duration_s: the TOPP-RA timing's duration, s (``duration_s`` unless the uniform
        scaling won).
    """

    request: TrajectoryCheckRequest
    verdict: CheckResult
    original: CheckResult
    duration_s: float
    original_duration_s: float
    iterations: int
    checks: int
    solve_ms: float
    check_ms: float
    s: np.ndarray
    solve_cpu_ms: float = math.nan
    method: str = "topp-ra"
    retimed_duration_s: float = math.nan

    @property
    def passes(self) -> bool:
        """The retimed trajectory violates nothing."""
        return not self.verdict.spills


def resolve_payload(request: TrajectoryCheckRequest, payload: Payload | CupConfig | list | None,
                    robot: RobotModel) -> Payload:
    """The payload check-trajectory would use (``payload`` wins over the file's)."""
    try:
        pl = as_payload(payload if payload is not None else
                        request.payload or request.cup or CupConfig())
    except PayloadError as exc:
        raise ValueError(f"payload: {exc}") from None
    size = robot.config.tray.size
    pl.check((size[0], size[1]))
    return pl


def _with_points(request: TrajectoryCheckRequest, points: list[TrajectoryPoint],
                 payload: Payload) -> TrajectoryCheckRequest:
    jt = JointTrajectory(joint_names=list(request.joint_trajectory.joint_names), points=points)
    return TrajectoryCheckRequest(joint_trajectory=jt, payload=payload, options=request.options)


def _points(t: np.ndarray, pos: np.ndarray, vel: np.ndarray | None, acc: np.ndarray | None
            ) -> list[TrajectoryPoint]:
    out = []
    for k in range(t.size):
        out.append(TrajectoryPoint.model_construct(
            positions=pos[k].tolist(), velocities=[] if vel is None else vel[k].tolist(),
            accelerations=[] if acc is None else acc[k].tolist(), effort=[],
            time_from_start=float(t[k])))
    return out


def timing(s: np.ndarray, sd: np.ndarray, t0: float) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) at the grid ``s`` of the profile ``s'`` (``sd``, constant ``s''`` per
    interval), and each interval's ``s''``."""
    ds = np.diff(s)
    x = sd * sd
    sdd = np.diff(x) / (2.0 * ds)
    dt = 2.0 * ds / (sd[1:] + sd[:-1])
    return t0 + np.concatenate([[0.0], np.cumsum(dt)]), sdd


def _solve(path: TrajectoryPath, s: np.ndarray, rows, gamma: np.ndarray) -> np.ndarray:
    """TOPP-RA's rest-to-rest ``s'`` on the grid ``s`` under ``rows`` with budgets ``gamma``
    (C, :mod:`controller.retime.native_topp`; toppra where it is not built)."""
    if native_topp.available():
        a, b, c = rows.coefficients(gamma)
        sd, code = native_topp.solve_c(s, a, b, c, rows.x_max, U_BOUND)
        if sd is None:
            raise RetimeError(f"TOPP-RA found no timing ({'backward' if code < 0 else 'forward'}"
                              f" pass, grid point {abs(code) - 1})")
        return sd
    algo = toppra.algorithm.TOPPRA([RowsConstraint(rows, gamma)], path, gridpoints=s,
                                   solver_wrapper="seidel")
    _, sd, _ = algo.compute_parameterization(0.0, 0.0)
    if sd is None or not np.all(np.isfinite(sd)):
        raise RetimeError(f"toppra found no timing ({algo.problem_data.return_code.value})")
    return np.maximum(np.asarray(sd, float), 0.0)


def retime(request: TrajectoryCheckRequest, robot: RobotModel | None = None,
           payload: Payload | CupConfig | list | None = None,
           options: RetimeOptions | None = None,
           original: CheckResult | None = None) -> RetimeResult:
    """The fastest timing of ``request``'s path that passes check-trajectory (module docstring).

    Args:
        request: the validated file.
        robot: the robot model (default :func:`default_model`).
        payload: the objects on the tray instead of the file's.
        options: the retimer's margins (default :class:`RetimeOptions`).
        original: the verdict on the input, if already computed.

    Returns:
        :class:`RetimeResult`; ``passes`` is False when ``max_iterations`` rounds did not find a
        passing timing (the last one is returned).

    Raises:
        ValueError: the file cannot be replayed (as check-trajectory), its payload is invalid.
        RetimeError: the path leaves the joint limits, tilts the tray beyond what the payload
            stands at rest, or toppra fails.
    """
    opts = options or RetimeOptions()
    robot = robot or default_model()
    request.joint_trajectory.require_arm(robot.joint_names)
    pl = resolve_payload(request, payload, robot)
    check_opts: CheckOptions = request.options
    if original is None:
        original = check_trajectory(request, robot, payload=pl)
    started, cpu_started = time.perf_counter(), time.process_time()
    jt = request.joint_trajectory
    path = TrajectoryPath(jt)
    check_joint_limits(path, check_opts.limit_tolerance, robot=robot)
    n = opts.grid_points or min(1000, max(100, len(jt.points)))
    s = grid(path, n)
    motion = path_motion(robot, path, s)
    keep = opts.rate_keep
    rows = build_rows(
        motion, pl, mu_margin=opts.mu_margin, tip_keep=opts.tip_keep,
        water_keep=opts.water_keep, fz_min=opts.fz_min,
        rate_limits=keep * np.asarray(robot.velocity_limits),
        acc_limits=np.full(robot.n_arm, opts.arm_acceleration),
        base_limits=(*(keep * v for v in base_speed_limits(robot, check_opts)),
                     opts.base_acceleration, opts.base_yaw_acceleration),
        joint_names=list(jt.joint_names), base_cols=tuple(jt.base_column(c) for c in range(3)),
        arm_joints=robot.joint_names)
    fixed = rows.fixed_violation()
    if fixed is not None:
        k, r = fixed
        kind, what = rows.kinds[r]
        raise RetimeError(f"path: {what} {kind} broken at rest at time_from_start "
                          f"{path.tau(s[k]):.4g} s")
    floor = rows.gamma_floor()
    if np.any(floor >= 1.0):
        k = int(np.argmax(floor))
        worst = int(np.argmax(rows.Lc[k] - rows.kappa * rows.fzc[k]))
        kind, what = rows.kinds[worst]
        raise RetimeError(f"path: the tray's tilt at time_from_start {path.tau(s[k]):.4g} s breaks "
                          f"{what}'s {kind} margin at rest: no timing can carry it there")
    floor = np.minimum(1.0, floor * 1.05 + 1e-3)
    liquids = pl.liquids()
    periods = np.array([SloshParams.from_cup(lq.cup).period_s for lq in liquids])
    window = float(periods.max(initial=0.25))
    surrogate = WaterSurrogate(motion, pl, settle_s=check_opts.settle_s)
    offsets = np.full(len(liquids), opts.surrogate_offset)
    gamma = np.ones_like(floor)
    t0 = jt.points[0].t
    check_s = check_cpu = 0.0
    rounds = checks = 0
    verdict = None

    def evaluate(g: np.ndarray) -> _Candidate:
        sd_ = _solve(path, s, rows, g)
        times_, sdd_ = timing(s, sd_, t0)
        knot = np.concatenate([[sdd_[0]], 0.5 * (sdd_[1:] + sdd_[:-1]), [sdd_[-1]]])
        sv_ = surrogate.evaluate(times_, sd_, knot, list(opts.margin + offsets))
        used_ = rows.used(np.concatenate([sdd_, sdd_[-1:]]), sd_ * sd_)
        return _Candidate(g.copy(), sd_, times_, knot, sv_, used_)

    kappa_hi = opts.water_max
    try_global = bool(liquids)
    while rounds < opts.max_iterations:
        rounds += 1
        cand = evaluate(gamma)
        sv = cand.sv
        local_left = (not try_global or rounds < opts.local_rounds)
        if not cand.dry and rounds < opts.max_iterations and local_left:
            changed = False
            for i, t_hit in enumerate(sv.first_below_s):
                if t_hit is not None:
                    want = 1.0 - (opts.margin + offsets[i])
                    factor = float(np.clip(want / max(1.0 - sv.margins[i], 1e-6), 0.6, 0.97))
                    # the first crossing only: the later ones are often the same
                    # excitation ringing on
                    changed |= _lower(gamma[:, 1 + i], floor[:, 1 + i], cand.used[:, 1 + i],
                                      cand.times, t_hit, periods[i], factor, opts.shrink_window)
            if changed:
                continue
        if try_global:  # the one water allowance along the whole path, by bisection
            try_global = False
            best, kappa, spent = _global_water(evaluate, gamma, floor, kappa_hi,
                                               opts.global_steps, opts.margin + offsets)
            rounds += spent
            if best is not None and (not cand.dry or best.duration < cand.duration):
                cand, kappa_hi = best, kappa
                gamma = best.gamma.copy()
        sd, times, sdd_knot, sv, used = cand.sd, cand.times, cand.sdd_knot, cand.sv, cand.used
        vel = motion.q_s * sd[:, None]
        acc = motion.q_s * sdd_knot[:, None] + motion.q_ss * (sd * sd)[:, None]
        vel[0], vel[-1] = 0.0, 0.0
        out = _with_points(request, _points(times, motion.q, vel, acc), pl)
        c0, c0_cpu = time.perf_counter(), time.process_time()
        verdict = check_trajectory(out, robot, payload=pl, options=check_opts)
        check_s, check_cpu = time.perf_counter() - c0, time.process_time() - c0_cpu
        checks += 1
        if not verdict.spills:
            break
        changed = False
        names = [lq.name for lq in liquids]
        by_liquid = {o.name: o for o in verdict.objects}
        for v in verdict.violations:
            if v.kind == "spill" and v.object in names:
                i = names.index(v.object)
                true_margin = by_liquid[v.object].min_spill_margin
                offsets[i] = min(MAX_OFFSET, max(offsets[i] + 0.05,
                                                 sv.margins[i] - true_margin + 0.02))
                factor = float(np.clip((1.0 - opts.margin) / (1.0 - true_margin), 0.5,
                                       opts.shrink))
                changed |= _lower(gamma[:, 1 + i], floor[:, 1 + i], used[:, 1 + i], times,
                                  v.first_time_s, periods[i], factor, opts.shrink_window)
                changed = True
                try_global = True  # again with the raised offset, below the last allowance
            elif v.kind == "velocity_limit":  # between the grid points: lower the rate bound
                near = np.abs(times - v.first_time_s) <= 0.5 * window
                near[np.argmin(np.abs(times - v.first_time_s))] = True
                rows.x_max[near] *= (v.limit / max(v.worst, v.limit) * 0.98) ** 2
                changed = True
            elif v.kind in _TIGHTENED:
                changed |= _lower(gamma[:, 0], floor[:, 0], used[:, 0], times, v.first_time_s,
                                  0.5 * window, opts.shrink, opts.shrink_window)
        if not changed:
            break
    total, total_cpu = time.perf_counter() - started, time.process_time() - cpu_started
    duration = float(times[-1] - t0)
    return RetimeResult(
        request=out, verdict=verdict, original=original, duration_s=duration,
        original_duration_s=float(jt.points[-1].t - t0), iterations=rounds, checks=checks,
        solve_ms=1e3 * (total - check_s), check_ms=1e3 * check_s, s=path.tau(s),
        solve_cpu_ms=1e3 * (total_cpu - check_cpu), retimed_duration_s=duration)


@dataclass(frozen=True)
class _Candidate:
    """One TOPP-RA timing: its budgets, ``s'``, times, knot ``s''``, the surrogate's verdict and
    the budgets it used."""

    gamma: np.ndarray
    sd: np.ndarray
    times: np.ndarray
    sdd_knot: np.ndarray
    sv: object
    used: np.ndarray

    @property
    def dry(self) -> bool:
        """The surrogate keeps every liquid's margin."""
        return all(t is None for t in self.sv.first_below_s)

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])


def _global_water(evaluate, gamma: np.ndarray, floor: np.ndarray, hi: float, steps: int,
                  targets: np.ndarray) -> tuple[_Candidate | None, float, int]:
    """The largest single water allowance ``kappa`` (every liquid's budget at every grid point,
    the contacts' budgets as ``gamma`` has them) whose timing the surrogate passes.

    From ``kappa = 1`` (at most ``hi``), a proportional step: the water's rise is nearly linear
    in the drive, so ``kappa`` times the least ratio, over the liquids, of the rise the target
    margin allows (``1 - targets[i]``) to the rise seen (``1 - margin``), kept inside the
    bracket of the largest passing and the least failing ``kappa`` (their geometric mean where
    the step leaves it), ``steps`` rounds at most, until the bracket is within 3 % or the
    least failing allowance's timing is within 1 % of the best passing one's.
    Returns ``(candidate, kappa, rounds)``, candidate None when none passed."""
    lo_k = max(float(np.max(floor[:, 1:], initial=0.0)), 1e-3)
    dry_k, wet_k = 0.0, math.inf
    best, wet_duration = None, 0.0

    def at(k: float) -> _Candidate:
        g = gamma.copy()
        g[:, 1:] = np.maximum(floor[:, 1:], k)
        return evaluate(g)

    k = min(1.0, hi)
    spent = 0
    while spent < steps:
        c = at(k)
        spent += 1
        rise = np.maximum(1.0 - np.asarray(c.sv.margins), 1e-6)
        ratio = float(np.min((1.0 - targets) / rise))
        # the allowance the timing uses (any above it gives the same timing)
        k = max(lo_k, min(k, float(np.max(c.used[:, 1:], initial=0.0)) * 1.001))
        if c.dry:
            if k > dry_k:
                best, dry_k = c, k
            if k < hi and not math.isfinite(wet_k) and k < 0.99 * min(1.0, hi):
                break  # the water does not bind: a larger allowance changes nothing
        elif k < wet_k:
            wet_k, wet_duration = k, c.duration
        if best is not None and (dry_k >= hi or wet_k / dry_k < 1.03
                                 or best.duration <= 1.01 * wet_duration):
            break  # at the top, the bracket closed, or a larger allowance gains < 1 %
        if not c.dry and k <= lo_k:
            break
        step = k * float(np.clip(ratio, 0.3, 3.0)) * (0.99 if ratio < 1.0 else 1.0)
        top = min(hi, wet_k)
        if not dry_k < step < top:
            step = math.sqrt(max(dry_k, lo_k) * top) if math.isfinite(top) else min(hi, 2 * k)
        if step >= hi and dry_k >= hi:
            break
        k = float(np.clip(step, lo_k, hi))
    return best, dry_k, spent


def _lower(gamma: np.ndarray, floor: np.ndarray, used: np.ndarray, times: np.ndarray,
           t_hit: float, before_s: float, factor: float, window: float) -> bool:
    """Lower one group's budgets to ``factor`` times what the timing used of them (at most
    ``factor`` times what they were) over ``window`` x ``before_s`` seconds before ``t_hit``
    (s; a hit after the last point: the last ``before_s`` of the motion); False when they are
    all at their floor already."""
    t_end = times[-1]
    span = window * before_s
    lo, hi = t_hit - span, t_hit + 0.1 * before_s
    if t_hit >= t_end:
        lo, hi = t_end - span, t_end
    idx = np.flatnonzero((times >= lo) & (times <= hi))
    if idx.size == 0:
        idx = np.array([int(np.clip(np.searchsorted(times, t_hit), 0, times.size - 1))])
    top = np.nanmax(np.clip(used[idx], 0.0, None), initial=0.0)  # the window's peak use
    new = np.maximum(floor[idx], np.minimum(gamma[idx], top) * factor)
    changed = bool(np.any(new < gamma[idx] - 1e-12))
    gamma[idx] = new
    return changed


# ------------------------------------------------------------------------------ uniform scaling
def scaled(request: TrajectoryCheckRequest, factor: float, payload: Payload
           ) -> TrajectoryCheckRequest:
    """The file with its timing stretched by ``factor`` (times from the first point times it,
    velocities over it, accelerations over its square)."""
    jt = request.joint_trajectory
    t0 = jt.points[0].t
    pts = []
    for p in jt.points:
        pts.append(TrajectoryPoint.model_construct(
            positions=list(p.positions), velocities=[v / factor for v in p.velocities],
            accelerations=[a / factor**2 for a in p.accelerations], effort=[],
            time_from_start=t0 + (p.t - t0) * factor))
    return _with_points(request, pts, payload)


def prefer_uniform(result: RetimeResult, request: TrajectoryCheckRequest, factor: float | None,
                   robot: RobotModel | None = None,
                   payload: Payload | CupConfig | list | None = None) -> RetimeResult:
    """``result``, or the original timing stretched by ``factor`` (:func:`uniform_scaling`'s)
    where that is shorter and passes check-trajectory (or ``result`` does not pass): never
    slower than what a careful user does by hand. The uniform one keeps the file's own points,
    its ``method`` is ``"uniform scaling"``; ``retimed_duration_s`` stays TOPP-RA's."""
    if factor is None:
        return result
    duration = factor * result.original_duration_s
    if result.passes and duration >= result.duration_s:
        return result
    robot = robot or default_model()
    request.joint_trajectory.require_arm(robot.joint_names)
    pl = resolve_payload(request, payload, robot)
    out = scaled(request, factor, pl)
    verdict = check_trajectory(out, robot, payload=pl, options=request.options)
    if verdict.spills:
        return result
    jt = request.joint_trajectory
    return replace(result, request=out, verdict=verdict, duration_s=duration,
                   method="uniform scaling", s=np.array([p.t for p in jt.points]))


def uniform_scaling(request: TrajectoryCheckRequest, robot: RobotModel | None = None,
                    payload: Payload | CupConfig | list | None = None,
                    original: CheckResult | None = None, rel_tol: float = 0.01,
                    max_factor: float = 64.0) -> float | None:
    """The least factor on the original timing at which it passes check-trajectory, by
    bisection (below 1 where the original passes: it may be sped up), to ``rel_tol``; None when
    not even ``max_factor`` passes (the path's own fault: a joint limit, sideways motion)."""
    robot = robot or default_model()
    request.joint_trajectory.require_arm(robot.joint_names)
    pl = resolve_payload(request, payload, robot)

    def passes(f: float) -> bool:
        try:
            return not check_trajectory(scaled(request, f, pl), robot, payload=pl).spills
        except ValueError:  # too fast to replay (beyond any joint rate)
            return False

    ok1 = (not original.spills) if original is not None else passes(1.0)
    if ok1:
        hi, lo = 1.0, 0.5
        while passes(lo):
            hi, lo = lo, lo / 2
            if lo < 1e-3:
                return hi
    else:
        lo, hi = 1.0, 2.0
        while not passes(hi):
            lo, hi = hi, hi * 2
            if hi > max_factor:
                return None
    while hi / lo > 1.0 + rel_tol:
        mid = math.sqrt(lo * hi)
        if passes(mid):
            hi = mid
        else:
            lo = mid
    return hi
