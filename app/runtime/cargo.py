"""What the service carries and where it starts: the payload (or one cup), the twin's reset, and
the spill check of trajectories against the payload carried now.

A mixin of :class:`app.runtime.service.Runtime`: the changes run on the loop's thread (queued
there), between ticks; nothing changes on an error.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

from app.errors import ConflictError, InvalidInputError
from app.schemas import CupResponse, ResetResponse, payload_error_field
from controller.cup import CupConfig
from controller.kinematics import RobotModel
from controller.payload import Payload, as_payload
from controller.trajectory_check import check_trajectory
from controller.trajectory_schema import CheckResult, TrajectoryCheckRequest

if TYPE_CHECKING:
    from app.runtime.service import Runtime


class CargoMixin:
    """Payload, reset and trajectory check of the runtime (module docstring)."""

    def _init_cargo(self: Runtime) -> None:
        self._check_lock = threading.Lock()
        self._check_model: RobotModel | None = None

    @property
    def payload(self: Runtime) -> Payload:
        """The objects on the tray now (the truth the twin simulates)."""
        return self.scene.payload

    @property
    def cup(self: Runtime) -> CupConfig:
        """The first object as a cup (the one-cup view of ``/api/cup``)."""
        return self.scene.payload.first_cup()

    def reset(self: Runtime) -> ResetResponse:
        """Put the twin back at the scenario's start; cancels every goal.

        Raises:
            ConflictError: the bridge is a real robot.
        """
        if not self.bridge.simulated:
            raise ConflictError(f"reset needs the sim bridge; this service drives the "
                                f"{self.bridge.name} bridge")
        return self._in_loop(self._do_reset)

    def _do_reset(self: Runtime) -> ResetResponse:
        t_before = self._t
        state = self.bridge.reset()
        canceled = self.goals.end_all("canceled", "reset", self._t)
        self.loop.restart(float(state.t))
        self._telemetry.reset()
        removed = self.obstacles.after_reset(t_before - self._t, state)
        return ResetResponse(t=self._t, base_pose=[float(v) for v in state.base_pose],
                             q=[float(v) for v in state.q], canceled=canceled,
                             obstacles_removed=removed)

    def set_cup(self: Runtime, cup: CupConfig) -> CupResponse:
        """Carry one cup (a one-object payload at the tray origin): :meth:`set_payload`.

        Raises:
            ConflictError: a goal is pending or active.
            InvalidInputError: the cup does not fit on the tray.
        """
        applied = self.set_payload(Payload.from_cup(cup))
        return CupResponse(cup=cup, water_mass_kg=cup.water_mass, freeboard_m=cup.freeboard,
                           applied_to=applied)

    def set_payload(self: Runtime, payload: Payload) -> list[str]:
        """Carry ``payload`` from now on: the twin (sim bridge), the controllers (rebuilt on the
        next goal, planning with the scene's model of it), the braking and the telemetry.
        Nothing changes on an error.

        Returns:
            What it was applied to.

        Raises:
            ConflictError: a goal is pending or active.
            InvalidInputError: the payload does not fit on this robot's tray.
        """
        self._require_running()
        self._no_goal_unfinished()
        tray = self.robot.config.tray.size
        try:
            payload.check((tray[0], tray[1]))
        except ValueError as exc:
            field, reason = payload_error_field(str(exc), list(payload.objects))
            raise InvalidInputError(reason, field=field) from None
        applied = self._in_loop(lambda: self._do_set_payload(payload))
        # a new payload is a new NMPC (compiled once per payload geometry, tens of seconds cold):
        # build the default controller now, in the background, so the next goal starts at once
        if self._warm_enabled:
            self._warm_in_background()
        return applied

    def _no_goal_unfinished(self: Runtime) -> None:
        if self.goals.has_unfinished():
            raise ConflictError("cannot change the payload while a goal is pending or active")

    def _do_set_payload(self: Runtime, payload: Payload) -> list[str]:
        self._no_goal_unfinished()  # again on the loop thread: a goal may have come in between
        scene = self.scene.with_payload(payload)
        self.bridge.set_payload(payload)
        self.controllers.set_scene(scene)
        self.loop.set_scene(scene)
        self._telemetry.set_payload(payload)
        self.obstacles.set_payload(payload)
        return (["bridge"] if self.bridge.simulated else []) + ["controllers", "telemetry"]

    def check_trajectory(self: Runtime, req: TrajectoryCheckRequest) -> CheckResult:
        """The spill check of ``req`` with its payload (or cup), else the payload carried now, as
        the controllers model it (the tray contacts' friction scaled as the scene's, either way).
        One check at a time, on a robot model of its own (never the control loop's).

        Raises:
            InvalidInputError: the check refuses the input (e.g. a payload off the tray).
        """
        with self._check_lock:
            if self._check_model is None:
                self._check_model = RobotModel(self.robot.config)
            given = req.payload or req.cup
            try:
                payload = (self.scene.model if given is None else
                           as_payload(given).with_tray_friction(self.scene.tray_friction))
                return check_trajectory(req, robot=self._check_model, payload=payload)
            except ValueError as exc:
                msg = str(exc).removeprefix("payload: ")
                if msg.startswith("payload["):
                    objects = list(req.payload.objects) if req.payload is not None else []
                    field, reason = payload_error_field(msg, objects)
                    raise InvalidInputError(reason, field=field.replace("objects", "payload", 1))\
                        from None
                raise InvalidInputError(str(exc), field="cup" if "cup" in str(exc) else "body") \
                    from None
