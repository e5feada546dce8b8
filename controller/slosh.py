"""Water slosh: the equivalent mechanical model of the first sloshing mode of a cylindrical cup.

The liquid's first antisymmetric mode is replaced by a point mass ``m1`` on a massless rod of
length ``L`` swinging about a pivot fixed in the cup (a damped *spherical* pendulum, nonlinear,
valid at large angles); the rest of the water, ``m_water - m1``, moves rigidly with the cup
(Abramson, NASA SP-106, 1966, ch. 6; Ibrahim, *Liquid Sloshing Dynamics*, 2005, ch. 7; Dodge,
*The New "Dynamic Behavior of Liquids in Moving Containers"*, SwRI 2000, ch. 3).

Parameters (R inner radius, h fill height, xi11 = 1.84118 first root of J1'):

- natural frequency ``omega1^2 = (g xi11 / R) tanh(xi11 h / R)``, rod length ``L = g / omega1^2``;
- sloshing mass ``m1 = m_water 2R / (xi11 h (xi11^2 - 1)) tanh(xi11 h / R)``;
- the mass hangs at rest at the convective height ``h1 = h [1 - (cosh l - 1) / (l sinh l)]``,
  ``l = xi11 h / R`` (Veletsos & Yang 1977; EN 1998-4 Annex A, force-equivalent, base pressure
  excluded); the pivot is ``L`` above it, on the axis;
- damping ratio ``zeta``: the cup's value, or the laminar boundary-layer (Stokes) estimate of
  Mikishev & Doroshkin / Stephens et al. (NASA TN D-1367, 1962), quoted in SP-106 sec. 4.2 and
  Ibrahim 2005 sec. 1.6:
  ``zeta = 0.79 sqrt(nu) R^(-3/4) g^(-1/4) [1 + 0.318 / sinh(l) (1 + (1 - h/R) / cosh(l))]``
  (``log decrement = 2 pi zeta``), ``nu`` the kinematic viscosity of water. About 0.005 for a
  cup of a few cm; real cups often damp more (contact line), so a measured value may be given.

Frames. The cup frame has its origin at the centre of the cup's bottom, z along the axis. Every
vector here is expressed in the cup frame. The drive is the cup frame's *specific force*
``f_cup = R_world_cup^T (a_world_cup - g_world)`` (m/s^2; ``(0, 0, +9.81)`` at rest and level),
its angular velocity ``omega_cup`` (rad/s) and angular acceleration ``alpha_cup`` (rad/s^2).

State ``x = (a, b, da, db)`` (rad, rad, rad/s, rad/s). The rod's unit direction from the pivot
to the mass is ``n(a, b) = (sin a cos b, sin b, -cos a cos b)``, i.e.
``n = R_y(-a) R_x(b) (0, 0, -1)``:
``a`` swings the mass towards +x, then ``b`` towards +y. The chart is smooth around the hanging
position ``a = b = 0``, its tangent vectors are orthogonal (mass matrix ``L^2 diag(cos^2 b, 1)``)
and it is singular only at ``|b| = 90 deg``, far beyond any spill. The slosh angle ``theta``
between the rod and the cup axis satisfies ``cos theta = cos a cos b``; the free surface is taken
perpendicular to the rod, so it rises at the wall by ``R tan theta``.

Equations of motion (per unit mass, in the cup frame; Lagrange with generalised forces):
``r = p_pivot + L n``, ``v = L (n_a da + n_b db)``,
``A = -f_cup - alpha x r - omega x (omega x r) - 2 omega x v`` (gravity, inertial, centrifugal and
Coriolis accelerations),
``dda = (c_a . A) / (L cos b) + 2 tan b da db - 2 zeta w da``, ``c_a = (cos a, 0, sin a)``,
``ddb = (n_b . A) / L - sin b cos b da^2 - 2 zeta w db``, ``w = omega1``.
Linearised at rest this is ``dda + 2 zeta w da + w^2 a = -f_x / L``: the first slosh mode.

Every function that takes ``lib`` works with ``lib=numpy`` (floats or arrays, vectorised along a
trailing axis) and ``lib=casadi`` (SX/MX expressions, for the NMPC).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import numpy as np

from sloshless.controller.cup import GRAVITY, CupConfig

XI11 = 1.84118  # first zero of J1' (first antisymmetric mode of a circular cylinder)
WATER_KINEMATIC_VISCOSITY = 1.0e-6  # m^2/s, water at 20 C

#: Largest |b| the numeric simulator lets the pendulum reach (rad): the chart's singularity is at
#: 90 deg; at this angle the water is long spilled (the rise is ~12 cup radii).
_B_LIMIT = math.radians(85.0)

Vec = Any  # a numpy array or a CasADi SX/MX column


# ------------------------------------------------------------------------------ lib shim
def _stack(lib: ModuleType, *comps: Any) -> Vec:
    """A 3-vector (numpy: array, stacked along the first axis; CasADi: a column)."""
    if lib is np:
        return np.array(np.broadcast_arrays(*comps), dtype=float)
    return lib.vertcat(*comps)


def _dot(u: Vec, v: Vec) -> Any:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _cross(lib: ModuleType, u: Vec, v: Vec) -> Vec:
    return _stack(
        lib,
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    )


def _as_vec3(lib: ModuleType, v: Any, name: str) -> Vec:
    if lib is np:
        arr = np.asarray(v, dtype=float)
        if arr.shape[:1] != (3,):
            raise ValueError(f"{name} must have 3 entries, got shape {arr.shape}")
        return arr
    return v


# ------------------------------------------------------------------------------ parameters
def viscous_damping_ratio(radius: float, fill_height: float,
                          nu: float = WATER_KINEMATIC_VISCOSITY, g: float = GRAVITY) -> float:
    """Laminar boundary-layer damping ratio of the first slosh mode of a flat-bottom cylinder.

    Mikishev & Doroshkin's formula as quoted in Abramson, NASA SP-106 (1966) sec. 4.2 and Ibrahim,
    *Liquid Sloshing Dynamics* (2005) sec. 1.6 (log decrement ``delta = 2 pi zeta``):
    ``zeta = 0.79 sqrt(nu) R^(-3/4) g^(-1/4) [1 + 0.318/sinh(l) (1 + (1 - h/R)/cosh(l))]``,
    ``l = 1.84 h / R``.

    Args:
        radius: inner radius R, m.
        fill_height: water depth h, m.
        nu: kinematic viscosity, m^2/s.
        g: gravity, m/s^2.

    Returns:
        The damping ratio (dimensionless).
    """
    lam = XI11 * fill_height / radius
    # 1/sinh(l) and 1/cosh(l) through exp(-l): no overflow for deep water (l of hundreds)
    e = math.exp(-lam)
    inv_sinh, inv_cosh = 2.0 * e / -math.expm1(-2.0 * lam), 2.0 * e / (1.0 + e * e)
    bottom = 0.318 * inv_sinh * (1.0 + (1.0 - fill_height / radius) * inv_cosh)
    return 0.79 * math.sqrt(nu) * radius**-0.75 * g**-0.25 * (1.0 + bottom)


@dataclass(frozen=True)
class SloshParams:
    """Parameters of the slosh pendulum of one cup (SI units, cup frame).

    Attributes:
        omega_n: natural angular frequency of the first mode, rad/s.
        length: rod length ``g / omega_n^2``, m.
        slosh_mass: mass of the pendulum bob ``m1``, kg.
        rigid_mass: water that moves with the cup, ``m_water - m1``, kg.
        rigid_com_height: height of the rigid water's centre of mass above the cup bottom, m (so
            that rigid water plus the hanging bob have their centre at ``h / 2``).
        damping_ratio: viscous damping ratio of the mode.
        radius: inner radius of the cup, m.
        freeboard: rim height above the calm surface, m.
        p_cup_pivot: pivot position in the cup frame, m.
        gravity: the ``g`` the rod length was computed with, m/s^2.
    """

    omega_n: float
    length: float
    slosh_mass: float
    rigid_mass: float
    rigid_com_height: float
    damping_ratio: float
    radius: float
    freeboard: float
    p_cup_pivot: tuple[float, float, float]
    gravity: float = GRAVITY

    @property
    def frequency_hz(self) -> float:
        """Natural frequency of the first mode, Hz."""
        return self.omega_n / (2.0 * math.pi)

    @property
    def period_s(self) -> float:
        """Natural period, s."""
        return 1.0 / self.frequency_hz

    @property
    def bob_rest_height(self) -> float:
        """Height of the bob above the cup bottom when the water is calm, m."""
        return self.p_cup_pivot[2] - self.length

    @classmethod
    def from_cup(cls, cup: CupConfig, damping_ratio: float | None = None,
                 g: float = GRAVITY) -> SloshParams:
        """The pendulum of ``cup`` (formulas in the module docstring).

        Args:
            cup: the cup and its water.
            damping_ratio: overrides ``cup.damping_ratio``; ``None``: the cup's value, or the
                viscous estimate :func:`viscous_damping_ratio` when the cup has none.
            g: gravity, m/s^2.

        Raises:
            ValueError: the cup holds no water (``fill_height`` is 0).
        """
        R, h = cup.radius, cup.fill_height
        if h <= 0.0:
            raise ValueError("cup.fill_height: the slosh model needs water (fill_height > 0)")
        lam = XI11 * h / R
        omega2 = g * XI11 / R * math.tanh(lam)
        length = g / omega2
        m_water = cup.water_mass
        m1 = m_water * 2.0 * R / (XI11 * h * (XI11**2 - 1.0)) * math.tanh(lam)
        h1 = h * (1.0 - math.tanh(lam / 2.0) / lam)  # (cosh l - 1) / (l sinh l) = tanh(l/2) / l
        m0 = m_water - m1
        h0 = (m_water * h / 2.0 - m1 * h1) / m0
        zeta = damping_ratio if damping_ratio is not None else cup.damping_ratio
        if zeta is None:
            zeta = viscous_damping_ratio(R, h, g=g)
            if zeta >= 1.0:
                raise ValueError(
                    f"cup.fill_height: {h} m of water is too shallow for the slosh model (its "
                    f"viscous damping estimate is {zeta:.3g} >= 1); give a damping_ratio"
                )
        if not 0.0 <= zeta < 1.0:
            raise ValueError(f"damping_ratio must be in [0, 1), got {zeta}")
        return cls(
            omega_n=math.sqrt(omega2),
            length=length,
            slosh_mass=m1,
            rigid_mass=m0,
            rigid_com_height=h0,
            damping_ratio=float(zeta),
            radius=R,
            freeboard=cup.freeboard,
            p_cup_pivot=(0.0, 0.0, h1 + length),
            gravity=g,
        )


# ------------------------------------------------------------------------------ kinematics
def _basis(x: Vec, lib: ModuleType) -> tuple[Vec, Vec, Vec, tuple[Any, ...]]:
    """``n``, ``n_a``, ``n_b`` and the trig values of the chart."""
    a, b = x[0], x[1]
    sa, ca_, sb, cb = lib.sin(a), lib.cos(a), lib.sin(b), lib.cos(b)
    n = _stack(lib, sa * cb, sb, -ca_ * cb)
    n_a = _stack(lib, ca_ * cb, 0.0 * a, sa * cb)
    n_b = _stack(lib, -sa * sb, cb, ca_ * sb)
    return n, n_a, n_b, (sa, ca_, sb, cb)


def rod_direction(x: Vec, lib: ModuleType = np) -> Vec:
    """Unit vector from the pivot to the bob, cup frame."""
    return _basis(x, lib)[0]


def surface_normal(x: Vec, lib: ModuleType = np) -> Vec:
    """Upward unit normal of the (planar) free surface, cup frame: ``-n``."""
    return -rod_direction(x, lib)


def bob_position(x: Vec, params: SloshParams, lib: ModuleType = np) -> Vec:
    """Position of the sloshing mass in the cup frame, m."""
    n = rod_direction(x, lib)
    p = params.p_cup_pivot
    L = params.length
    return _stack(lib, p[0] + L * n[0], p[1] + L * n[1], p[2] + L * n[2])


def bob_offset(x: Vec, params: SloshParams, lib: ModuleType = np) -> Vec:
    """Displacement of the sloshing mass from its calm position, cup frame, m."""
    n = rod_direction(x, lib)
    L = params.length
    return _stack(lib, L * n[0], L * n[1], L * (n[2] + 1.0))


def _bob_velocity(x: Vec, n_a: Vec, n_b: Vec, L: float, lib: ModuleType) -> Vec:
    da, db = x[2], x[3]
    return _stack(lib, *(L * (n_a[i] * da + n_b[i] * db) for i in range(3)))


# ------------------------------------------------------------------------------ dynamics
def slosh_rhs(x: Vec, f_cup: Vec, omega_cup: Vec, alpha_cup: Vec, params: SloshParams,
              lib: ModuleType = np) -> Vec:
    """Time derivative of the pendulum state.

    Args:
        x: state ``(a, b, da, db)``, rad and rad/s (module docstring).
        f_cup: specific force of the cup frame origin in the cup frame,
            ``R_world_cup^T (a_world_cup - g_world)``, m/s^2.
        omega_cup: angular velocity of the cup, cup frame, rad/s.
        alpha_cup: angular acceleration of the cup, cup frame, rad/s^2.
        params: the cup's pendulum.
        lib: ``numpy`` or ``casadi``.

    Returns:
        ``dx = (da, db, dda, ddb)`` (numpy array or CasADi column).
    """
    f = _as_vec3(lib, f_cup, "f_cup")
    w = _as_vec3(lib, omega_cup, "omega_cup")
    al = _as_vec3(lib, alpha_cup, "alpha_cup")
    L = params.length
    n, _n_a, n_b, (sa, ca_, sb, cb) = _basis(x, lib)
    da, db = x[2], x[3]
    p = params.p_cup_pivot
    r = _stack(lib, p[0] + L * n[0], p[1] + L * n[1], p[2] + L * n[2])
    v = _bob_velocity(x, _n_a, n_b, L, lib)
    a_rot = _cross(lib, al, r)
    a_cen = _cross(lib, w, _cross(lib, w, r))
    a_cor = _cross(lib, w, v)
    A = _stack(lib, *(-f[i] - a_rot[i] - a_cen[i] - 2.0 * a_cor[i] for i in range(3)))
    c_a = _stack(lib, ca_, 0.0 * sa, sa)
    two_zw = 2.0 * params.damping_ratio * params.omega_n
    dda = _dot(c_a, A) / (L * cb) + 2.0 * (sb / cb) * da * db - two_zw * da
    ddb = _dot(n_b, A) / L - sb * cb * da * da - two_zw * db
    if lib is np:
        return np.array(np.broadcast_arrays(da, db, dda, ddb), dtype=float)
    return lib.vertcat(da, db, dda, ddb)


def reaction_force(x: Vec, f_cup: Vec, omega_cup: Vec, alpha_cup: Vec, params: SloshParams,
                   lib: ModuleType = np) -> Vec:
    """Force the sloshing mass exerts on the cup, N, cup frame, applied at the pivot.

    It is minus the bob's mass times its own specific force,
    ``-m1 (f_cup + alpha x r + omega x (omega x r) + 2 omega x v + a_rel)``: rod tension plus the
    viscous damping force. At rest it is the bob's weight, ``(0, 0, -m1 g)``. The rest of the
    water (``params.rigid_mass`` at ``params.rigid_com_height``) moves rigidly with the cup, so a
    simulator gives the cup body that mass and applies this force on top.

    Args: as :func:`slosh_rhs`.

    Returns:
        The force (3,), N, in the cup frame.
    """
    f = _as_vec3(lib, f_cup, "f_cup")
    w = _as_vec3(lib, omega_cup, "omega_cup")
    al = _as_vec3(lib, alpha_cup, "alpha_cup")
    L = params.length
    dx = slosh_rhs(x, f, w, al, params, lib)
    n, n_a, n_b, (sa, ca_, sb, cb) = _basis(x, lib)
    da, db, dda, ddb = x[2], x[3], dx[2], dx[3]
    n_aa = _stack(lib, -sa * cb, 0.0 * sa, ca_ * cb)
    n_ab = _stack(lib, -ca_ * sb, 0.0 * sa, -sa * sb)
    n_bb = _stack(lib, -sa * cb, -sb, ca_ * cb)
    a_rel = _stack(lib, *(
        L * (n_a[i] * dda + n_b[i] * ddb + n_aa[i] * da * da + 2.0 * n_ab[i] * da * db
             + n_bb[i] * db * db)
        for i in range(3)
    ))
    p = params.p_cup_pivot
    r = _stack(lib, p[0] + L * n[0], p[1] + L * n[1], p[2] + L * n[2])
    v = _bob_velocity(x, n_a, n_b, L, lib)
    a_rot = _cross(lib, al, r)
    a_cen = _cross(lib, w, _cross(lib, w, r))
    a_cor = _cross(lib, w, v)
    m1 = params.slosh_mass
    return _stack(lib, *(
        -m1 * (f[i] + a_rot[i] + a_cen[i] + 2.0 * a_cor[i] + a_rel[i]) for i in range(3)
    ))


# ------------------------------------------------------------------------------ outputs
def tan_slosh_angle_sq(x: Vec, lib: ModuleType = np) -> Any:
    """``tan^2 theta = (n_x^2 + n_y^2) / n_z^2``: smooth everywhere below 90 deg (optimisers)."""
    n = rod_direction(x, lib)
    return (n[0] ** 2 + n[1] ** 2) / n[2] ** 2


def slosh_angle(x: Vec, lib: ModuleType = np) -> Any:
    """Angle between the rod (hence the free-surface normal) and the cup axis, rad, in [0, pi].

    Computed as ``atan2(|n_xy|, -n_z)``; its gradient is undefined at exactly 0, so optimisers
    should bound :func:`tan_slosh_angle_sq` instead.
    """
    n = rod_direction(x, lib)
    return lib.arctan2(lib.sqrt(n[0] ** 2 + n[1] ** 2), -n[2])


def wall_rise(x: Vec, params: SloshParams, lib: ModuleType = np) -> Any:
    """Rise of the free surface at the wall, ``R tan theta``, m (the plane pivots about the axis,
    which conserves the volume). Numerically ``inf`` from 90 deg on (the cup is long spilled);
    the CasADi expression is meant for angles below 90 deg."""
    n = rod_direction(x, lib)
    horiz = lib.sqrt(n[0] ** 2 + n[1] ** 2)
    if lib is np:  # at or past 90 deg the surface is vertical: report an infinite rise
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(-n[2] > 1e-12, params.radius * horiz / -n[2], np.inf)
    return params.radius * horiz / (-n[2])


def spill_margin(x: Vec, params: SloshParams, lib: ModuleType = np) -> Any:
    """``1 - rise / freeboard``: 1 calm, <= 0 spilled."""
    return 1.0 - wall_rise(x, params, lib) / params.freeboard


def spill_margin_sq(x: Vec, params: SloshParams, lib: ModuleType = np) -> Any:
    """``1 - (rise / freeboard)^2``: the same sign as :func:`spill_margin`, smooth (optimisers)."""
    return 1.0 - (params.radius / params.freeboard) ** 2 * tan_slosh_angle_sq(x, lib)


# ------------------------------------------------------------------------------ simulator
def _rhs_scalar(x: tuple[float, ...], f: tuple[float, ...], w: tuple[float, ...],
                al: tuple[float, ...], params: SloshParams) -> tuple[float, float, float, float]:
    """:func:`slosh_rhs` on plain floats (the simulator's hot path, ~10x faster than numpy on
    3-vectors); ``tests/controller/test_slosh.py`` checks it equals :func:`slosh_rhs`."""
    a, b, da, db = x
    sa, ca_, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
    L = params.length
    px, py, pz = params.p_cup_pivot
    nx, ny, nz = sa * cb, sb, -ca_ * cb
    rx, ry, rz = px + L * nx, py + L * ny, pz + L * nz
    # v = L (n_a da + n_b db)
    vx = L * (ca_ * cb * da - sa * sb * db)
    vy = L * (cb * db)
    vz = L * (sa * cb * da + ca_ * sb * db)
    wx, wy, wz = w
    ax, ay, az = al
    # omega x r, omega x (omega x r), alpha x r, omega x v
    wrx, wry, wrz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
    cex, cey, cez = wy * wrz - wz * wry, wz * wrx - wx * wrz, wx * wry - wy * wrx
    arx, ary, arz = ay * rz - az * ry, az * rx - ax * rz, ax * ry - ay * rx
    cox, coy, coz = wy * vz - wz * vy, wz * vx - wx * vz, wx * vy - wy * vx
    Ax = -f[0] - arx - cex - 2.0 * cox
    Ay = -f[1] - ary - cey - 2.0 * coy
    Az = -f[2] - arz - cez - 2.0 * coz
    two_zw = 2.0 * params.damping_ratio * params.omega_n
    dda = (ca_ * Ax + sa * Az) / (L * cb) + 2.0 * (sb / cb) * da * db - two_zw * da
    ddb = (-sa * sb * Ax + cb * Ay + ca_ * sb * Az) / L - sb * cb * da * da - two_zw * db
    return da, db, dda, ddb


def _reaction_scalar(x: tuple[float, ...], f: tuple[float, ...], w: tuple[float, ...],
                     al: tuple[float, ...], params: SloshParams) -> tuple[float, float, float]:
    """:func:`reaction_force` on plain floats (the simulator's hot path)."""
    a, b, da, db = x
    _, _, dda, ddb = _rhs_scalar(x, f, w, al, params)
    sa, ca_, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
    L = params.length
    px, py, pz = params.p_cup_pivot
    rx, ry, rz = px + L * sa * cb, py + L * sb, pz - L * ca_ * cb
    vx = L * (ca_ * cb * da - sa * sb * db)
    vy = L * (cb * db)
    vz = L * (sa * cb * da + ca_ * sb * db)
    # a_rel = L (n_a dda + n_b ddb + n_aa da^2 + 2 n_ab da db + n_bb db^2)
    da2, dadb, db2 = da * da, 2.0 * da * db, db * db
    arx = L * (ca_ * cb * dda - sa * sb * ddb - sa * cb * da2 - ca_ * sb * dadb - sa * cb * db2)
    ary = L * (cb * ddb - sb * db2)
    arz = L * (sa * cb * dda + ca_ * sb * ddb + ca_ * cb * da2 - sa * sb * dadb + ca_ * cb * db2)
    wx, wy, wz = w
    ax, ay, az = al
    wrx, wry, wrz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
    m1 = params.slosh_mass
    return (
        -m1 * (f[0] + (ay * rz - az * ry) + (wy * wrz - wz * wry) + 2.0 * (wy * vz - wz * vy)
               + arx),
        -m1 * (f[1] + (az * rx - ax * rz) + (wz * wrx - wx * wrz) + 2.0 * (wz * vx - wx * vz)
               + ary),
        -m1 * (f[2] + (ax * ry - ay * rx) + (wx * wry - wy * wrx) + 2.0 * (wx * vy - wy * vx)
               + arz),
    )


def _rk4(x0: tuple[float, ...], dt: float, f_: tuple[float, ...], w_: tuple[float, ...],
         al_: tuple[float, ...], params: SloshParams) -> list[float]:
    a, b, da, db = x0
    h = 0.5 * dt  # the stages written out (no per-stage tuples built from generators)
    k1 = _rhs_scalar(x0, f_, w_, al_, params)
    k2 = _rhs_scalar((a + h * k1[0], b + h * k1[1], da + h * k1[2], db + h * k1[3]),
                     f_, w_, al_, params)
    k3 = _rhs_scalar((a + h * k2[0], b + h * k2[1], da + h * k2[2], db + h * k2[3]),
                     f_, w_, al_, params)
    k4 = _rhs_scalar((a + dt * k3[0], b + dt * k3[1], da + dt * k3[2], db + dt * k3[3]),
                     f_, w_, al_, params)
    s = dt / 6.0
    return [a + s * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            b + s * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            da + s * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
            db + s * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])]


class SloshDivergedError(ValueError):
    """The pendulum's state left the floats during one :meth:`SloshSimulator.step` (a violent
    drive, or a bob already whirling far past the rim): the water is long spilled.

    The message names the state the step started from and the drive held over it; that drive is
    only the last one (under gravity alone a whirling bob can diverge), not necessarily what
    spilled the water.

    Attributes:
        x: the state ``(a, b, da, db)`` before the step (rad, rad/s).
        f_cup, omega_cup, alpha_cup: the drive of the step, cup frame (m/s^2, rad/s, rad/s^2).
    """

    def __init__(self, x: tuple[float, ...], f_cup: tuple[float, ...],
                 omega_cup: tuple[float, ...], alpha_cup: tuple[float, ...]) -> None:
        self.x, self.f_cup, self.omega_cup, self.alpha_cup = x, f_cup, omega_cup, alpha_cup
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, math.cos(x[0]) * math.cos(x[1])))))
        super().__init__(
            f"the slosh state diverged from a slosh angle of {tilt:.3g} deg and rates "
            f"|(da, db)| = {math.hypot(x[2], x[3]):.3g} rad/s under a drive of "
            f"|f_cup| = {math.hypot(*f_cup):.3g} m/s^2, |omega| = {math.hypot(*omega_cup):.3g} "
            f"rad/s, |alpha| = {math.hypot(*alpha_cup):.3g} rad/s^2"
        )


class SloshSimulator:
    """Numeric slosh state of one cup, stepped with RK4 (inputs held over a step).

    Steps longer than ``max_substep`` are split, so RK4 stays accurate (at 1 kHz and omega_n of
    ~25 rad/s, ``omega_n dt`` is 0.025). Spills are latched: ``spilled`` stays true once the rise
    has reached the freeboard, and ``spill_count`` counts the separate times it did.

    Args:
        params: the pendulum; see :meth:`SloshParams.from_cup`.
        x0: initial state ``(a, b, da, db)``; default calm.
        max_substep: longest internal RK4 step, s; default ``0.05 / omega_n``.
    """

    def __init__(self, params: SloshParams, x0: np.ndarray | None = None,
                 max_substep: float | None = None) -> None:
        self.params = params
        self.max_substep = max_substep or 0.05 / params.omega_n
        self._x0 = np.zeros(4) if x0 is None else np.asarray(x0, dtype=float).copy()
        if self._x0.shape != (4,) or not np.all(np.isfinite(self._x0)):
            raise ValueError("x0 must be 4 finite numbers (a, b, da, db)")
        self.reset()

    @classmethod
    def from_cup(cls, cup: CupConfig, **kwargs: Any) -> SloshSimulator:
        """A simulator of ``cup``'s water at rest."""
        return cls(SloshParams.from_cup(cup), **kwargs)

    def reset(self, x: np.ndarray | None = None) -> None:
        """Back to ``x`` (default: the initial state); clears the spill record."""
        x = self._x0 if x is None else np.asarray(x, dtype=float)
        if x.shape != (4,) or not np.all(np.isfinite(x)):
            raise ValueError("the slosh state must be 4 finite numbers (a, b, da, db)")
        self.x = x.copy()
        self.t = 0.0
        self.spilled = False
        self.spill_count = 0
        self._was_over = False
        self.min_spill_margin = math.inf
        self.max_angle_deg = 0.0
        self._update_spill()

    def step(self, dt: float, f_cup: np.ndarray, omega_cup: np.ndarray | None = None,
             alpha_cup: np.ndarray | None = None) -> np.ndarray:
        """Advance by ``dt`` seconds under the given drive (see :func:`slosh_rhs`); returns x.

        Raises:
            ValueError: ``dt`` not positive or an input not finite; :class:`SloshDivergedError` (a
                ValueError) for a drive so violent that the state leaves the floats (the state
                is unchanged in every case).
        """
        dt = float(dt)
        f = tuple(float(v) for v in np.ravel(f_cup))
        w = (0.0, 0.0, 0.0) if omega_cup is None else tuple(float(v) for v in np.ravel(omega_cup))
        al = (0.0, 0.0, 0.0) if alpha_cup is None else tuple(float(v) for v in np.ravel(alpha_cup))
        if len(f) != 3 or len(w) != 3 or len(al) != 3:
            raise ValueError("f_cup, omega_cup and alpha_cup must have 3 entries each")
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive number of seconds, got {dt}")
        if not math.isfinite(sum(f) + sum(w) + sum(al)):
            raise ValueError("f_cup, omega_cup and alpha_cup must be finite")
        n_sub = max(1, math.ceil(dt / self.max_substep))
        h = dt / n_sub
        x = tuple(float(v) for v in self.x)
        try:
            for _ in range(n_sub):
                xs = _rk4(x, h, f, w, al, self.params)
                if abs(xs[1]) > _B_LIMIT:  # keep off the chart's singularity (long spilled)
                    xs[1] = math.copysign(_B_LIMIT, xs[1])
                    xs[3] = 0.0
                x = tuple(xs)
        except (ValueError, OverflowError):  # math.sin of an overflowed angle
            x = (math.nan,)
        if not all(math.isfinite(v) for v in x):
            raise SloshDivergedError(tuple(float(v) for v in self.x), f, w, al)
        self.x = np.array(x)
        self.t += dt
        self._update_spill()
        return self.x

    def _update_spill(self) -> None:
        # Scalar versions of slosh_angle / spill_margin (this runs every physics step).
        a, b = float(self.x[0]), float(self.x[1])
        cos_theta = math.cos(a) * math.cos(b)
        sin_theta = math.sqrt(max(0.0, 1.0 - cos_theta * cos_theta))
        self._angle = math.atan2(sin_theta, cos_theta)
        if cos_theta > 1e-12:
            self._rise = self.params.radius * sin_theta / cos_theta
        else:
            self._rise = math.inf
        margin = 1.0 - self._rise / self.params.freeboard
        self._margin = margin
        over = margin <= 0.0
        if over and not self._was_over:
            self.spill_count += 1
        self._was_over = over
        self.spilled = self.spilled or over
        self.min_spill_margin = min(self.min_spill_margin, margin)
        self.max_angle_deg = max(self.max_angle_deg, math.degrees(self._angle))

    def reaction_force(self, f_cup: np.ndarray, omega_cup: np.ndarray | None = None,
                       alpha_cup: np.ndarray | None = None) -> np.ndarray:
        """Force (N, cup frame, at ``params.p_cup_pivot``) of the bob on the cup, current state."""
        f = tuple(float(v) for v in np.ravel(f_cup))
        w = (0.0, 0.0, 0.0) if omega_cup is None else tuple(float(v) for v in np.ravel(omega_cup))
        al = (0.0, 0.0, 0.0) if alpha_cup is None else tuple(float(v) for v in np.ravel(alpha_cup))
        if len(f) != 3 or len(w) != 3 or len(al) != 3:
            raise ValueError("f_cup, omega_cup and alpha_cup must have 3 entries each")
        return np.array(_reaction_scalar(tuple(float(v) for v in self.x), f, w, al, self.params))

    @property
    def angle_deg(self) -> float:
        """Slosh angle, deg."""
        return math.degrees(self._angle)

    @property
    def wall_rise_m(self) -> float:
        """Rise of the surface at the wall, m (``inf`` from 90 deg on)."""
        return self._rise

    @property
    def spill_margin(self) -> float:
        """``1 - rise / freeboard`` now."""
        return self._margin

    @property
    def surface_normal(self) -> np.ndarray:
        """Upward unit normal of the free surface in the cup frame."""
        return surface_normal(self.x)
