"""The shared 3D scene: robot from the URDF, every object of the payload, every water surface,
goal marker, predicted tray path.

Everything is placed from telemetry frames in the world frame (z up). The robot is the shipped
URDF through ``viser.extras.ViserUrdf`` (yourdfpy), under a node that carries the base pose; its
joints are set by name. Each object is a node at its base centre (cylinder or box, a container
drawn translucent with its water inside), placed from the frame's ``objects`` (or, for an object
the frame lacks, where the payload puts it on the tray: stacked ones on their support). Each
liquid's surface is a thin disc at the calm fill height, tilted to its own surface normal and
coloured by its own spill margin.
"""

from __future__ import annotations

import asyncio
import io
from collections.abc import Callable

import numpy as np
import viser
import yourdfpy
from viser.extras import ViserUrdf

from app.schemas import ObstacleFrame, TelemetryFrame
from app.viewer.geometry import margin_color, quat_rotate, quat_z_to, yaw_quat
from controller import kinova_j2n6s300 as kin
from controller.kinematics import RobotModel
from controller.payload import Payload, PayloadObject

PATH_COLOR = (255, 120, 0)
GOAL_COLOR = (20, 200, 90)
CONTAINER_COLOR = (200, 205, 215)
#: Colours of the solid objects, in payload order.
SOLID_COLORS = ((60, 140, 90), (170, 110, 60), (120, 120, 200), (200, 160, 60), (150, 80, 150))


class ObjectNodes:
    """The scene nodes of one object: its frame (at the base centre) with its body, and for a
    liquid the water surface (a node of its own, tilted in the world).

    Args:
        scene: the viser scene.
        obj: the object.
        index: its index in the payload (picks a colour).
    """

    def __init__(self, scene: viser.SceneApi, obj: PayloadObject, index: int) -> None:
        self.obj = obj
        root = f"/objects/{obj.name}"
        self.frame = scene.add_frame(root, show_axes=False)
        self.handles: list = []
        h = obj.height_m
        if obj.shape == "box":
            self.handles.append(scene.add_box(
                f"{root}/body", color=SOLID_COLORS[index % len(SOLID_COLORS)],
                dimensions=tuple(float(v) for v in obj.size), position=(0.0, 0.0, h / 2)))
        elif obj.fill_height is not None:  # an open container, maybe empty
            self.handles.append(scene.add_cylinder(
                f"{root}/body", radius=obj.radius * 1.06, height=h, color=CONTAINER_COLOR,
                opacity=0.25, side="double", position=(0.0, 0.0, h / 2)))
        else:
            self.handles.append(scene.add_cylinder(
                f"{root}/body", radius=obj.radius, height=h,
                color=SOLID_COLORS[index % len(SOLID_COLORS)], position=(0.0, 0.0, h / 2)))
        self.surface = None
        if obj.liquid:
            fill = float(obj.fill_height)
            self.handles.append(scene.add_cylinder(
                f"{root}/water", radius=obj.radius, height=fill, color=(150, 190, 255),
                opacity=0.3, position=(0.0, 0.0, fill / 2)))
            self.surface = scene.add_cylinder(f"/water_surface/{obj.name}",
                                              radius=obj.radius * 1.02, height=0.003,
                                              color=margin_color(1.0), side="double")

    def place(self, position: np.ndarray, wxyz: list[float] | tuple[float, ...],
              normal: list[float] | None, margin: float | None) -> None:
        """Base centre (world, m), orientation, and the water's surface normal (world) and
        spill margin (None: calm, drawn along the object's axis)."""
        self.frame.position = tuple(float(v) for v in position)
        self.frame.wxyz = tuple(float(v) for v in wxyz)
        if self.surface is not None:
            up = quat_rotate(wxyz, np.array([0.0, 0.0, float(self.obj.fill_height)]))
            self.surface.position = tuple(float(v) for v in np.asarray(position) + up)
            self.surface.wxyz = quat_z_to(np.asarray(normal)) if normal is not None \
                else tuple(float(v) for v in wxyz)
            self.surface.color = margin_color(1.0 if margin is None else margin)

    def remove(self) -> None:
        for h in [*self.handles, self.surface, self.frame]:
            if h is not None:
                h.remove()


#: Colour of obstacles.
OBSTACLE_COLOR = (200, 90, 60)


class ObstacleNodes:
    """One obstacle of the telemetry (``frame.obstacles``), drawn where it is now. A static one
    stands on a transform gizmo the operator drags it with (x, y; a sphere also z): its root
    node is the gizmo, its body a child, so the body follows the drag in the browser, and
    ``on_drag(name, event)`` is called at each phase of it (``app.viewer.server.Viewer``)."""

    def __init__(self, scene: viser.SceneApi, of: ObstacleFrame, draggable: bool,
                 on_drag: Callable[[str, viser.TransformControlsEvent], None] | None) -> None:
        self.key = (of.shape, of.radius, of.height, tuple(of.size or ()), draggable)
        self.name = of.name
        root = f"/obstacles/{of.name}"
        if draggable:
            sphere = of.shape == "sphere"
            r = float(of.radius) if sphere else 0.0
            self.root = scene.add_transform_controls(
                root, scale=0.35, active_axes=(True, True, sphere), disable_rotations=True,
                depth_test=False, translation_limits=((-100.0, 100.0), (-100.0, 100.0),
                                                      (r, 20.0) if sphere else (0.0, 0.0)))
            if on_drag is not None:
                async def dragged(event: viser.TransformControlsEvent) -> None:
                    # on viser's event loop, so the phases arrive in order; the move itself
                    # (it waits for the control loop) in a thread
                    if event.phase == "end":
                        await asyncio.to_thread(on_drag, self.name, event)
                    else:
                        on_drag(self.name, event)

                self.root.on_update(dragged)
        else:
            self.root = scene.add_frame(root, show_axes=False)
        body = f"{root}/body"
        if of.shape == "sphere":
            lift = 0.0
            scene.add_icosphere(body, radius=float(of.radius), color=OBSTACLE_COLOR, opacity=0.8)
        elif of.shape == "cylinder":
            lift = float(of.height) / 2
            scene.add_cylinder(body, radius=float(of.radius), height=float(of.height),
                               color=OBSTACLE_COLOR, opacity=0.8, position=(0.0, 0.0, lift))
        else:
            lift = float(of.size[2]) / 2
            scene.add_box(body, dimensions=tuple(float(v) for v in of.size),
                          color=OBSTACLE_COLOR, opacity=0.8, position=(0.0, 0.0, lift))
        self.lift = lift
        self._placed: tuple[float, float, float] | None = None
        self.dragging = False

    def place(self, of: ObstacleFrame) -> None:
        """Put the obstacle where the frame says (its ``position``), unless the operator is
        dragging it; only a changed position is sent."""
        p = tuple(float(v) for v in of.position)
        if self.dragging or p == self._placed:
            return
        self.root.position = p
        self._placed = p

    def drag_ended(self) -> None:
        """The next :meth:`place` puts it where the telemetry says (the new place, or back where
        it was if the move was refused)."""
        self.dragging = False
        self._placed = None

    def remove(self) -> None:
        self.root.remove()


class RobotScene:
    """Scene nodes of one server, updated from frames (call from one thread).

    Args:
        server: the viser server.
        robot: the robot whose URDF is drawn.
        payload: the objects on the tray.
    """

    def __init__(self, server: viser.ViserServer, robot: RobotModel, payload: Payload,
                 on_obstacle_drag: Callable[[str, viser.TransformControlsEvent], None] | None
                 = None) -> None:
        self.server = server
        self._on_obstacle_drag = on_obstacle_drag
        scene = server.scene
        scene.set_up_direction("+z")
        scene.add_grid("/floor", width=20.0, height=20.0, cell_size=0.5, section_size=1.0,
                       position=(0.0, 0.0, 0.0))
        self._base = scene.add_frame("/robot", show_axes=False)
        urdf = yourdfpy.URDF.load(io.StringIO(robot.urdf), build_scene_graph=True,
                                  load_meshes=True)
        self._urdf = ViserUrdf(server, urdf, root_node_name="/robot")
        self._joint_names = self._urdf.get_actuated_joint_names()
        self._cfg = np.zeros(len(self._joint_names))
        self._arm_index = [self._joint_names.index(n) for n in kin.ARM_JOINTS]
        self._goal = scene.add_frame("/goal", axes_length=0.15, axes_radius=0.006, visible=False)
        scene.add_icosphere("/goal/marker", radius=0.03, color=GOAL_COLOR, opacity=0.8)
        self._path = scene.add_line_segments(
            "/predicted_tray_path", points=np.zeros((1, 2, 3), np.float32), colors=PATH_COLOR,
            thickness=3.0, thickness_units="screen", visible=False)
        self.objects: list[ObjectNodes] = []
        self.obstacles: dict[str, ObstacleNodes] = {}
        self.set_payload(payload)

    def set_payload(self, payload: Payload) -> None:
        """(Re)build the object and water nodes for ``payload``."""
        for nodes in self.objects:
            nodes.remove()
        self.payload = payload
        self._places = payload.placements()
        self.objects = [ObjectNodes(self.server.scene, o, i)
                        for i, o in enumerate(payload.objects)]

    def update(self, frame: TelemetryFrame, goal_position: list[float] | None,
               goal_yaw: float, draggable: frozenset[str] = frozenset()) -> None:
        """Move every node to ``frame`` (batch the call in ``server.atomic()``); the obstacles
        named in ``draggable`` (the static ones) get a gizmo."""
        b = frame.base
        self._base.position = (b.x, b.y, 0.0)
        self._base.wxyz = yaw_quat(b.yaw)
        self._cfg[self._arm_index] = frame.arm.q
        self._urdf.update_cfg(self._cfg)
        self._place_objects(frame)
        self._place_obstacles(frame, draggable)
        if goal_position is not None:
            self._goal.position = tuple(goal_position)
            self._goal.wxyz = yaw_quat(goal_yaw)
        self._goal.visible = goal_position is not None
        path = np.asarray(frame.predicted_tray_path, float).reshape(-1, 3)
        if len(path) >= 2:
            self._path.points = np.stack([path[:-1], path[1:]], axis=1).astype(np.float32)
            self._path.visible = True
        else:
            self._path.visible = False

    def _place_obstacles(self, frame: TelemetryFrame, draggable: frozenset[str]) -> None:
        """Every obstacle of the frame where it is (moving ones move); gone ones removed."""
        seen = {o.name: o for o in frame.obstacles}
        for name in [n for n in self.obstacles if n not in seen]:
            self.obstacles.pop(name).remove()
        for name, of in seen.items():
            nodes = self.obstacles.get(name)
            key = (of.shape, of.radius, of.height, tuple(of.size or ()), name in draggable)
            if nodes is not None and nodes.key != key:
                nodes.remove()
                nodes = None
            if nodes is None:
                nodes = self.obstacles[name] = ObstacleNodes(
                    self.server.scene, of, name in draggable, self._on_obstacle_drag)
            nodes.place(of)

    def _place_objects(self, frame: TelemetryFrame) -> None:
        """Each object where the frame says, else at its place on the tray."""
        seen = {o.name: o for o in frame.objects}
        p_tray, q_tray = np.asarray(frame.tray.position, float), frame.tray.quaternion
        for i, nodes in enumerate(self.objects):
            of = seen.get(nodes.obj.name)
            if of is not None:
                w = of.water
                nodes.place(np.asarray(of.position, float), of.quat_wxyz,
                            w.normal if w is not None else None,
                            w.spill_margin if w is not None else None)
            else:
                nodes.place(p_tray + quat_rotate(q_tray, self._places[i]), q_tray, None, None)
