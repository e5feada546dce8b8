"""The shared 3D scene: robot from the URDF, every object of the payload, every water surface,
goal marker, predicted tray path.

Everything is placed from telemetry frames in the world frame (z up). The robot is the shipped
URDF through ``viser.extras.ViserUrdf`` (yourdfpy), under a node that carries the base pose; its
joints are set by name. Each object is a node at its base centre (cylinder or box, a container
drawn translucent with its water inside), placed from the frame's ``objects`` (or, for an object
the frame lacks, where the payload puts it on the tray: stacked ones on their support). Each
liquid's surface is a thin disc at the calm fill height, tilted to its own surface normal and
coloured by its own spill margin.

Colours are for contrast at a glance: a dark slate floor, the robot's links recoloured by role
(:func:`colored_urdf`: chassis yellow, tyres black, arm links blue and white, the tray light wood
with a white outline), each object its own colour (a container: faint glass with a coloured
rim, deep-blue water), obstacles amber.
"""

from __future__ import annotations

import asyncio
import io
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence

import numpy as np
import trimesh
import viser
import yourdfpy
from viser.extras import ViserUrdf

from sloshless.app.schemas import ObstacleFrame, TelemetryFrame
from sloshless.app.viewer.geometry import margin_color, quat_rotate, quat_z_to, yaw_quat
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.payload import Payload, PayloadObject

PATH_COLOR = (255, 120, 0)
GOAL_COLOR = (20, 200, 90)
#: The floor: a dark slate plane, its 0.5 m cells and 1 m sections lighter lines.
FLOOR_COLOR, CELL_COLOR, SECTION_COLOR = (62, 70, 84), (92, 102, 118), (132, 144, 162)
#: RGBA (0-1) of the robot's links by role, replacing the URDF's greys: the chassis Jackal
#: yellow, black tyres, the arm's links alternating blue and white from a dark base, the tray
#: light wood.
CHASSIS_RGBA, WHEEL_RGBA = (0.96, 0.76, 0.12, 1.0), (0.08, 0.08, 0.09, 1.0)
ARM_RGBA = ((0.16, 0.42, 0.86, 1.0), (0.93, 0.94, 0.96, 1.0))
ARM_BASE_RGBA = (0.22, 0.24, 0.28, 1.0)
TRAY_RGBA = (0.93, 0.78, 0.52, 1.0)
#: The tray's outline (its top edge, drawn over the tray), so it shows from afar and edge on.
TRAY_EDGE_COLOR = (255, 255, 255)
#: Glass of a container (faint), its water (deep blue), and the water's body opacity.
GLASS_COLOR, WATER_COLOR, WATER_OPACITY = (225, 235, 245), (30, 105, 225), 0.55
#: Colours of the objects, in payload order: a solid's body, a container's rim.
OBJECT_COLORS = ((20, 160, 150), (150, 80, 220), (60, 175, 80), (225, 70, 160), (170, 105, 50),
                 (90, 200, 240), (240, 140, 40))
#: Colour of obstacles: warning amber.
OBSTACLE_COLOR = (255, 170, 0)
#: A ghost (a trajectory played in the view): the robot and its objects pale violet,
#: translucent; its water keeps the margin colours.
GHOST_COLOR, GHOST_OPACITY = (170, 140, 255), 0.4
GHOST_RGBA = (*(c / 255 for c in GHOST_COLOR), GHOST_OPACITY)


def colored_urdf(urdf: str, tray_link: str = TRAY_FRAME) -> str:
    """``urdf`` with its links' visual colours by role (:data:`CHASSIS_RGBA`, ...): a link
    named like a wheel is a tyre, the chassis or ``base_link`` the chassis, ``tray_link`` the
    tray, an arm's base link dark, the other links alternate :data:`ARM_RGBA` in file order."""
    root = ET.fromstring(urdf)
    k = 0
    for link in root.iter("link"):
        name = link.get("name", "")
        visuals = link.findall("visual")
        if not visuals:
            continue
        if "wheel" in name:
            rgba = WHEEL_RGBA
        elif name == tray_link:
            rgba = TRAY_RGBA
        elif "chassis" in name or name == "base_link":
            rgba = CHASSIS_RGBA
        elif name.endswith("link_base") or name.endswith("base_link"):
            rgba = ARM_BASE_RGBA
        else:
            rgba, k = ARM_RGBA[k % len(ARM_RGBA)], k + 1
        for visual in visuals:
            for material in visual.findall("material"):
                visual.remove(material)
            material = ET.SubElement(visual, "material", name=f"{name}_view")
            ET.SubElement(material, "color", rgba=" ".join(f"{v:g}" for v in rgba))
    return ET.tostring(root, encoding="unicode")


def robot_points(robot: RobotModel, base_pose: tuple[float, float, float],
                 q: list[float] | tuple[float, ...], payload: Payload) -> np.ndarray:
    """Points (N x 3, world, m) that a view of the robot must show: every link frame's origin,
    the chassis box's corners, and the tray's corners at the tray and at the top of its tallest
    object."""
    links = robot.link_poses(base_pose, q)
    pts = [T[:3, 3] for T in links.values()]
    base = robot.config.base
    x, y, yaw = (float(v) for v in base_pose)
    half = np.array(base.chassis_size[:2]) / 2
    top = base.chassis_bottom_z + base.chassis_size[2]
    for sx in (-1, 1):
        for sy in (-1, 1):
            c = quat_rotate(yaw_quat(yaw), np.array([sx * half[0], sy * half[1], 0.0]))
            pts += [np.array([x, y, 0.0]) + c, np.array([x + c[0], y + c[1], top])]
    T = links[TRAY_FRAME]
    tall = max((float(o.height_m) for o in payload.objects), default=0.0)
    half = np.array(robot.config.tray.size[:2]) / 2
    for sx in (-1, 1):
        for sy in (-1, 1):
            for z in (0.0, tall):
                pts.append(T[:3, :3] @ np.array([sx * half[0], sy * half[1], z]) + T[:3, 3])
    return np.array(pts)

class ObjectNodes:
    """The scene nodes of one object: its frame (at the base centre) with its body, and for a
    liquid the water surface (a node of its own, tilted in the world).

    Args:
        scene: the viser scene.
        obj: the object.
        index: its index in the payload (picks a colour).
        prefix: the scene path its nodes go under (``""``: the scene's root).
        ghost: drawn as a ghost (:data:`GHOST_COLOR`, translucent), its water surface still
            coloured by its spill margin.
    """

    def __init__(self, scene: viser.SceneApi, obj: PayloadObject, index: int,
                 prefix: str = "", ghost: bool = False) -> None:
        self.obj = obj
        root = f"{prefix}/objects/{obj.name}"
        self.frame = scene.add_frame(root, show_axes=False)
        self.handles: list = []
        h = obj.height_m
        color = GHOST_COLOR if ghost else OBJECT_COLORS[index % len(OBJECT_COLORS)]
        solid = GHOST_OPACITY if ghost else 1.0
        if obj.shape == "box":
            self.handles.append(scene.add_box(
                f"{root}/body", color=color, dimensions=tuple(float(v) for v in obj.size),
                opacity=solid, position=(0.0, 0.0, h / 2)))
        elif obj.fill_height is not None:  # an open container, maybe empty: glass, coloured rim
            r = float(obj.radius)
            self.handles.append(scene.add_cylinder(
                f"{root}/body", radius=r * 1.06, height=h, color=GLASS_COLOR, opacity=0.3,
                side="double", position=(0.0, 0.0, h / 2)))
            rim = trimesh.creation.annulus(r_min=r * 1.06, r_max=r * 1.2, height=min(0.008, h))
            self.handles.append(scene.add_mesh_simple(
                f"{root}/rim", vertices=rim.vertices, faces=rim.faces, color=color,
                opacity=solid, position=(0.0, 0.0, h - min(0.008, h) / 2)))
        else:
            self.handles.append(scene.add_cylinder(
                f"{root}/body", radius=obj.radius, height=h, color=color, opacity=solid,
                position=(0.0, 0.0, h / 2)))
        self.surface = None
        if obj.liquid:
            fill = float(obj.fill_height)
            self.handles.append(scene.add_cylinder(
                f"{root}/water", radius=obj.radius, height=fill, color=WATER_COLOR,
                opacity=WATER_OPACITY * solid, position=(0.0, 0.0, fill / 2)))
            self.surface = scene.add_cylinder(f"{prefix}/water_surface/{obj.name}",
                                              radius=obj.radius * 1.04, height=0.004,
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
            scene.add_icosphere(body, radius=float(of.radius), color=OBSTACLE_COLOR, opacity=0.85)
        elif of.shape == "cylinder":
            lift = float(of.height) / 2
            scene.add_cylinder(body, radius=float(of.radius), height=float(of.height),
                               color=OBSTACLE_COLOR, opacity=0.85, position=(0.0, 0.0, lift))
        else:
            lift = float(of.size[2]) / 2
            scene.add_box(body, dimensions=tuple(float(v) for v in of.size),
                          color=OBSTACLE_COLOR, opacity=0.85, position=(0.0, 0.0, lift))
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


class RobotNodes:
    """The robot drawn from its URDF (its links set by joint name), its tray's outline and its
    payload, under ``prefix``: the live robot at the scene's root, a ghost (a trajectory played
    in the view) under a node of its own.

    Args:
        server: the viser server.
        robot: the robot whose URDF is drawn.
        payload: the objects on the tray.
        prefix: the scene path the nodes go under (``""``: the root; else a frame that shows or
            hides them all, hidden at first).
        ghost: drawn translucent in :data:`GHOST_COLOR`.
    """

    def __init__(self, server: viser.ViserServer, robot: RobotModel, payload: Payload,
                 prefix: str = "", ghost: bool = False) -> None:
        self.server = server
        self.prefix = prefix
        self.ghost = ghost
        scene = server.scene
        self.root = scene.add_frame(prefix, show_axes=False, visible=False) if prefix else None
        self._base = scene.add_frame(f"{prefix}/robot", show_axes=False)
        urdf = yourdfpy.URDF.load(io.StringIO(colored_urdf(robot.urdf)), build_scene_graph=True,
                                  load_meshes=True)
        self._urdf = ViserUrdf(server, urdf, root_node_name=f"{prefix}/robot",
                               mesh_color_override=GHOST_RGBA if ghost else None)
        self._joint_names = self._urdf.get_actuated_joint_names()
        self._cfg = np.zeros(len(self._joint_names))
        self._arm_index = [self._joint_names.index(n) for n in robot.joint_names]
        self._tray = scene.add_frame(f"{prefix}/tray_outline", show_axes=False)
        lx, ly = (float(v) / 2 for v in robot.config.tray.size[:2])
        corners = np.array([[lx, ly, 0.001], [-lx, ly, 0.001], [-lx, -ly, 0.001],
                            [lx, -ly, 0.001]], np.float32)
        scene.add_line_segments(
            f"{prefix}/tray_outline/edge",
            points=np.stack([corners, np.roll(corners, -1, axis=0)], 1),
            colors=GHOST_COLOR if ghost else TRAY_EDGE_COLOR, thickness=2.0,
            thickness_units="screen")
        self.objects: list[ObjectNodes] = []
        self.set_payload(payload)

    def set_payload(self, payload: Payload) -> None:
        """(Re)build the object and water nodes for ``payload``."""
        for nodes in self.objects:
            nodes.remove()
        self.payload = payload
        self.places = payload.placements()
        self.objects = [ObjectNodes(self.server.scene, o, i, self.prefix, self.ghost)
                        for i, o in enumerate(payload.objects)]

    def place_robot(self, base: tuple[float, float, float], q: Sequence[float],
                    tray_position: Sequence[float], tray_wxyz: Sequence[float]) -> None:
        """The base at ``(x, y, yaw)`` (world, m, rad), the arm at ``q`` (rad, the robot's
        joint order), the tray outline at its pose (world)."""
        self._base.position = (float(base[0]), float(base[1]), 0.0)
        self._base.wxyz = yaw_quat(float(base[2]))
        self._cfg[self._arm_index] = q
        self._urdf.update_cfg(self._cfg)
        self._tray.position = tuple(float(v) for v in tray_position)
        self._tray.wxyz = tuple(float(v) for v in tray_wxyz)

    def place_on_tray(self, index: int, tray_position: np.ndarray,
                      tray_wxyz: Sequence[float], normal: Sequence[float] | None = None,
                      margin: float | None = None) -> None:
        """Object ``index`` at its place on the tray (stacked ones on their support), its water
        surface along ``normal`` (world; None: calm) coloured by ``margin``."""
        self.objects[index].place(tray_position + quat_rotate(tray_wxyz, self.places[index]),
                                  tray_wxyz, normal, margin)

    @property
    def visible(self) -> bool:
        return self.root is None or self.root.visible

    @visible.setter
    def visible(self, on: bool) -> None:
        if self.root is not None:
            self.root.visible = on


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
        scene.add_grid("/floor", width=40.0, height=40.0, cell_size=0.5, section_size=1.0,
                       plane_color=FLOOR_COLOR, plane_opacity=1.0, cell_color=CELL_COLOR,
                       section_color=SECTION_COLOR, section_thickness=1.5,
                       shadow_opacity=0.35, position=(0.0, 0.0, 0.0))
        self.robot = RobotNodes(server, robot, payload)
        self._goal = scene.add_frame("/goal", axes_length=0.15, axes_radius=0.006, visible=False)
        scene.add_icosphere("/goal/marker", radius=0.03, color=GOAL_COLOR, opacity=0.8)
        self._path = scene.add_line_segments(
            "/predicted_tray_path", points=np.zeros((1, 2, 3), np.float32), colors=PATH_COLOR,
            thickness=3.0, thickness_units="screen", visible=False)
        self.obstacles: dict[str, ObstacleNodes] = {}

    @property
    def objects(self) -> list[ObjectNodes]:
        """The live robot's object nodes, in payload order."""
        return self.robot.objects

    def set_payload(self, payload: Payload) -> None:
        """(Re)build the object and water nodes for ``payload``."""
        self.robot.set_payload(payload)

    def update(self, frame: TelemetryFrame, goal_position: list[float] | None,
               goal_yaw: float, draggable: frozenset[str] = frozenset()) -> None:
        """Move every node to ``frame`` (batch the call in ``server.atomic()``); the obstacles
        named in ``draggable`` (the static ones) get a gizmo."""
        b = frame.base
        self.robot.place_robot((b.x, b.y, b.yaw), frame.arm.q, frame.tray.position,
                               frame.tray.quaternion)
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
                self.robot.place_on_tray(i, p_tray, q_tray)
