"""Scenario files: a robot start, a payload (or one cup), a controller and goals, as YAML.

Example (``sims/scenarios/straight-2m.yaml``)::

    name: straight-2m
    robot:
      base: {x: 0.0, y: 0.0, yaw: 0.0}        # m, m, rad
      arm: home                                # or six joint angles in rad
    cup: {radius: 0.035, height: 0.10, fill_height: 0.07, mass: 0.05, friction: 0.5}
    controller: nmpc                           # nmpc | baseline | rl
    goals:                                     # tray frame origin in world, tray level, yaw (rad)
      - {position: [2.0, 0.0, 0.75], yaw: 0.0, timeout: 20.0}
    duration: 30.0                             # s of simulated time at most

Instead of ``cup`` a scenario may list a ``payload`` (:class:`controller.payload.Payload`): the
objects on the tray, cups of water, a bottle, a stack (``on: other``)::

    payload:
      - {name: left, radius: 0.035, height: 0.10, mass: 0.05, friction: 0.5,
         position: [-0.09, 0.06], fill_height: 0.07}
      - {name: saucer, radius: 0.065, height: 0.012, mass: 0.15, friction: 0.4,
         position: [0.065, 0.0]}
      - {name: espresso, radius: 0.03, height: 0.07, mass: 0.08, friction: 0.35, on: saucer,
         position: [0.0, 0.0], fill_height: 0.045}

``cup:`` is the one-object payload of that cup, named ``cup``, at the tray origin. One scene feeds
the twin (the truth) and the controllers (their model): :meth:`Scenario.model_payload` is what the
controllers plan with, the payload with the friction of the tray contacts scaled by
``twin.tray_friction`` exactly as the twin has it, or ``model.payload`` where the model should
differ from the truth (mismatch studies), taken as written: its frictions are the contacts'
coefficients the controllers assume, not scaled again.

The loader reads YAML with only ``true``/``false`` as booleans (YAML 1.2), so a key written ``on``
stays the string ``"on"`` (PyYAML's YAML 1.1 would make it ``True``); pydantic still takes
``yes``/``no``/``on``/``off`` for a boolean field.

Optional: ``description``, ``twin`` (a :class:`sims.config.TwinConfig`: rates, tray friction,
water, ...), ``arena`` (the base must stay inside; the run stops when it leaves) and
``controller_config`` (passed to the controller as its config).

:func:`load_scenario` turns any bad file into one :class:`ScenarioError` whose message names
the file and the field; it never lets a YAML tag build Python objects (``yaml.safe_load``) and
refuses files over :data:`MAX_SCENARIO_BYTES`.
"""

from __future__ import annotations

import math
import re
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import (
    Field,
    PositiveFloat,
    ValidationError,
    field_validator,
    model_validator,
)

from sloshless.controller.cup import CupConfig
from sloshless.controller.interface import Goal
from sloshless.controller.obstacles import Obstacle, ObstacleError, check_goals, parse_obstacles
from sloshless.controller.payload import Payload
from sloshless.controller.registry import CONTROLLERS
from sloshless.controller.validation import (
    FiniteFrozenModel,
    error_message,
    more_errors,
    shown_name,
)
from sloshless.sims.config import TwinConfig

MAX_SCENARIO_BYTES = 256 * 1024
#: A controller's name: one of the registry's (:data:`controller.registry.CONTROLLERS`).
ControllerName = Literal[tuple(CONTROLLERS)]  # type: ignore[valid-type]


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the file and the field."""


class BasePose(FiniteFrozenModel):
    """Start pose of ``base_link`` in the world."""

    x: float = Field(0.0, ge=-100.0, le=100.0, description="m")
    y: float = Field(0.0, ge=-100.0, le=100.0, description="m")
    yaw: float = Field(0.0, ge=-2 * math.pi, le=2 * math.pi, description="rad")


class RobotStart(FiniteFrozenModel):
    """Where and how the robot starts."""

    base: BasePose = BasePose()
    arm: Literal["home"] | tuple[float, ...] = Field(
        "home", min_length=1, max_length=20,
        description="'home' (the robot file's) or one joint angle per arm joint, rad, root to "
        "tip (the URDF's joint coordinates; Kinova's physical angles on the Jaco2)")

    @field_validator("arm")
    @classmethod
    def _within_joint_limits(cls, v: Any) -> Any:
        """Angles of the default robot's length are checked against its limits here (the
        robot the scenario runs on checks its own: :meth:`q_for`)."""
        if v == "home":
            return v
        from sloshless.controller.robot_description import default_robot_description

        desc = default_robot_description()
        if len(v) == desc.n_arm:
            _check_limits(desc.lower, desc.upper, v)
        return v

    def q_for(self, lower: Any, upper: Any, home: Any) -> tuple[float, ...]:
        """The start joint angles (rad) on a robot with these joint limits (rad, +-inf for a
        continuous joint) and home posture.

        Raises:
            ValueError: ``arm`` of the wrong length for the robot, or outside its limits.
        """
        if self.arm == "home":
            return tuple(float(v) for v in home)
        if len(self.arm) != len(home):
            raise ValueError(f"arm: {len(self.arm)} joint angles, the robot has {len(home)}")
        _check_limits(lower, upper, self.arm)
        return tuple(self.arm)

    @property
    def q(self) -> tuple[float, ...]:
        """The start joint angles on the default robot, rad."""
        from sloshless.controller.robot_description import default_robot_description

        desc = default_robot_description()
        return self.q_for(desc.lower, desc.upper, desc.home)


def _check_limits(lower: Any, upper: Any, q: Any) -> None:
    for i, (lo, hi, value) in enumerate(zip(lower, upper, q, strict=True)):
        if math.isfinite(lo) and not lo <= value <= hi:
            raise ValueError(f"joint {i + 1} = {value:g} rad is outside its limits "
                             f"[{lo:.4f}, {hi:.4f}] rad")


class GoalSpec(FiniteFrozenModel):
    """A goal for the tray frame origin in the world, tray level."""

    position: tuple[float, float, float] = Field(description="x, y, z in the world, m")
    yaw: float = Field(0.0, ge=-2 * math.pi, le=2 * math.pi, description="tray heading, rad")
    timeout: PositiveFloat = Field(
        30.0, le=3600.0, description="s allowed for this goal from when it is given"
    )

    @field_validator("position")
    @classmethod
    def _within_reason(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if max(abs(v[0]), abs(v[1])) > 100.0 or not 0.0 < v[2] < 3.0:
            raise ValueError("position must have |x|, |y| <= 100 m and 0 < z < 3 m")
        return v

    def to_goal(self) -> Goal:
        """As the controllers take it."""
        return Goal(position=tuple(float(c) for c in self.position), yaw=float(self.yaw))


class Arena(FiniteFrozenModel):
    """Rectangle the base origin must stay in, world, m."""

    x: tuple[float, float] = Field((-20.0, 20.0), description="x_min, x_max, m")
    y: tuple[float, float] = Field((-20.0, 20.0), description="y_min, y_max, m")

    @model_validator(mode="after")
    def _ordered(self) -> Arena:
        for name, (lo, hi) in (("x", self.x), ("y", self.y)):
            if not lo < hi:
                raise ValueError(f"arena.{name}: min must be below max")
        return self

    def contains(self, x: float, y: float) -> bool:
        """Whether ``(x, y)`` (m) is inside."""
        return self.x[0] <= x <= self.x[1] and self.y[0] <= y <= self.y[1]


class ModelOverride(FiniteFrozenModel):
    """Where the controllers' model of the scene differs from the truth (the twin)."""

    payload: Payload | None = Field(
        None, description="the payload the controllers plan with instead of the scene's"
    )
    obstacles_seen: bool = Field(
        True, description="the controllers are told of the obstacles (false: they run blind, "
        "the obstacles only in the twin, to compare against)")


class Scenario(FiniteFrozenModel):
    """One run: start, payload, controller, goals, time limit."""

    name: str = Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9_.\- ]+$")
    description: str = Field("", max_length=2000)
    robot: RobotStart = RobotStart()
    cup: CupConfig | None = Field(None, description="one cup at the tray origin (or payload)")
    payload: Payload | None = Field(None, description="the objects on the tray")
    model: ModelOverride = ModelOverride()
    controller: ControllerName = "nmpc"
    controller_config: dict[str, Any] | None = Field(
        None, description="passed to the controller as its config"
    )
    goals: list[GoalSpec] = Field(min_length=1, max_length=100)
    duration: PositiveFloat = Field(description="s of simulated time at most", le=3600.0)
    twin: TwinConfig = TwinConfig()
    arena: Arena = Arena()
    obstacles: tuple[Obstacle, ...] = Field(
        (), description="static, walking or thrown obstacles (controller.obstacles)")
    estop_at: PositiveFloat | None = Field(
        None, le=3600.0, description="an operator's e-stop this long into the run, s: the robot "
        "brakes to rest and every goal is aborted (sims.playback)")

    @field_validator("obstacles", mode="before")
    @classmethod
    def _obstacles(cls, v: Any) -> tuple[Obstacle, ...]:
        try:
            return parse_obstacles(v)
        except ObstacleError as exc:
            raise ValueError(str(exc).removeprefix("obstacles: ")) from None

    @field_validator("cup")
    @classmethod
    def _cup_fits(cls, v: CupConfig | None) -> CupConfig | None:
        if v is not None:
            try:
                Payload.from_cup(v)
            except ValidationError as exc:
                msg = error_message(exc.errors(include_url=False)[0])
                raise ValueError(msg.removeprefix("payload[0] (cup): position: ")) from None
        return v

    @model_validator(mode="after")
    def _start_in_arena(self) -> Scenario:
        if not self.arena.contains(self.robot.base.x, self.robot.base.y):
            raise ValueError("robot.base must start inside the arena")
        if self.cup is not None and self.payload is not None and \
                self.payload != Payload.from_cup(self.cup):  # a dump holds the cup's own
            raise ValueError("give either cup or payload, not both")
        if self.payload is None:  # frozen: fill the derived field once, here
            object.__setattr__(self, "payload", Payload.from_cup(self.cup or CupConfig()))
        if self.obstacles:
            try:
                check_goals(self.obstacles, [g.position for g in self.goals])
                check_start_clear(self.obstacles, self.robot, self.payload)
            except ObstacleError as exc:
                raise ValueError(str(exc)) from None
        return self

    def model_payload(self) -> Payload:
        """The payload the controllers plan with: ``model.payload`` as written (an explicit
        model), else the scene's with the friction of every contact with the tray scaled by
        ``twin.tray_friction`` as in the twin."""
        if self.model.payload is not None:
            return self.model.payload
        return self.payload.with_tray_friction(self.twin.tray_friction)


def check_start_clear(obstacles: tuple[Obstacle, ...], start: RobotStart, payload: Payload,
                      robot: Any = None) -> None:
    """Refuse a robot (a :class:`~controller.kinematics.RobotModel`; default: the default robot)
    that starts in collision: any of its covering spheres
    (:func:`controller.robot_spheres.robot_spheres`) inside an obstacle at t = 0.

    Raises:
        ObstacleError: ``obstacles[i] (name): position: the robot starts in collision ...``.
    """
    from sloshless.controller.kinematics import default_model
    from sloshless.controller.robot_spheres import robot_spheres, sphere_centres

    robot = robot or default_model()
    spheres = robot_spheres(robot, payload)
    b = start.base
    q = start.q_for(robot.lower, robot.upper, robot.home)
    centres = sphere_centres(robot, spheres, (b.x, b.y, b.yaw), q)
    for i, ob in enumerate(obstacles):
        for s, c in zip(spheres, centres, strict=True):
            d = ob.distance(c, 0.0) - s.radius
            if d < 0.0:
                raise ObstacleError(f"obstacles[{i}] ({ob.name}): position: the robot starts in "
                                    f"collision with it ({s.name}, {-d:.3f} m deep)")


class _StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that also refuses aliases (no "billion laughs") and duplicate keys."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.constructor.ConstructorError(
                None, None, "aliases (*name) are not allowed in scenario files", event.start_mark
            )
        return super().compose_node(parent, index)

    def construct_mapping(self, node, deep=False):
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:  # an unhashable key; SafeLoader reports it
                break
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


# YAML 1.2 booleans only: ``on`` / ``off`` / ``yes`` / ``no`` stay strings (``on:`` is a key).
_StrictLoader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag != "tag:yaml.org,2002:bool"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"),
    list("tTfF"))


def _field_path(loc: tuple[Any, ...]) -> str:
    out, prev = "", None
    for part in loc:
        if part == "objects" and prev == "payload":  # Payload takes a plain list
            prev = part
            continue
        prev = part
        part = part if isinstance(part, int) else shown_name(str(part))  # a key like "a\nb"
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out or "(top level)"


def format_validation_error(exc: ValidationError) -> str:
    """The first error of a pydantic validation as ``field: message`` (and how many more)."""
    first = exc.errors(include_url=False)[0]
    loc = _field_path(tuple(p for p in first["loc"] if p not in ("function-after",)))
    msg = error_message(first, unknown_field=True)
    more = more_errors(exc)
    if loc == "(top level)" and msg.startswith(("payload[", "obstacles[")):
        return f"{msg}{more}"
    if msg.startswith(loc.rsplit(".", 1)[-1] + "["):  # the message names the object itself
        loc = loc.rsplit(".", 1)[0] if "." in loc else ""
        return f"{loc + ': ' if loc else ''}{msg}{more}"
    return f"{loc}: {msg}{more}"


def parse_scenario(data: Any, source: str = "scenario") -> Scenario:
    """Validate already-parsed YAML/JSON data.

    Raises:
        ScenarioError: the data does not describe a scenario.
    """
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: expected a mapping of fields at the top level")
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(f"{source}: {format_validation_error(exc)}") from None


def read_yaml(path: str | Path) -> Any:
    """Read a YAML file the way scenario files are read (size cap, UTF-8, no tags or aliases,
    YAML 1.2 booleans, duplicate keys refused).

    Raises:
        ScenarioError: missing or unreadable file, too large, or bad YAML; the message names the
            file.
    """
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_SCENARIO_BYTES:
            raise ScenarioError(f"{p}: file is {size} bytes; scenarios are at most "
                                f"{MAX_SCENARIO_BYTES} bytes")
        raw = p.read_bytes()[: MAX_SCENARIO_BYTES + 1]
    except FileNotFoundError:
        raise ScenarioError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{p}: is a directory, not a scenario file") from None
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError(f"{p}: not UTF-8 text") from None
    try:
        return yaml.load(text, Loader=_StrictLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ScenarioError(f"{p}: invalid YAML{where}: {exc.problem or exc}") from None
    except yaml.reader.ReaderError as exc:  # a character YAML does not allow
        char = chr(exc.character) if isinstance(exc.character, int) else exc.character
        raise ScenarioError(f"{p}: invalid YAML at character {exc.position + 1}: "
                            f"{char!r} is not allowed") from None
    except (yaml.YAMLError, RecursionError) as exc:
        raise ScenarioError(f"{p}: invalid YAML: {' '.join(str(exc).split())}") from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario YAML file.

    Raises:
        ScenarioError: missing or unreadable file, too large, bad YAML (syntax, tags, aliases
            that blow up), or a field that does not validate. The message names the file and,
            for validation errors, the field.
    """
    return parse_scenario(read_yaml(path), str(Path(path)))


def load_payload(path: str | Path) -> Payload:
    """The payload of a YAML file: a plain list of objects, or a mapping with ``payload:`` (a
    scenario file), or ``cup:`` (a one-object payload).

    Raises:
        ScenarioError: as :func:`load_scenario`; the message names the file, the object and the
            field.
    """
    data = read_yaml(path)
    if isinstance(data, dict):
        if "payload" in data:
            data = data["payload"]
        elif "cup" in data:
            try:
                return Payload.from_cup(CupConfig.model_validate(data["cup"]))
            except ValidationError as exc:
                raise ScenarioError(f"{path}: cup: {format_validation_error(exc)}") from None
    if not isinstance(data, list):
        raise ScenarioError(f"{path}: expected a list of objects or a payload: key")
    try:
        return Payload.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(f"{path}: {format_validation_error(exc)}") from None


def scenarios_dir() -> Path:
    """The folder of shipped scenarios."""
    return Path(str(resources.files("sloshless.sims").joinpath("scenarios")))


def shipped_scenarios() -> list[Path]:
    """The shipped scenario files, sorted by name."""
    return sorted(scenarios_dir().glob("*.yaml"))
