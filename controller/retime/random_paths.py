"""Seeded random MoveIt-style trajectories for ``sloshless bench retime``.

A path through 2-6 joint-space waypoints from the arm's home (the arm joints moved at random
up to ``arm_step`` rad per waypoint, kept well inside their limits, then the wrist, the last
three joints, moved the least to bring the tray level: a carrying plan keeps it so), optionally
with a mobile base driving straight ahead or back along its heading (``base_x`` only: a
differential drive cannot move sideways, and a path that does is no timing's to fix). Timed as
a planner's time parameterisation would, at rest at both ends (:data:`TIMINGS`): each segment at
a nominal fraction of the robot's joint rate and base speed limits along a cubic spline through
the waypoints (``spline``), or time-optimally along that curve within that fraction of the
rate and acceleration limits, as MoveIt's default parameterisation (TOTG) does with its scaling
factors (``totg``); sampled at ``points`` instants with positions and velocities, as a
``JointTrajectory`` file.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import least_squares

from sloshless.controller.angles import tilts_of
from sloshless.controller.kinematics import RobotModel, default_model
from sloshless.controller.trajectory_check import tray_motion
from sloshless.controller.trajectory_schema import BASE_JOINTS

#: The wrist: the last joints, which level the tray after each random move.
WRIST_JOINTS = 3
#: Shares of ``arm_step``: the first joint (the arm's turn), the joints between it and the
#: wrist (they tilt the tray the most), the wrist.
_TURN_SHARE, _MID_SHARE, _WRIST_SHARE = 1.0, 0.6, 0.3


def step_shares(n_arm: int) -> np.ndarray:
    """Each arm joint's share of ``arm_step`` (root to tip) for an arm of ``n_arm`` joints."""
    if n_arm < WRIST_JOINTS + 1:
        raise ValueError(f"random paths need an arm of at least {WRIST_JOINTS + 1} joints (a "
                         f"wrist of {WRIST_JOINTS} to level the tray), the robot has {n_arm}")
    return np.array([_TURN_SHARE] + [_MID_SHARE] * (n_arm - 1 - WRIST_JOINTS)
                    + [_WRIST_SHARE] * WRIST_JOINTS)


#: How the original trajectory is timed: ``spline`` (each segment at a nominal fraction of the
#: rate limits, a cubic spline through the waypoints) or ``totg`` (MoveIt's default time
#: parameterisation, time-optimal along the path under the joints' rate and acceleration limits
#: scaled by ``nominal``, as MoveIt's velocity and acceleration scaling factors do).
TIMINGS = ("spline", "totg")


def random_trajectory(rng: np.random.Generator, points: int, waypoints: int, with_base: bool,
                      arm_step: float = 0.5, base_step: float = 0.8,
                      nominal: float = 0.6, robot: RobotModel | None = None,
                      max_tilt_deg: float = 8.0, tries: int = 500,
                      timing: str = "spline") -> dict:
    """One trajectory file (a dict: ``joint_names``, ``points``) whose tray stays within
    ``max_tilt_deg`` of level along the whole path (a planner's orientation constraint for a
    tray that carries cups; drawn again until it does).

    Args:
        rng: the random source.
        points: number of trajectory points (>= 2).
        waypoints: waypoints of the path (>= 2), the first at home.
        with_base: the base joints too (``base_x`` moving, ``base_y``, ``base_yaw`` at 0).
        arm_step: largest move of an arm joint between waypoints, rad.
        base_step: largest base move between waypoints, m.
        nominal: fraction of the robot's rate limits (each arm joint's; the base's speed) the
            segments are timed at.
        robot: the robot model (default :func:`default_model`).
        timing: one of :data:`TIMINGS`.

    Raises:
        RuntimeError: no level path in ``tries`` draws.
        ValueError: ``with_base`` for a fixed base, an arm without a wrist to level with, or
            an unknown ``timing``.
    """
    robot = robot or default_model()
    step_shares(robot.n_arm)
    if with_base and robot.description.base_limits is None:
        raise ValueError(f"with_base: the robot's base is {robot.base_kind}: it does not move")
    if timing not in TIMINGS:
        raise ValueError(f"timing: one of {', '.join(TIMINGS)}, got {timing!r}")
    for _ in range(tries):
        data = _draw(rng, points, waypoints, with_base, arm_step, base_step, nominal, robot,
                     timing)
        if _max_tilt_deg(robot, data) <= max_tilt_deg:
            return data
    raise RuntimeError(f"no path within {max_tilt_deg} deg of level in {tries} draws")


def _max_tilt_deg(robot: RobotModel, data: dict) -> float:
    pos = np.array([p["positions"] for p in data["points"]])
    idx = np.unique(np.linspace(0, len(pos) - 1, min(len(pos), 120)).astype(int))
    q = pos[idx][:, -robot.n_arm:]
    zeros = np.zeros((idx.size, 3))
    R = tray_motion(robot, zeros, zeros, zeros, q, np.zeros_like(q), np.zeros_like(q))["R"]
    return float(np.degrees(tilts_of(R)).max())


def _tray_normal(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    z = np.zeros((1, 3))
    rest = np.zeros((1, robot.n_arm))
    R = tray_motion(robot, z, z, z, q[None], rest, rest)["R"][0]
    return R[:, 2]


def _levelled(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """``q`` with the wrist (the last :data:`WRIST_JOINTS`) moved the least to bring the tray
    level."""
    k = q.size - WRIST_JOINTS

    def tilt(wrist: np.ndarray) -> np.ndarray:
        return _tray_normal(robot, np.concatenate([q[:k], wrist]))[:2]

    sol = least_squares(tilt, q[k:], xtol=1e-10, ftol=1e-10)
    return np.concatenate([q[:k], sol.x])


def _draw(rng: np.random.Generator, points: int, waypoints: int, with_base: bool,
          arm_step: float, base_step: float, nominal: float, robot: RobotModel,
          timing: str = "spline") -> dict:
    W = [np.array(robot.home, dtype=float)]
    base = [0.0]
    for _ in range(waypoints - 1):
        q = W[-1] + rng.uniform(-1.0, 1.0, robot.n_arm) * arm_step * step_shares(robot.n_arm)
        for i, (lower, upper) in enumerate(zip(robot.lower, robot.upper, strict=True)):
            if np.isfinite(lower) and np.isfinite(upper):
                pad = 0.15 * (upper - lower)
                q[i] = np.clip(q[i], lower + pad, upper - pad)
        W.append(_levelled(robot, q))
        base.append(base[-1] + (rng.uniform(-base_step, base_step) if with_base else 0.0))
    W = np.array(W)
    B = np.array(base)
    rates = nominal * np.asarray(robot.velocity_limits)
    seg = np.max(np.abs(np.diff(W, axis=0)) / rates, axis=1)
    if with_base:
        speed = float(robot.description.base_limits.speed.linear)
        seg = np.maximum(seg, np.abs(np.diff(B)) / (nominal * speed))
    seg = np.maximum(seg, 0.2) * 1.5  # room to speed up and slow down in each
    t = np.concatenate([[0.0], np.cumsum(seg)])
    cols = np.column_stack([B, np.zeros_like(B), np.zeros_like(B), W]) if with_base else W
    names = (list(BASE_JOINTS) if with_base else []) + list(robot.joint_names)
    spline = CubicSpline(t, cols, axis=0, bc_type="clamped")
    if timing == "totg":
        pos, vel, ts = _time_optimal(spline, t[-1], points, nominal, robot, with_base)
    else:
        ts = np.linspace(0.0, t[-1], points)
        pos, vel = spline(ts), spline(ts, 1)
    vel[0] = vel[-1] = 0.0
    return {"joint_names": names,
            "points": [{"positions": pos[k].tolist(), "velocities": vel[k].tolist(),
                        "time_from_start": float(ts[k])} for k in range(points)]}


def _time_optimal(spline: CubicSpline, length: float, points: int, nominal: float,
                  robot: RobotModel, with_base: bool) -> tuple[np.ndarray, ...]:
    """The curve of ``spline`` (parameter 0 to ``length``) timed time-optimally, rest to rest,
    within ``nominal`` times the joints' rate and acceleration limits (the base's speed and
    acceleration for ``base_x``; ``base_y``, ``base_yaw`` stand still), as MoveIt's default
    time parameterisation does: ``(positions, velocities, times)`` at ``points`` instants."""
    import toppra
    from toppra.constraint import JointAccelerationConstraint, JointVelocityConstraint

    d = robot.description
    vmax = list(robot.velocity_limits)
    amax = list(d.acceleration_limits)
    if with_base:
        lim = d.base_limits
        big = 1e3  # base_y, base_yaw: they do not move
        vmax = [float(lim.speed.linear), big, big, *vmax]
        amax = [float(lim.acceleration.linear), big, big, *amax]
    v = nominal * np.asarray(vmax, float)
    a = nominal * np.asarray(amax, float)
    ss = np.linspace(0.0, length, 200)
    path = toppra.SplineInterpolator(ss, spline(ss))
    algo = toppra.algorithm.TOPPRA(
        [JointVelocityConstraint(np.column_stack([-v, v])),
         JointAccelerationConstraint(np.column_stack([-a, a]))], path,
        gridpoints=np.linspace(0.0, length, 400), solver_wrapper="seidel")
    traj = algo.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise RuntimeError("toppra found no timing of the random path")
    ts = np.linspace(0.0, traj.duration, points)
    return traj(ts), traj(ts, 1), ts
