"""A robot description file resolved against its arm's URDF: what every layer is sized from.

:func:`load_robot_description` reads a file (:mod:`controller.robot_file`), reads the arm's chain
``root_link`` -> ``tip_link`` out of the URDF next to it, and returns a
:class:`RobotDescription`: the moving joints in order, root to tip (names, position limits from
the URDF or ``None`` for a continuous joint, velocity limits from the URDF, the file's overrides
applied, acceleration and jerk limits), the home posture checked against them, the mount and the
tray frames (the tray made level at home where the file says ``level_at_home: true``), and the
collision spheres of the arm (:mod:`controller.collision_spheres`) and of the base's body.

A bad file raises :class:`RobotFileError`, one line ``FILE: field: what is wrong``: an unreadable
file or URDF, an invalid field, links that the URDF does not connect, a prismatic (or any other
unsupported) joint between them, a ``home`` of the wrong length or outside the limits, overrides
of joints that are not in the chain. A URDF whose meshes cannot be found still loads: the links
they draw are covered along their frames and a :class:`RobotFileWarning` says so.

Frames (SI units, rad): ``base_link`` (the base, x forward, z up), the arm's ``root_link`` at
``T_base_root`` (the mount), ``tip_link``, and ``tray`` at ``T_tip_tray``. Joint values are the
URDF's joint coordinates, rad, root to tip.
"""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from pathlib import Path

import casadi as ca
import numpy as np
import yaml
from pydantic import ValidationError

from sloshless.controller.base_motion import BaseMotion, base_motion
from sloshless.controller.collision_spheres import (
    LinkSphere,
    SphereCover,
    body_spheres,
    cover_chain,
)
from sloshless.controller.robot_file import ArmSpec, BaseLimits, JointLimitOverride, RobotFile
from sloshless.controller.urdf_chain import UrdfJoint, chain_fk_casadi, parse_joints, rpy_matrix
from sloshless.controller.validation import error_message, error_path

#: The shipped robot files (``controller/data/robots/``, package data: installed with the package).
ROBOTS_DIR = Path(__file__).resolve().parent / "data" / "robots"
#: The default robot: the Jackal with the Jaco2 j2n6s300 (today's robot).
DEFAULT_ROBOT_FILE = ROBOTS_DIR / "jackal-j2n6s300.yaml"
TRAY_FRAME = "tray"
MOVING = ("revolute", "continuous")
#: Slack of the home-within-limits check, rad (limits written with a few decimals).
HOME_TOLERANCE = 1e-9


class RobotFileError(ValueError):
    """A robot description file that cannot be used: one line naming the file and the field.

    Attributes:
        source: the file.
        field: the dotted field (``arm.home``), ``""`` for the file as a whole.
        reason: what is wrong.
    """

    def __init__(self, source: str, field: str, reason: str) -> None:
        self.source, self.field, self.reason = source, field, reason
        where = f"{field}: " if field else ""
        super().__init__(f"{source}: {where}{reason}")


class RobotFileWarning(UserWarning):
    """A robot file that loads, with something the user should know (meshes not found)."""


@dataclass(frozen=True)
class ArmJoint:
    """One moving joint of the arm, with the limits the controllers use.

    Attributes:
        name: the URDF's joint name.
        kind: the URDF's type, ``revolute`` or ``continuous``.
        lower: lower position limit, rad; ``None`` for a joint treated as continuous.
        upper: upper position limit, rad; ``None`` for a joint treated as continuous.
        velocity: |dq| limit, rad/s.
        acceleration: |ddq| limit, rad/s^2.
        jerk: |dddq| limit, rad/s^3.
        home: the home posture's value, rad.
    """

    name: str
    kind: str
    lower: float | None
    upper: float | None
    velocity: float
    acceleration: float
    jerk: float
    home: float

    @property
    def continuous(self) -> bool:
        """No position limits (a continuous joint, or a revolute one the file declares so)."""
        return self.lower is None


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """A loaded, checked robot (module docstring).

    Attributes:
        spec: the file's contents.
        source: the file's path (as given).
        urdf_path: the arm's URDF file.
        urdf: the URDF's text (undeclared XML prefixes such as ``drake:`` declared).
        chain: every joint from ``root_link`` to ``tip_link``, fixed ones included, in order.
        joints: the moving joints, root to tip.
        T_base_root: the mount, ``root_link`` in ``base_link`` (4x4).
        T_tip_tray: the tray frame in ``tip_link`` (4x4).
        arm_spheres: the arm's collision spheres and where they came from.
        base_spheres: the base body's spheres, in the robot's ``base_link`` (not the arm's link
            of that name where its URDF has one); none for a fixed base without a footprint.
        warnings: what loaded with a warning.
    """

    spec: RobotFile
    source: str
    urdf_path: Path
    urdf: str
    chain: tuple[UrdfJoint, ...]
    joints: tuple[ArmJoint, ...]
    T_base_root: np.ndarray
    T_tip_tray: np.ndarray
    arm_spheres: SphereCover
    base_spheres: tuple[LinkSphere, ...]
    warnings: tuple[str, ...] = field(default=())

    # ---------------------------------------------------------------- sizes and vectors
    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def base_kind(self) -> str:
        """``diff_drive``, ``omni`` or ``fixed``."""
        return self.spec.base.kind

    @property
    def base_motion(self) -> BaseMotion:
        """How the base moves: its velocity inputs (:mod:`controller.base_motion`)."""
        return base_motion(self.spec.base.kind)

    @property
    def base_limits(self) -> BaseLimits | None:
        """The base's planning limits (the file's or the kind's defaults; ``None``: fixed)."""
        return self.spec.base.planning_limits

    @property
    def n_arm(self) -> int:
        """The number of moving arm joints."""
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def continuous_joints(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints if j.continuous)

    @property
    def home(self) -> np.ndarray:
        """The home posture, rad, root to tip."""
        return np.array([j.home for j in self.joints])

    @property
    def lower(self) -> np.ndarray:
        """Lower position limits, rad (-inf for a continuous joint)."""
        return np.array([-math.inf if j.lower is None else j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        """Upper position limits, rad (+inf for a continuous joint)."""
        return np.array([math.inf if j.upper is None else j.upper for j in self.joints])

    @property
    def velocity_limits(self) -> np.ndarray:
        return np.array([j.velocity for j in self.joints])

    @property
    def acceleration_limits(self) -> np.ndarray:
        return np.array([j.acceleration for j in self.joints])

    @property
    def jerk_limits(self) -> np.ndarray:
        return np.array([j.jerk for j in self.joints])

    @property
    def root_link(self) -> str:
        return self.spec.arm.root_link

    @property
    def tip_link(self) -> str:
        return self.spec.arm.tip_link

    @property
    def links(self) -> tuple[str, ...]:
        """The chain's links, ``root_link`` first."""
        return (self.root_link, *(j.child for j in self.chain))

    # ---------------------------------------------------------------- kinematics
    @cached_property
    def _link_fk(self) -> ca.Function:
        q = ca.SX.sym("q", self.n_arm)
        values = dict(zip(self.joint_names, ca.vertsplit(q), strict=True))
        outs = [ca.DM(self.T_base_root) @ chain_fk_casadi(list(self.chain[:i]), values)
                for i in range(len(self.chain) + 1)]
        outs.append(outs[-1] @ ca.DM(self.T_tip_tray))
        return ca.Function("robot_link_fk", [q], outs)

    def casadi_fk(self, frame: str = TRAY_FRAME) -> ca.Function:
        """CasADi ``q (n_arm) -> T (4x4)``: ``frame`` (a chain link or ``tray``) in
        ``base_link``."""
        q = ca.SX.sym("q", self.n_arm)
        index = self._frame_index(frame)
        label = re.sub(r"\W", "_", frame)
        return ca.Function(f"fk_{label}", [q], [self._link_fk(q)[index]], ["q"], ["T"])

    def casadi_world_fk(self, frame: str = TRAY_FRAME) -> ca.Function:
        """CasADi ``(base (3), q (n_arm)) -> T (4x4)``: ``frame`` in the world for the base pose
        ``(x, y, yaw)`` of ``base_link`` (m, m, rad; a fixed base's placement) and arm ``q``."""
        base = ca.SX.sym("base", 3)
        q = ca.SX.sym("q", self.n_arm)
        c, s = ca.cos(base[2]), ca.sin(base[2])
        T_world_base = ca.vertcat(ca.horzcat(c, -s, 0, base[0]), ca.horzcat(s, c, 0, base[1]),
                                  ca.DM([[0, 0, 1, 0], [0, 0, 0, 1]]))
        T = T_world_base @ self._link_fk(q)[self._frame_index(frame)]
        label = re.sub(r"\W", "_", frame)
        return ca.Function(f"world_fk_{label}", [base, q], [T], ["base", "q"], ["T"])

    def _frame_index(self, frame: str) -> int:
        names = [*self.links, TRAY_FRAME]
        if frame not in names:
            raise ValueError(f"frame {frame!r} is not a link of the chain nor the tray")
        return names.index(frame)

    def arm_angles(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """``q`` as this arm's joint angles (rad, root to tip), checked.

        Raises:
            ValueError: not one finite angle per joint.
        """
        arr = np.asarray(q, dtype=float).reshape(-1)
        if arr.shape != (self.n_arm,):
            raise ValueError(f"expected {self.n_arm} arm joint angles, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("arm joint angles must be finite")
        return arr

    def fk(self, q: Sequence[float] | np.ndarray, frame: str = TRAY_FRAME) -> np.ndarray:
        """``frame`` (a chain link or ``tray``) in ``base_link`` at ``q`` (rad): a 4x4 transform."""
        return np.array(self._link_fk(self.arm_angles(q))[self._frame_index(frame)])

    def link_poses(self, q: Sequence[float] | np.ndarray) -> dict[str, np.ndarray]:
        """Every chain link and the tray in ``base_link`` at ``q`` (4x4 each), by name."""
        outs = self._link_fk(self.arm_angles(q))
        return {name: np.array(T) for name, T in zip([*self.links, TRAY_FRAME], outs,
                                                      strict=True)}

    def home_tray_pose(self) -> np.ndarray:
        """The tray frame in ``base_link`` at home (4x4)."""
        return self.fk(self.home, TRAY_FRAME)

    @property
    def spheres(self) -> tuple[LinkSphere, ...]:
        """Every collision sphere: the base body's (in ``base_link``), then the arm's."""
        return (*self.base_spheres, *self.arm_spheres.spheres)

    def sphere_centres(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """Centres ``(n, 3)`` of :attr:`spheres` in ``base_link`` at ``q``, m: the base's as they
        are, the arm's through their links' poses (an arm whose URDF names its root link
        ``base_link`` too, as Kinova's and UR's do, keeps the two apart this way)."""
        poses = self.link_poses(q)
        base = [np.asarray(s.offset, float) for s in self.base_spheres]
        arm = [poses[s.frame][:3, :3] @ s.offset + poses[s.frame][:3, 3]
               for s in self.arm_spheres.spheres]
        return np.array(base + arm).reshape(-1, 3)


# -------------------------------------------------------------------- loading
def _read_file(path: Path, source: str) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise RobotFileError(source, "", "not UTF-8 text") from None
    except OSError as exc:
        raise RobotFileError(source, "", f"cannot read ({exc.strerror or exc})") from None


def _validation_error(exc: ValidationError, source: str) -> RobotFileError:
    err = exc.errors(include_url=False)[0]
    where = error_path(err["loc"])
    msg = "unknown field" if err["type"] == "extra_forbidden" else error_message(err)
    nested = re.match(r"^([\w.]+): (.*)$", msg)
    if nested:  # a model's own check names its field: base + footprint -> base.footprint
        where, msg = (f"{where}.{nested.group(1)}" if where else nested.group(1)), nested.group(2)
    more = f" (and {exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
    return RobotFileError(source, where or "(top level)", msg + more)


def parse_robot_file(path: str | Path) -> RobotFile:
    """Read and validate a robot description file (no URDF read).

    Raises:
        RobotFileError: unreadable file, bad YAML or an invalid field.
    """
    source = str(path)
    text = _read_file(Path(path), source)
    try:
        data = yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError) as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise RobotFileError(source, "", f"invalid YAML{where}") from None
    try:
        return RobotFile.model_validate(data)
    except ValidationError as exc:
        raise _validation_error(exc, source) from None


def _parse_urdf(text: str) -> tuple[str, ET.Element]:
    """The URDF's text and root element; XML prefixes it uses without declaring (``drake:``
    attributes of Drake's URDFs) are declared first."""
    try:
        return text, ET.fromstring(text)
    except ET.ParseError as exc:
        if "unbound prefix" not in str(exc):
            raise
    declared = set(re.findall(r"xmlns:([A-Za-z_][\w.-]*)\s*=", text))
    used = set(re.findall(r"[<\s]([A-Za-z_][\w.-]*):[A-Za-z_][\w.-]*(?=\s*[=>/\s])", text))
    missing = sorted(used - declared - {"xml", "xmlns"})
    decl = " ".join(f'xmlns:{p}="urn:undeclared:{p}"' for p in missing)
    fixed = re.sub(r"<robot\b", f"<robot {decl}", text, count=1)
    return fixed, ET.fromstring(fixed)


def _walk(by_child: dict[str, UrdfJoint], root: str, tip: str) -> list[UrdfJoint] | None:
    """The joints from ``root`` down to ``tip``, or ``None`` where ``tip`` is not below it."""
    out: list[UrdfJoint] = []
    link, seen = tip, set()
    while link != root:
        if link in seen or link not in by_child:
            return None
        seen.add(link)
        out.append(by_child[link])
        link = by_child[link].parent
    return out[::-1]


def _limit(element: ET.Element | None, key: str) -> float | None:
    if element is None or element.get(key) is None:
        return None
    return float(element.get(key))


def _transform(xyz: Sequence[float], R: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, xyz
    return T


def _fmt(x: float) -> str:
    return f"{x:.4g}"


class _Failer:
    """Raises the file's :class:`RobotFileError` for a field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def __call__(self, where: str, reason: str) -> RobotFileError:
        return RobotFileError(self.source, where, reason)


def _read_chain(arm: ArmSpec, urdf_path: Path, fail: _Failer
                ) -> tuple[str, ET.Element, list[UrdfJoint]]:
    """The URDF's text and root element, and its joints from ``root_link`` to ``tip_link``."""
    if not urdf_path.is_file():
        raise fail("arm.urdf", f"no URDF file at {urdf_path}")
    text = _read_file(urdf_path, str(urdf_path))
    try:
        text, root = _parse_urdf(text)
        by_child = parse_joints(text)
    except (ET.ParseError, AttributeError, KeyError, ValueError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise fail("arm.urdf", f"{urdf_path.name} is not a readable URDF ({reason})") from None
    link_names = {el.get("name") for el in root.findall("link")}
    for key in ("root_link", "tip_link"):
        if getattr(arm, key) not in link_names:
            raise fail(f"arm.{key}", f"no link {getattr(arm, key)!r} in {urdf_path.name}")
    chain = _walk(by_child, arm.root_link, arm.tip_link)
    if chain is None:
        raise fail("arm.tip_link", f"link {arm.tip_link!r} is not below arm.root_link "
                   f"{arm.root_link!r} in {urdf_path.name}: no chain of joints connects them")
    for j in chain:
        if j.kind not in (*MOVING, "fixed"):
            raise fail("arm.urdf", f"joint {j.name!r} between root_link and tip_link is {j.kind}: "
                       "only revolute, continuous and fixed joints are supported")
    if not any(j.kind in MOVING for j in chain):
        raise fail("arm.tip_link", f"no moving joint between {arm.root_link!r} and "
                   f"{arm.tip_link!r}")
    return text, root, chain


def _arm_joints(arm: ArmSpec, root: ET.Element, chain: list[UrdfJoint], fail: _Failer
                ) -> list[ArmJoint]:
    """The moving joints with their limits (the URDF's, the file's overrides applied) and home,
    checked."""
    moving = [j for j in chain if j.kind in MOVING]
    names = [j.name for j in moving]
    for name in arm.limits.joints:
        if name not in names:
            raise fail(f"arm.limits.joints.{name}", "no revolute or continuous joint of that "
                       "name between root_link and tip_link")
    for i, name in enumerate(arm.continuous):
        if name not in names:
            raise fail(f"arm.continuous.{i}", f"no revolute or continuous joint {name!r} between "
                       "root_link and tip_link")
    if len(arm.home) != len(moving):
        raise fail("arm.home", f"{len(arm.home)} values for the {len(moving)} moving joints "
                   f"from {arm.root_link} to {arm.tip_link} ({', '.join(names)})")
    elements = {el.get("name"): el for el in root.findall("joint")}
    joints = []
    for i, (j, home) in enumerate(zip(moving, arm.home, strict=True)):
        limit = elements[j.name].find("limit")
        over = arm.limits.joints.get(j.name) or JointLimitOverride()
        lower = over.lower if over.lower is not None else _limit(limit, "lower")
        upper = over.upper if over.upper is not None else _limit(limit, "upper")
        velocity = over.velocity if over.velocity is not None else _limit(limit, "velocity")
        positional = over.lower is not None or over.upper is not None
        if (j.kind == "continuous" and not positional) or j.name in arm.continuous:
            lower = upper = None
        elif lower is None or upper is None or lower >= upper:
            raise fail(f"arm.limits.joints.{j.name}", f"revolute joint {j.name!r} has no usable "
                       "position limits in the URDF: give lower and upper here, or list it in "
                       "arm.continuous")
        if velocity is None or not velocity > 0:
            raise fail(f"arm.limits.joints.{j.name}.velocity", f"the URDF gives joint {j.name!r} "
                       "no velocity limit: give one here")
        if lower is not None and not (lower - HOME_TOLERANCE <= home <= upper + HOME_TOLERANCE):
            raise fail(f"arm.home.{i}", f"{_fmt(home)} rad is outside the limits of joint "
                       f"{j.name!r}, [{_fmt(lower)}, {_fmt(upper)}] rad")
        joints.append(ArmJoint(
            j.name, j.kind, lower, upper, float(velocity),
            over.acceleration or arm.limits.acceleration, over.jerk or arm.limits.jerk,
            float(home)))
    return joints


def _tray_transform(spec: RobotFile, chain: list[UrdfJoint], joints: list[ArmJoint],
                    T_base_root: np.ndarray) -> np.ndarray:
    """``T_tip_tray``: the file's rpy, or the rotation that makes the tray's axes base_link's at
    home (``level_at_home``)."""
    if not spec.tray.level_at_home:
        return _transform(spec.tray.xyz, rpy_matrix(spec.tray.rpy))
    q = ca.SX.sym("q", len(joints))
    values = dict(zip((j.name for j in joints), ca.vertsplit(q), strict=True))
    T_root_tip = ca.Function("T_root_tip", [q], [chain_fk_casadi(chain, values)])
    T_base_tip = T_base_root @ np.array(T_root_tip([j.home for j in joints]))
    return _transform(spec.tray.xyz, T_base_tip[:3, :3].T)


def _arm_spheres(arm: ArmSpec, root: ET.Element, chain: list[UrdfJoint], urdf_path: Path,
                 fail: _Failer) -> SphereCover:
    """The spheres generated from the URDF, or the file's in their place (their links checked;
    what the URDF's geometry covers, and what it lacks, stays the URDF's)."""
    cover = cover_chain(root, chain, arm.root_link, urdf_path.parent, arm.sphere_radius)
    if arm.spheres is None:
        return cover
    chain_links = {arm.root_link, *(j.child for j in chain)}
    for i, s in enumerate(arm.spheres):
        if s.link not in chain_links:
            raise fail(f"arm.spheres.{i}.link", f"no link {s.link!r} between root_link and "
                       "tip_link")
    given = tuple(LinkSphere(s.name or f"{s.link}/given/{i}", s.link, s.xyz, s.radius)
                  for i, s in enumerate(arm.spheres))
    return dataclasses.replace(cover, spheres=given)


def load_robot_description(path: str | Path | None = None) -> RobotDescription:
    """Load and check a robot description file (module docstring); ``None``: the default robot.

    Raises:
        RobotFileError: one line naming the file and the field.
    """
    path = Path(DEFAULT_ROBOT_FILE if path is None else path)
    source = str(path)
    fail = _Failer(source)
    spec = parse_robot_file(path)
    arm = spec.arm
    urdf_path = path.parent / arm.urdf
    text, root, chain = _read_chain(arm, urdf_path, fail)
    joints = _arm_joints(arm, root, chain, fail)
    bridge = spec.bridge
    if bridge is not None and bridge.arm_command.type == "kinova_msgs/JointVelocity" \
            and len(joints) > 7:
        raise fail("bridge.arm_command.type", f"kinova_msgs/JointVelocity carries 7 joints, the "
                   f"arm has {len(joints)}")
    T_base_root = _transform(arm.mount.xyz, rpy_matrix(arm.mount.rpy))
    T_tip_tray = _tray_transform(spec, chain, joints, T_base_root)
    cover = _arm_spheres(arm, root, chain, urdf_path, fail)
    notes = []
    if cover.missing_meshes:
        notes.append(f"{source}: arm.urdf: {len(cover.missing_meshes)} mesh file(s) not found or "
                     f"not readable (first: {cover.missing_meshes[0]}); links "
                     f"{', '.join(cover.from_frames)} covered along their frames")
    base = spec.base
    base_spheres = () if base.footprint is None else body_spheres(
        base.footprint, base.height, base.ground_clearance)
    for note in notes:
        warnings.warn(note, RobotFileWarning, stacklevel=2)
    return RobotDescription(spec, source, urdf_path, text, tuple(chain), tuple(joints),
                            T_base_root, T_tip_tray, cover, base_spheres, tuple(notes))


@lru_cache(maxsize=1)
def default_robot_description() -> RobotDescription:
    """The default robot (``controller/data/robots/jackal-j2n6s300.yaml``), loaded once."""
    return load_robot_description(DEFAULT_ROBOT_FILE)

