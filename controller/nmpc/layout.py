"""Where everything is in the NMPC's vectors, generated from the sizes it depends on.

One description that the model, costs, constraints, solver and controller all read:

- :class:`StateLayout`: the state ``x = [pose (3), q (n_arm), nu (n_nu), acc (n_nu), slosh (4)
  x n_liquids]``, ``nu = (base inputs (n_base), dq (n_arm))`` the generalized velocity;
- :class:`InputLayout`: a stage's input ``u = [jerk (n_nu), slack (one per slack group)]``;
- :class:`SlackGroups`: the soft constraints' slack groups (contact, water, arm, obstacle);
- :class:`ParamLayout`: the stage parameter vector (references, weights, friction and obstacle
  slots, the interval);
- :class:`ConstraintLayout`: the path-constraint rows of one payload (contacts, water, arm,
  obstacles);
- :class:`OcpLayout`: the decision vector over the horizon;
- :class:`NmpcLayout`: all of them for one robot, payload and horizon.

Each layout's parts are declared in order with their sizes (:func:`_part`); the offsets are
counted when it is made, so no offset is written by hand.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from sloshless.controller.base_motion import BaseMotion, base_motion
from sloshless.controller.kinematics import TRAY_FRAME, RobotModel
from sloshless.controller.obstacles import MAX_OBSTACLES
from sloshless.controller.payload import MAX_OBJECTS, Payload
from sloshless.controller.robot_description import default_robot_description

#: Entries of the base pose ``(x, y, yaw)`` (m, m, rad).
N_POSE = 3
#: The default robot's base (differential drive) and its inputs ``(v, omega)``, m/s and
#: rad/s; :meth:`StateLayout.for_robot` reads a model's own (:mod:`controller.base_motion`).
DEFAULT_BASE_KIND = default_robot_description().base_kind
N_BASE_INPUTS = base_motion(DEFAULT_BASE_KIND).n
#: Entries of a liquid's slosh state ``(a, b, da, db)``.
N_SLOSH = 4
#: Arm joints of the default robot (its description file); :func:`arm_joint_count` reads a
#: model's own.
DEFAULT_N_ARM = default_robot_description().n_arm
#: Numbers per obstacle slot: its centre (3, m, world) and capsule ``(rho, half_height,
#: rounding)`` (:meth:`controller.obstacles.Obstacle.capsule`).
OBSTACLE_STRIDE = 6
#: What an empty obstacle slot holds (far below the floor, a point).
FAR_OBSTACLE = (1e3, 1e3, -1e3, 0.0, 0.0, 0.0)


def _part(size: int | str | None = None):
    """A part of a layout: ``None`` one entry (an index), else a slice of ``size`` entries (a
    number, or the name of the layout's field that holds it)."""
    return field(init=False, metadata={"size": size})


def _count(layout) -> int:
    """Give each :func:`_part` of ``layout`` its place, in declaration order; the total."""
    k = 0
    for f in fields(layout):
        if "size" not in f.metadata:
            continue
        size = f.metadata["size"]
        if size is None:
            object.__setattr__(layout, f.name, k)
            k += 1
            continue
        n = getattr(layout, size) if isinstance(size, str) else size
        object.__setattr__(layout, f.name, slice(k, k + n))
        k += n
    return k


def arm_joint_count(robot: RobotModel) -> int:
    """The arm joints of ``robot``: the size of the joint vector its symbolic kinematics take."""
    return int(robot.casadi_world_fk(TRAY_FRAME).size1_in(1))


@dataclass(frozen=True)
class StateLayout:
    """The state vector of a robot with ``n_arm`` arm joints carrying ``n_liquids`` liquids.

    Attributes:
        n_liquids: number of slosh pendulums (one per container of water).
        n_arm: arm joints.
        base_kind: the base's kind (``diff_drive``, ``omni``, ``fixed``).
        base: how it moves (:class:`controller.base_motion.BaseMotion`).
        n_base: its velocity inputs (``(v, omega)``, ``(vx, vy, omega)`` or none).
        pose, arm, nu, acc: the base pose, the joint angles, the generalized velocity and its
            rate (slices).
        slosh_all: every liquid's slosh state, stacked (``4 n_liquids``).
        nx: state size.
    """

    n_liquids: int
    n_arm: int = DEFAULT_N_ARM
    base_kind: str = DEFAULT_BASE_KIND
    pose: slice = _part(N_POSE)
    arm: slice = _part("n_arm")
    nu: slice = _part("n_nu")
    acc: slice = _part("n_nu")
    slosh_all: slice = _part("n_slosh_all")
    nx: int = field(init=False)

    def __post_init__(self) -> None:
        if self.n_liquids < 0:
            raise ValueError(f"n_liquids must be >= 0, got {self.n_liquids}")
        object.__setattr__(self, "nx", _count(self))

    @classmethod
    def from_payload(cls, payload: Payload, n_arm: int = DEFAULT_N_ARM,
                     base_kind: str = DEFAULT_BASE_KIND) -> StateLayout:
        return cls(len(payload.liquids()), n_arm, base_kind)

    @classmethod
    def for_robot(cls, robot: RobotModel, payload: Payload | None = None) -> StateLayout:
        """The state of ``robot`` (its arm's joints, its base's inputs) carrying ``payload``
        (``None``: no liquid)."""
        n_liquids = 0 if payload is None else len(payload.liquids())
        return cls(n_liquids, arm_joint_count(robot), robot.base_kind)

    @property
    def base(self) -> BaseMotion:
        """How the base moves."""
        return base_motion(self.base_kind)

    @property
    def n_base(self) -> int:
        """The base's velocity inputs."""
        return self.base.n

    @property
    def n_nu(self) -> int:
        """Size of the generalized velocity (base inputs, then the arm's joint rates)."""
        return self.n_base + self.n_arm

    @property
    def n_slosh_all(self) -> int:
        return N_SLOSH * self.n_liquids

    @property
    def n_rigid(self) -> int:
        """Entries before the slosh states (pose, q, nu, acc)."""
        return self.slosh_all.start

    def slosh(self, i: int) -> slice:
        """Slosh state ``(a, b, da, db)`` of liquid ``i``.

        Raises:
            IndexError: no liquid ``i``.
        """
        if not 0 <= i < self.n_liquids:
            raise IndexError(f"liquid {i} of {self.n_liquids}")
        start = self.n_rigid + N_SLOSH * i
        return slice(start, start + N_SLOSH)


@dataclass(frozen=True)
class SlackGroups:
    """The slack groups of the soft path constraints (one slack each, exact L1 penalty).

    Attributes:
        contact: every support contact's rows.
        water: every liquid's slosh bound.
        arm: the workspace box and the manipulability.
        obstacle: every obstacle slot's clearance (its own penalty).
        n: number of groups.
    """

    contact: int = _part()
    water: int = _part()
    arm: int = _part()
    obstacle: int = _part()
    n: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n", _count(self))


@dataclass(frozen=True)
class InputLayout:
    """A stage's input: the jerk of the generalized velocity, then the slacks.

    Attributes:
        n_jerk: jerk entries (the generalized velocity's size).
        n_slack: slacks (one per slack group).
        jerk, slack: their slices.
        nu: input size.
    """

    n_jerk: int
    n_slack: int = SlackGroups().n
    jerk: slice = _part("n_jerk")
    slack: slice = _part("n_slack")
    nu: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "nu", _count(self))


@dataclass(frozen=True)
class ParamLayout:
    """The stage parameter vector (:mod:`controller.nmpc.costs`): one compiled function serves
    every reference, weight setting, friction, obstacle and interval.

    Attributes:
        n_arm: arm joints.
        n_nu: generalized velocity size.
        n_objects: friction slots (one per contact; the payload's unused beyond it).
        n_obstacles: obstacle slots.
        ref: the reference tray position (3, m, world).
        yaw: ``(cos, sin)`` of the reference tray heading.
        base: the reference base pose ``(x, y, cos yaw, sin yaw)``.
        qnom: the preferred arm posture (rad).
        w_pos, w_tilt, w_yaw, w_base, w_posture: weights (one each).
        w_vel, w_acc, w_jerk: weights per generalized-velocity axis.
        w_slosh: the slosh states' weight.
        rho: exact L1 penalty of the contact, water and arm slacks.
        l2: quadratic penalty of every slack.
        mu: factor on every contact's friction coefficient (1.0: the payload's).
        friction: each contact's friction coefficient (payload order).
        obstacles: the obstacle slots, :data:`OBSTACLE_STRIDE` numbers each (an empty slot
            holds :data:`FAR_OBSTACLE`).
        dt: the stage's shooting interval, s.
        nu_ref: the reference generalized velocity (m/s, rad/s).
        rho_obstacle: exact L1 penalty of the obstacle slack.
        np: parameters per stage.
    """

    n_arm: int = DEFAULT_N_ARM
    n_nu: int = N_BASE_INPUTS + DEFAULT_N_ARM
    n_objects: int = MAX_OBJECTS
    n_obstacles: int = MAX_OBSTACLES
    ref: slice = _part(3)
    yaw: slice = _part(2)
    base: slice = _part(4)
    qnom: slice = _part("n_arm")
    w_pos: int = _part()
    w_tilt: int = _part()
    w_yaw: int = _part()
    w_base: int = _part()
    w_posture: int = _part()
    w_vel: slice = _part("n_nu")
    w_acc: slice = _part("n_nu")
    w_jerk: slice = _part("n_nu")
    w_slosh: int = _part()
    rho: int = _part()
    l2: int = _part()
    mu: int = _part()
    friction: slice = _part("n_objects")
    obstacles: slice = _part("n_obstacle_params")
    dt: int = _part()
    nu_ref: slice = _part("n_nu")
    rho_obstacle: int = _part()
    np: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "np", _count(self))

    @classmethod
    def for_state(cls, state: StateLayout, n_objects: int = MAX_OBJECTS,
                  n_obstacles: int = MAX_OBSTACLES) -> ParamLayout:
        return cls(state.n_arm, state.n_nu, n_objects, n_obstacles)

    @property
    def n_obstacle_params(self) -> int:
        return OBSTACLE_STRIDE * self.n_obstacles

    @property
    def stage_weights(self) -> np.ndarray:
        """The rows of the stage residual's weights (``w_pos`` through ``w_slosh``), which
        :func:`controller.nmpc.costs.interval_weights` scales."""
        return np.r_[self.w_pos:self.w_slosh + 1]

    def obstacle_slot(self, j: int) -> slice:
        """Obstacle slot ``j``'s numbers within :attr:`obstacles`."""
        return slice(j * OBSTACLE_STRIDE, (j + 1) * OBSTACLE_STRIDE)

    @property
    def far_obstacles(self) -> tuple[float, ...]:
        """Every slot empty."""
        return FAR_OBSTACLE * self.n_obstacles


@dataclass(frozen=True)
class ContactRows:
    """The rows of one support contact.

    Attributes:
        name: the object whose base is the contact.
        support: what it stands on (an object's name or ``"tray"``).
        normal: row of the normal specific force.
        slip: row of the friction cone.
        tips: rows of the tipping condition (one for a disc, two for a rectangle).
    """

    name: str
    support: str
    normal: int
    slip: int
    tips: slice


@dataclass(frozen=True)
class ArmRows:
    """Rows of the arm group, in order: the workspace box (upper, lower) and the
    manipulability."""

    ws_upper: slice = _part(3)
    ws_lower: slice = _part(3)
    manip: int = _part()
    n: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n", _count(self))


def _shift(s: slice | int, k: int) -> slice | int:
    return k + s if isinstance(s, int) else slice(k + s.start, k + s.stop)


@dataclass(frozen=True)
class ConstraintLayout:
    """Row layout of the path constraints of one payload: contacts, water, arm, obstacles, the
    payload's clearance from the arm (in that order; :mod:`controller.nmpc.constraints`).

    Attributes:
        contacts: one :class:`ContactRows` per contact (:meth:`Payload.contacts` order).
        water: the water row of each liquid (:meth:`Payload.liquids` order).
        ws_upper, ws_lower: the workspace box rows (3 each).
        manip: the manipulability row.
        obstacles: the obstacle rows (one per slot).
        payload: the arm's clearance from each payload object (one per object, payload order).
        ng: number of rows.
    """

    contacts: tuple[ContactRows, ...]
    water: tuple[int, ...]
    ws_upper: slice
    ws_lower: slice
    manip: int
    obstacles: slice
    payload: slice
    ng: int

    @classmethod
    def from_payload(cls, payload: Payload, n_obstacles: int = MAX_OBSTACLES
                     ) -> ConstraintLayout:
        rows, k = [], 0
        for c in payload.contacts():
            n_tip = 1 if c.footprint[0] == "circle" else 2
            rows.append(ContactRows(c.name, c.support, k, k + 1, slice(k + 2, k + 2 + n_tip)))
            k += 2 + n_tip
        water = tuple(range(k, k + len(payload.liquids())))
        k += len(water)
        arm = ArmRows()
        k_obs = k + arm.n
        k_pay = k_obs + n_obstacles
        n_pay = len(payload.objects)
        return cls(tuple(rows), water, _shift(arm.ws_upper, k), _shift(arm.ws_lower, k),
                   _shift(arm.manip, k), slice(k_obs, k_pay), slice(k_pay, k_pay + n_pay),
                   k_pay + n_pay)

    def contact(self, name: str) -> ContactRows:
        """The rows of the contact of object ``name``.

        Raises:
            KeyError: no such contact.
        """
        for c in self.contacts:
            if c.name == name:
                return c
        raise KeyError(name)

    @property
    def contact_rows(self) -> slice:
        """Every contact row (slack group 0)."""
        return slice(0, self.water[0] if self.water else self.ws_upper.start)


class OcpLayout:
    """Index helpers for the decision vector ``w = [x_0, u_0, ..., x_N]`` (horizon ``N``, state
    size ``nx``, ``nu`` inputs per stage)."""

    def __init__(self, N: int, nx: int, nu: int | None = None) -> None:
        self.N = N
        self.nx = nx
        self.nu = INPUTS.nu if nu is None else nu
        self.nz = nx + self.nu
        self.n_w = (N + 1) * nx + N * self.nu

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(X (N+1, nx), U (N, nu))`` views of a numeric ``w``."""
        N, nx, nz = self.N, self.nx, self.nz
        head = w[: N * nz].reshape(N, nz)
        X = np.vstack([head[:, :nx], w[N * nz :][None, :]])
        return X, head[:, nx:]

    def join(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """``w`` from ``X (N+1, nx)`` and ``U (N, nu)``."""
        head = np.hstack([X[:-1], U]).reshape(-1)
        return np.concatenate([head, X[-1]])


@dataclass(frozen=True)
class NmpcLayout:
    """The layout of one NMPC: its state, input, slack groups, stage parameters and rows.

    Attributes:
        state, inputs, slacks, params, rows: see the classes.
    """

    state: StateLayout
    inputs: InputLayout
    slacks: SlackGroups
    params: ParamLayout
    rows: ConstraintLayout

    @classmethod
    def build(cls, robot: RobotModel, payload: Payload, n_objects: int = MAX_OBJECTS,
              n_obstacles: int = MAX_OBSTACLES) -> NmpcLayout:
        """The layout for ``robot`` (its arm's joint count) carrying ``payload``."""
        state = StateLayout.for_robot(robot, payload)
        return cls(state, InputLayout(state.n_nu), SLACKS,
                   ParamLayout.for_state(state, n_objects, n_obstacles),
                   ConstraintLayout.from_payload(payload, n_obstacles))

    def horizon(self, N: int) -> OcpLayout:
        """The decision vector's layout over ``N`` intervals."""
        return OcpLayout(N, self.state.nx, self.inputs.nu)


#: The default robot's layouts (no liquid: the rigid part of the state).
STATE = StateLayout(0)
SLACKS = SlackGroups()
INPUTS = InputLayout(STATE.n_nu)
PARAMS = ParamLayout.for_state(STATE)
