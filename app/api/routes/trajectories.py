"""``POST /api/trajectories/check``: the spill check of a posted joint trajectory.

The body is a MoveIt-style ``JointTrajectory`` (base as joints ``base_x``, ``base_y``,
``base_yaw`` plus the arm joints, by name), optionally with a cup and replay options; see
:mod:`controller.trajectory_schema`. Without a cup the check uses the cup the service carries
now. Nothing about the running robot changes.
"""

from __future__ import annotations

from fastapi import APIRouter

from app.api.deps import AuthDep, RuntimeDep
from app.api.routes.common import errors
from controller.trajectory_schema import CheckResult, TrajectoryCheckRequest

router = APIRouter(prefix="/trajectories", tags=["trajectories"], dependencies=[AuthDep])


@router.post("/check", response_model=CheckResult, responses=errors(400, 401, 413, 422))
def check(body: TrajectoryCheckRequest, runtime: RuntimeDep) -> CheckResult:
    """Replay the trajectory through the kinematics, the water and the cup's contact; the
    verdict lists every violation (spill, slip, tip, joint and base limits)."""
    return runtime.check_trajectory(body)
