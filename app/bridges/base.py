"""The one small interface every robot bridge implements.

A bridge connects to a robot (the pybullet twin, or a real one over rosbridge), reads its state,
sends velocity commands (base twist and six arm joint rates, held until the next command) and
stops it. The control loop calls every method from its own thread, except :meth:`connect` and
:meth:`close`, which the runtime calls before the loop starts and after it ends.

Units: m, rad, s; frames: world (z up) and ``base_link``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

from sloshless.app.schemas import CupFrame, ObjectFrame, TrackHealth, TrayFrame, WaterFrame
from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Command, RobotState
from sloshless.controller.obstacles import Obstacle
from sloshless.controller.payload import Payload


@dataclass
class BridgeReading:
    """What the bridge measured at one tick.

    Attributes:
        state: the robot's joint-space state.
        tray: the tray's pose and motion, if the bridge observes it (else the runtime computes it
            from the kinematics).
        cup: the first object on the tray, if observed.
        water: the water in the first object, if observed.
        objects: every object of the payload, in payload order, if observed (else the
            telemetry places them from the kinematics and estimates their water).
        obstacles: the obstacles the bridge tracks (motion capture), their motion in bridge
            time (``launch_t``); None: it tracks none. They replace the scene's obstacles of the
            same names (:meth:`app.runtime.Runtime` applies them the way it applies ``PUT
            /api/obstacles/{name}``).
    """

    state: RobotState
    tray: TrayFrame | None = None
    cup: CupFrame | None = None
    water: WaterFrame | None = None
    objects: list[ObjectFrame] | None = None
    obstacles: tuple[Obstacle, ...] | None = None


@dataclass
class BridgeStatus:
    """Health of the link to the robot.

    Attributes:
        connected: the bridge is connected.
        ok: state is fresh and no watchdog has tripped; when False the bridge holds the robot
            stopped and the runtime aborts the active goal.
        message: why it is not ok.
    """

    connected: bool
    ok: bool
    message: str = ""


class RobotBridge(ABC):
    """A robot the service can drive."""

    #: Bridge name, as the ``bridge`` setting spells it.
    name: str = ""
    #: Whether :meth:`reset` and :meth:`set_payload` change the robot (twin only).
    simulated: bool = False

    @abstractmethod
    def connect(self) -> None:
        """Open the connection; raises :class:`app.errors.BridgeError` when it cannot."""

    @abstractmethod
    def read(self) -> BridgeReading:
        """The latest measurement."""

    @abstractmethod
    def send(self, command: Command) -> None:
        """Command base twist (m/s, rad/s) and arm joint rates (rad/s) until the next call."""

    def advance(self) -> None:  # noqa: B027 - a real robot advances on its own
        """Let one control period pass (the twin steps its physics; a real robot: nothing)."""

    @abstractmethod
    def stop(self) -> None:
        """Command zero velocities now."""

    @abstractmethod
    def status(self) -> BridgeStatus:
        """Connection and watchdog state."""

    @abstractmethod
    def close(self) -> None:
        """Stop the robot and release the connection. Idempotent."""

    def tracks(self) -> list[TrackHealth]:
        """Health of the obstacles it tracks by motion capture (none by default)."""
        return []

    def reset(self) -> RobotState:
        """Put the robot back at its start (twin only)."""
        raise NotImplementedError(f"the {self.name} bridge cannot reset the robot")

    def set_payload(self, payload: Payload) -> None:  # noqa: B027 - a real tray is not set
        """Carry ``payload`` from now on (twin only; a real robot carries what it carries)."""

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:  # noqa: B027 - none to set
        """Put ``obstacles`` in the world (twin only; a real robot's obstacles are real, the
        controllers avoid the declared ones all the same)."""

    def set_cup(self, cup: CupConfig) -> None:
        """One cup at the tray's centre as the whole payload (:meth:`set_payload`)."""
        self.set_payload(Payload.from_cup(cup))
