"""The service's obstacles: what REST, the 3D view and motion capture change, checked against the
robot and applied to the twin and the closed loop in one place.

Every change runs on the control loop's thread (the runtime queues it there): the new list is
validated (one line naming the obstacle and the field), refused when the robot is inside one now,
and then applied to the bridge (the twin's bodies) and to the loop's scene, which feeds the
controllers every tick and the telemetry. Nothing changes on an error.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from sloshless.app.bridges.base import RobotBridge
from sloshless.app.errors import ConflictError, InvalidInputError, NotFoundError
from sloshless.app.schemas import ObstacleFrame, ObstaclesResponse
from sloshless.controller.interface import RobotState
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.obstacles import (
    MAX_SCENE_OBSTACLES,
    Obstacle,
    ObstacleError,
    parse_obstacles,
)
from sloshless.controller.payload import Payload
from sloshless.controller.robot_spheres import robot_spheres, sphere_centres
from sloshless.sims.closed_loop import ClosedLoop

if TYPE_CHECKING:
    from sloshless.app.runtime.service import Runtime

log = logging.getLogger(__name__)

Change = Callable[[list[Obstacle]], list[Obstacle]]


class ObstacleBook:
    """The obstacles of one service run (module docstring).

    Args:
        robot: the kinematic model (the robot's covering spheres).
        bridge: the robot bridge (its tracks; the twin's bodies).
        loop: the closed loop whose scene holds the obstacles.
    """

    def __init__(self, robot: RobotModel, bridge: RobotBridge, loop: ClosedLoop) -> None:
        self.robot = robot
        self.bridge = bridge
        self.loop = loop
        #: the scenario's own obstacles: a reset starts their motions over
        self._scenario = tuple(loop.scene.obstacles)
        self._spheres = robot_spheres(robot, loop.scene.payload)

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        return self.loop.scene.obstacles

    def set_payload(self, payload: Payload) -> None:
        """The robot's covering spheres with ``payload`` on the tray."""
        self._spheres = robot_spheres(self.robot, payload)

    def response(self, t: float, applied: list[str] | None = None) -> ObstaclesResponse:
        """The obstacles now (their motion in bridge time ``t``, s)."""
        return ObstaclesResponse(obstacles=list(self.obstacles), t=t, applied_to=applied or [])

    # ----------------------------------------------------------------- checks (any thread)
    def tracked_names(self) -> set[str]:
        """The obstacles motion capture places (REST and the 3D view cannot move them)."""
        return {t.name for t in self.bridge.tracks()}

    def not_tracked(self, name: str) -> None:
        if name in self.tracked_names():
            raise ConflictError(f"obstacle {name!r} is tracked by motion capture "
                                "(rosbridge.mocap.obstacles): its poses place it")

    def require(self, name: str) -> None:
        if all(o.name != name for o in self.obstacles):
            raise NotFoundError(f"no obstacle named {name!r}")

    @staticmethod
    def adding(ob: Obstacle) -> Change:
        return lambda obs: [*obs, ob]

    @staticmethod
    def putting(name: str, ob: Obstacle) -> Change:
        """Replace (or add) the obstacle called ``name`` by ``ob``.

        Raises:
            InvalidInputError: ``ob.name`` is not ``name``.
        """
        if ob.name != name:
            raise InvalidInputError(f"the body's name {ob.name!r} is not the path's {name!r}",
                                    field="name")

        def change(obs: list[Obstacle]) -> list[Obstacle]:
            out = [ob if o.name == name else o for o in obs]
            return out if any(o.name == name for o in obs) else [*out, ob]

        return change

    @staticmethod
    def removing(name: str) -> Change:
        return lambda obs: [o for o in obs if o.name != name]

    # ----------------------------------------------------------------- the loop's thread
    def change(self, change: Change, state: RobotState) -> list[str]:
        """Apply ``change`` with the robot in ``state`` (module docstring); what it was applied
        to.

        Raises:
            InvalidInputError: a bad list, too many obstacles, or the robot inside one now.
        """
        try:
            new = parse_obstacles(change(list(self.obstacles)))
        except ObstacleError as exc:
            raise InvalidInputError(str(exc), field="obstacles") from None
        unseen = self.tracked_names() - {o.name for o in new}  # their places are kept free
        if len(new) + len(unseen) > MAX_SCENE_OBSTACLES:
            raise InvalidInputError(f"obstacles: at most {MAX_SCENE_OBSTACLES}, and "
                                    f"{len(unseen)} more are tracked by motion capture (not "
                                    "seen yet)", field="obstacles")
        for i, ob in enumerate(new):
            inside = self.robot_inside(ob, state)
            if inside is not None:
                raise InvalidInputError(f"obstacles[{i}] ({ob.name}): position: the robot "
                                        f"is inside it now ({inside})", field="position")
        try:
            self._apply(tuple(new))
        except ValueError as exc:
            raise InvalidInputError(str(exc), field="obstacles") from None
        return (["bridge"] if self.bridge.simulated else []) + ["controllers", "telemetry"]

    def _apply(self, obstacles: tuple[Obstacle, ...]) -> None:
        """The one place the scene's obstacles change (REST, motion capture, reset): the twin's
        bodies (sim bridge), then the loop's scene."""
        self.bridge.set_obstacles(obstacles)
        self.loop.set_obstacles(obstacles)

    def track(self, tracked: tuple[Obstacle, ...]) -> None:
        """The bridge's tracked obstacles (motion capture) replace the scene's of the same
        names, the others stay; a new track is added. Unchanged ones change nothing."""
        current = self.obstacles
        by_name = {o.name: o for o in tracked}
        if all(by_name.get(o.name, o) is o for o in current) and \
                len(by_name.keys() - {o.name for o in current}) == 0:
            return
        new = [by_name.pop(o.name, o) for o in current]
        new += list(by_name.values())
        if len(new) > MAX_SCENE_OBSTACLES:  # the REST refuses to fill tracked slots: not here
            log.error("%d obstacles, more than %d: the last tracked ones are left out", len(new),
                      MAX_SCENE_OBSTACLES)
            new = new[:MAX_SCENE_OBSTACLES]
        self._apply(tuple(new))

    def after_reset(self, dt: float, state: RobotState) -> list[str]:
        """The obstacles on the clock a reset restarted (``dt`` s back): the scenario's own, as
        it lists them, start over with it; the ones added or changed since (REST, the 3D view)
        stay where they are and move on as they were moving (:meth:`Obstacle.rebased`). One of
        those the robot, back at its start, would be inside is removed; their names."""
        kept, removed = [], []
        for ob in self.obstacles:
            if ob in self._scenario:
                kept.append(ob)
                continue
            ob = ob.rebased(dt)
            if self.robot_inside(ob, state) is None:
                kept.append(ob)
            else:
                removed.append(ob.name)
        if tuple(kept) != self.obstacles:
            self._apply(tuple(kept))
        return removed

    def robot_inside(self, ob: Obstacle, state: RobotState) -> str | None:
        """The name of a covering sphere of the robot (in ``state``) inside ``ob``, or None."""
        centres = sphere_centres(self.robot, self._spheres, state.base_pose, state.q)
        for sp, c in zip(self._spheres, centres, strict=True):
            if ob.distance(c, state.t) < sp.radius:
                return sp.name
        return None

    def frames(self, state: RobotState) -> list[ObstacleFrame]:
        """Each obstacle now and its clearance from the robot, for telemetry."""
        obstacles = self.obstacles
        if not obstacles:
            return []
        centres = sphere_centres(self.robot, self._spheres, state.base_pose, state.q)
        t = float(state.t)
        out = []
        for ob in obstacles:
            clearance = min(ob.distance(c, t) - sp.radius
                            for sp, c in zip(self._spheres, centres, strict=True))
            out.append(ObstacleFrame(
                name=ob.name, shape=ob.shape, position=ob.position_at(t).tolist(),
                velocity=ob.velocity_at(t).tolist(), radius=ob.radius, height=ob.height,
                size=list(ob.size) if ob.size else None, clearance_m=float(clearance)))
        return out


class ObstacleRoutes:
    """What routes may do with the obstacles: a mixin of :class:`app.runtime.service.Runtime`;
    every change runs on the loop's thread (:meth:`ObstacleBook.change`)."""

    def obstacles_response(self: Runtime, applied: list[str] | None = None) -> ObstaclesResponse:
        """The obstacles now (their motion in bridge time)."""
        return self.obstacles.response(self._t, applied)

    def add_obstacle(self: Runtime, ob: Obstacle) -> ObstaclesResponse:
        """Add ``ob`` (its ``launch_t`` counted from now).

        Raises:
            InvalidInputError: its name is taken, too many obstacles, or the robot is in it.
            ConflictError: its name is a motion-capture track's.
        """
        self._require_running()
        self.obstacles.not_tracked(ob.name)
        return self._change_obstacles(lambda: self.obstacles.adding(self._now(ob)))

    def put_obstacle(self: Runtime, name: str, ob: Obstacle) -> ObstaclesResponse:
        """Replace (or add) the obstacle called ``name`` by ``ob`` (moved, reshaped, thrown;
        ``launch_t`` counted from now).

        Raises:
            InvalidInputError: ``ob.name`` is not ``name``, or as :meth:`add_obstacle`.
            ConflictError: ``name`` is a motion-capture track's (its poses place it).
        """
        self._require_running()
        self.obstacles.not_tracked(name)
        self.obstacles.putting(name, ob)  # the name check, before it goes to the loop
        return self._change_obstacles(lambda: self.obstacles.putting(name, self._now(ob)))

    def delete_obstacle(self: Runtime, name: str) -> ObstaclesResponse:
        """Remove the obstacle called ``name``.

        Raises:
            NotFoundError: no such obstacle.
            ConflictError: it is a motion-capture track (stale tracks are kept on purpose).
        """
        self._require_running()
        self.obstacles.not_tracked(name)
        self.obstacles.require(name)
        return self._change_obstacles(lambda: self.obstacles.removing(name))

    def tracked_obstacle_names(self: Runtime) -> set[str]:
        """The obstacles motion capture places (REST and the 3D view cannot move them)."""
        return self.obstacles.tracked_names()

    def _now(self: Runtime, ob: Obstacle) -> Obstacle:
        return ob.model_copy(update={"launch_t": ob.launch_t + self._t})

    def _change_obstacles(self: Runtime, make: Callable[[], Any]) -> ObstaclesResponse:
        def run() -> ObstaclesResponse:
            applied = self.obstacles.change(make(), self.bridge.read().state)
            return self.obstacles_response(applied)

        return self._in_loop(run)
