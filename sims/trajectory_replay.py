"""Play a trajectory file (a MoveIt ``JointTrajectory``, optionally with the base joints) on the
pybullet twin and report what the payload did: per object the peak slip on its support, the
peak tilt, whether it fell and whether its water spilled.

The file's curve is what check-trajectory replays (:func:`controller.trajectory_check.
_interpolant`: quintic, cubic Hermite or clamped cubic through the points). The twin is driven
by velocity commands each control tick (``TwinConfig.control_hz``), as the closed loop drives
it: the reference velocity at the end of the tick (the twin's ``ramp`` actuation goes linearly
to it over the tick, so the tick's travel is the trapezoid of the reference's velocities) plus
proportional feedback on the tracking error (:class:`controller.replay.ReplayGains`: the arm
joints against the reference angles; the base's along-track, cross-track and heading errors in
its own frame), so integration differences do not add up. The base's forward speed and yaw
rate come from the file's ``base_x``, ``base_y``, ``base_yaw`` (world, m, rad): the forward
speed is the velocity along the heading (a sideways component is what check-trajectory calls
``nonholonomic``; a Jackal cannot follow it). Without base joints the base stands still at the
origin. After the last point the robot holds still for ``settle_s`` (the water rings on and
may still spill), as check-trajectory's settle.

The twin's water (:class:`controller.water_drive.WaterDrive`) knows whether it reached the
rim, not how much poured out: ``spilled`` is that verdict (and a container that fell counts as
spilled), with the least spill margin; no volume is modelled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, Field

from controller import kinova_j2n6s300 as kin
from controller.angles import wrap_angle
from controller.cup import CupConfig
from controller.interface import Command
from controller.kinematics import RobotModel, default_model
from controller.payload import Payload
from controller.replay import ReplayGains
from controller.trajectory_check import _interpolant
from controller.trajectory_schema import TrajectoryCheckRequest
from sims.config import TwinConfig

#: Peak slip above which a replay fails, m (issue 31: "without a spill or a slip over 5 mm").
MAX_SLIP_M = 0.005


class ReplayObject(BaseModel):
    """One payload object after the replay."""

    name: str
    max_slip_mm: float = Field(description="peak slip on its support since the start, mm")
    max_tilt_deg: float = Field(description="peak tilt on its support, deg")
    fell: bool = Field(description="it fell over, off its support or off the tray")
    liquid: bool = Field(description="it holds water")
    spilled: bool = Field(description="its water reached the rim (or it fell holding water)")
    min_spill_margin: float = Field(description="least 1 - rise / freeboard (1: no water)")
    max_slosh_deg: float = Field(description="largest slosh angle, deg")
    ok: bool = Field(description="no spill, not fallen, slip within the limit")


class ReplayReport(BaseModel):
    """The twin's verdict on a trajectory file (``sloshless sim replay --json``)."""

    passes: bool = Field(description="no object spilled or fell, and none slid more than "
                         "max_slip_mm")
    duration_s: float = Field(description="the file's duration, s")
    simulated_s: float = Field(description="simulated time, the settle included, s")
    max_slip_mm_allowed: float = Field(description="the slip limit, mm")
    spilled: bool
    first_spill_t: float | None = Field(description="time of the first spill, s (from the "
                                        "file's first point)")
    max_slip_mm: float
    fell: bool
    max_joint_error_rad: float = Field(description="largest arm tracking error, rad")
    max_base_error_m: float = Field(description="largest base position tracking error, m")
    objects: list[ReplayObject]


@dataclass(frozen=True)
class _Reference:
    """The file's base and arm reference at times ``t`` (s from its first point)."""

    evaluate: object
    t0: float
    base_cols: tuple[int | None, int | None, int | None]
    arm_cols: list[int]

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(base pose, base pose rate, q, dq)`` at ``t`` (held at the end beyond it)."""
        pos, vel, _ = self.evaluate(np.array([self.t0 + t]))
        pos, vel = pos[0], vel[0]
        base = np.zeros(3)
        dbase = np.zeros(3)
        for c, col in enumerate(self.base_cols):
            if col is not None:
                base[c], dbase[c] = pos[col], vel[col]
        return base, dbase, pos[self.arm_cols], vel[self.arm_cols]


def replay_trajectory(request: TrajectoryCheckRequest, robot: RobotModel | None = None,
                      payload: Payload | CupConfig | list | None = None,
                      config: TwinConfig | None = None, gains: ReplayGains | None = None,
                      settle_s: float | None = None,
                      max_slip_m: float = MAX_SLIP_M) -> ReplayReport:
    """Play ``request`` on a fresh twin (module docstring).

    Args:
        request: the validated trajectory file.
        robot: the robot model (default :func:`default_model`).
        payload: the objects instead of the file's (its ``payload`` or ``cup``, else the
            default cup).
        config: the twin's settings (default :class:`TwinConfig`).
        gains: the tracking feedback (default :class:`ReplayGains`).
        settle_s: the hold after the last point, s (default the file's ``options.settle_s``).
        max_slip_m: the slip limit, m.

    Raises:
        ValueError: the payload does not fit, the first point is outside the joint limits.
    """
    from controller.retime.retimer import resolve_payload
    from sims.twin import Twin

    robot = robot or default_model()
    pl = resolve_payload(request, payload, robot)
    cfg = config or TwinConfig()
    g = gains or ReplayGains()
    jt = request.joint_trajectory
    t_first, t_last = jt.points[0].t, jt.points[-1].t
    ref = _Reference(_interpolant(jt), t_first, tuple(jt.base_column(c) for c in range(3)),
                     [jt.joint_names.index(n) for n in kin.ARM_JOINTS])
    duration = t_last - t_first
    hold = request.options.settle_s if settle_s is None else float(settle_s)
    dt = cfg.control_dt
    twin = Twin(robot, pl, cfg)
    try:
        base0, _, q0, _ = ref.at(0.0)
        twin.reset(base0, q0)
        steps = int(math.ceil((duration + hold) / dt - 1e-9))
        joint_err = base_err = 0.0
        for _ in range(steps):
            state = twin.state()
            t = float(state.t)
            base_now, _, q_now, _ = ref.at(min(t, duration))
            base_next, dbase_next, _, dq_next = ref.at(min(t + dt, duration))
            if t + dt > duration:
                dbase_next, dq_next = np.zeros(3), np.zeros_like(dq_next)
            pose = np.asarray(state.base_pose, float)
            c, s = math.cos(pose[2]), math.sin(pose[2])
            # the reference's forward speed along its own heading, and its yaw rate
            v = math.cos(base_next[2]) * dbase_next[0] + math.sin(base_next[2]) * dbase_next[1]
            omega = float(dbase_next[2])
            dx, dy = base_now[0] - pose[0], base_now[1] - pose[1]
            e_along, e_cross = c * dx + s * dy, -s * dx + c * dy
            e_head = wrap_angle(float(base_now[2] - pose[2]))
            v += g.along * e_along
            omega += g.heading * e_head + g.cross * v * e_cross
            q = np.asarray(state.q, float)
            e_q = np.array([wrap_angle(float(e)) for e in q_now - q])
            joint_err = max(joint_err, float(np.abs(e_q).max()))
            base_err = max(base_err, math.hypot(dx, dy))
            twin.apply(Command(float(v), float(omega), dq_next + g.joints * e_q))
            twin.step()
        simulated = twin.t
        m = twin.metrics()
    finally:
        twin.close()
    liquid = {o.name: o.liquid is not None for o in pl.objects}
    objects = []
    for o in m.objects:
        ok = not o.spilled and not o.fell and o.max_slip_m <= max_slip_m
        objects.append(ReplayObject(
            name=o.name, max_slip_mm=1e3 * o.max_slip_m, max_tilt_deg=o.max_tilt_deg,
            fell=o.fell, liquid=liquid.get(o.name, False), spilled=o.spilled,
            min_spill_margin=o.min_spill_margin, max_slosh_deg=o.max_slosh_deg, ok=ok))
    return ReplayReport(
        passes=all(o.ok for o in objects), duration_s=duration, simulated_s=simulated,
        max_slip_mm_allowed=1e3 * max_slip_m, spilled=m.spilled, first_spill_t=m.first_spill_t,
        max_slip_mm=1e3 * m.max_cup_slip_m, fell=m.cup_fell, max_joint_error_rad=joint_err,
        max_base_error_m=base_err, objects=objects)
