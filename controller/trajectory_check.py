"""Replay a time-stamped base + arm joint trajectory and judge it: does the water spill, does the
payload slide, tip or lift, does the robot leave its limits? Per object too.

The seed checks each MoveIt plan this way and re-plans when it spills. Steps:

1. Interpolate the points as a robot's trajectory controller would, but smoothly: a cubic spline
   through the positions, clamped at both ends to the end points' velocities, or at rest where
   they give none (``scipy.interpolate.CubicSpline``); a cubic Hermite spline when every point
   has velocities, a quintic one when every point also has accelerations (as ros_control's
   ``joint_trajectory_controller`` does).
2. Sample it at ``options.sample_rate_hz``; joint positions, rates and accelerations are the
   spline's analytic derivatives.
3. Tray motion through the robot model (pinocchio: ``forwardKinematics`` with q, v, a, then the
   tray frame's velocity and classical acceleration), the base entering through its planar root
   joint.
4. Every liquid's container stands at its place on the tray (``Payload.liquids``), its axis along
   the tray normal. Its water (:class:`controller.water_drive.WaterDrive`) is driven by its own
   container's specific force (the tray's acceleration plus ``alpha x r + omega x (omega x r)``
   at the container's offset ``r``), angular velocity and acceleration, and then, for
   ``options.settle_s``, by the robot standing still at the last point (the slosh keeps going
   after a hard stop). A pendulum that diverges (a violent drive: the water is thrown out) is
   a spill from then on, not an error.
5. Contact margins (:func:`controller.nonprehensile.support_margins`) of every contact
   (``Payload.contacts``: each object with all stacked on it, on its support) at the assembly's
   centre of mass, with the horizontal shift of that centre by its liquids' slosh bobs (their
   vertical shift, second order in the slosh angle, is left out); the robot's joint position
   and rate limits, its base's speed limits (:func:`base_speed_limits`) and, for a
   differential drive, its nonholonomic constraint (no sideways motion).

The robot is taken to be at rest before the first point and after the last (the water starts
calm and settles with the robot standing still). A first point whose given velocities are not
zero (beyond ``options.velocity_step_tolerance``), or a last one, is an instant velocity step: an
unbounded acceleration. It is judged as one: a ``velocity_step`` violation per joint, the water
kicked by the step (:meth:`controller.water_drive.WaterDrive.velocity_step`), and every contact
condition that an unbounded acceleration in that direction breaks (slip, tip or lift) violated
at that instant, its margin reported as :data:`UNBOUNDED_MARGIN`.

The file format is in :mod:`controller.trajectory_schema`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from pydantic import ValidationError
from scipy.interpolate import BPoly, CubicHermiteSpline, CubicSpline

from sloshless.controller.angles import tilts_of
from sloshless.controller.cup import GRAVITY, CupConfig
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel, default_model
from sloshless.controller.nonprehensile import support_margins
from sloshless.controller.payload import Payload, PayloadError, as_payload
from sloshless.controller.slosh import (
    SloshDivergedError,
    SloshParams,
    bob_offset,
    surface_normal,
)
from sloshless.controller.trajectory_schema import (
    CheckOptions,
    CheckResult,
    JointTrajectory,
    ObjectVerdict,
    TrajectoryCheckRequest,
    Violation,
)
from sloshless.controller.validation import format_validation_error
from sloshless.controller.water_drive import WaterDrive, container_drive

G_UP = np.array([0.0, 0.0, GRAVITY])  # -g_world, m/s^2
SPILL_MARGIN_FLOOR = -1000.0  # reported instead of -inf once the surface has passed vertical
#: A contact margin at a velocity step (unbounded: -inf), as reported (m/s^2 or m^2/s^2).
UNBOUNDED_MARGIN = -1000.0
#: Joint rates beyond this (rad/s or m/s: 50 times the Jackal's top speed, 100 times the
#: Jaco2's joints) are no robot's: the file's times or units are wrong.
MAX_JOINT_RATE = 100.0
#: A velocity step's contact margin within this fraction of the step's size (m/s) is left to
#: the finite drive (a step 0.06 deg off the tray plane counts as in it).
_STEP_MARGIN_REL = 1e-3


# ------------------------------------------------------------------------------ loading
def load_trajectory(path: str | Path, arm: Sequence[str] | None = None
                    ) -> TrajectoryCheckRequest:
    """Read and validate a trajectory file (JSON) for an arm of the joints ``arm`` (default: the
    default robot's).

    Raises:
        ValueError: unreadable, not JSON, or not a valid trajectory; the message names the file
            and the field.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text (JSON) file") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot read: {exc.strerror or exc}") from None
    return parse_request(decode_json(text, str(path)), source=str(path), arm=arm)


def decode_json(text: str, source: str) -> object:
    """``json.loads(text)``; one-line :class:`ValueError` naming ``source`` when it is not JSON
    (or nests too deeply to decode)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{source}: not valid JSON: {exc.msg} (line {exc.lineno})") from None
    except RecursionError:
        raise ValueError(f"{source}: JSON nested too deeply") from None


def parse_request(data: object, source: str = "trajectory",
                  arm: Sequence[str] | None = None) -> TrajectoryCheckRequest:
    """Validate a decoded file or REST body for a robot whose arm has the joints ``arm``
    (default: the default robot's); one-line :class:`ValueError` naming the field."""
    flat = isinstance(data, dict) and "joint_trajectory" not in data
    try:
        req = TrajectoryCheckRequest.model_validate(data)
        req.joint_trajectory.require_arm(default_model().joint_names if arm is None else arm)
        return req
    except ValidationError as exc:
        message = format_validation_error(exc)
        if flat:  # name the fields as the file spells them
            message = message.removeprefix("joint_trajectory.").removeprefix("joint_trajectory: ")
        raise ValueError(f"{source}: {message}") from None
    except ValueError as exc:  # the joints (require_arm), named as the file spells them
        prefix = "" if flat else "joint_trajectory."
        raise ValueError(f"{source}: {prefix}{exc}") from None


# ------------------------------------------------------------------------------ interpolation
def _quintic_hermite(t: np.ndarray, P: np.ndarray, V: np.ndarray, A: np.ndarray) -> BPoly:
    """The quintic through positions ``P``, velocities ``V`` and accelerations ``A`` (each
    (K, J)) at the times ``t`` (K,), s: the polynomial ``BPoly.from_derivatives`` builds per
    joint, its Bernstein coefficients written down at once for every interval and joint (that
    builds them one interval at a time, 50 ms per joint at 200 points)."""
    h = np.diff(t)[:, None]
    p0, p1, v0, v1, a0, a1 = P[:-1], P[1:], V[:-1], V[1:], A[:-1], A[1:]
    c = np.stack([p0, p0 + h * v0 / 5, p0 + 2 * h * v0 / 5 + h * h * a0 / 20,
                  p1 - 2 * h * v1 / 5 + h * h * a1 / 20, p1 - h * v1 / 5, p1])
    return BPoly(c, t)


def _interpolant(traj: JointTrajectory):
    """``t -> (pos, vel, acc)``, each (S, J), of the trajectory's joints in file order."""
    t = np.array([p.t for p in traj.points])
    P = np.array([p.positions for p in traj.points])
    has_v = all(p.velocities for p in traj.points)
    has_a = has_v and all(p.accelerations for p in traj.points)
    if has_a:
        V = np.array([p.velocities for p in traj.points])
        A = np.array([p.accelerations for p in traj.points])
        quintic = _quintic_hermite(t, P, V, A)
        d1, d2 = quintic.derivative(1), quintic.derivative(2)
        return lambda ts: (quintic(ts), d1(ts), d2(ts))
    if has_v:
        spline = CubicHermiteSpline(t, P, np.array([p.velocities for p in traj.points]), axis=0)
    else:  # clamped to the end points' own velocities where they give them, else to rest
        ends = [np.array(p.velocities or np.zeros(P.shape[1]), dtype=float)
                for p in (traj.points[0], traj.points[-1])]
        spline = CubicSpline(t, P, axis=0, bc_type=((1, ends[0]), (1, ends[1])))
    d1, d2 = spline.derivative(1), spline.derivative(2)
    return lambda ts: (spline(ts), d1(ts), d2(ts))


# ------------------------------------------------------------------------------ kinematics
def tray_motion(robot: RobotModel, base: np.ndarray, dbase: np.ndarray, ddbase: np.ndarray,
                q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> dict[str, np.ndarray]:
    """World motion of the tray frame along sampled base and arm trajectories.

    Args:
        robot: the robot model.
        base, dbase, ddbase: (S, 3) base pose ``(x, y, yaw)`` of ``base_link`` in the world and
            its first and second time derivatives (m, rad, /s, /s^2).
        q, dq, ddq: (S, n_arm) arm joint angles, rates, accelerations (rad, rad/s, rad/s^2).

    Returns:
        ``p`` (S, 3) m, ``R`` (S, 3, 3) ``R_world_tray``, ``v`` (S, 3) m/s, ``w`` (S, 3) rad/s,
        ``a`` (S, 3) m/s^2 (classical acceleration of the origin), ``alpha`` (S, 3) rad/s^2;
        vectors in world axes.
    """
    m, d = robot.model, robot.data
    fid = m.getFrameId(TRAY_FRAME)
    root = m.joints[m.getJointId("root_joint")]
    arm = [m.joints[m.getJointId(n)] for n in robot.joint_names]
    S = base.shape[0]
    out = {k: np.zeros((S, 3)) for k in ("p", "v", "w", "a", "alpha")}
    out["R"] = np.zeros((S, 3, 3))
    # every sample's configuration, velocity and acceleration at once, as
    # RobotModel.configuration lays them out (one at a time it was half of this function's time)
    c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
    Q = np.tile(pin.neutral(m), (S, 1))
    Q[:, root.idx_q:root.idx_q + 4] = np.stack([base[:, 0], base[:, 1], c, s], axis=1)
    for i, j in enumerate(arm):
        if j.nq == 2:  # a continuous joint: (cos, sin)
            Q[:, j.idx_q], Q[:, j.idx_q + 1] = np.cos(q[:, i]), np.sin(q[:, i])
        else:
            Q[:, j.idx_q] = q[:, i]
    # The planar root joint's velocity is (vx, vy, omega) in base_link axes; its acceleration
    # is the time derivative of those components.
    (dx, dy, dyaw), (ddx, ddy, ddyaw) = dbase.T, ddbase.T
    vx, vy = c * dx + s * dy, -s * dx + c * dy
    V, A = np.zeros((S, m.nv)), np.zeros((S, m.nv))
    V[:, root.idx_v:root.idx_v + 3] = np.stack([vx, vy, dyaw], axis=1)
    A[:, root.idx_v:root.idx_v + 3] = np.stack(
        [c * ddx + s * ddy + dyaw * vy, -s * ddx + c * ddy - dyaw * vx, ddyaw], axis=1)
    arm_v = [j.idx_v for j in arm]
    V[:, arm_v], A[:, arm_v] = dq, ddq
    for k in range(S):
        pin.forwardKinematics(m, d, Q[k], V[k], A[k])
        T = pin.updateFramePlacement(m, d, fid)
        vel = pin.getFrameVelocity(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
        acc = pin.getFrameClassicalAcceleration(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
        out["p"][k], out["R"][k] = T.translation, T.rotation
        out["v"][k], out["w"][k] = vel.linear, vel.angular
        out["a"][k], out["alpha"][k] = acc.linear, acc.angular
    return out


# ------------------------------------------------------------------------------ verdict
def _violation(kind: str, mask: np.ndarray, t: np.ndarray, dt: float, values: np.ndarray,
               worst: str, limit: float, unit: str, detail: str = "",
               obj: str | None = None) -> Violation | None:
    """One :class:`Violation` from a per-sample mask, or None when the mask is all false."""
    if not np.any(mask):
        return None
    starts = np.count_nonzero(mask[1:] & ~mask[:-1]) + int(mask[0])
    picked = values[mask]
    value = float(picked.min() if worst == "min" else picked.max())
    return Violation(kind=kind, detail=detail, object=obj,
                     first_time_s=round(float(t[np.argmax(mask)]), 6),
                     count=int(starts), duration_s=round(float(np.count_nonzero(mask) * dt), 6),
                     worst=value, limit=float(limit), unit=unit)


def base_speed_limits(robot: RobotModel, opts: CheckOptions) -> tuple[float, float]:
    """``(speed m/s, yaw rate rad/s)`` the check holds the base to: the options' where they
    give them, else the robot description's base speed limits (0 for a fixed base: it does
    not move)."""
    lim = robot.description.base_limits
    v = opts.base_max_speed if opts.base_max_speed is not None else \
        (float(lim.speed.linear) if lim is not None else 0.0)
    w = opts.base_max_yaw_rate if opts.base_max_yaw_rate is not None else \
        (float(lim.speed.angular) if lim is not None else 0.0)
    return v, w


def _limit_violations(robot: RobotModel, t: np.ndarray, dt: float, q: np.ndarray,
                      dq: np.ndarray, base_v: np.ndarray, base_lat: np.ndarray,
                      base_w: np.ndarray, opts: CheckOptions) -> list[Violation | None]:
    tol = opts.limit_tolerance
    found: list[Violation | None] = []
    for i, name in enumerate(robot.joint_names):
        lower, upper = float(robot.lower[i]), float(robot.upper[i])
        if math.isfinite(lower) and math.isfinite(upper):
            slack = tol * (upper - lower)
            found.append(_violation("joint_limit", q[:, i] < lower - slack, t, dt, q[:, i],
                                    "min", lower, "rad", f"{name} (lower)"))
            found.append(_violation("joint_limit", q[:, i] > upper + slack, t, dt, q[:, i],
                                    "max", upper, "rad", f"{name} (upper)"))
        lim = float(robot.velocity_limits[i])
        speed = np.abs(dq[:, i])
        found.append(_violation("velocity_limit", speed > lim * (1 + tol), t, dt, speed, "max",
                                lim, "rad/s", name))
    v_max, w_max = base_speed_limits(robot, opts)
    speed = np.abs(base_v)
    found.append(_violation("velocity_limit", speed > v_max * (1 + tol), t, dt,
                            speed, "max", v_max, "m/s", "base forward speed"))
    rate = np.abs(base_w)
    found.append(_violation("velocity_limit", rate > w_max * (1 + tol), t, dt,
                            rate, "max", w_max, "rad/s", "base yaw rate"))
    lat = np.abs(base_lat)
    if robot.base_motion.holonomic:  # it moves sideways, within the same speed limit
        found.append(_violation("velocity_limit", lat > v_max * (1 + tol), t, dt,
                                lat, "max", v_max, "m/s", "base sideways speed"))
    else:
        found.append(_violation("nonholonomic", lat > opts.lateral_speed_tolerance, t, dt, lat,
                                "max", opts.lateral_speed_tolerance, "m/s",
                                f"sideways base speed (a {robot.base_kind} base cannot move "
                                "sideways)"))
    return found


def _check_rates(jt: JointTrajectory, interpolant, vel: np.ndarray) -> None:
    """Refuse joint rates beyond :data:`MAX_JOINT_RATE` at the samples (``vel``), the points and
    the middle of every interval (the samples may be coarser than the points)."""
    t = np.array([p.t for p in jt.points])
    _, at, _ = interpolant(np.concatenate([t, 0.5 * (t[1:] + t[:-1])]))
    rates = np.abs(np.concatenate([vel, at]))
    peak = rates.max(axis=0)
    if np.all(peak <= MAX_JOINT_RATE):  # False for NaN too
        return
    j = int(np.argmax(np.where(np.isfinite(peak), peak, np.inf)))
    unit = "m/s" if j in (jt.base_column(0), jt.base_column(1)) else "rad/s"
    raise ValueError(
        f"points: the trajectory moves {jt.joint_names[j]} at {peak[j]:.3g} {unit} (more than "
        f"{MAX_JOINT_RATE:g}); are positions in rad/m and time_from_start in seconds?")


def _step_violations(jt: JointTrajectory, first: np.ndarray, last: np.ndarray,
                     opts: CheckOptions) -> list[Violation]:
    """One ``velocity_step`` per joint whose velocity at the first point (from rest) or the last
    (to rest) exceeds the tolerance; ``first`` and ``last`` in file order (rad/s, m/s)."""
    tol = opts.velocity_step_tolerance
    t0, t1 = jt.points[0].t, jt.points[-1].t
    found = []
    for j, name in enumerate(jt.joint_names):
        at = [(t, abs(float(v)), where) for t, v, where in
              ((t0, first[j], "from rest at the first point"),
               (t1, last[j], "to rest after the last point")) if abs(float(v)) > tol]
        if not at:
            continue
        linear = any(jt.base_column(c) == j for c in (0, 1))
        found.append(Violation(
            kind="velocity_step", object=None,
            detail=f"{name} ({' and '.join(w for _, _, w in at)}: an unbounded acceleration)",
            first_time_s=round(float(at[0][0]), 6), count=len(at), duration_s=0.0,
            worst=max(v for _, v, _ in at), limit=float(tol), unit="m/s" if linear else "rad/s"))
    return found


def _break_by_step(ct, R: np.ndarray, com: np.ndarray, com_offset: np.ndarray, dv: np.ndarray,
                   dw: np.ndarray, opts: CheckOptions, margins: tuple[np.ndarray, ...],
                   k: int) -> None:
    """Set ``margins`` (normal, slip, tip) at sample ``k`` to :data:`UNBOUNDED_MARGIN` where
    the velocity step ``(dv, dw)`` of the tray (m/s, rad/s, world axes) breaks them.

    Under an impulse the specific force is ``dv_com / eps`` for ``eps -> 0``: the finite drive
    vanishes beside it, and every margin, homogeneous of degree one in the specific force and
    the angular acceleration, takes the sign of the impulse's own margin (``support_margins``
    of ``dv_com`` and ``dw``, m/s). ``com``: the assembly's centre of mass then, tray frame, m.
    """
    r_w = R @ com
    dv_com = R.T @ (dv + np.cross(dw, r_w))  # tray axes, m/s
    size = float(np.linalg.norm(dv_com)) + float(np.linalg.norm(dw)) * float(np.linalg.norm(com))
    if size == 0.0:
        return
    n_k, s_k, t_k = support_margins(dv_com, ct, mu_margin=opts.mu_margin, alpha_tray=R.T @ dw,
                                    com_offset=com_offset)
    arm = max(float(np.linalg.norm(np.asarray(ct.com) - ct.base)), 1e-3)  # tip margins: m^2/s
    for arr, m_k, scale in zip(margins, (n_k, s_k, min(t_k)), (size, size, size * arm),
                               strict=True):
        if float(m_k) < -_STEP_MARGIN_REL * scale:
            arr[k] = UNBOUNDED_MARGIN


@dataclass(frozen=True)
class CheckTrack:
    """What the check replayed, sample by sample: the robot, the tray and every liquid's water
    (for drawing a trajectory as the check sees it, e.g. the 3D view's playback).

    Attributes:
        t: (S,) sample times, s (``time_from_start``; the settling samples after the last point
            included).
        base: (S, 3) base pose ``(x, y, yaw)`` in the world, m and rad.
        q: (S, n_arm) arm joint angles in the robot's order, rad.
        tray_position: (S, 3) tray origin in the world, m.
        tray_rotation: (S, 3, 3) ``R_world_tray``.
        payload: the objects the check judged.
        liquids: the payload's liquids, by object index.
        surface_normals: (L, S, 3) each liquid's free-surface upward normal, tray axes.
        spill_margins: (L, S) each liquid's spill margin (1 calm, <= 0 at the rim).
    """

    t: np.ndarray
    base: np.ndarray
    q: np.ndarray
    tray_position: np.ndarray
    tray_rotation: np.ndarray
    payload: Payload
    liquids: tuple[int, ...]
    surface_normals: np.ndarray
    spill_margins: np.ndarray


def check_trajectory(
    traj: TrajectoryCheckRequest | JointTrajectory,
    robot: RobotModel | None = None,
    cup: CupConfig | None = None,
    options: CheckOptions | None = None,
    payload: Payload | CupConfig | list | None = None,
) -> CheckResult:
    """Replay ``traj`` through the kinematics, the water of every liquid and every contact.

    Args:
        traj: a validated file (:class:`TrajectoryCheckRequest`) or a bare trajectory.
        robot: the robot model; default :func:`controller.kinematics.default_model`.
        cup: one cup at the tray origin (the old argument; ``payload`` wins).
        options: replay options; default the file's ``options``.
        payload: the objects on the tray (a :class:`Payload`, a list of objects or a
            :class:`CupConfig`); default the file's ``payload``, else its ``cup``, else
            :class:`CupConfig` defaults. Each object's ``friction`` is its contact's coefficient.

    Returns:
        The verdict (:class:`CheckResult`), per object in ``objects``. Times are
        ``time_from_start`` seconds.

    Raises:
        ValueError: joints that are not the robot's (``joint_names: ...``), a payload that is
            invalid or off the robot's tray, a joint rate beyond
            :data:`MAX_JOINT_RATE` or a motion that is not finite (times or units wrong).
    """
    return check_with_track(traj, robot, cup, options, payload)[0]


def check_with_track(
    traj: TrajectoryCheckRequest | JointTrajectory,
    robot: RobotModel | None = None,
    cup: CupConfig | None = None,
    options: CheckOptions | None = None,
    payload: Payload | CupConfig | list | None = None,
) -> tuple[CheckResult, CheckTrack]:
    """:func:`check_trajectory`'s verdict and what it replayed (:class:`CheckTrack`); the same
    arguments and errors."""
    if isinstance(traj, JointTrajectory):
        traj = TrajectoryCheckRequest(joint_trajectory=traj)
    robot = robot or default_model()
    traj.joint_trajectory.require_arm(robot.joint_names)
    try:
        pl = as_payload(payload if payload is not None else
                        cup if cup is not None else traj.payload or traj.cup or CupConfig())
    except PayloadError as exc:
        raise ValueError(f"payload: {exc}") from None
    size = robot.config.tray.size
    pl.check((size[0], size[1]))
    liquids = pl.liquids()
    opts = options or traj.options
    jt = traj.joint_trajectory
    params = [SloshParams.from_cup(lq.cup) for lq in liquids]

    # 1-2. Interpolate and sample; then hold the last point for the settling time.
    t0, t1 = jt.points[0].t, jt.points[-1].t
    dt = 1.0 / opts.sample_rate_hz
    n_move = max(2, math.ceil((t1 - t0) / dt) + 1)
    t_move = np.linspace(t0, t1, n_move)
    dt_move = (t1 - t0) / (n_move - 1)
    interpolant = _interpolant(jt)
    pos, vel, acc = interpolant(t_move)
    cols = [jt.joint_names.index(n) for n in robot.joint_names]
    q, dq, ddq = pos[:, cols], vel[:, cols], acc[:, cols]
    base, dbase, ddbase = (np.zeros((n_move, 3)) for _ in range(3))
    for c in range(3):
        col = jt.base_column(c)
        if col is not None:
            base[:, c], dbase[:, c], ddbase[:, c] = pos[:, col], vel[:, col], acc[:, col]

    _check_rates(jt, interpolant, vel)

    # 3. Tray motion.
    mot = tray_motion(robot, base, dbase, ddbase, q, dq, ddq)
    if not all(np.all(np.isfinite(mot[k])) for k in ("v", "a", "w", "alpha")):
        raise ValueError("points: the trajectory's motion is not finite (points too close in "
                         "time?)")
    # Velocity steps from rest at the first point and to rest after the last: sample -> the
    # jump of the tray's (velocity, angular velocity), world axes.
    steps = _step_violations(jt, vel[0], vel[-1], opts)
    kicks: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    if np.any(np.abs(vel[0]) > opts.velocity_step_tolerance):
        kicks[0] = (mot["v"][0].copy(), mot["w"][0].copy())
    if np.any(np.abs(vel[-1]) > opts.velocity_step_tolerance):
        kicks[n_move - 1] = (-mot["v"][-1], -mot["w"][-1])
    n_settle = math.ceil(opts.settle_s / dt)
    t_all = np.concatenate([t_move, t1 + dt * np.arange(1, n_settle + 1)])
    step = np.concatenate([np.full(n_move - 1, dt_move), np.full(n_settle, dt)])
    R = np.concatenate([mot["R"], np.repeat(mot["R"][-1:], n_settle, axis=0)])

    def extend(key: str) -> np.ndarray:  # the robot stands still after the last point
        return np.concatenate([mot[key], np.zeros((n_settle, 3))])

    a_w, w_w, al_w, v_w = extend("a"), extend("w"), extend("alpha"), extend("v")
    w_cup = np.einsum("sji,sj->si", R, w_w)  # tray axes (= every container's axes)
    al_cup = np.einsum("sji,sj->si", R, al_w)

    # 4. Water of each liquid, driven by its own container's motion: one RK4 step per sample
    # interval, inputs averaged over its ends; kicked at a velocity step.
    S = t_all.size
    margins, angles, bob_shift, spilled, spill_notes, normals = [], [], [], [], [], []
    for lq, par in zip(liquids, params, strict=True):
        f_cup, _, _ = container_drive(R, a_w, w_w, al_w, lq.base)
        drive = WaterDrive(par)
        sim = drive.sim
        xs = np.zeros((S, 4))
        margin, angle = np.zeros(S), np.zeros(S)
        margin[0], angle[0] = sim.spill_margin, sim.angle_deg
        diverged_t = None
        for k in range(S - 1):
            if k in kicks:
                dv, dw = kicks[k]
                dv = dv + np.cross(dw, R[k] @ lq.base)  # the container's own jump
                drive.velocity_step(R[k].T @ dv, R[k].T @ dw)
            try:
                drive.step(step[k], 0.5 * (f_cup[k] + f_cup[k + 1]),
                           0.5 * (w_cup[k] + w_cup[k + 1]), 0.5 * (al_cup[k] + al_cup[k + 1]),
                           t_all[k + 1])
            except SloshDivergedError:  # the water is thrown out: spilled from here on
                diverged_t = float(t_all[k + 1])
                xs[k + 1:], margin[k + 1:], angle[k + 1:] = xs[k], SPILL_MARGIN_FLOOR, 180.0
                break
            xs[k + 1], margin[k + 1], angle[k + 1] = sim.x, sim.spill_margin, sim.angle_deg
        margins.append(np.maximum(margin, SPILL_MARGIN_FLOOR))
        normals.append(surface_normal(xs.T).T)
        angles.append(angle)
        bob_shift.append(par.slosh_mass * bob_offset(xs.T, par))  # kg m, (3, S), tray axes
        spilled.append(bool(sim.spilled) or diverged_t is not None)
        spill_notes.append(_spill_note(margin, f_cup, w_cup, kicks, t_all, diverged_t))

    # 5. Every contact at its assembly's centre of mass (its liquids' bob shift included).
    contacts = pl.contacts()
    cms = []
    for ct in contacts:
        shift = sum((bob_shift[i] for i in ct.liquids), np.zeros((3, S))) / ct.mass
        com = ct.com[:, None] + shift  # (3, S), tray frame
        r_w = np.einsum("sij,js->si", R, com)
        a_com = a_w + np.cross(al_w, r_w) + np.cross(w_w, np.cross(w_w, r_w))
        f_com = np.einsum("sji,sj->si", R, a_com + G_UP)
        normal, slip, tips = support_margins(f_com.T, ct, mu_margin=opts.mu_margin,
                                             alpha_tray=al_cup.T, omega_tray=w_cup.T,
                                             com_offset=shift[:2])
        tip = np.minimum.reduce([np.broadcast_to(t_, (S,)) for t_ in tips])
        normal = np.array(np.broadcast_to(normal, (S,)))  # writable copies
        slip = np.array(np.broadcast_to(slip, (S,)))
        for k, (dv, dw) in kicks.items():
            _break_by_step(ct, R[k], com[:, k], shift[:2, k], dv, dw, opts, (normal, slip, tip), k)
        cms.append((normal, slip, tip))

    single = len(pl.objects) == 1
    violations: list[Violation | None] = []
    for lq, margin, note in zip(liquids, margins, spill_notes, strict=True):
        violations.append(_violation(
            "spill", margin <= 0.0, t_all, dt, margin, "min", 0.0, "1",
            _named(lq.name, f"the free surface reached the rim{note}", single), lq.name))
    for ct, (normal, slip, tip) in zip(contacts, cms, strict=True):
        on = "the tray" if ct.support == "tray" else repr(ct.support)
        what = "the cup" if single else "it"
        violations += [
            _violation("slip", slip < 0.0, t_all, dt, slip, "min", 0.0, "m/s^2",
                       _named(ct.name, f"{what} slides on {on}", single), ct.name),
            _violation("tip", tip < 0.0, t_all, dt, tip, "min", 0.0, "m^2/s^2",
                       _named(ct.name, f"{what} tips over its base rim", single), ct.name),
            _violation("lift", normal <= 0.0, t_all, dt, normal, "min", 0.0, "m/s^2",
                       _named(ct.name, f"{what} leaves {on}", single), ct.name),
        ]
    c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
    base_v = c * dbase[:, 0] + s * dbase[:, 1]
    base_lat = -s * dbase[:, 0] + c * dbase[:, 1]
    violations += _limit_violations(robot, t_move, dt_move, q, dq, base_v, base_lat, dbase[:, 2],
                                  opts)
    violations += steps
    found = sorted((v for v in violations if v is not None), key=lambda v: v.first_time_s)

    tilt = np.degrees(tilts_of(R))
    liquid_of = {lq.object_index: i for i, lq in enumerate(liquids)}
    objects = []
    for j, (o, (normal, slip, tip)) in enumerate(zip(pl.objects, cms, strict=True)):
        li = liquid_of.get(j)
        own = [v for v in found if v is not None and v.object == o.name]
        objects.append(ObjectVerdict(
            name=o.name, liquid=li is not None, ok=not own,
            water_spilled=spilled[li] if li is not None else False,
            min_spill_margin=float(margins[li].min()) if li is not None else 1.0,
            max_slosh_deg=float(angles[li].max()) if li is not None else 0.0,
            min_slip_margin=float(slip.min()), min_tip_margin=float(tip.min()),
            min_normal_mps2=float(normal.min()),
            violations=sorted({v.kind for v in own})))
    def hold(a: np.ndarray) -> np.ndarray:  # the last point held for the settling samples
        return np.concatenate([a, np.repeat(a[-1:], n_settle, axis=0)])

    track = CheckTrack(
        t=t_all, base=hold(base), q=hold(q), tray_position=hold(mot["p"]), tray_rotation=R,
        payload=pl, liquids=tuple(lq.object_index for lq in liquids),
        surface_normals=np.array(normals).reshape(len(liquids), S, 3),
        spill_margins=np.array(margins).reshape(len(liquids), S))
    return CheckResult(
        spills=bool(found),
        water_spilled=any(spilled),
        min_spill_margin=float(min((m.min() for m in margins), default=1.0)),
        max_slosh_deg=float(max((a.max() for a in angles), default=0.0)),
        violations=found,
        duration_s=float(t1 - t0),
        checked_s=float(t_all[-1] - t0),
        samples=int(S),
        min_slip_margin=float(min(c[1].min() for c in cms)),
        min_tip_margin=float(min(c[2].min() for c in cms)),
        min_normal_mps2=float(min(c[0].min() for c in cms)),
        max_tray_speed_mps=float(np.linalg.norm(v_w, axis=1).max()),
        max_tray_acc_mps2=float(np.linalg.norm(a_w, axis=1).max()),
        max_tray_tilt_deg=float(tilt.max()),
        cup=pl.first_cup(),
        objects=objects,
    ), track


def _spill_note(margin: np.ndarray, f_cup: np.ndarray, w_cup: np.ndarray,
                kicks: dict[int, tuple[np.ndarray, np.ndarray]], t: np.ndarray,
                diverged_t: float | None) -> str:
    """What drove a liquid's first spill: the drive over the sample interval in which its
    surface first reached the rim (or the velocity step just before), and where its pendulum
    diverged; empty when it did not spill."""
    over = np.flatnonzero(margin <= 0.0)
    if over.size == 0:
        return ""
    k = int(over[0])  # >= 1: the water starts calm
    f = 0.5 * (f_cup[k - 1] + f_cup[k])
    w = 0.5 * (w_cup[k - 1] + w_cup[k])
    note = (f" under |f_cup| = {np.linalg.norm(f):.3g} m/s^2 ({np.linalg.norm(f[:2]):.3g} "
            f"across the cup), |omega| = {np.linalg.norm(w):.3g} rad/s")
    kicked = [j for j in kicks if j < k]
    if kicked:
        j = max(kicked)
        note += f", {t[k] - t[j]:.3g} s after the velocity step at {t[j]:.6g} s"
    if diverged_t is not None:
        note += f"; the slosh diverged at {diverged_t:.6g} s (the water is thrown out)"
    return note


def _named(name: str, text: str, single: bool) -> str:
    """A violation's detail: ``text``, prefixed by the object's name in a payload of several."""
    return text if single else f"{name}: {text}"


