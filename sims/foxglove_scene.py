"""The robot, its payload, the obstacles, the goal and the plan as Foxglove's own messages.

Built with Foxglove's SDK (``foxglove.messages``, protobuf-encoded with the schema the SDK
registers), so Foxglove's 3D panel draws a recording or a live connection without any setup:

- ``/tf`` (``foxglove.FrameTransforms``): the whole kinematic tree, ``world -> base_link`` and
  every URDF joint's ``parent -> child`` (chassis, wheels, every arm link, end effector,
  ``tray``), from the robot model's link poses (pinocchio FK of base pose and arm angles).
- ``/scene/payload`` (``foxglove.SceneUpdate``): each object as its primitive (cylinder, box;
  containers translucent), its water as a column up to the fill height and the free surface as
  a thin disc tilted to the water's surface normal (the pendulum's), frame ``world``.
- ``/scene/obstacles`` (``foxglove.SceneUpdate``): each obstacle (sphere, cylinder, box) where it
  is now, frame ``world``; an obstacle that goes away is deleted.
- ``/scene/goal`` (``foxglove.SceneUpdate``): the goal being driven to (a sphere at the tray
  goal and an arrow along its heading), deleted when it ends.
- ``/controller/predicted_path`` (``foxglove.PosesInFrame``): the controller's plan.
- ``/robot_description``: the robot's URDF (JSON ``{"data": urdf}``, schema ``std_msgs/String``,
  what Foxglove's URDF layer reads from a topic).

Units SI, world frame z up; message ``timestamp``\\ s are the log time of the message (the
service: Unix time; the runner: simulated time from 0).
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CubePrimitive,
    CylinderPrimitive,
    Duration,
    FrameTransform,
    FrameTransforms,
    Pose,
    PosesInFrame,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)

from sloshless.controller.kinematics import RobotModel
from sloshless.controller.payload import Payload, PayloadObject
from sloshless.controller.urdf_builder import BASE_LINK

TF = "/tf"
SCENE_PAYLOAD = "/scene/payload"
SCENE_OBSTACLES = "/scene/obstacles"
SCENE_GOAL = "/scene/goal"
ROBOT_DESCRIPTION = "/robot_description"
PREDICTED_PATH = "/controller/predicted_path"
WORLD = "world"

#: Every Foxglove-schema topic and its SDK message type.
FOXGLOVE_TOPICS: dict[str, type] = {
    TF: FrameTransforms, SCENE_PAYLOAD: SceneUpdate, SCENE_OBSTACLES: SceneUpdate,
    SCENE_GOAL: SceneUpdate, PREDICTED_PATH: PosesInFrame}
#: ``/robot_description``'s JSON schema (ROS's ``std_msgs/String``: one string ``data``).
ROBOT_DESCRIPTION_SCHEMA = {"type": "object", "title": "std_msgs/String",
                            "properties": {"data": {"type": "string"}}}

_GLASS = Color(r=0.85, g=0.9, b=0.95, a=0.35)
_SOLID = Color(r=0.8, g=0.55, b=0.3, a=1.0)
_WATER = Color(r=0.15, g=0.45, b=0.95, a=0.55)
_SURFACE = Color(r=0.3, g=0.7, b=1.0, a=0.9)
_OBSTACLE = Color(r=0.9, g=0.2, b=0.15, a=0.7)
_GOAL = Color(r=0.1, g=0.8, b=0.3, a=0.8)
_SURFACE_THICKNESS_M = 0.002
_FOREVER = Duration(0, 0)


def timestamp(t_ns: int) -> Timestamp:
    """Foxglove's time of ``t_ns`` ns."""
    t_ns = max(0, int(t_ns))
    return Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)


def _v(p: Sequence[float]) -> Vector3:
    return Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _q_xyzw(q: Sequence[float]) -> Quaternion:
    return Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))


def _q_wxyz(q: Sequence[float]) -> Quaternion:
    return Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0]))


def _pose(p: Sequence[float], q: Quaternion | None = None) -> Pose:
    return Pose(position=_v(p), orientation=q or Quaternion(w=1.0))


def _z_to(normal: Sequence[float]) -> tuple[float, float, float, float]:
    """The rotation (x, y, z, w) taking world z to ``normal`` by the shortest arc."""
    nx, ny, nz = (float(v) for v in normal)
    norm = math.sqrt(nx * nx + ny * ny + nz * nz) or 1.0
    nx, ny, nz = nx / norm, ny / norm, nz / norm
    if nz < -1.0 + 1e-12:  # upside down: half a turn about x
        return (1.0, 0.0, 0.0, 0.0)
    x, y, w = -ny, nx, 1.0 + nz  # (cross(z, n), 1 + z.n), normalised
    k = 1.0 / math.sqrt(x * x + y * y + w * w)
    return (x * k, y * k, 0.0, w * k)


def _z_axis(q_wxyz: Sequence[float]) -> np.ndarray:
    """The z axis of the rotation ``q_wxyz`` (unit or not)."""
    w, x, y, z = np.asarray(q_wxyz, float) / max(np.linalg.norm(q_wxyz), 1e-12)
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


# --------------------------------------------------------------------------- the robot
class RobotTree:
    """The kinematic tree of a robot model, as Foxglove transforms.

    Keeps pinocchio data of its own: the model's is the control loop's, and this may run on
    another thread (the recorder's writer, the live server's publisher).

    Args:
        robot: the model (its URDF's joints give the tree; its FK the poses).
    """

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        root = ET.fromstring(robot.urdf)
        self.joints: list[tuple[str, str]] = [
            (j.find("parent").get("link"), j.find("child").get("link"))
            for j in root.findall("joint")]
        self.links: list[str] = [link.get("name") for link in root.findall("link")]
        self._model = robot.model
        self._data = robot.model.createData()
        fid = {f.name: i for i, f in enumerate(self._model.frames)
               if f.type == pin.FrameType.BODY}
        self._base = fid[BASE_LINK]
        self._edges = [(p, c, fid[p], fid[c]) for p, c in self.joints]

    @property
    def urdf(self) -> str:
        return self.robot.urdf

    def transforms(self, t_ns: int, base_pose: Sequence[float],
                   q: Sequence[float]) -> FrameTransforms:
        """``world -> base_link`` and every joint's ``parent -> child`` for base pose ``(x, y,
        yaw)`` (m, m, rad) and arm angles ``q`` (rad)."""
        pin.framesForwardKinematics(self._model, self._data,
                                    self.robot.configuration(base_pose, q))
        oMf = self._data.oMf
        ts = timestamp(t_ns)

        def edge(parent: str, child: str, M: pin.SE3) -> FrameTransform:
            return FrameTransform(timestamp=ts, parent_frame_id=parent, child_frame_id=child,
                                  translation=_v(M.translation),
                                  rotation=_q_xyzw(pin.Quaternion(M.rotation).coeffs()))

        return FrameTransforms(transforms=[edge(WORLD, BASE_LINK, oMf[self._base])] + [
            edge(p, c, oMf[ip].actInv(oMf[ic])) for p, c, ip, ic in self._edges])


# --------------------------------------------------------------------------- entities
@dataclass(frozen=True)
class ObjectPose:
    """One payload object now: base centre ``position`` (world, m), ``quat_wxyz`` (world), the
    water surface's upward ``water_normal`` in the world (None: no water)."""

    name: str
    position: Sequence[float]
    quat_wxyz: Sequence[float]
    water_normal: Sequence[float] | None = None


def object_entity(obj: PayloadObject, pose: ObjectPose, ts: Timestamp) -> SceneEntity:
    """``obj`` drawn at ``pose``: its primitive (a container translucent), its water column and
    its tilted free surface (frame ``world``, id ``payload/<name>``)."""
    base = np.asarray(pose.position, float)
    axis = _z_axis(pose.quat_wxyz)
    q_obj = _q_wxyz(pose.quat_wxyz)
    h = obj.height_m
    centre = base + axis * h / 2
    cubes, cylinders = [], []
    if obj.shape == "box":
        cubes.append(CubePrimitive(pose=_pose(centre, q_obj), size=_v(obj.size), color=_SOLID))
    else:
        d = 2 * float(obj.radius)
        cylinders.append(CylinderPrimitive(pose=_pose(centre, q_obj), size=Vector3(x=d, y=d, z=h),
                                           bottom_scale=1.0, top_scale=1.0,
                                           color=_GLASS if obj.liquid else _SOLID))
        if obj.liquid:
            f = float(obj.fill_height)
            cylinders.append(CylinderPrimitive(
                pose=_pose(base + axis * f / 2, q_obj), size=Vector3(x=d, y=d, z=f),
                bottom_scale=1.0, top_scale=1.0, color=_WATER))
            normal = pose.water_normal if pose.water_normal is not None else axis
            cylinders.append(CylinderPrimitive(
                pose=_pose(base + axis * f, _q_xyzw(_z_to(normal))),
                size=Vector3(x=d, y=d, z=_SURFACE_THICKNESS_M), bottom_scale=1.0, top_scale=1.0,
                color=_SURFACE))
    return SceneEntity(timestamp=ts, frame_id=WORLD, id=f"payload/{obj.name}",
                       lifetime=_FOREVER, cubes=cubes, cylinders=cylinders)


def obstacle_entity(ob: Mapping[str, Any], ts: Timestamp) -> SceneEntity:
    """One obstacle (a mapping with ``name``, ``shape``, ``position`` (a sphere's centre, a
    cylinder's or box's base centre, world, m), ``radius`` / ``height`` / ``size``), frame
    ``world``, id ``obstacle/<name>``."""
    p = np.asarray(ob["position"], float)
    spheres, cylinders, cubes = [], [], []
    if ob["shape"] == "sphere":
        d = 2 * float(ob["radius"])
        spheres.append(SpherePrimitive(pose=_pose(p), size=Vector3(x=d, y=d, z=d),
                                       color=_OBSTACLE))
    elif ob["shape"] == "cylinder":
        d, h = 2 * float(ob["radius"]), float(ob["height"])
        cylinders.append(CylinderPrimitive(pose=_pose(p + [0, 0, h / 2]),
                                           size=Vector3(x=d, y=d, z=h), bottom_scale=1.0,
                                           top_scale=1.0, color=_OBSTACLE))
    else:
        size = [float(s) for s in ob["size"]]
        cubes.append(CubePrimitive(pose=_pose(p + [0, 0, size[2] / 2]), size=_v(size),
                                   color=_OBSTACLE))
    return SceneEntity(timestamp=ts, frame_id=WORLD, id=f"obstacle/{ob['name']}",
                       lifetime=_FOREVER, spheres=spheres, cylinders=cylinders, cubes=cubes)


def goal_entity(goal_id: str, position: Sequence[float], yaw: float,
                ts: Timestamp) -> SceneEntity:
    """The tray goal: a 4 cm sphere at ``position`` (world, m) and an arrow along ``yaw``."""
    q = Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    return SceneEntity(
        timestamp=ts, frame_id=WORLD, id=f"goal/{goal_id}", lifetime=_FOREVER,
        spheres=[SpherePrimitive(pose=_pose(position), size=Vector3(x=0.04, y=0.04, z=0.04),
                                 color=_GOAL)],
        arrows=[ArrowPrimitive(pose=_pose(position, q), shaft_length=0.12, shaft_diameter=0.01,
                               head_length=0.04, head_diameter=0.03, color=_GOAL)])


def plan_message(t_ns: int, path: Any) -> PosesInFrame | None:
    """The finite rows of a predicted tray path (N x 3, world, m) as ``PosesInFrame`` (frame
    ``world``, orientation not predicted: identity); None when it has none."""
    arr = np.asarray(path, float).reshape(-1, 3) if path is not None else np.zeros((0, 3))
    arr = arr[np.all(np.isfinite(arr), axis=1)]
    if not len(arr):
        return None
    return PosesInFrame(timestamp=timestamp(t_ns), frame_id=WORLD,
                        poses=[_pose(p) for p in arr])


class SceneTopic:
    """The entities of one ``SceneUpdate`` topic: each update holds every entity now and a
    deletion for each one the last update had and this one has not."""

    def __init__(self) -> None:
        self._ids: set[str] = set()

    def update(self, entities: dict[str, SceneEntity], ts: Timestamp) -> SceneUpdate:
        """The update of ``entities`` (by id)."""
        gone = sorted(self._ids - set(entities))
        self._ids = set(entities)
        return SceneUpdate(entities=list(entities.values()),
                           deletions=[SceneEntityDeletion(timestamp=ts, id=i) for i in gone])


# --------------------------------------------------------------------------- a whole scene
Message = tuple[str, Any]
_ENDED = frozenset({"reached", "failed", "canceled", "aborted", "timeout"})


class FoxgloveScene:
    """Foxglove messages of a robot's state, for any source (the runner's twin, the service's
    telemetry frames); remembers which entities each scene topic has.

    Args:
        robot: the robot model.
        payload: the payload now (a function: the service's can change).
    """

    def __init__(self, robot: RobotModel, payload: Callable[[], Payload]) -> None:
        self.tree = RobotTree(robot)
        self.payload = payload
        self._topics = {SCENE_PAYLOAD: SceneTopic(), SCENE_OBSTACLES: SceneTopic(),
                        SCENE_GOAL: SceneTopic()}

    def robot_description(self) -> dict[str, str]:
        """``/robot_description``'s message: the URDF."""
        return {"data": self.tree.urdf}

    def state(self, t_ns: int, base_pose: Sequence[float], q: Sequence[float],
              objects: Iterable[ObjectPose], obstacles: Iterable[Mapping[str, Any]]
              ) -> list[Message]:
        """``/tf``, ``/scene/payload`` and ``/scene/obstacles`` of one instant."""
        ts = timestamp(t_ns)
        by_name = {o.name: o for o in self.payload().objects}
        ents = {f"payload/{p.name}": object_entity(by_name[p.name], p, ts)
                for p in objects if p.name in by_name}
        obs = {f"obstacle/{o['name']}": obstacle_entity(o, ts) for o in obstacles}
        return [(TF, self.tree.transforms(t_ns, base_pose, q)),
                (SCENE_PAYLOAD, self._topics[SCENE_PAYLOAD].update(ents, ts)),
                (SCENE_OBSTACLES, self._topics[SCENE_OBSTACLES].update(obs, ts))]

    def goal(self, t_ns: int, goal_id: str, status: str, position: Sequence[float],
             yaw: float) -> list[Message]:
        """``/scene/goal`` when a goal changes status: drawn while pending or active, deleted
        when it ends."""
        ts = timestamp(t_ns)
        ents = {} if status in _ENDED else {f"goal/{goal_id}": goal_entity(goal_id, position,
                                                                           yaw, ts)}
        return [(SCENE_GOAL, self._topics[SCENE_GOAL].update(ents, ts))]

    # ----------------------------------------------------------------- the service's frames
    def from_frame(self, frame: Mapping[str, Any], t_ns: int) -> list[Message]:
        """The messages of one service telemetry frame (``app.schemas.TelemetryFrame`` as
        JSON-decoded data): ``/tf``, ``/scene/payload``, ``/scene/obstacles``."""
        base = frame["base"]
        objects = [ObjectPose(o["name"], o["position"], o["quat_wxyz"],
                              (o.get("water") or {}).get("normal"))
                   for o in frame.get("objects") or []]
        return self.state(t_ns, (base["x"], base["y"], base["yaw"]), frame["arm"]["q"],
                          objects, frame.get("obstacles") or [])

    def from_frame_json(self, data: bytes | str, t_ns: int) -> list[Message]:
        """:meth:`from_frame` of the frame's JSON text."""
        return self.from_frame(json.loads(data), t_ns)

    def from_goal_event_json(self, data: bytes | str, t_ns: int) -> list[Message]:
        """``/scene/goal`` of a ``/goals`` message's JSON (``sims.record_messages.GoalEventMsg``).
        """
        g = json.loads(data)
        return self.goal(t_ns, g["id"], g["status"], g["position"], g["yaw"])
