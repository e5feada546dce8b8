"""One browser tab's panel in the viser view: what only the 3D view can do. The operator page
(``frontend/``) holds the one set of robot controls (e-stop, release, reset, the goal form with
controller and queue); this panel adds the 3D goal tools (a click on the floor, the gizmo), the
scene's obstacles (placed by a floor click, dragged on their gizmos, removed, a ball thrown at
the tray), the fill of each liquid and the live plots. Each client gets its own panel (its own
inputs and, when the service has a token, its own unlock), built when it connects.

Actions go through the runtime's public methods, so they are validated exactly like REST calls
(goals as ``POST /api/goals``, obstacles as ``POST`` / ``PUT`` / ``DELETE /api/obstacles``); a
rejected action shows a notification with the reason and changes nothing. 3D goals use the
service's default controller and preempt, as a goal posted without those fields does.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import viser
import viser.uplot
from pydantic import ValidationError

from sloshless.app.api.deps import token_matches
from sloshless.app.errors import InvalidInputError, ServiceError, UnauthorizedError
from sloshless.app.schemas import GoalRequest, TelemetryFrame
from sloshless.app.viewer.geometry import VIEW_FOV_RAD, frame_points
from sloshless.app.viewer.history import SIGNALS, History
from sloshless.controller.obstacles import Obstacle, ObstacleError, parse_obstacles
from sloshless.controller.payload import Payload
from sloshless.controller.validation import error_message
from sloshless.sims.throws import AIM_ABOVE_TRAY_M, BALL_RADIUS, aim_throw, upright_velocity

if TYPE_CHECKING:
    from sloshless.app.viewer.server import Viewer

log = logging.getLogger(__name__)

PLOT_COLORS = {"slosh_deg": "#2f7ef7", "spill_margin": "#e0a800", "tray_speed": "#2aa876",
               "solve_ms": "#b04de0"}

#: What a click on the floor does (the panel's "Floor click").
FLOOR_GOAL, FLOOR_OBSTACLE, FLOOR_NOTHING = "sets a goal", "places an obstacle", "does nothing"
#: Sides a ball is thrown from, relative to the robot's heading: the direction it flies along
#: (rad from the base's +x). From the right it flies towards the robot's left (+y at yaw 0, as
#: upright's throw), and so on.
THROW_SIDES = {"right": math.pi / 2, "left": -math.pi / 2, "front": math.pi}
#: The name a thrown ball gets: a new throw replaces the last one.
BALL_NAME = "ball"
NO_OBSTACLE = "(none)"


class ClientPanel:
    """The GUI of one connected client.

    Args:
        client: the viser client.
        viewer: the viewer (runtime, settings, scene).
    """

    def __init__(self, client: viser.ClientHandle, viewer: Viewer) -> None:
        self.client = client
        self.viewer = viewer
        runtime, settings = viewer.runtime, viewer.settings
        gui = client.gui
        self.status = gui.add_markdown("**sloshless** — connecting…")
        self.token = None
        if settings.token is not None:
            self.token = gui.add_text("Token", initial_value="",
                                      hint="the service's token unlocks the commands")
        self.follow = gui.add_checkbox(
            "Follow robot", True,
            hint="the camera moves with the robot's base, as View robot put it (untick to keep "
                 "your own view while it drives)")
        view = gui.add_button("View robot", icon=viser.Icon.FOCUS_CENTERED,
                              hint="put the camera back on the robot and its tray")
        self._followed: tuple[float, float] | None = None
        #: camera position and look-at relative to the base (world axes, m): where "View
        #: robot" put it
        self._view: tuple[np.ndarray, np.ndarray] | None = None
        self.floor_mode = gui.add_dropdown(
            "Floor click", (FLOOR_GOAL, FLOOR_OBSTACLE, FLOOR_NOTHING), initial_value=FLOOR_GOAL,
            hint="what a click on the floor does (goal: 3D goal folder; obstacle: Obstacles)")
        with gui.add_folder("3D goal", expand_by_default=False):
            z0 = float(viewer.home_tray_z)
            self.height = gui.add_number("Height (m)", z0, min=round(runtime.workspace.z_min, 3),
                                         max=round(runtime.workspace.z_max, 3), step=0.01,
                                         hint="tray height of a goal set by a floor click")
            self.yaw = gui.add_number("Yaw (deg)", 0.0, min=-180.0, max=180.0, step=5.0,
                                      hint="tray heading of a goal set by a floor click")
            send = gui.add_button("Send gizmo goal", icon=viser.Icon.TARGET,
                                  hint="drag the gizmo, then send its position and yaw")
        with gui.add_folder("Obstacles", expand_by_default=False):
            self.shape = gui.add_dropdown("Shape", ("cylinder", "box", "sphere"),
                                          initial_value="cylinder",
                                          hint="of an obstacle placed by a floor click")
            self.radius = gui.add_number("Radius (m)", 0.15, min=0.02, max=2.0, step=0.01)
            self.obstacle_height = gui.add_number("Height (m)", 1.0, min=0.05, max=5.0,
                                                  step=0.05, hint="a cylinder's height")
            self.box_size = gui.add_vector3("Size (m)", (0.4, 0.4, 1.0), min=(0.05,) * 3,
                                            max=(5.0,) * 3, step=0.05,
                                            hint="a box's x, y, z extents (world axes)",
                                            visible=False)
            self.obstacle = gui.add_dropdown("Obstacle", (NO_OBSTACLE,),
                                             hint="drag a static one on its gizmo")
            remove = gui.add_button("Remove obstacle", icon=viser.Icon.TRASH)
            self.throw_from = gui.add_dropdown("Throw from", tuple(THROW_SIDES),
                                               initial_value="right",
                                               hint="side of the robot the ball comes from")
            throw = gui.add_button("Throw ball at tray", icon=viser.Icon.BALL_VOLLEYBALL,
                                   hint="upright's throw (r 0.11 m, 2.67 m/s across, 3.68 m/s "
                                        "up) at where the tray is now")
            self.shape.on_update(lambda _: self._show_shape_fields())
        with gui.add_folder("Water", expand_by_default=False):
            liquids = [o for o in viewer.payload.objects if o.fill_height is not None]
            names = [o.name for o in liquids] or ["(no container)"]
            self.container = gui.add_dropdown("Container", names, initial_value=names[0],
                                              disabled=not liquids)
            top = max((o.height_m for o in liquids), default=0.1)
            first = liquids[0] if liquids else None
            self.fill = gui.add_slider(
                "Fill (m)", min=0.0, max=round(top - 0.005, 3), step=0.005,
                initial_value=float(first.fill_height) if first else 0.0, disabled=not liquids)
            apply_cup = gui.add_button("Apply fill", disabled=not liquids)
            self.container.on_update(lambda _: self._show_fill())
        with gui.add_folder("Plots", expand_by_default=False):
            self.plots = {
                key: gui.add_uplot(
                    data=History(2).arrays(key), title=f"{label} ({unit})", aspect=2.0,
                    series=({"label": "t (s)"},
                            {"label": label, "stroke": PLOT_COLORS[key], "width": 1.5}),
                    scales={"x": {"time": False}}, legend={"show": False})
                for key, (label, unit) in SIGNALS.items()
            }
        view.on_click(lambda _: self._act("view", self.view_robot))
        send.on_click(lambda _: self._act("goal", self._send_gizmo_goal))
        apply_cup.on_click(lambda _: self._act("fill", self._apply_fill))
        remove.on_click(lambda _: self._act("remove", self._remove_obstacle))
        throw.on_click(lambda _: self._act("throw", self._throw_ball))
        self._status_text = ""
        self._obstacle_names: tuple[str, ...] = ()

    # ----------------------------------------------------------------- actions
    def _act(self, what: str, fn: Callable[[], object]) -> None:
        """Run an action; report a rejection as a notification."""
        try:
            if self.token is not None and not token_matches(
                    self.viewer.settings, self.token.value):
                raise UnauthorizedError("enter the service's token first")
            fn()
        except ServiceError as exc:
            self.client.add_notification(f"{what} rejected", exc.message, color="red",
                                         auto_close_seconds=6.0)
        except Exception as exc:  # never let a GUI callback die silently
            log.exception("viewer action %s", what)
            self.client.add_notification(f"{what} failed", f"{type(exc).__name__}: {exc}",
                                         color="red", auto_close_seconds=6.0)

    def goal_at(self, x: float, y: float, yaw_rad: float | None = None) -> None:
        """Post a goal at floor point ``(x, y)`` (m) with the panel's height and yaw."""
        yaw = math.radians(float(self.yaw.value)) if yaw_rad is None else yaw_rad

        def post() -> None:
            req = GoalRequest(position=[float(x), float(y), float(self.height.value)], yaw=yaw)
            self.viewer.runtime.submit_goal(req)

        self._act("goal", post)

    def floor_click(self, x: float, y: float) -> None:
        """A click on the floor at ``(x, y)`` (m, world): what "Floor click" says."""
        mode = self.floor_mode.value
        if mode == FLOOR_GOAL:
            self.goal_at(x, y)
        elif mode == FLOOR_OBSTACLE:
            self._act("obstacle", lambda: self._place_obstacle(x, y))

    def _place_obstacle(self, x: float, y: float) -> None:
        """A new obstacle of the panel's shape and size standing at ``(x, y)`` (a sphere rests
        on the floor), named after its shape (``cylinder-1``, ...): ``POST /api/obstacles``."""
        shape = self.shape.value
        taken = {o.name for o in self.viewer.runtime.scene.obstacles}
        n = next(k for k in range(1, len(taken) + 2) if f"{shape}-{k}" not in taken)
        item: dict = {"name": f"{shape}-{n}", "shape": shape}
        if shape == "box":
            item["size"] = [float(v) for v in self.box_size.value]
        else:
            item["radius"] = float(self.radius.value)
        if shape == "cylinder":
            item["height"] = float(self.obstacle_height.value)
        z = item["radius"] if shape == "sphere" else 0.0
        item["position"] = [float(x), float(y), z]
        self.viewer.runtime.add_obstacle(_one_obstacle(item))

    def move_obstacle(self, name: str, position: tuple[float, float, float]) -> None:
        """The static obstacle ``name`` moved to ``position`` (m, world; its gizmo let go
        there): ``PUT /api/obstacles/{name}``."""

        def put() -> None:
            ob = next((o for o in self.viewer.runtime.scene.obstacles if o.name == name), None)
            if ob is None:
                raise InvalidInputError(f"no obstacle named {name!r} now")
            item = {**ob.model_dump(), "position": list(position), "launch_t": 0.0}
            self.viewer.runtime.put_obstacle(name, _one_obstacle(item))

        self._act("move", put)

    def _remove_obstacle(self) -> None:
        """``DELETE /api/obstacles/{name}`` of the one picked in "Obstacle"."""
        name = self.obstacle.value
        if name == NO_OBSTACLE:
            raise InvalidInputError("no obstacle to remove")
        self.viewer.runtime.delete_obstacle(name)

    def _throw_ball(self) -> None:
        """Upright's throw at the tray where it is now, launched now from the chosen side
        (:func:`sims.throws.aim_throw`): ``PUT /api/obstacles/ball``."""
        frame = self.viewer.runtime.latest_frame()
        if frame is None:
            raise InvalidInputError("no telemetry yet: the tray's position is not known")
        heading = frame.base.yaw + THROW_SIDES[self.throw_from.value]
        v = upright_velocity(heading)
        aim = [*frame.tray.position[:2], frame.tray.position[2] + AIM_ABOVE_TRAY_M]
        flight_s = 2.0 / math.hypot(v[0], v[1])
        try:
            ball = aim_throw(aim, flight_s, v, name=BALL_NAME, radius=BALL_RADIUS,
                             flight_s=flight_s)  # launched at 0: now, as a REST request
        except ValueError as exc:
            raise InvalidInputError(f"throw: {exc}".splitlines()[0]) from None
        self.viewer.runtime.put_obstacle(BALL_NAME, ball)

    def _show_shape_fields(self) -> None:
        shape = self.shape.value
        self.radius.visible = shape in ("sphere", "cylinder")
        self.obstacle_height.visible = shape == "cylinder"
        self.box_size.visible = shape == "box"

    def _send_gizmo_goal(self) -> None:
        gizmo = self.viewer.gizmo
        w, _, _, z = gizmo.wxyz
        yaw = 2.0 * math.atan2(z, w)
        x, y, height = (float(v) for v in gizmo.position)
        req = GoalRequest(position=[x, y, height], yaw=yaw)
        self.viewer.runtime.submit_goal(req)

    def _show_fill(self) -> None:
        """Show the selected container's fill on the slider."""
        payload = self.viewer.payload
        try:
            obj = payload.objects[payload.index(self.container.value)]
        except KeyError:
            return
        self.fill.value = float(obj.fill_height or 0.0)

    def _apply_fill(self) -> None:
        """The selected container with the slider's fill, the rest of the payload unchanged
        (validated as the REST API does: water above the rim is refused)."""
        payload = self.viewer.payload
        name = self.container.value
        try:
            i = payload.index(name)
        except KeyError:
            raise InvalidInputError(f"no object named {name!r} on the tray now") from None
        objs = [o.model_dump() for o in payload.objects]
        objs[i]["fill_height"] = float(self.fill.value)
        try:
            new = Payload.model_validate({"objects": objs})
        except ValidationError as exc:
            msg = error_message(exc.errors(include_url=False)[0])
            raise InvalidInputError(f"{name}: {msg}") from None
        self.viewer.runtime.set_payload(new)

    def view_robot(self) -> None:
        """The camera on the robot and its tray where they are now (framed for this client's
        view size, from the robot's right side); "Follow robot" keeps it there."""
        self._aim(self.viewer.framing)

    def view_points(self, points: np.ndarray, yaw: float) -> None:
        """The camera on ``points`` (N x 3, world, m), looking as "View robot" does from a
        base turned by ``yaw`` (rad), framed for this client's view size (a trajectory played
        in the view: its ghost's poses and the robot's)."""
        self._aim(lambda _frame, aspect: frame_points(points, yaw, VIEW_FOV_RAD, aspect))

    def _aim(self, framing: Callable[[TelemetryFrame | None, float],
                                     tuple[np.ndarray, np.ndarray]]) -> None:
        """The camera where ``framing(frame, aspect)`` (the latest telemetry frame, this
        client's view's width / height) puts it, ``(position, look_at)``; "Follow robot" then
        keeps it so relative to the base."""
        cam = self.client.camera
        aspect = cam.aspect if cam.image_height > 0 else 1.0
        frame = self.viewer.runtime.latest_frame()
        position, look_at = framing(frame, aspect)
        base = np.array([frame.base.x, frame.base.y, 0.0]) if frame is not None else np.zeros(3)
        self._followed = (float(base[0]), float(base[1]))
        self._set_camera(position, look_at)
        self._view = (position - base, look_at - base)  # last: set, the camera is on the robot

    def _set_camera(self, position: np.ndarray, look_at: np.ndarray) -> None:
        cam = self.client.camera
        with self.client.atomic():
            cam.fov = VIEW_FOV_RAD
            cam.position = tuple(float(v) for v in position)
            cam.look_at = tuple(float(v) for v in look_at)

    # ----------------------------------------------------------------- updates
    def follow_robot(self, frame: TelemetryFrame) -> None:
        """With "Follow robot" on, a base that moved (world x, y; by more than 1 mm since the
        camera was last put) takes the camera along: where "View robot" (or connecting) put it,
        relative to the base, moved with it (its heading not turned; a reset twin's jump back
        too). Off, or with the robot standing, the camera is the operator's."""
        here = (float(frame.base.x), float(frame.base.y))
        if self._view is None or not self.follow.value:
            self._followed = here
            return
        last = self._followed
        if last is not None and abs(here[0] - last[0]) + abs(here[1] - last[1]) < 1e-3:
            return
        self._followed = here
        base = np.array([*here, 0.0])
        self._set_camera(base + self._view[0], base + self._view[1])

    def update_status(self, frame: TelemetryFrame) -> None:
        parts = []
        if frame.estop:
            parts.append("**E-STOP engaged**")
        if not frame.objects and frame.water is not None and frame.water.spilled:
            parts.append("**WATER SPILLED**")
        spilled = [o.name for o in frame.objects if o.water is not None and o.water.spilled]
        if spilled:
            parts.append("**SPILLED: " + ", ".join(spilled) + "**")
        fell = [o.name for o in frame.objects if o.fell]
        if fell or (not frame.objects and frame.cup is not None and frame.cup.fell):
            parts.append("**FELL: " + (", ".join(fell) or "cup") + "**")
        goal = f"goal {frame.goal.id}: {frame.goal.status}" if frame.goal else "no goal"
        margins = [o.water.spill_margin for o in frame.objects if o.water is not None]
        if not margins and frame.water is not None:
            margins = [frame.water.spill_margin]
        margin = f"{min(margins):.2f}" if margins else "n/a"
        parts.append(f"{goal} · t {frame.t:.1f} s · margin {margin} · "
                     f"{frame.controller.name or 'idle'} {frame.controller.solve_ms:.1f} ms")
        text = "  \n".join(parts)
        if text != self._status_text:
            self._status_text = text
            self.status.content = text

    def update_obstacles(self, frame: TelemetryFrame) -> None:
        """The "Obstacle" choices: the frame's obstacles."""
        names = tuple(o.name for o in frame.obstacles)
        if names != self._obstacle_names:
            self._obstacle_names = names
            self.obstacle.options = names or (NO_OBSTACLE,)

    def update_plots(self, history: History) -> None:
        for key, handle in self.plots.items():
            handle.data = history.arrays(key)


def _one_obstacle(item: dict) -> Obstacle:
    """``item`` validated as a REST body is (one line naming the field on an error)."""
    try:
        return parse_obstacles([item])[0]
    except ObstacleError as exc:
        raise InvalidInputError(str(exc), field="obstacles") from None
