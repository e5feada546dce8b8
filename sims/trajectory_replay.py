"""Play a trajectory file (a MoveIt ``JointTrajectory``, optionally with the base joints) on the
pybullet twin and report what the payload did: per object the peak slip on its support, the
peak tilt, whether it fell and whether its water spilled.

The twin is driven by :class:`controller.trajectory_tracker.JointTrajectoryTracker` each control
tick (``TwinConfig.control_hz``), as the closed loop drives it: the file's curve (what
check-trajectory replays) as velocity commands with feedback on the tracking error, from the
file's first point (the base at its ``base_x``, ``base_y``, ``base_yaw``, else at the origin).
After the last point the robot holds still for ``settle_s`` (the water rings on and may still
spill), as check-trajectory's settle.

The twin's water (:class:`controller.water_drive.WaterDrive`) knows whether it reached the
rim, not how much poured out: ``spilled`` is that verdict (and a container that fell counts as
spilled), with the least spill margin; no volume is modelled.
"""

from __future__ import annotations

import math

from pydantic import BaseModel, Field

from sloshless.controller.cup import CupConfig
from sloshless.controller.kinematics import RobotModel, default_model
from sloshless.controller.payload import Payload
from sloshless.controller.replay import ReplayGains
from sloshless.controller.trajectory_schema import TrajectoryCheckRequest
from sloshless.controller.trajectory_tracker import JointTrajectoryTracker
from sloshless.sims.config import TwinConfig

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
    from sloshless.controller.retime.retimer import resolve_payload
    from sloshless.sims.twin import Twin

    robot = robot or default_model()
    pl = resolve_payload(request, payload, robot)
    cfg = config or TwinConfig()
    jt = request.joint_trajectory
    tracker = JointTrajectoryTracker(robot, jt, cfg.control_dt, gains)
    duration = tracker.duration_s
    hold = request.options.settle_s if settle_s is None else float(settle_s)
    twin = Twin(robot, pl, cfg)
    try:
        twin.reset(*tracker.start_state())
        tracker.set_goal(tracker.final_goal(), twin.state())
        for _ in range(int(math.ceil((duration + hold) / cfg.control_dt - 1e-9))):
            twin.apply(tracker.step(twin.state()))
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
        max_slip_mm=1e3 * m.max_cup_slip_m, fell=m.cup_fell,
        max_joint_error_rad=tracker.max_joint_error_rad,
        max_base_error_m=tracker.max_base_error_m, objects=objects)
