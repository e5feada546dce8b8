"""The quasi-static contact, water and robot limits along a path as second-order path constraints.

Along a path ``q(s)`` timed by ``s(t)`` (``u = s''``, ``x = s'^2``) every joint rate is
``q_s s'`` and every acceleration ``q_s u + q_ss x``; the tray's velocity is ``p_s s'``, its
classical acceleration ``p_s u + p_ss x``, its angular velocity ``w_s s'`` and angular
acceleration ``w_s u + w_ss x`` (``p_s, w_s`` the tray's velocity and ``p_ss, w_ss`` its
acceleration along the path with ``s`` taken as time: :func:`controller.trajectory_check.
tray_motion` of ``(q, q_s, q_ss)``). So the specific force of any point on the tray, its angular
acceleration and the gyroscopic moment (``omega x I omega``, quadratic in ``s'``) are affine in
``(u, x)``: every quantity of :func:`controller.nonprehensile.support_margins` (``f_z``, the
centre-of-pressure moments ``z_x, z_y``, the spin demand) is ``A u + B x + C``. The conditions
become rows ``a u + b x + c <= 0`` (TOPP-RA's canonical linear form):

- no lift: ``f_z >= fz_min``;
- no slip: ``|(f_x, f_y, spin)| <= mu_eff f_z``, inner polygon of ``POLYGON`` sides for
  ``f_xy`` and the spin added (``|f_xy| + |spin| <= mu_eff f_z`` implies the cone);
- no tip: ``|z| <= r_keep f_z`` (disc, inner polygon) or ``|z_x| <= a_x f_z``, ``|z_y| <= a_y
  f_z`` (rectangle), the slosh bobs' shift of the centre of mass left to the margin;
- water, quasi-static, per liquid: the free surface at rest in the container's specific force
  ``f`` tilts by ``atan(|f_xy| / f_z)`` and rises ``R tan`` at the wall; keep it within
  ``water_keep`` of the freeboard, ``|f_xy| <= water_keep (freeboard / R) f_z`` (the pendulum's
  overshoot, up to twice the static tilt for a step, is what ``water_keep`` holds back; the
  dynamic check decides);
- joint (and base forward / yaw) accelerations within their limits; rates within theirs as
  bounds on ``x``.

The friction, tip and water budgets of every row are scaled per grid point by ``gamma`` (1: the
margins alone; the retimer lowers it where the dynamic check finds a violation).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from toppra.constraint import DiscretizationType, LinearConstraint

from sloshless.controller.cup import GRAVITY
from sloshless.controller.kinematics import RobotModel
from sloshless.controller.payload import Payload
from sloshless.controller.retime.path import TrajectoryPath
from sloshless.controller.robot_description import default_robot_description
from sloshless.controller.trajectory_check import tray_motion
from sloshless.controller.trajectory_schema import JointTrajectory

#: Sides of the inner polygons that stand for the friction cone, the tipping disc and the
#: water's circle (the polygon reaches ``cos(pi / POLYGON)`` = 98 % of the circle).
POLYGON = 16
G_UP = np.array([0.0, 0.0, GRAVITY])
#: Bound on the path acceleration ``s''`` (1/s^2 with ``s`` in s: far beyond any robot's).
U_BOUND = 1e5


@dataclass(frozen=True)
class PathMotion:
    """The tray's motion along the path per grid point ``s`` (world axes, ``s`` as time).

    Attributes:
        s: grid (N,), s.
        q, q_s, q_ss: joints in file order and their path derivatives (N, J).
        R: ``R_world_tray`` (N, 3, 3).
        p_s, p_ss: tray origin velocity / classical acceleration along the path (N, 3), m/s, m/s^2.
        w_s, w_ss: tray angular velocity / acceleration along the path (N, 3), rad/s, rad/s^2.
        fwd_s, fwd_ss: base forward speed and its acceleration's affine parts (N,) (m/s): the
            forward speed is ``fwd_s s'``, its rate ``fwd_s u + fwd_ss x``.
        yaw_s, yaw_ss: base yaw rate parts (N,), rad/s.
    """

    s: np.ndarray
    q: np.ndarray
    q_s: np.ndarray
    q_ss: np.ndarray
    R: np.ndarray
    p_s: np.ndarray
    p_ss: np.ndarray
    w_s: np.ndarray
    w_ss: np.ndarray
    fwd_s: np.ndarray
    fwd_ss: np.ndarray
    yaw_s: np.ndarray
    yaw_ss: np.ndarray


def path_motion(robot: RobotModel, path: TrajectoryPath, s: np.ndarray) -> PathMotion:
    """:class:`PathMotion` at the grid ``s`` (pinocchio, as check-trajectory's tray motion)."""
    jt: JointTrajectory = path.traj
    q, q_s, q_ss = path.evaluate(s)
    n = s.size
    cols = [jt.joint_names.index(j) for j in robot.joint_names]
    base, dbase, ddbase = (np.zeros((n, 3)) for _ in range(3))
    for c in range(3):
        col = jt.base_column(c)
        if col is not None:
            base[:, c], dbase[:, c], ddbase[:, c] = q[:, col], q_s[:, col], q_ss[:, col]
    mot = tray_motion(robot, base, dbase, ddbase, q[:, cols], q_s[:, cols], q_ss[:, cols])
    cy, sy = np.cos(base[:, 2]), np.sin(base[:, 2])
    fwd_s = cy * dbase[:, 0] + sy * dbase[:, 1]
    lat_s = -sy * dbase[:, 0] + cy * dbase[:, 1]
    fwd_ss = cy * ddbase[:, 0] + sy * ddbase[:, 1] + dbase[:, 2] * lat_s
    return PathMotion(s=s, q=q, q_s=q_s, q_ss=q_ss, R=mot["R"], p_s=mot["v"], p_ss=mot["a"],
                      w_s=mot["w"], w_ss=mot["alpha"], fwd_s=fwd_s, fwd_ss=fwd_ss,
                      yaw_s=dbase[:, 2], yaw_ss=ddbase[:, 2])


@dataclass(frozen=True)
class Affine:
    """A scalar field ``a u + b x + c`` per grid point (each (N,))."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray

    def __add__(self, o: Affine) -> Affine:
        return Affine(self.a + o.a, self.b + o.b, self.c + o.c)

    def __sub__(self, o: Affine) -> Affine:
        return Affine(self.a - o.a, self.b - o.b, self.c - o.c)

    def scale(self, k) -> Affine:
        return Affine(k * self.a, k * self.b, k * self.c)

    def at(self, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        return self.a * u + self.b * x + self.c


def _vec(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> list[Affine]:
    """Three :class:`Affine` components of a vector field with parts ``a, b, c`` (N, 3)."""
    return [Affine(a[:, k], b[:, k], c[:, k]) for k in range(3)]


def _tray_axes(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("sji,sj->si", R, v)


def point_force(m: PathMotion, r_tray: np.ndarray) -> list[Affine]:
    """Specific force of the tray point ``r_tray`` (tray frame, m) in tray axes, m/s^2:
    ``R^T (a + alpha x r + omega x (omega x r) - g)`` as affine fields (module docstring)."""
    r_w = np.einsum("sij,j->si", m.R, np.asarray(r_tray, float))
    A = m.p_s + np.cross(m.w_s, r_w)
    B = m.p_ss + np.cross(m.w_ss, r_w) + np.cross(m.w_s, np.cross(m.w_s, r_w))
    C = np.broadcast_to(G_UP, A.shape)
    return _vec(_tray_axes(m.R, A), _tray_axes(m.R, B), _tray_axes(m.R, C))


def contact_fields(m: PathMotion, ct) -> dict[str, Affine]:
    """``f_z``, ``f_x``, ``f_y``, ``z_x``, ``z_y`` and ``spin`` of a contact
    (:class:`controller.payload.Contact`, calm water) as affine fields: the quantities of
    :func:`controller.nonprehensile.support_margins` (m/s^2; ``z`` in m^2/s^2)."""
    fx, fy, fz = point_force(m, ct.com)
    I = np.asarray(ct.inertia, float)  # noqa: E741
    al_a, al_b = _tray_axes(m.R, m.w_s), _tray_axes(m.R, m.w_ss)
    om = al_a  # the angular velocity per s' (tray axes)
    gyro = np.cross(om, om @ I.T)  # omega x I omega per s'^2
    dH = _vec(al_a @ I.T, al_b @ I.T + gyro, np.zeros_like(al_a))
    d = np.asarray(ct.com, float) - np.asarray(ct.base, float)
    M = ct.mass
    zx = fz.scale(d[0]) - fx.scale(d[2]) - dH[1].scale(1.0 / M)
    zy = fz.scale(d[1]) - fy.scale(d[2]) + dH[0].scale(1.0 / M)
    spin = dH[2].scale(1.0 / (M * ct.torsion_radius))
    return {"fx": fx, "fy": fy, "fz": fz, "zx": zx, "zy": zy, "spin": spin}


@dataclass
class Rows:
    """Rows ``L.a u + L.b x + L.c - gamma kappa f_z <= 0`` per grid point.

    Attributes:
        La, Lb, Lc: the rows' budget-free parts (N, m).
        kappa: each row's budget on ``f_z`` (m,) (0: a fixed row: lift, accelerations).
        fz: the normal specific force of each row's object or container (N, m) parts ``a, b, c``.
        kinds: what each row stands for (``slip``, ``tip``, ``lift``, ``water``, ``accel``),
            with the object's name.
        x_max: the rate limits' bound on ``x = s'^2`` per grid point (N,).
        group: each row's budget group (m,): 0 the contacts, ``1 + i`` liquid ``i``'s water.
    """

    La: np.ndarray
    Lb: np.ndarray
    Lc: np.ndarray
    kappa: np.ndarray
    fza: np.ndarray
    fzb: np.ndarray
    fzc: np.ndarray
    kinds: list[tuple[str, str]]
    x_max: np.ndarray
    group: np.ndarray

    @property
    def groups(self) -> int:
        """Budget groups (1 + liquids)."""
        return int(self.group.max(initial=0)) + 1

    def coefficients(self, gamma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(a, b, c)`` (N, m) of the rows with the budgets scaled by ``gamma`` (N, groups)."""
        k = gamma[:, self.group] * self.kappa[None, :]
        return self.La - k * self.fza, self.Lb - k * self.fzb, self.Lc - k * self.fzc

    def gamma_floor(self) -> np.ndarray:
        """The least ``gamma`` per grid point and group at which standing still (``u = x =
        0``) satisfies every budgeted row (N, groups); above 1 where the path's own tilt
        breaks a margin."""
        kc = self.kappa[None, :] * self.fzc
        with np.errstate(divide="ignore", invalid="ignore"):
            need = np.where(kc > 0, self.Lc / kc, np.where(self.Lc > 0, np.inf, 0.0))
        need = np.where(self.kappa[None, :] > 0, need, 0.0)
        out = np.zeros((self.Lc.shape[0], self.groups))
        for g in range(self.groups):
            cols = self.group == g
            if np.any(cols):
                out[:, g] = need[:, cols].max(axis=1)
        return out

    def used(self, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        """The ``gamma`` each group uses at ``(u, x)`` per grid point (N, groups): the largest
        ``L / (kappa f_z)`` of its rows (the rows hold while it is at most ``gamma``)."""
        L = self.La * u[:, None] + self.Lb * x[:, None] + self.Lc
        fz = self.fza * u[:, None] + self.fzb * x[:, None] + self.fzc
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(self.kappa[None, :] > 0, L / (self.kappa[None, :] * fz), -np.inf)
        out = np.zeros((u.size, self.groups))
        for g in range(self.groups):
            cols = self.group == g
            if np.any(cols):
                out[:, g] = np.nanmax(r[:, cols], axis=1)
        return out

    def fixed_violation(self) -> tuple[int, int] | None:
        """``(grid index, row)`` of a fixed row broken at rest, or None."""
        fixed = self.kappa == 0
        bad = (self.Lc[:, fixed] > 0)
        if not np.any(bad):
            return None
        k, r = np.argwhere(bad)[0]
        return int(k), int(np.flatnonzero(fixed)[r])


def _polygon(n: int) -> tuple[np.ndarray, np.ndarray]:
    th = 2 * math.pi * (np.arange(n) + 0.5) / n
    return np.cos(th), np.sin(th)


def build_rows(m: PathMotion, payload: Payload, *, mu_margin: float, tip_keep: float,
               water_keep: float, fz_min: float, rate_limits: np.ndarray,
               acc_limits: np.ndarray, base_limits: tuple[float, float, float, float],
               joint_names: list[str], base_cols: tuple[int | None, int | None, int | None],
               arm_joints: Sequence[str] | None = None) -> Rows:
    """Every row (module docstring) along the path.

    Args:
        m: the path's motion.
        payload: the objects (each contact) and liquids.
        mu_margin: fraction of each friction coefficient held back.
        tip_keep: fraction of each footprint kept (the centre of pressure stays within it).
        water_keep: fraction of each liquid's freeboard the quasi-static surface may rise.
        fz_min: least normal specific force, m/s^2.
        rate_limits, acc_limits: the arm joints' limits (rad/s, rad/s^2), ``arm_joints`` order.
        base_limits: base forward speed (m/s), yaw rate (rad/s), forward acceleration (m/s^2),
            yaw acceleration (rad/s^2).
        joint_names: the file's joint names.
        base_cols: the columns of base x, y, yaw (or None).
        arm_joints: the robot's arm joints, root to tip (default: the default robot's).
    """
    arm = default_robot_description().joint_names if arm_joints is None else tuple(arm_joints)
    n = m.s.size
    cx, sx = _polygon(POLYGON)
    shrink = math.cos(math.pi / POLYGON)
    La, Lb, Lc, kap, fa, fb, fc, kinds, groups = [], [], [], [], [], [], [], [], []

    def add(row: Affine, kappa: float, fz: Affine | None, kind: tuple[str, str],
            group: int = 0) -> None:
        """Rows whose parts are (N,) or (N, k) (k rows of one kind, budget and group)."""
        a, b, c = (np.asarray(v, float).reshape(n, -1) for v in (row.a, row.b, row.c))
        k = a.shape[1]
        groups.extend([group] * k)
        La.append(a)
        Lb.append(b)
        Lc.append(c)
        kap.extend([kappa] * k)
        for out, part in zip((fa, fb, fc), ("a", "b", "c"), strict=True):
            out.append(np.repeat(getattr(fz, part)[:, None], k, axis=1) if fz is not None
                       else np.zeros((n, k)))
        kinds.extend([kind] * k)

    def polygon(x: Affine, y: Affine) -> Affine:
        """``x cos + y sin`` for every side of the polygon (N, POLYGON)."""
        return Affine(*(getattr(x, p)[:, None] * cx + getattr(y, p)[:, None] * sx
                        for p in ("a", "b", "c")))

    signs = np.array([1.0, -1.0])
    for ct in payload.contacts():
        f = contact_fields(m, ct)
        fz = f["fz"]
        add(Affine(-fz.a, -fz.b, fz_min - fz.c), 0.0, None, ("lift", ct.name))
        mu = (1.0 - mu_margin) * ct.friction
        # every direction of the polygon with the spin added and taken away (N, POLYGON, 2)
        along, spin = polygon(f["fx"], f["fy"]), f["spin"]
        add(Affine(*((getattr(along, p)[:, :, None] + getattr(spin, p)[:, None, None] * signs)
                     .reshape(n, -1) for p in ("a", "b", "c"))), mu * shrink, fz,
            ("slip", ct.name))
        shape = ct.footprint
        if shape[0] == "circle":
            add(polygon(f["zx"], f["zy"]), tip_keep * shape[1] * shrink, fz, ("tip", ct.name))
        else:
            for key, half in (("zx", shape[1]), ("zy", shape[2])):
                for sign in (1.0, -1.0):
                    add(f[key].scale(sign), tip_keep * half, fz, ("tip", ct.name))
    for i, lq in enumerate(payload.liquids()):
        fx, fy, fz = point_force(m, lq.base)
        k = water_keep * lq.cup.freeboard / lq.cup.radius * shrink
        add(polygon(fx, fy), k, fz, ("water", lq.name), 1 + i)
    # accelerations of the arm joints and the base (fixed rows)
    for i, name in enumerate(arm):
        j = joint_names.index(name)
        acc = Affine(m.q_s[:, j], m.q_ss[:, j], np.zeros(n))
        for sign in (1.0, -1.0):
            add(acc.scale(sign) - Affine(0 * acc.a, 0 * acc.a, np.full(n, acc_limits[i])), 0.0,
                None, ("accel", name))
    v_max, w_max, a_fwd, a_yaw = base_limits
    has_base = any(c is not None for c in base_cols)
    if has_base:
        for a_, b_, lim, what in ((m.fwd_s, m.fwd_ss, a_fwd, "base forward"),
                                  (m.yaw_s, m.yaw_ss, a_yaw, "base yaw")):
            acc = Affine(a_, b_, np.zeros(n))
            for sign in (1.0, -1.0):
                add(acc.scale(sign) - Affine(0 * a_, 0 * a_, np.full(n, lim)), 0.0, None,
                    ("accel", what))
    # rates: x <= (limit / |q_s|)^2
    with np.errstate(divide="ignore"):
        bounds = [(rate_limits[i] / np.abs(m.q_s[:, joint_names.index(name)])) ** 2
                  for i, name in enumerate(arm)]
        if has_base:
            bounds += [(v_max / np.abs(m.fwd_s)) ** 2, (w_max / np.abs(m.yaw_s)) ** 2]
    x_max = np.minimum.reduce(bounds)
    x_max = np.minimum(x_max, 1e8)
    cat = np.concatenate
    return Rows(La=cat(La, axis=1), Lb=cat(Lb, axis=1), Lc=cat(Lc, axis=1),
                kappa=np.array(kap), fza=cat(fa, axis=1), fzb=cat(fb, axis=1),
                fzc=cat(fc, axis=1), kinds=kinds, x_max=x_max, group=np.array(groups))


class RowsConstraint(LinearConstraint):
    """The rows as one toppra canonical linear constraint (``F = I``, ``g = 0``), with the
    rates as bounds on ``x``."""

    def __init__(self, rows: Rows, gamma: np.ndarray) -> None:
        super().__init__()
        # the rows at s_{i+1} hold for the interval's s'' too (not only at s_i): no joint
        # acceleration spike at a knot where s'' changes
        self.discretization_type = DiscretizationType.Interpolation
        self.identical = True
        self._a, self._b, self._c = rows.coefficients(gamma)
        self._xbound = np.stack([np.zeros_like(rows.x_max), rows.x_max], axis=1)
        # where the path stands still (q_s = 0: a clamped end) no row holds u; bound it so that
        # the LPs there are not degenerate
        self._ubound = np.tile([-U_BOUND, U_BOUND], (rows.x_max.size, 1))
        self.dof = -1  # not a per-joint constraint

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        m = self._a.shape[1]
        return (self._a, self._b, self._c, np.eye(m), np.zeros(m), self._ubound, self._xbound)
