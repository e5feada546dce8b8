"""``POST /api/trajectories/check``: the spill check of a posted joint trajectory;
``POST /api/trajectories/retime``: the same path retimed so that it passes
(:mod:`controller.retime`); ``POST /api/trajectories/execute``: one that passes run on the robot
through the control loop, as a goal; ``/api/trajectories/playback``: one played in the 3D view
as the check sees it (a ghost of the robot, the water tilting), started, followed and stopped.

The body is a MoveIt-style ``JointTrajectory`` (base as joints ``base_x``, ``base_y``,
``base_yaw`` plus the arm joints, by name), optionally with a cup and replay options; see
:mod:`controller.trajectory_schema`. Without a cup the check uses the cup the service carries
now. Only ``execute`` moves the robot.
"""

from __future__ import annotations

import threading

from fastapi import APIRouter, Request
from pydantic import BaseModel, Field

from sloshless.app.api.deps import AuthDep, RuntimeDep
from sloshless.app.api.routes.common import errors
from sloshless.app.errors import ConflictError, InvalidInputError
from sloshless.app.goals import goal_response
from sloshless.app.runtime.trajectories import trajectory_error
from sloshless.app.schemas import GoalResponse
from sloshless.controller.trajectory_schema import (
    CheckResult,
    JointTrajectory,
    TrajectoryCheckRequest,
)

router = APIRouter(prefix="/trajectories", tags=["trajectories"], dependencies=[AuthDep])


@router.post("/check", response_model=CheckResult, responses=errors(400, 401, 413, 422))
def check(body: TrajectoryCheckRequest, runtime: RuntimeDep) -> CheckResult:
    """Replay the trajectory through the kinematics, the water and the cup's contact; the
    verdict lists every violation (spill, slip, tip, joint and base limits)."""
    return runtime.check_trajectory(body)


class RetimeResponse(BaseModel):
    """The retimed trajectory and its report.

    Attributes:
        joint_trajectory: the same path with the new timing (positions, velocities and
            accelerations at every point), the body's joint names.
        duration_s: its duration, s.
        original_duration_s: the posted one's, s.
        solve_ms: the retiming's wall time, its last check left out, ms.
        passes: the retimed trajectory violates nothing.
        verdict: check-trajectory's verdict on it.
        original: the verdict on the posted one.
    """

    joint_trajectory: JointTrajectory
    duration_s: float = Field(description="s")
    original_duration_s: float = Field(description="s")
    solve_ms: float = Field(description="ms")
    passes: bool
    verdict: CheckResult
    original: CheckResult


_retime_lock = threading.Lock()


@router.post("/retime", response_model=RetimeResponse, responses=errors(400, 401, 413, 422))
def retime(body: TrajectoryCheckRequest, runtime: RuntimeDep) -> RetimeResponse:
    """Retime the posted trajectory on the same path, as fast as the robot and every contact
    allow with the water kept in, for its payload (or cup), else the payload carried now as the
    controllers model it. One at a time, on a robot model of its own; the robot is not moved."""
    from sloshless.controller.kinematics import RobotModel
    from sloshless.controller.payload import as_payload
    from sloshless.controller.retime import retime as retime_path

    given = body.payload or body.cup
    with _retime_lock:
        try:
            payload = (runtime.scene.model if given is None else
                       as_payload(given).with_tray_friction(runtime.scene.tray_friction))
            res = retime_path(body, robot=RobotModel(runtime.robot.config), payload=payload)
        except ValueError as exc:
            raise InvalidInputError(*trajectory_error(str(exc))) from None
    return RetimeResponse(
        joint_trajectory=res.request.joint_trajectory, duration_s=res.duration_s,
        original_duration_s=res.original_duration_s, solve_ms=res.solve_ms,
        passes=res.passes, verdict=res.verdict, original=res.original)


class TrajectoryExecuteRequest(TrajectoryCheckRequest):
    """A trajectory to run (the check's body), and how.

    Attributes:
        timeout_s: the goal's timeout, s (default: the file's duration and settle time plus
            10 s).
        allow_spill: run it even when the check says it spills or breaks a limit (for a test
            rig; never with water on the tray).
    """

    timeout_s: float | None = Field(None, gt=0.0, le=3600.0, description="s")
    allow_spill: bool = False


@router.post("/execute", response_model=GoalResponse, status_code=201,
             responses=errors(400, 401, 409, 413, 422),
             summary="Run a trajectory on the robot (a goal)")
def execute(body: TrajectoryExecuteRequest, runtime: RuntimeDep) -> GoalResponse:
    """Check the trajectory (as ``/check``), then run it on the robot through the control loop:
    the arm joints (and the base, given as ``base_x``, ``base_y``, ``base_yaw``) follow the
    file's curve with feedback, supervised, e-stoppable and recorded like every goal; the goal
    is the tray where the file ends, and its finished message says how closely the file was
    followed. Refused with 422 when the check finds a violation (retime it first, ``/retime``)
    unless ``allow_spill``; with 409 during an e-stop, while a goal is active or pending, or
    when the robot does not stand where the trajectory starts (within 0.05 rad per joint and
    0.05 m)."""
    verdict = runtime.check_trajectory(body)
    if verdict.spills and not body.allow_spill:
        raise InvalidInputError(
            f"the trajectory does not pass the check: "
            f"{verdict.first_violation() or 'it breaks a limit'}; retime it "
            "(POST /api/trajectories/retime) first", field="joint_trajectory")
    return goal_response(runtime.execute_trajectory(body, body.timeout_s))


class TrajectoryPlayRequest(TrajectoryCheckRequest):
    """A trajectory to play in the 3D view (the check's body), and how.

    Attributes:
        speed: playback speed, times real time.
        loop: play it again and again until stopped.
        label: what to call it (the page: the file's name, "retimed").
    """

    speed: float = Field(1.0, ge=0.05, le=10.0, description="times real time")
    loop: bool = False
    label: str = Field("", max_length=120)


class PlaybackStatus(BaseModel):
    """What the 3D view plays.

    Attributes:
        playing: a trajectory is shown (playing, or holding its last frame).
        label: its label.
        t_s: where it is, s from its start.
        played_s: its length as played: the trajectory and the check's settling time, s.
        frames: frames drawn at the view's rate.
        speed: times real time.
        loop: it loops.
        verdict: the check's verdict on it (None when nothing plays).
    """

    playing: bool
    label: str = ""
    t_s: float = Field(0.0, description="s")
    played_s: float = Field(0.0, description="s")
    frames: int = 0
    speed: float = 1.0
    loop: bool = False
    verdict: CheckResult | None = None


def _viewer(request: Request):
    viewer = getattr(request.app.state, "viewer", None)
    if viewer is None or viewer.server is None:
        raise ConflictError("the 3D view is off (settings.viewer): nothing can be played",
                            field="viewer")
    return viewer


def _status(viewer) -> PlaybackStatus:
    p, t = viewer.playback_status()
    if p is None:
        return PlaybackStatus(playing=False)
    return PlaybackStatus(playing=True, label=p.frames.label, t_s=t,
                          played_s=p.frames.duration_s, frames=int(p.frames.t.size),
                          speed=p.speed, loop=p.loop, verdict=p.verdict)


@router.post("/playback", response_model=PlaybackStatus, responses=errors(400, 401, 409, 413, 422),
             summary="Play a trajectory in the 3D view")
def play(body: TrajectoryPlayRequest, request: Request, runtime: RuntimeDep) -> PlaybackStatus:
    """Check the trajectory (as ``/check``) and play it in the 3D view from now: a translucent
    ghost of the robot follows it with the payload the check judged, each liquid's surface
    tilted as the check's pendulum has it and coloured by its spill margin (red at the rim),
    then holds the last frame. The robot is not moved. Replaces what plays; 409 when the 3D
    view is off."""
    viewer = _viewer(request)
    verdict, track = runtime.check_with_track(body)
    viewer.play_trajectory(track, body.label, body.speed, body.loop, verdict)
    return _status(viewer)


@router.get("/playback", response_model=PlaybackStatus, responses=errors(401, 409))
def playback(request: Request) -> PlaybackStatus:
    """What the 3D view plays, and where it is."""
    return _status(_viewer(request))


@router.delete("/playback", response_model=PlaybackStatus, responses=errors(401, 409))
def stop_playback(request: Request) -> PlaybackStatus:
    """Hide the played trajectory's ghost: nothing plays."""
    viewer = _viewer(request)
    viewer.stop_playback()
    return _status(viewer)
