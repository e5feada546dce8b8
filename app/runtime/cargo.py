"""What the service carries and where it starts: the payload (or one cup) and the twin's reset.

A mixin of :class:`app.runtime.service.Runtime`: the changes run on the loop's thread (queued
there), between ticks; nothing changes on an error.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sloshless.app.errors import ConflictError, InvalidInputError
from sloshless.app.schemas import CupResponse, ResetResponse, payload_error_field
from sloshless.controller.cup import CupConfig
from sloshless.controller.payload import Payload

if TYPE_CHECKING:
    from sloshless.app.runtime.service import Runtime


class CargoMixin:
    """Payload and reset of the runtime (module docstring)."""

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
