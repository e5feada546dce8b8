"""Where the robot starts: the scenario's start (or the ``start_pose`` override), and the bridge
the settings name."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sloshless.app.bridges.base import RobotBridge
from sloshless.app.settings import Settings
from sloshless.controller.cup import CupConfig
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.payload import Payload


@dataclass(frozen=True)
class Start:
    """Start of the twin and the payload it carries.

    Attributes:
        base_pose: ``(x, y, yaw)`` of ``base_link`` in the world, m, m, rad.
        q: arm joint angles, rad.
        payload: the objects on the tray (the twin's truth).
        source: the scenario it came from.
        twin: the scenario's twin settings (``sims.config.TwinConfig``), or None.
        scene: the scenario's ``sims.loop.Scene`` (the payload and what the controllers plan
            with: the tray contacts' friction scaled as the twin has it), what the runtime
            builds from.
    """

    base_pose: tuple[float, float, float]
    q: tuple[float, ...]
    payload: Payload
    source: str
    twin: object | None = None
    scene: object | None = None

    @property
    def cup(self) -> CupConfig:
        """The first object as a cup (the one-cup view)."""
        return self.payload.first_cup()


def scenario_path(name: str) -> Path:
    """A shipped scenario by name (``straight-2m``), or a YAML path."""
    if name.endswith((".yaml", ".yml")) or "/" in name:
        return Path(name)
    from sloshless.sims.scenario import scenarios_dir

    return scenarios_dir() / f"{name}.yaml"


def resolve_start(settings: Settings, robot: RobotModel | None = None) -> Start:
    """The start the settings ask for: the scenario's robot start and payload, with
    ``settings.start_pose`` overriding the base pose; the arm's angles those of ``robot``
    (default: the default robot): its home, or the scenario's angles checked against it.

    Raises:
        ValueError: the scenario cannot be loaded, or its arm angles do not fit the robot (the
            message names the file and field).
    """
    from sloshless.sims.loop import Scene
    from sloshless.sims.scenario import load_scenario

    sc = load_scenario(scenario_path(settings.scenario))
    base = sc.robot.base
    pose = settings.start_pose or (base.x, base.y, base.yaw)
    if robot is None:
        q = sc.robot.q
    else:
        try:
            q = sc.robot.q_for(robot.lower, robot.upper, robot.home)
        except ValueError as exc:
            raise ValueError(f"{sc.name}: robot.{exc}") from None
    return Start(base_pose=tuple(pose), q=tuple(q), payload=sc.payload, source=sc.name,
                 twin=sc.twin, scene=Scene.from_scenario(sc))


def make_bridge(settings: Settings, robot: RobotModel, start: Start) -> RobotBridge:
    """The bridge named by ``settings.bridge`` (not yet connected)."""
    if settings.bridge == "rosbridge":
        from sloshless.app.bridges.rosbridge import RosbridgeBridge

        return RosbridgeBridge(settings.rosbridge, robot=robot)
    obstacles = getattr(start.scene, "obstacles", ()) if start.scene else ()
    if settings.twin_process:
        from sloshless.app.bridges.sim_process import SimProcessBridge
        from sloshless.app.runtime.priority import TWIN_BELOW_LOOP

        fifo = settings.loop_scheduling == "fifo"
        return SimProcessBridge(robot, start.payload, start.base_pose, start.q,
                                settings.control_hz, twin_config=start.twin, obstacles=obstacles,
                                rt_priority=settings.loop_rt_priority - TWIN_BELOW_LOOP
                                if fifo else None)
    from sloshless.app.bridges.sim import SimBridge

    return SimBridge(robot, start.payload, start.base_pose, start.q, settings.control_hz,
                     twin_config=start.twin, obstacles=obstacles)
