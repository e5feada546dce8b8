"""The viser server of the service: the shared scene, one panel per client, and the thread that
keeps them up to date from the runtime's latest telemetry frame.

The update thread runs at ``viewer_hz`` (30 Hz): the scene is moved in one ``server.atomic()``
batch per update; plots refresh at ``plot_hz``. It only reads the runtime's frame, so a slow
browser can never hold up the control loop. A click on the floor does what the clicking client's
panel says: post a goal there (height and yaw from the panel; the transform gizmo plus "Send
gizmo goal" is the alternative) or place an obstacle there (shape and size from the panel).
Each static obstacle stands on a gizmo of its own; letting go of one moves the obstacle there.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque

import numpy as np
import viser

from sloshless.app.errors import NotFoundError
from sloshless.app.runtime import Runtime
from sloshless.app.schemas import TelemetryFrame, ViewerHealth
from sloshless.app.settings import Settings
from sloshless.app.viewer.geometry import VIEW_FOV_RAD, floor_hit, frame_points
from sloshless.app.viewer.history import History
from sloshless.app.viewer.panel import ClientPanel
from sloshless.app.viewer.scene import RobotNodes, RobotScene, robot_points
from sloshless.app.viewer.trajectory_playback import PlaybackFrames, Playing, TrajectoryPlayer
from sloshless.controller.kinematics import TRAY_FRAME
from sloshless.controller.payload import Payload
from sloshless.controller.trajectory_check import CheckTrack

log = logging.getLogger(__name__)

STATUS_HZ = 5.0
#: Width / height of the view the initial camera frames: the operator page's at 1280 x 760
#: (940 x 716 px); a client's own view is framed when it connects.
INITIAL_ASPECT = 940 / 716
#: The panel's accent colour (the operator page's).
BRAND_COLOR = (37, 99, 235)


class Viewer:
    """The 3D view on ``settings.viser_port``.

    Args:
        runtime: the running service.
        settings: its settings (host, port, rates, token).
    """

    def __init__(self, runtime: Runtime, settings: Settings) -> None:
        self.runtime = runtime
        self.settings = settings
        self.server: viser.ViserServer | None = None
        self.scene: RobotScene | None = None
        self.gizmo = None
        self.panels: dict[int, ClientPanel] = {}
        self._panels_lock = threading.Lock()
        samples = int(settings.plot_window_s * settings.viewer_hz)
        self.history = History(max(2, samples))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._updates: deque[float] = deque(maxlen=1000)
        self.payload: Payload = runtime.payload
        self.player: TrajectoryPlayer | None = None
        self._player_lock = threading.Lock()
        p, _ = runtime.robot.frame_pose((0.0, 0.0, 0.0), runtime.robot.home, TRAY_FRAME)
        self.home_tray_z = round(float(p[2]), 3)

    def framing(self, frame: TelemetryFrame | None,
                aspect: float) -> tuple[np.ndarray, np.ndarray]:
        """Camera ``(position, look_at)`` (world, m) that frames the robot and its tray as
        ``frame`` has them (None: at home at the origin) in a view of ``aspect`` (width /
        height) and :data:`VIEW_FOV_RAD`."""
        if frame is None:
            base, q = (0.0, 0.0, 0.0), list(self.runtime.robot.home)
        else:
            base, q = (frame.base.x, frame.base.y, frame.base.yaw), list(frame.arm.q)
        pts = robot_points(self.runtime.robot, base, q, self.payload)
        tray = self.runtime.robot.frame_pose(base, q, TRAY_FRAME)[0]
        # between the whole robot's middle and the tray: the tray and its water the nearer
        target = ((pts.min(axis=0) + pts.max(axis=0)) / 2 + tray) / 2
        return frame_points(pts, base[2], VIEW_FOV_RAD, aspect, target=target)

    @property
    def port(self) -> int | None:
        return self.server.get_port() if self.server is not None else None

    def start(self) -> None:
        """Open the port, build the scene, start the update thread."""
        s = self.settings
        self.server = viser.ViserServer(host=s.host, port=s.viser_port, label="sloshless",
                                        verbose=False)
        self.server.gui.configure_theme(control_layout="floating", control_width="small",
                                        dark_mode=False, show_share_button=False,
                                        brand_color=BRAND_COLOR)
        # the panel starts as its title bar in the view's top-right corner (a click opens it)
        self.server.gui.main_panel.minimize()
        self.payload = self.runtime.payload
        self.scene = RobotScene(self.server, self.runtime.robot, self.payload,
                                on_obstacle_drag=self._on_obstacle_drag)
        p, _ = self.runtime.robot.frame_pose((0.0, 0.0, 0.0), self.runtime.robot.home,
                                             TRAY_FRAME)
        self.gizmo = self.server.scene.add_transform_controls(
            "/goal_gizmo", scale=0.25, position=tuple(p + np.array([1.0, 0.0, 0.0])),
            active_axes=(True, True, True), disable_sliders=False, depth_test=False)
        cam = self.server.initial_camera
        cam.fov = VIEW_FOV_RAD
        position, look_at = self.framing(None, INITIAL_ASPECT)
        cam.position, cam.look_at = tuple(position), tuple(look_at)
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self.server.scene.on_click()(self._on_click)
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="viewer", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the update thread and the server (frees the port). Idempotent."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        if self.server is not None:
            self.server.stop()
            self.server = None
        self.player = None

    # ----------------------------------------------------------------- trajectory playback
    def play_trajectory(self, track: CheckTrack, label: str = "", speed: float = 1.0,
                        loop: bool = False, verdict: object = None) -> Playing:
        """Play a checked trajectory (``track``, :func:`check_with_track`) as a ghost in the
        view from now, at ``speed`` times real time (:mod:`app.viewer.trajectory_playback`);
        the ghost carries the payload the check judged. Replaces what plays.

        Raises:
            RuntimeError: the view is not running.
        """
        with self._player_lock:
            if self.server is None:
                raise RuntimeError("the 3D view is not running")
            if self.player is None:  # made on first use: a second URDF's meshes
                self.player = TrajectoryPlayer(RobotNodes(
                    self.server, self.runtime.robot, track.payload, prefix="/playback",
                    ghost=True))
            elif (self.player.ghost.payload.model_dump(mode="json")
                  != track.payload.model_dump(mode="json")):  # (its fields hold arrays)
                with self.server.atomic():
                    self.player.ghost.set_payload(track.payload)
            frames = PlaybackFrames.from_track(track, self.settings.viewer_hz, label)
            playing = self.player.play(frames, speed, loop, verdict)
        self._frame_playback(frames, track.payload)
        return playing

    def _frame_playback(self, frames: PlaybackFrames, payload: Payload) -> None:
        """Every client's camera on the played trajectory: its ghost at the start, halfway and
        at the end, and the robot where it stands."""
        with self.runtime.check_robot() as robot:
            pts = [robot_points(robot, tuple(frames.base[k]), list(frames.q[k]), payload)
                   for k in (0, frames.t.size // 2, frames.t.size - 1)]
            live = self.runtime.latest_frame()
            if live is not None:
                pts.append(robot_points(robot, (live.base.x, live.base.y, live.base.yaw),
                                        list(live.arm.q), self.payload))
        with self._panels_lock:
            panels = list(self.panels.values())
        for panel in panels:
            try:
                panel.view_points(np.concatenate(pts), float(frames.base[0, 2]))
            except Exception:  # a client gone meanwhile
                log.debug("framing a playback", exc_info=True)

    def stop_playback(self) -> None:
        """Hide the ghost; nothing plays."""
        with self._player_lock:
            if self.player is not None:
                self.player.stop()

    def playback_status(self) -> tuple[Playing | None, float]:
        """What plays (None: nothing) and its time now, s from its start."""
        player = self.player
        return player.status() if player is not None else (None, 0.0)

    def health(self) -> ViewerHealth:
        now = time.perf_counter()
        recent = [t for t in list(self._updates) if t >= now - 1.0]
        return ViewerHealth(enabled=True, port=self.port, measured_hz=float(len(recent)))

    # ----------------------------------------------------------------- clients
    def _on_connect(self, client: viser.ClientHandle) -> None:
        panel = ClientPanel(client, self)
        with self._panels_lock:
            self.panels[client.client_id] = panel
        try:
            client.gui.main_panel.minimize()  # a phone's too (its panel is a bottom sheet)
            panel.view_robot()  # framed for this client's own view size
        except Exception:  # a client gone already, or no camera yet: the initial camera stays
            log.debug("framing a new client's camera", exc_info=True)

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._panels_lock:
            self.panels.pop(client.client_id, None)

    def _panel(self, client_id: int | None) -> ClientPanel | None:
        with self._panels_lock:
            return self.panels.get(client_id) if client_id is not None else None

    def _on_click(self, event: viser.SceneClickEvent) -> None:
        panel = self._panel(event.client_id)
        if panel is None:
            return
        hit = floor_hit(event.ray_origin, event.ray_direction)
        if hit is not None:
            panel.floor_click(*hit)

    def _on_obstacle_drag(self, name: str, event: viser.TransformControlsEvent) -> None:
        """A static obstacle's gizmo: held still while dragged, moved (through the dragging
        client's panel, so validated and token-checked as a REST ``PUT``) when let go."""
        nodes = self.scene.obstacles.get(name) if self.scene is not None else None
        if nodes is None:
            return
        if event.phase != "end":
            nodes.dragging = True
            return
        try:
            panel = self._panel(event.client_id)
            if panel is not None:
                panel.move_obstacle(name, tuple(float(v) for v in event.target.position))
        finally:
            nodes.drag_ended()

    # ----------------------------------------------------------------- updates
    def _run(self) -> None:
        period = 1.0 / self.settings.viewer_hz
        plot_every = max(1, round(self.settings.viewer_hz / self.settings.plot_hz))
        status_every = max(1, round(self.settings.viewer_hz / STATUS_HZ))
        last_seq, k = -1, 0
        deadline = time.perf_counter()
        while not self._stop.is_set():
            frame = self.runtime.latest_frame()
            if frame is not None and frame.seq != last_seq:
                last_seq = frame.seq
                try:
                    self._update(frame, k, plot_every, status_every)
                except Exception:
                    log.exception("viewer update")
                k += 1
            player = self.player
            if player is not None and self.server is not None:
                try:
                    with self.server.atomic():
                        player.step()
                except Exception:
                    log.exception("trajectory playback")
            deadline += period
            now = time.perf_counter()
            if deadline < now - period:
                deadline = now
            self._stop.wait(max(0.0, deadline - now))

    def _update(self, frame: TelemetryFrame, k: int, plot_every: int, status_every: int) -> None:
        assert self.server is not None and self.scene is not None
        self.history.add(frame)
        if self.runtime.payload is not self.payload:
            self.payload = self.runtime.payload
            with self.server.atomic():
                self.scene.set_payload(self.payload)
        goal_p, goal_yaw = None, 0.0
        if frame.goal is not None and frame.goal.status in ("pending", "active"):
            try:
                g = self.runtime.goals.get(frame.goal.id).goal
                goal_p, goal_yaw = list(g.position), g.yaw
            except NotFoundError:
                pass
        tracked = self.runtime.tracked_obstacle_names()
        draggable = frozenset(o.name for o in self.runtime.scene.obstacles
                              if not o.moving and o.name not in tracked)
        with self.server.atomic():
            self.scene.update(frame, goal_p, goal_yaw, draggable)
        with self._panels_lock:
            panels = list(self.panels.values())
        for panel in panels:
            panel.follow_robot(frame)
            if k % status_every == 0:
                panel.update_status(frame)
                panel.update_obstacles(frame)
            if k % plot_every == 0:
                panel.update_plots(self.history)
        self._updates.append(time.perf_counter())

