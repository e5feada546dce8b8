"""Contact conditions of the objects standing free on the tray: no lift, no slip, no tip.

Each contact of a payload (:meth:`controller.payload.Payload.contacts`: an object, with its water
and everything stacked on it taken as one rigid body, on its support) stands on its flat base, a
disc of radius ``r`` or a rectangle, centred at the object's base centre; the tray frame's z is
the tray normal (every support's top face is parallel to the tray). :func:`support_margins` is the
general form; :func:`contact_margins` the one cup at the tray origin. Everything follows from the
*specific force* of the assembly's centre of mass in the tray frame,
``f = R_world_tray^T (a_com - g_world)`` (m/s^2; ``(0, 0, 9.81)`` at rest on a level tray), the
formulation of Heins & Schoellig, "Keep It Upright: Model Predictive Control for Nonprehensile
Object Transportation With Obstacle Avoidance on a Mobile Manipulator", IEEE RA-L 2023 (contact
force in the friction cone, the zero-moment point inside the support polygon).

Derivation. Newton: the total contact force is ``F = m f``. Euler about the centre of mass ``c``
(height ``h`` above the base, horizontal offset ``c_xy``): the contact force acting at the centre
of pressure ``p`` (z = 0) plus a torsional moment ``tau_z`` must supply
``dH = I alpha + omega x I omega`` (zero for a tray that does not rotate). Solving the x, y rows
for ``p``:

``p_xy = c_xy - h f_xy / f_z + (-dH_y, dH_x) / (m f_z)``.

- normal (no lift): ``f_z - fz_min >= 0``;
- no slip: the force lies in the Coulomb cone, ``mu_eff f_z - |f_xy| >= 0``, ``mu_eff =
  (1 - mu_margin) mu``. With a spin demand ``tau_z = I_zz alpha_z`` the ellipsoidal limit surface
  of a uniformly loaded disc is used (Howe & Cutkosky, "Practical force-motion models for sliding
  manipulation", IJRR 1996): ``(|F_xy| / (mu N))^2 + (tau_z / (k mu N))^2 <= 1``, ``k = 2 r / 3``
  (the largest torsional friction of a disc is ``2/3 mu N r``);
- no tip: the centre of pressure stays inside the base circle, ``|p_xy| <= r``, i.e.
  ``r f_z - |f_z c_xy - h f_xy + (-dH_y, dH_x)/m| >= 0``; for a centred cup on a tray that does
  not rotate this is ``r f_z - h |f_xy| >= 0``, a tipping angle ``atan(r / h)``.

The smooth forms (``smooth=True``, for optimisers) square the norms:
``mu_eff^2 f_z^2 - |f_xy|^2 - (tau_z/(k m))^2`` and ``r^2 f_z^2 - |...|^2``; they have the same
sign as the plain forms wherever ``f_z >= 0``, so pair them with the normal condition.

Units: normal and slip margins in m/s^2, tip margin in m^2/s^2 (m^4/s^4 squared forms).
Functions take ``lib=numpy`` or ``lib=casadi``.
"""

from __future__ import annotations

from dataclasses import replace
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np

from sloshless.controller.cup import CupConfig
from sloshless.controller.payload import Contact, Payload


class ContactMargins(NamedTuple):
    """The three contact conditions, each >= 0 when it holds.

    Attributes:
        normal: ``f_z - fz_min``, m/s^2 (the cup is pressed onto the tray).
        slip: friction-cone margin, m/s^2 (squared form: m^2/s^4).
        tip: tipping margin, m^2/s^2 (squared form: m^4/s^4).
    """

    normal: Any
    slip: Any
    tip: Any


def cup_contact(cup: CupConfig, com_height: float | None = None) -> Contact:
    """The one contact of ``cup`` alone at the tray origin (:meth:`Payload.contacts`), its centre
    of mass at ``com_height`` (m above the base) if given."""
    contact = Payload.from_cup(cup).contacts()[0]
    if com_height is None:
        return contact
    return replace(contact, com=np.array([0.0, 0.0, float(com_height)]))


def cup_inertia(cup: CupConfig) -> tuple[float, float]:
    """Moments of inertia ``(I_xx, I_zz)`` of cup plus water about their centre of mass, kg m^2
    (:meth:`PayloadObject.inertia`: a thin cylindrical wall, the water a solid cylinder frozen in
    place; for the torsional demand this overestimates: water barely spins)."""
    inertia = cup_contact(cup).inertia
    return float(inertia[0, 0]), float(inertia[2, 2])


def contact_margins(
    f_tray: Any,
    cup: CupConfig,
    lib: ModuleType = np,
    mu_margin: float = 0.0,
    alpha_tray: Any | None = None,
    *,
    omega_tray: Any | None = None,
    fz_min: float = 0.0,
    com_offset: Any | None = None,
    com_height: float | None = None,
    smooth: bool = False,
) -> ContactMargins:
    """Lift, slip and tip margins of one ``cup`` at the tray origin: :func:`support_margins` of
    its contact (derivation in the module docstring).

    The defaults are the physical conditions (what the checker tests); an optimiser passes its
    safety margins (``mu_margin``, ``fz_min``) and ``smooth=True``.

    Args:
        f_tray: specific force of the cup's centre of mass in the tray frame,
            ``R_world_tray^T (a_com - g_world)``, m/s^2 (3,).
        cup: the cup (radius = base radius, friction, masses, centre-of-mass height).
        lib: ``numpy`` or ``casadi``.
        mu_margin: fraction of the friction coefficient held back, ``mu_eff = (1 - mu_margin) mu``.
        alpha_tray: angular acceleration of the tray (and the cup), tray frame, rad/s^2; adds the
            torsional friction demand and the tipping moment ``I alpha``.
        omega_tray: angular velocity of the tray, tray frame, rad/s (gyroscopic moment).
        fz_min: smallest acceptable normal specific force, m/s^2.
        com_offset: horizontal offset ``(x, y)`` of the centre of mass from the cup axis, tray
            frame, m (e.g. the slosh bob's shift: ``m1 / m_total * bob_offset``).
        com_height: centre-of-mass height above the base, m; default ``cup.com_height``.
        smooth: return the squared (smooth) slip and tip forms.

    Returns:
        :class:`ContactMargins` ``(normal, slip, tip)``.
    """
    if lib is np:
        f_tray = np.asarray(f_tray, dtype=float)
        if f_tray.shape[:1] != (3,):
            raise ValueError(f"f_tray must have 3 entries, got shape {f_tray.shape}")
    normal, slip, tips = support_margins(
        f_tray, cup_contact(cup, com_height), lib=lib, mu_margin=mu_margin, alpha_tray=alpha_tray,
        omega_tray=omega_tray, fz_min=fz_min, com_offset=com_offset, smooth=smooth)
    return ContactMargins(normal, slip, tips[0])


def tipping_angle(cup: CupConfig) -> float:
    """Static tilt of a level-standing cup at which it starts to tip, ``atan(r / h_com)``, rad."""
    return float(np.arctan2(cup.radius, cup.com_height))


def sliding_angle(cup: CupConfig) -> float:
    """Static tilt at which the cup starts to slide, ``atan(mu)``, rad."""
    return float(np.arctan(cup.friction))


def support_margins(
    f_com: Any,
    contact: Any,
    lib: ModuleType = np,
    mu_margin: float = 0.0,
    alpha_tray: Any | None = None,
    *,
    omega_tray: Any | None = None,
    fz_min: float = 0.0,
    com_offset: Any | None = None,
    tip_keep: float = 1.0,
    friction: Any | None = None,
    smooth: bool = False,
) -> tuple[Any, Any, tuple[Any, ...]]:
    """Lift, slip and tip margins of one support contact of a payload
    (:class:`controller.payload.Contact`: an object and all stacked on it, as one rigid body).

    The same derivation as :func:`contact_margins` (module docstring), with the assembly's full
    inertia ``I`` about its centre of mass ``c``, a contact plane through the object's base centre
    ``b`` (``d = c - b``, ``h = d_z``) and a circular or rectangular footprint. The centre of
    pressure relative to ``b`` is ``(z_x, z_y) / f_z`` with ``z_x = f_z d_x - h f_x - dH_y / M`` and
    ``z_y = f_z d_y - h f_y + dH_x / M``; no tip: inside the disc ``r f_z >= |z|``, or the rectangle
    ``a_x f_z >= |z_x|``, ``a_y f_z >= |z_y|``.

    Args:
        f_com: specific force of the assembly's centre of mass, tray axes, m/s^2 (3,).
        contact: the contact.
        lib: ``numpy`` or ``casadi``.
        mu_margin: fraction of the friction coefficient held back.
        alpha_tray: tray angular acceleration, tray axes, rad/s^2.
        omega_tray: tray angular velocity, tray axes, rad/s.
        fz_min: least normal specific force, m/s^2.
        com_offset: extra horizontal shift of the centre of mass (e.g. the slosh bobs'), m.
        tip_keep: the footprint is shrunk to this fraction of itself (a tipping margin).
        friction: the coefficient to use instead of ``contact.friction`` (e.g. a symbol).
        smooth: squared (smooth) slip and tip forms.

    Returns:
        ``(normal, slip, tips)``: ``tips`` has one entry for a disc and two for a rectangle, each
        >= 0 when it holds (normal and slip in m/s^2, tips in m^2/s^2; squared forms: slip in
        m^2/s^4, tips in m^4/s^4).
    """
    if not 0.0 <= mu_margin < 1.0:
        raise ValueError(f"mu_margin must be in [0, 1), got {mu_margin}")
    if lib is np:
        f_com = np.asarray(f_com, dtype=float)
    fx, fy, fz = f_com[0], f_com[1], f_com[2]
    M = contact.mass
    d = np.asarray(contact.com, float) - np.asarray(contact.base, float)
    dx, dy, h = float(d[0]), float(d[1]), float(d[2])
    mu = (1.0 - mu_margin) * (contact.friction if friction is None else friction)
    inertia = np.asarray(contact.inertia, dtype=float)
    dH = [0.0, 0.0, 0.0]
    if alpha_tray is not None:
        dH = [sum(inertia[r, k] * alpha_tray[k] for k in range(3) if inertia[r, k] != 0.0)
              for r in range(3)]
    if omega_tray is not None:
        Iw = [sum(inertia[r, k] * omega_tray[k] for k in range(3) if inertia[r, k] != 0.0)
              for r in range(3)]
        w = omega_tray
        gyro = (w[1] * Iw[2] - w[2] * Iw[1], w[2] * Iw[0] - w[0] * Iw[2],
                w[0] * Iw[1] - w[1] * Iw[0])
        dH = [dH[k] + gyro[k] for k in range(3)]
    if com_offset is not None:
        dx, dy = dx + com_offset[0], dy + com_offset[1]
    zx = fz * dx - h * fx - dH[1] / M
    zy = fz * dy - h * fy + dH[0] / M
    spin = dH[2] / (M * contact.torsion_radius)
    load_sq = fx * fx + fy * fy + spin * spin
    normal = fz - fz_min
    shape = contact.footprint
    if shape[0] == "circle":
        r = tip_keep * shape[1]
        if smooth:
            tips: tuple[Any, ...] = (r * r * fz * fz - zx * zx - zy * zy,)
        else:
            tips = (r * fz - lib.sqrt(zx * zx + zy * zy),)
    else:
        ax, ay = tip_keep * shape[1], tip_keep * shape[2]
        if smooth:
            tips = (ax * ax * fz * fz - zx * zx, ay * ay * fz * fz - zy * zy)
        else:
            tips = (ax * fz - lib.fabs(zx), ay * fz - lib.fabs(zy))
    slip = mu * mu * fz * fz - load_sq if smooth else mu * fz - lib.sqrt(load_sq)
    return normal, slip, tips
