"""Deployment settings of the operator service (host, ports, bridge, token, rates).

Read from, highest priority first: keyword arguments (the ``serve`` command's flags), environment
variables prefixed ``SLOSHLESS_`` (nested fields with ``__``, e.g. ``SLOSHLESS_ROSBRIDGE__URL``;
compose's ``env_file`` puts the token there), and an optional YAML file named by
``SLOSHLESS_CONFIG_FILE`` (unknown keys in it are errors). Experiment settings
(robot, cup, scenarios) live in their own YAML files under ``controller/`` and ``sims/``.

Units: Hz, s, m, rad, bytes. Frames: the arena bounds are in the world frame, z up.
"""

from __future__ import annotations

import ipaddress
import math
import os
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    Field,
    PositiveFloat,
    SecretStr,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_settings import (
    BaseSettings,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    YamlConfigSettingsSource,
)

from sloshless.controller.obstacles import MAX_SCENE_OBSTACLES, ObstacleShape
from sloshless.controller.validation import FiniteFrozenModel, error_line
from sloshless.sims.loop import BrakeLimits, ReachCriteria

ENV_PREFIX = "SLOSHLESS_"
CONFIG_FILE_ENV = "SLOSHLESS_CONFIG_FILE"
HEALTH_PATH = "/api/health"
REPO_ROOT = Path(__file__).resolve().parent.parent

Port = Annotated[int, Field(ge=0, le=65535)]
Pose2D = tuple[float, float, float]


class ArenaBounds(FiniteFrozenModel):
    """The region goals may lie in, world frame, m.

    The lower z bound is the ground; the upper bound is further limited by the arm's reach above
    the base (see :mod:`app.workspace`).
    """

    x_min: float = Field(-10.0, description="m")
    x_max: float = Field(10.0, description="m")
    y_min: float = Field(-10.0, description="m")
    y_max: float = Field(10.0, description="m")
    z_min: float = Field(0.0, ge=0.0, description="lowest tray height (the ground), m")

    @model_validator(mode="after")
    def _ordered(self) -> ArenaBounds:
        if self.x_min >= self.x_max or self.y_min >= self.y_max:
            raise ValueError("arena bounds need x_min < x_max and y_min < y_max")
        return self


class TrackedObstacle(ObstacleShape):
    """One obstacle tracked by motion capture: its name and shape
    (:class:`controller.obstacles.ObstacleShape`, as a scenario's obstacle has them), where its
    poses come from, and where the obstacle's ``position`` lies relative to the rigid body's.

    The obstacle's ``position`` (a sphere's centre, a cylinder's or box's base centre) is the
    rigid body's position plus ``offset``, in the world frame (boxes and cylinders are
    axis-aligned and upright: the body's orientation is not used). A helmet marker 1.8 m above
    the floor on a person modelled as a cylinder standing on the floor: ``offset: [0, 0, -1.8]``.
    """

    topic: str | None = Field(None, description="geometry_msgs/PoseStamped topic (default: "
                              "rosbridge.mocap.topic_pattern with the name)")
    offset: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="m, world: from the rigid body's origin to the "
        "obstacle's position")

    @field_validator("offset")
    @classmethod
    def _small_offset(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if max(abs(c) for c in v) > 5.0:
            raise ValueError("must be within 5 m on each axis")
        return v


class MocapSettings(FiniteFrozenModel):
    """Obstacles tracked by motion capture (OptiTrack, Vicon) through vrpn_client_ros, whose
    ``vrpn_client_node`` publishes each rigid body's ``geometry_msgs/PoseStamped`` on
    ``/vrpn_client_node/<name>/pose`` in its ``frame_id`` (``world`` by default). The world frame
    of the poses must be the robot's world frame (the odometry's ``odom``, z up): poses in any
    other ``frame_id`` are refused, with the reason in ``/api/health``.

    Velocities are estimated from the poses' header stamps (:mod:`app.bridges.mocap`); a track
    whose last pose is older than ``stale_s`` is *stale*: kept where it was, no longer moving,
    growing by ``stale_growth_mps`` up to ``stale_max_growth_m`` (never dropped); one never heard
    from is *missing*.
    """

    obstacles: list[TrackedObstacle] = Field(default_factory=list,
                                             description="the tracked obstacles")
    topic_pattern: str = Field("/vrpn_client_node/{name}/pose",
                               description="pose topic of a tracked obstacle, {name} its name")
    frame_id: str = Field("world", min_length=1,
                          description="the poses' frame (vrpn_client_ros's frame_id parameter)")
    stale_s: PositiveFloat = Field(0.25, le=5.0, description="a track silent this long is "
                                   "stale, s")
    window_s: PositiveFloat = Field(0.1, le=1.0, description="the velocity is fitted over the "
                                    "poses of this last span of stamps, s")
    max_jump_m: PositiveFloat = Field(0.3, le=5.0, description="a pose this far from where the "
                                      "track predicts it is an outlier (3 in a row: the track "
                                      "restarts there), m")
    static_speed_mps: float = Field(0.05, ge=0.0, le=1.0, description="below this estimated "
                                    "speed a track is static (the detour plans around it), m/s")
    stale_growth_mps: float = Field(1.0, ge=0.0, le=5.0, description="how fast a stale "
                                    "obstacle grows (where it may have gone), m/s")
    stale_max_growth_m: float = Field(1.0, ge=0.0, le=3.0, description="the most a stale "
                                      "obstacle grows, m")
    ballistic_tolerance_mps2: float = Field(3.0, ge=0.0, le=9.0, description="a track whose "
                                            "fitted vertical acceleration is within this of -g, "
                                            "above the floor, is flying (ballistic), m/s^2; 0: "
                                            "never")

    @field_validator("topic_pattern")
    @classmethod
    def _has_name(cls, v: str) -> str:
        if "{name}" not in v or not v.startswith("/"):
            raise ValueError("must start with / and contain {name}")
        return v

    @model_validator(mode="after")
    def _unique(self) -> MocapSettings:
        if len(self.obstacles) > MAX_SCENE_OBSTACLES:
            raise ValueError(f"obstacles: at most {MAX_SCENE_OBSTACLES}")
        names = [o.name for o in self.obstacles]
        topics = [self.topic_of(o) for o in self.obstacles]
        for kind, items in (("name", names), ("topic", topics)):
            dup = sorted({x for x in items if items.count(x) > 1})
            if dup:
                raise ValueError(f"obstacles: {kind} {dup[0]} is tracked twice")
        return self

    def topic_of(self, ob: TrackedObstacle) -> str:
        """The pose topic of ``ob``."""
        return ob.topic or self.topic_pattern.replace("{name}", ob.name)


class RosbridgeSettings(FiniteFrozenModel):
    """The rosbridge v2 connection to the real robot and its topic names.

    The watchdog needs every state topic faster than ``watchdog_s``. kinova-ros publishes
    ``out/joint_state`` every ``status_interval_seconds``, 0.1 s by default (kinova_arm.cpp):
    with the 0.1 s watchdog that trips on jitter alone, so run the driver with
    ``status_interval_seconds: 0.02`` or faster. robot_localization's ``/odometry/filtered``
    on the Jackal runs at 50 Hz.
    """

    url: str = Field("ws://127.0.0.1:9090", description="rosbridge_server WebSocket URL")
    cmd_vel_topic: str | None = Field(None, description="the base's geometry_msgs/Twist "
                                      "(default: the robot file's bridge.base_command)")
    joint_velocity_topic: str | None = Field(None, description="the arm's velocity command "
                                             "(default: the robot file's bridge.arm_command)")
    arm_command_type: Literal["kinova_msgs/JointVelocity", "std_msgs/Float64MultiArray"] | None \
        = Field(None, description="its type: kinova-ros JointVelocity (deg/s) or ros2_control's "
                "forward_velocity_controller (rad/s) (default: the robot file's)")
    joint_state_topic: str | None = Field(None, description="the arm's sensor_msgs/JointState "
                                          "(default: the robot file's bridge.joint_state)")
    odom_topic: str | None = Field(None, description="the base's nav_msgs/Odometry (default: "
                                   "the robot file's bridge.odometry)")
    watchdog_s: PositiveFloat = Field(
        0.1, le=5.0, description="stop the robot when state or commands are older than this, s"
    )
    connect_timeout_s: PositiveFloat = Field(5.0, description="s")
    mocap: MocapSettings = MocapSettings()

    @field_validator("url")
    @classmethod
    def _ws_url(cls, v: str) -> str:
        if not v.startswith(("ws://", "wss://")):
            raise ValueError("must start with ws:// or wss://")
        return v


class MoveItRelaySettings(FiniteFrozenModel):
    """MoveIt's plans checked and retimed over rosbridge (:mod:`app.bridges.moveit_relay`): the
    service subscribes to MoveIt's ``moveit_msgs/DisplayTrajectory`` topic on the rosbridge
    server at ``rosbridge.url`` and answers each plan with a verdict and, where the retimed
    plan passes, the retimed trajectory."""

    enabled: bool = Field(False, description="run the relay (a connection of its own to "
                          "rosbridge.url, with any bridge)")
    display_topic: str = Field("/display_planned_path", description="where MoveIt publishes "
                               "its plans (moveit_msgs/DisplayTrajectory)")
    verdict_topic: str = Field("/sloshless/trajectory_verdict", description="each plan's "
                               "verdict, std_msgs/String of JSON")
    retimed_topic: str = Field("/sloshless/retimed_trajectory", description="each plan "
                               "retimed, trajectory_msgs/JointTrajectory")
    show_in_view: bool = Field(True, description="play each plan in the 3D view as it comes "
                               "(the retimed one where it passes, else the plan as timed), as "
                               "RViz shows MoveIt's planned path")


class GoalSettings(ReachCriteria):
    """When a goal counts as reached (:class:`sims.loop.ReachCriteria`: the runner's definition,
    the same thresholds by default), and how long it may take."""

    timeout_s: PositiveFloat = Field(60.0, description="default time limit of a goal, s")
    history: int = Field(200, ge=1, description="finished goals kept for GET /api/goals")


class RecordingSettings(FiniteFrozenModel):
    """MCAP recordings of what the service runs (in ``<data_dir>/recordings``) and their limits.

    The oldest finished recordings are deleted, at start-up and whenever a file is started,
    until the directory is within ``max_total_bytes`` and none is older than ``keep_days``.
    """

    enabled: bool = Field(True, description="record telemetry, commands, goals, e-stops, faults")
    flush_s: PositiveFloat = Field(0.5, le=1.0, description="longest a message waits before it "
                                   "is in the file (what a kill -9 can lose), s")
    max_file_bytes: int = Field(256_000_000, ge=1_000_000, description="a recording this big is "
                                "finished and the next one started, bytes")
    max_total_bytes: int = Field(2_000_000_000, ge=1_000_000, description="delete the oldest "
                                 "recordings beyond this total, bytes")
    keep_days: PositiveFloat | None = Field(30.0, description="delete recordings older than "
                                            "this, days (None: keep)")


def default_data_dir() -> Path:
    """``$XDG_DATA_HOME/sloshless``, else ``~/.local/share/sloshless`` (the user's data
    directory, as platformdirs names it on Linux)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "sloshless"


class Settings(BaseSettings):
    """Everything the deployment chooses. See the module docstring for the sources."""

    model_config = SettingsConfigDict(
        env_prefix=ENV_PREFIX,
        env_nested_delimiter="__",
        extra="forbid",
        frozen=True,
        allow_inf_nan=False,
    )

    host: str = Field("127.0.0.1", description="address uvicorn binds")
    port: Port = Field(8000, description="REST/WebSocket/operator page port (0: any free)")
    viser_port: Port = Field(8080, description="viser 3D view port (0: any free)")
    foxglove_port: Port | None = Field(
        None, description="Foxglove's live WebSocket server (its SDK's) on this port, loopback "
        "only, read-only (the SDK's server cannot check a token); null: off (0: any free)")
    viewer: bool = Field(True, description="start the viser 3D view")
    bridge: Literal["sim", "rosbridge"] = "sim"
    token: SecretStr | None = Field(None, description="Bearer token for commands and telemetry")
    cors_origins: list[str] = Field(default_factory=list, description="empty: CORS off")
    control_hz: float = Field(100.0, gt=0.0, le=1000.0, description="control loop rate, Hz")
    telemetry_hz: float = Field(50.0, gt=0.0, le=200.0, description="WebSocket frame rate, Hz")
    viewer_hz: float = Field(30.0, gt=0.0, le=120.0, description="3D view update rate, Hz")
    plot_hz: float = Field(10.0, gt=0.0, le=60.0, description="viewer plot refresh rate, Hz")
    plot_window_s: PositiveFloat = Field(20.0, description="time span of the viewer plots, s")
    robot: Path | None = Field(None, description="the robot description file (a URDF and its "
                               "YAML: sloshless robot check FILE; $SLOSHLESS_ROBOT; default: "
                               "controller/data/robots/jackal-j2n6s300.yaml)")
    controller: str = Field("nmpc", description="controller of goals that name none")
    scenario: str = Field("straight-2m", description="scenario (name or YAML path) whose start "
                          "the twin resets to")
    start_pose: Pose2D | None = Field(None, description="base (x, y, yaw) start; overrides the "
                                      "scenario's, m, m, rad")
    arena: ArenaBounds = ArenaBounds()
    goals: GoalSettings = GoalSettings()
    brake: BrakeLimits = BrakeLimits()
    max_body_bytes: int = Field(1_000_000, ge=1024, description="largest request body, bytes")
    ws_send_timeout_s: PositiveFloat = Field(1.0, description="drop a WebSocket client whose "
                                             "send blocks this long, s")
    frontend_dir: Path | None = Field(None, description="operator page directory "
                                      "(default: the repo's frontend/)")
    rosbridge: RosbridgeSettings = RosbridgeSettings()
    moveit_relay: MoveItRelaySettings = MoveItRelaySettings()
    gil_switch_interval_s: float = Field(
        0.0005, gt=0.0, le=0.1, description="sys.setswitchinterval of the service: how long "
        "another thread (the WebSocket fan-out, a writer) may hold the GIL before the control "
        "loop's thread gets it back, s (Python's default is 0.005)")
    loop_process: bool = Field(
        True, description="sloshless serve runs the control loop (bridge, controllers, "
        "recorder) in a process of its own, so that it never waits for the interpreter lock "
        "of the API, the WebSocket fan-out and the 3D view; false: a thread of the service")
    api_niceness: int = Field(
        -5, ge=-20, le=19, description="with loop_process: the niceness of the API process "
        "(REST, WebSocket, 3D view), below the machine's ordinary 0 so that requests and "
        "telemetry are served before other work, above the loop's (which, with "
        "loop_scheduling fifo, runs ahead of it anyway); below 0 needs CAP_SYS_NICE, else a "
        "warning is logged once and the process runs at its own")
    controller_builds: Literal["process", "thread"] = Field(
        "process", description="where controllers are built: in a process of their own at a "
        "lower priority (CasADi holds the interpreter lock for seconds while it builds the "
        "NMPC, which would stall the loop), or on a thread of the loop's process")
    goal_planning: Literal["process", "loop"] = Field(
        "process", description="where a goal's path is planned (the NMPC's placement, arm turn "
        "and base path: tens of milliseconds): in a process of its own while the goal waits "
        "pending, so that its start does not take the loop's time; or on the loop's thread as "
        "the goal starts, as the headless runner does (the two then run the same ticks)")
    loop_niceness: int = Field(
        -10, ge=-20, le=19, description="the control loop thread's CPU niceness (lower runs "
        "first; below 0 needs CAP_SYS_NICE, else a warning is logged once and the loop runs "
        "at the service's own); the build and plan workers run at 10 and 0 whatever it is")
    twin_process: bool = Field(
        True, description="the twin (bridge: sim) steps in a process of its own while the loop "
        "computes, as a real robot moves while its controller does: a command then reaches its "
        "actuators one control period after it is sent (the scenario's command latency, if "
        "longer, is kept); false: the loop steps the twin itself, with no latency, as sim run "
        "does")
    loop_scheduling: Literal["fifo", "other"] = Field(
        "fifo", description="fifo: the control loop's thread runs under SCHED_FIFO at "
        "loop_rt_priority (a real-time task: it takes its CPU from every ordinary task the "
        "moment a tick is due; needs CAP_SYS_NICE or an rtprio limit, else a warning is logged "
        "once and it runs at loop_niceness); other: an ordinary task at loop_niceness")
    loop_rt_priority: int = Field(
        50, ge=2, le=98, description="the loop thread's SCHED_FIFO priority with loop_scheduling "
        "fifo (1-99, higher first; ros2_control's controller manager uses 50); the twin's "
        "process runs one below it, the loop process's other threads two below")
    data_dir: Path | None = Field(None, description="recordings and the goal database "
                                  "(default: the user's data directory, ~/.local/share/sloshless)")
    recording: RecordingSettings = RecordingSettings()

    @field_validator("token")
    @classmethod
    def _token_nonempty(cls, v: SecretStr | None) -> SecretStr | None:
        if v is not None and not v.get_secret_value():
            return None
        if v is not None and len(v.get_secret_value()) < 8:
            raise ValueError("must be at least 8 characters")
        return v

    @field_validator("start_pose")
    @classmethod
    def _finite_pose(cls, v: Pose2D | None) -> Pose2D | None:
        if v is not None and not all(math.isfinite(c) for c in v):
            raise ValueError("must be finite")
        return v

    @model_validator(mode="after")
    def _loopback_or_token(self) -> Settings:
        if not is_loopback(self.host) and self.token is None:
            raise ValueError(
                f"refusing to listen on {self.host!r} without a token: the API moves a robot. "
                f"Set {ENV_PREFIX}TOKEN (at least 8 characters) or bind 127.0.0.1"
            )
        return self

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        sources = [init_settings, env_settings]
        config_file = os.environ.get(CONFIG_FILE_ENV)
        if config_file:
            path = Path(config_file)
            if not path.is_file():
                raise FileNotFoundError(f"{CONFIG_FILE_ENV}={config_file}: no such file")
            sources.append(YamlConfigSettingsSource(settings_cls, yaml_file=path))
        return tuple(sources)

    @property
    def control_period_s(self) -> float:
        """Control period, s."""
        return 1.0 / self.control_hz

    def resolved_data_dir(self) -> Path:
        """The data directory: ``data_dir``, else :func:`default_data_dir`."""
        return self.data_dir if self.data_dir is not None else default_data_dir()

    def resolved_frontend_dir(self) -> Path:
        """The operator page directory: the override, else ``frontend/`` next to ``app/``."""
        return self.frontend_dir if self.frontend_dir is not None else REPO_ROOT / "frontend"


def is_loopback(host: str) -> bool:
    """Whether ``host`` only accepts connections from this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def load_settings(**overrides: Any) -> Settings:
    """Settings from all sources, with ``overrides`` (non-None values) on top.

    Raises:
        ValueError: naming the bad field and the reason, for invalid values.
    """
    kwargs = {k: v for k, v in overrides.items() if v is not None}
    try:
        return Settings(**kwargs)
    except ValidationError as exc:
        raise ValueError(format_settings_error(exc)) from None


def format_settings_error(exc: ValidationError) -> str:
    """One line per bad field: ``field: reason``."""
    return "invalid settings: " + "; ".join(error_line(e, top="settings") for e in exc.errors())


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process's settings, read once on first use (not at import)."""
    return load_settings()
