"""Constraints of the NMPC: box limits (hard) and the path constraints (soft, exact L1 slacks).

Hard box bounds on every node: arm joints 2 and 3 within their limits, the generalized velocity
and acceleration within the planning limits, every liquid's pendulum angles off the chart's
singularity; on every input: the jerk limits. The path constraints are nonlinear; each row is
``lower <= g(x) + D s <= upper`` with a slack ``s >= 0`` penalised in the cost, so a QP
linearised far from feasibility still has a solution and the optimum is the hard-constrained one
whenever that exists (exact penalty). The rows are generated from the payload
(:class:`ConstraintLayout`); there are three slack groups whatever the payload:

Group 0, every support contact of the payload (:meth:`controller.payload.Payload.contacts`: each
object, with everything stacked on it, on its support; :func:`controller.nonprehensile.
support_margins`, smooth forms): normal specific force ``>= normal_min``; friction cone with
``scale mu (1 - friction_margin)`` (``scale`` the stage parameter ``P_MU``, 1.0: the payload's
coefficients), normalised by ``(scale mu g)^2``; the resultant inside ``(1 - tip_margin)`` of the
footprint (one row for a disc, two for a rectangle), normalised by ``(keep a g)^2``, ``a`` the
footprint's radius or half extent and ``keep = 1 - tip_margin``. Each uses the specific force of
its assembly's centre of mass (water at rest; a point fixed in the tray, so
``f_tray + alpha x c + omega x (omega x c)``), shifted by the slosh bobs of the liquids in the
assembly (``m1 / M bob_offset``), and the tray's angular velocity and acceleration, tray axes.

Group 1, the water (:mod:`controller.slosh`), one row per liquid: a bound on the peak slosh angle
the current motion can reach, phase independent (the shooting nodes are 0.05-0.2 s apart, up to
about three quarters of the default cup's 0.28 s slosh period): with ``e = -(f_x, f_y) / f_z``
the quasi-static surface tilt under the specific force at the container's base,
``d = (a, b) - e`` the oscillation about it and ``w`` the natural frequency, the peak is at
most ``|e| + sqrt(|d|^2 + |d_dot|^2/w^2)``; its smooth bound
``2 (|e|^2 + |d|^2 + |d_dot|^2 / w^2) <= theta_max^2`` is imposed, ``theta_max`` the angle whose
wall rise is ``(1 - spill_margin_min)`` of that container's freeboard.

Group 2, the arm: the tray origin inside a box in ``base_link`` (EE workspace, seed eq. 2) and
the singularity measure ``det(J J^T) > epsilon`` (seed eq. 7e), normalised by its home value.

Group 3, the obstacles, one row per obstacle slot (:data:`controller.obstacles.MAX_OBSTACLES`,
stage parameters ``P_OBSTACLES``: each obstacle's centre predicted at the stage's time and its
capsule ``(rho, half_height, rounding)``): the smooth minimum (log-sum-exp, ``sharpness``) over the
robot's covering spheres (:func:`controller.robot_spheres.robot_spheres`: base, arm, tray with its
payload) of ``dist(sphere centre, capsule core) - rounding - sphere radius - margin_m``, divided by
``row_scale_m``, ``>= 0``; clearances beyond :data:`CLEARANCE_CAP_M` count as that. ``dist``
to the core (a vertical disc of radius ``rho`` over ``+-half_height``) is
``sqrt(max(d_xy - rho, 0)^2 + max(|d_z| - half_height, 0)^2)``.

Group 3 also holds the arm's clearance from its own payload, one row per object
(:func:`controller.robot_spheres.payload_cores`: the object's axis as a segment and its
circumscribed radius): the smooth minimum over the arm's spheres that move relative to the tray
(:func:`controller.robot_spheres.tray_relative_spheres`) of ``dist(sphere centre, axis) - radius
- sphere radius - margin``, ``margin`` the smaller of ``obstacles.payload_margin_m`` and that
pair's clearance at the robot's home less :data:`HOME_SLACK_M` (the covering spheres are coarse
next to the tray: at home the UR5e's wrist spheres reach 25 mm into the waiter's rear glasses,
which its links do not touch), divided by ``row_scale_m``, ``>= 0``. Without it the omni UR5e's
forearm swept into the cup on 6 of 50 random goals.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from sloshless.controller import nonprehensile, slosh
from sloshless.controller.cup import GRAVITY, CupConfig
from sloshless.controller.kinematics import RobotModel, default_model
from sloshless.controller.nmpc.config import NmpcConfig
from sloshless.controller.nmpc.dynamics import point_specific_force, world_tray_pose
from sloshless.controller.nmpc.layout import (
    N_SLOSH,
    SLACKS,
    STATE,
    ConstraintLayout,
    ContactRows,
    InputLayout,
    ParamLayout,
    StateLayout,
)
from sloshless.controller.payload import Payload, as_payload
from sloshless.controller.robot_spheres import (
    casadi_sphere_centres,
    pair_clearances,
    payload_cores,
    robot_spheres,
    segment_distance,
    tray_relative_spheres,
)

__all__ = ["ConstraintLayout", "ContactRows", "PathConstraints", "input_bounds",
           "joint_position_limits", "slosh_limit_angle", "state_bounds"]

# The slack groups (:data:`controller.nmpc.layout.SLACKS`).
N_SLACK = SLACKS.n
SLACK_CONTACT, SLACK_WATER = SLACKS.contact, SLACKS.water
SLACK_ARM, SLACK_OBSTACLE = SLACKS.arm, SLACKS.obstacle
SLACK_BIG = 1e3
#: Clearances beyond this (m) are all the same to the obstacle rows.
CLEARANCE_CAP_M = 1.0
#: A payload object and an arm sphere closer than the margin at the robot's home keep at least
#: their home clearance less this, m.
HOME_SLACK_M = 0.01


def _soft_min(ds: list, sharpness: float) -> ca.SX:
    """The smooth minimum (log-sum-exp) of ``ds``: at most ``ln(len(ds)) / sharpness`` below the
    true one."""
    m = ds[0]
    for d in ds[1:]:
        m = ca.fmin(m, d)
    return m - ca.log(sum(ca.exp(-sharpness * (d - m)) for d in ds)) / sharpness


def slosh_limit_angle(cup: CupConfig, spill_margin_min: float) -> float:
    """Slosh angle (rad) whose wall rise is ``(1 - spill_margin_min)`` of the freeboard."""
    return math.atan((1.0 - spill_margin_min) * cup.freeboard / cup.radius)


class PathConstraints:
    """Builds ``g(x, s)`` and its constant bounds for one robot, payload and configuration.

    Args:
        robot: the kinematic model.
        payload: the objects on the tray (a :class:`CupConfig` is a one-cup payload); their
            friction coefficients are the contacts' (scaled by the stage parameter ``P_MU``).
        config: the NMPC configuration (margins and limits).
        params: the stage parameters' layout (its obstacle slots); default: the robot's.
    """

    def __init__(self, robot: RobotModel, payload: Payload | CupConfig,
                 config: NmpcConfig, params: ParamLayout | None = None) -> None:
        self.robot = robot
        self.payload = as_payload(payload)
        self.config = config
        self.model_layout = StateLayout.for_robot(robot, self.payload)
        self.param_layout = (params if params is not None
                             else ParamLayout.for_state(StateLayout.for_robot(robot)))
        self.slacks = SLACKS
        self.layout = ConstraintLayout.from_payload(self.payload, self.param_layout.n_obstacles)
        self.ng = self.layout.ng
        self.contacts = self.payload.contacts()
        self.liquids = self.payload.liquids()
        self.params = [slosh.SloshParams.from_cup(lq.cup) for lq in self.liquids]
        self.manip = robot.casadi_manipulability(robot.ee_frame)
        self.manip_ref = float(robot.manipulability(robot.home, robot.ee_frame))
        spill = config.margins.spill_margin_min
        self.theta_max = [slosh_limit_angle(lq.cup, spill) for lq in self.liquids]
        # each liquid's factor: the default cup's bound over its own (tan of each)
        default = math.tan(slosh_limit_angle(CupConfig(), spill))
        factors = [default / math.tan(th) for th in self.theta_max]
        #: each slosh state's weight factor (its liquid's), so the slosh weights mean the same
        #: fraction of every liquid's bound
        self.slosh_weight_scale = (np.repeat(factors, N_SLOSH) if self.liquids
                                   else np.zeros(0))
        #: the fullest liquid's bound over the default cup's (its factor's inverse), at most 1
        #: (1 without liquids): what the guidance scales its accelerations by
        self.liquid_bound_ratio = min([1.0] + [1.0 / f for f in factors])
        self.spheres = robot_spheres(robot, self.payload)
        self.sphere_centres = casadi_sphere_centres(robot, self.spheres)
        #: the payload's objects as the arm keeps clear of them, the arm's spheres that do,
        #: and each pair's margin (objects x those spheres, m; module docstring)
        self.payload_cores = payload_cores(self.payload)
        self.tray_relative = tray_relative_spheres(robot, self.spheres)
        self.payload_margins = self._payload_margins(robot)

    def _payload_margins(self, robot: RobotModel) -> np.ndarray:
        """Each (object, tray-relative sphere) pair's margin (module docstring), m."""
        home = pair_clearances(robot, self.spheres, self.payload, np.zeros(3), robot.home)
        return np.minimum(self.config.obstacles.payload_margin_m, home - HOME_SLACK_M)

    def expression(self, x: ca.SX, slack: ca.SX, motion: tuple, friction_scale: ca.SX = 1.0,
                   frictions: ca.SX | None = None, obstacles: ca.SX | None = None) -> ca.SX:
        """``g(x, s)`` (:attr:`ng` rows, :class:`ConstraintLayout`) given the tray motion at ``x``.

        Args:
            x: the state (:class:`ModelLayout`).
            slack: the slacks (3), one per group.
            motion: ``(p_base_tray, R_base_tray, f_tray, omega_tray, alpha_tray)`` at ``x``.
            friction_scale: factor on every contact's friction coefficient (a parameter, so one
                compiled function serves nominal, robust and worst-case friction).
            frictions: each contact's friction coefficient (parameters, ``P_FRICTION``: the
                payload's coefficients are not compiled in); None: the payload's numbers.
            obstacles: the obstacle slots (parameters, ``P_OBSTACLES``); None: none.
        """
        if frictions is None:
            frictions = [c.friction for c in self.contacts]
        m = self.config.margins
        p_b, R_b, f_o, w, al = motion
        ml = self.model_layout
        G = self.slacks
        s0, s1, s2 = slack[G.contact], slack[G.water], slack[G.arm]
        bobs = [slosh.bob_offset(x[ml.slosh(i)], sp, lib=ca) for i, sp in enumerate(self.params)]
        keep = 1.0 - m.tip_margin
        rows = []
        for k, c in enumerate(self.contacts):
            f_com = point_specific_force(f_o, w, al, ca.DM(np.asarray(c.com, dtype=float)))
            shift = None
            for i in c.liquids:
                d = self.params[i].slosh_mass / c.mass * bobs[i][0:2]
                shift = d if shift is None else shift + d
            mu = friction_scale * frictions[k]
            normal, slip, tips = nonprehensile.support_margins(
                f_com, c, lib=ca, mu_margin=m.friction_margin, alpha_tray=al, omega_tray=w,
                com_offset=shift, tip_keep=keep, friction=mu, smooth=True,
            )
            rows += [normal + s0, slip / (mu * GRAVITY) ** 2 + s0]
            sizes = c.footprint[1:]
            rows += [t / (keep * a * GRAVITY) ** 2 + s0 for t, a in zip(tips, sizes, strict=False)]
        for i, (lq, sp) in enumerate(zip(self.liquids, self.params, strict=True)):
            # Water: phase-independent bound of the peak slosh angle, driven at the base.
            xs = x[ml.slosh(i)]
            f_l = point_specific_force(f_o, w, al, ca.DM(np.asarray(lq.base, dtype=float)))
            fz = ca.fmax(f_l[2], 1.0)
            e = -f_l[0:2] / fz
            d = xs[0:2] - e
            osc = ca.sumsqr(d) + ca.sumsqr(xs[2:4]) / sp.omega_n**2
            rows.append(1.0 - 2.0 * (ca.sumsqr(e) + osc) / self.theta_max[i] ** 2 + s1)
        manip = self.manip(x[ml.arm]) / self.manip_ref
        rows += [p_b - s2, p_b + s2, manip + s2]
        C = self.sphere_centres(x[ml.pose], x[ml.arm])
        rows += [r + slack[G.obstacle] for r in self.obstacle_rows(x, obstacles, C)]
        rows += [r + slack[G.obstacle] for r in self.payload_rows(x, p_b, R_b, C)]
        return ca.vertcat(*rows)

    def payload_rows(self, x: ca.SX, p_base_tray: ca.SX, R_base_tray: ca.SX,
                     centres: ca.SX) -> list[ca.SX]:
        """The arm's clearance from each payload object (group 3, module docstring), given the
        tray's pose in ``base_link`` and the spheres' world ``centres`` (3, n) at ``x``."""
        oc = self.config.obstacles
        p, R = world_tray_pose(x[self.model_layout.pose], p_base_tray, R_base_tray)
        out = []
        for k, core in enumerate(self.payload_cores):
            a = p + R @ ca.DM(core.base)
            ds = [segment_distance(centres[:, i], a, R[:, 2], core.height, lib=ca) - core.radius
                  - self.spheres[i].radius - self.payload_margins[k, j]
                  for j, i in enumerate(self.tray_relative)]
            soft = _soft_min(ds, oc.payload_sharpness) if ds else ca.SX(CLEARANCE_CAP_M)
            out.append(ca.fmin(soft, CLEARANCE_CAP_M) / oc.row_scale_m)
        return out

    def obstacle_rows(self, x: ca.SX, obstacles: ca.SX | None,
                      centres: ca.SX | None = None) -> list[ca.SX]:
        """The clearance rows (group 3, module docstring), one per obstacle slot; ``centres``:
        the spheres' world centres (3, n) at ``x`` where the caller has them."""
        Q, ml = self.param_layout, self.model_layout
        if obstacles is None:
            obstacles = ca.DM(Q.far_obstacles)
        oc = self.config.obstacles
        C = self.sphere_centres(x[ml.pose], x[ml.arm]) if centres is None else centres
        eps = 1e-6
        out = []
        for j in range(Q.n_obstacles):
            o = obstacles[Q.obstacle_slot(j)]
            ds = []
            for i, sp in enumerate(self.spheres):
                d = C[:, i] - o[0:3]
                a = ca.fmax(ca.sqrt(d[0] ** 2 + d[1] ** 2 + eps) - o[3], 0.0)
                b = ca.fmax(ca.sqrt(d[2] ** 2 + eps) - o[4], 0.0)
                ds.append(ca.sqrt(a * a + b * b + eps) - o[5] - (sp.radius + oc.margin_m))
            soft = _soft_min(ds, oc.sharpness)
            # capped: a far (or empty) slot is a constant row, which keeps the QP well scaled
            out.append(ca.fmin(soft, CLEARANCE_CAP_M) / oc.row_scale_m)
        return out

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Constant ``(lower, upper)`` of the :attr:`ng` rows."""
        lim, m, L = self.config.limits, self.config.margins, self.layout
        lo = np.full(L.ng, -np.inf)
        hi = np.full(L.ng, np.inf)
        for c in L.contacts:
            lo[c.normal] = m.normal_min
            lo[c.slip] = 0.0
            lo[c.tips] = 0.0
        lo[list(L.water)] = 0.0
        hi[L.ws_upper] = lim.workspace_upper
        lo[L.ws_lower] = lim.workspace_lower
        lo[L.manip] = lim.manipulability_min / self.manip_ref
        lo[L.obstacles] = 0.0
        lo[L.payload] = 0.0
        return lo, hi


def joint_position_limits(robot: RobotModel | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper arm joint limits of ``robot`` (default: the default robot's; rad, +-inf
    for the continuous joints), root to tip."""
    robot = robot or default_model()
    return np.array(robot.lower, float), np.array(robot.upper, float)


def state_bounds(config: NmpcConfig, layout: StateLayout, robot: RobotModel | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds of a node's state (``layout.nx``): ``robot``'s joint limits (default: the
    default robot's), velocity and acceleration limits, every liquid's pendulum angles within
    1.2 rad (off the chart's singularity)."""
    lim = config.limits
    lo = np.full(layout.nx, -np.inf)
    hi = np.full(layout.nx, np.inf)
    qlo, qhi = joint_position_limits(robot)
    lo[layout.arm], hi[layout.arm] = qlo, qhi
    lo[layout.nu], hi[layout.nu] = -np.asarray(lim.velocity), np.asarray(lim.velocity)
    lo[layout.acc], hi[layout.acc] = -np.asarray(lim.acceleration), np.asarray(lim.acceleration)
    for i in range(layout.n_liquids):
        sl = layout.slosh(i)
        lo[sl.start : sl.start + 2], hi[sl.start : sl.start + 2] = -1.2, 1.2
    return lo, hi


def input_bounds(config: NmpcConfig, layout: InputLayout | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds of a stage's input (``layout``, default the default robot's): the jerk, then
    the slacks (non-negative)."""
    L = layout or InputLayout(STATE.n_nu)
    lo, hi = np.zeros(L.nu), np.full(L.nu, SLACK_BIG)
    jerk = np.asarray(config.limits.jerk)
    lo[L.jerk], hi[L.jerk] = -jerk, jerk
    return lo, hi
