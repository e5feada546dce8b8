"""The spill check of trajectories (``POST /api/trajectories/check``) against the payload carried
now, as the controllers model it. A mixin of the runtime and of the loop process's client: the
check runs where it is asked (one at a time, on a robot model of its own), never in the loop.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import TYPE_CHECKING

from sloshless.app.errors import InvalidInputError
from sloshless.app.schemas import payload_error_field
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.payload import as_payload
from sloshless.controller.trajectory_check import CheckTrack, check_with_track
from sloshless.controller.trajectory_schema import CheckResult, TrajectoryCheckRequest

if TYPE_CHECKING:
    from sloshless.sims.loop import Scene


def trajectory_error(msg: str) -> tuple[str, str]:
    """``(message, field)`` of a check's or a retiming's refusal: the trajectory's joints
    (``joint_names: ...``), the cup, else the body."""
    if msg.startswith("joint_names: "):
        return msg.removeprefix("joint_names: "), "joint_trajectory.joint_names"
    return msg, "cup" if "cup" in msg else "body"


class TrajectoryChecks:
    """``check_trajectory`` for a class with ``robot`` and ``scene``."""

    robot: RobotModel
    scene: Scene

    def _init_checks(self) -> None:
        self._check_lock = threading.Lock()
        self._check_model: RobotModel | None = None

    @contextlib.contextmanager
    def check_robot(self) -> Iterator[RobotModel]:
        """The trajectory work's own robot model (made on first use; never the control loop's,
        whose pinocchio data the loop's telemetry uses), held by one caller at a time."""
        with self._check_lock:
            if self._check_model is None:
                self._check_model = RobotModel(self.robot.config)
            yield self._check_model

    def check_trajectory(self, req: TrajectoryCheckRequest) -> CheckResult:
        """The spill check of ``req`` with its payload (or cup), else the payload carried now, as
        the controllers model it (the tray contacts' friction scaled as the scene's, either way).
        One check at a time, on a robot model of its own (never the control loop's).

        Raises:
            InvalidInputError: the check refuses the input (e.g. a payload off the tray).
        """
        return self.check_with_track(req)[0]

    def check_with_track(self, req: TrajectoryCheckRequest) -> tuple[CheckResult, CheckTrack]:
        """:meth:`check_trajectory`'s verdict and what the check replayed (its robot, tray and
        water, sample by sample: :class:`CheckTrack`)."""
        with self.check_robot() as robot:
            given = req.payload or req.cup
            try:
                payload = (self.scene.model if given is None else
                           as_payload(given).with_tray_friction(self.scene.tray_friction))
                return check_with_track(req, robot=robot, payload=payload)
            except ValueError as exc:
                msg = str(exc).removeprefix("payload: ")
                if msg.startswith("payload["):
                    objects = list(req.payload.objects) if req.payload is not None else []
                    field, reason = payload_error_field(msg, objects)
                    raise InvalidInputError(reason, field=field.replace("objects", "payload", 1))\
                        from None
                raise InvalidInputError(*trajectory_error(str(exc))) from None
